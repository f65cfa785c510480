"""Open-loop scenarios: a scripted robot, scripted walkers, a simulated detector, ground truth.

``generate(cfg, seed)`` integrates the robot's scripted trajectory (segments of
constant forward speed v and turn rate w), builds the people of the scenario
(random statures, widths, appearance and a small waypoint jitter drawn from the
seed), renders every frame with :func:`rpfd.sim.render.render_frame` and returns
a :class:`Sequence` with the frames (odometry with noise in ``frame.odom``) and
the ground truth of the target (person 0) in base_link at each frame.

Odometry noise: each step integrates ``v (1 + s_v + n_v)`` and ``w (1 + s_w + n_w) + b_w``
with a per-sequence scale error s ~ N(0, odom_scale_std), white n ~ N(0, odom_noise_std)
and a gyro-like bias b_w ~ N(0, odom_bias_std), so odom drifts slowly from the truth
as wheel odometry does. Truth uses the true robot pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from rpfd.camera import CameraConfig
from rpfd.config import Section
from rpfd.geometry import CameraModel
from rpfd.io.observations import GroundTruth, PersonTruth, TargetTruth
from rpfd.sim import people as P
from rpfd.sim.body import ANKLE_LIFT, H_ANKLE, H_HIP, H_KNEE, H_SHOULDER, SIDE_WIDTH, BodyShape
from rpfd.sim.depth import DepthScanSim, LegScanSim
from rpfd.sim.render import Obstacle, RenderNoise, render_frame
from rpfd.types import FrameObservations, Pose2D


class BodySpec(Section):
    """A person's proportions beyond stature and width (``rpfd.sim.body.BodyShape``; unset = standard)."""

    shoulder_frac: float = Field(H_SHOULDER, gt=0.6, lt=0.95, description="shoulder height standing, of stature")
    hip_frac: float = Field(H_HIP, gt=0.4, lt=0.65, description="hip joint height standing, of stature")
    knee_frac: float = Field(H_KNEE, gt=0.2, lt=0.35, description="knee height standing, of stature")
    ankle_frac: float = Field(H_ANKLE, gt=0.02, lt=0.08, description="ankle bone height above the bare sole, of stature")
    toe_m: float | None = Field(None, ge=0, le=0.5, description="ankle bone to toe tip, shoes on, m (default 0.11 of stature)")
    heel_m: float | None = Field(None, ge=0, le=0.5, description="ankle bone to heel back, shoes on, m (default 0.04 of stature)")
    ankle_lift: float = Field(ANKLE_LIFT, ge=0, le=0.3, description="peak rise of the swinging ankle at normal speed, m")
    shoe_m: float = Field(0.0, ge=0, le=0.1, description="shoe sole thickness: the whole body stands this much higher, m")
    stride_scale: float = Field(1.0, ge=0.5, le=1.5, description="stride relative to the average at that speed")
    side_width: float = Field(SIDE_WIDTH, ge=0.3, le=1.0, description="apparent width side-on / frontal width")


class PersonSpec(Section):
    """One walker of a scenario. Waypoints are in the world frame = base_link at t = 0."""

    role: Literal["target", "lookalike", "other"] = Field("other", description="person 0 must be the target")
    waypoints: list[tuple[float, float]] = Field(..., min_length=1, description="ground positions to walk through, m")
    speed: float = Field(1.1, gt=0, le=3.0, description="cruise speed, m/s")
    dwell: float | list[float] = Field(0.0, description="seconds standing at each waypoint, the first one "
                                       "included (scalar = all)")
    start_time: float = Field(0.0, ge=0, description="the walker stands at its first waypoint until then, s")
    present: tuple[float, float] | None = Field(None, description="[t_enter, t_exit]: in the world only then")
    stature: float | None = Field(None, ge=1.0, le=2.3, description="m; random in 1.55..1.95 if unset")
    width: float | None = Field(None, ge=0.2, le=1.0, description="body width with arms, m; random 0.45..0.6")
    jitter: float = Field(0.1, ge=0, description="std of the per-seed waypoint jitter, m")
    lookalike_cosine: float = Field(0.92, ge=-1, le=1, description="appearance similarity to the target (lookalike)")
    turn_rate: float = Field(2.0, gt=0, description="max turn rate, rad/s")
    initial_heading_deg: float | None = Field(None, description="facing at the start (default: toward waypoint 2)")
    final_heading_deg: float | None = Field(None, description="turn to face this way once arrived")
    body: BodySpec | None = Field(None, description="proportions, feet, shoes, stride (default: the standard body)")

    @model_validator(mode="after")
    def _dwell_len(self) -> "PersonSpec":
        if isinstance(self.dwell, list) and len(self.dwell) != len(self.waypoints):
            raise ValueError(f"dwell has {len(self.dwell)} entries for {len(self.waypoints)} waypoints")
        return self


def check_target_first(people: list[PersonSpec]) -> None:
    """Person 0 is the target, and the only one (the scenario's and the sim profile's rule)."""
    roles = [p.role for p in people]
    if not roles or roles[0] != "target" or roles.count("target") != 1:
        raise ValueError("people[0] must be the one person with role 'target'")


class RobotSegment(Section):
    """A piece of the robot's scripted trajectory: constant v (m/s) and w (rad/s) for ``duration`` s."""

    duration: float = Field(..., gt=0, description="s")
    v: float = Field(0.0, ge=-1.3, le=1.3, description="forward speed, m/s (Dingo limit 1.3)")
    w: float = Field(0.0, ge=-4.0, le=4.0, description="turn rate, rad/s (Dingo limit 4)")


class ScenarioConfig(Section):
    """A scenario: camera, robot script, people, detector noise."""

    name: str = Field("custom", description="scenario name, written to the observation header")
    description: str = Field("", description="one line, shown by --list")
    camera: CameraConfig = Field(default_factory=CameraConfig, description="the profile's camera section")
    duration: float = Field(30.0, gt=0, le=3600, description="s")
    fps: float = Field(10.0, gt=0, le=120, description="camera frame rate, Hz")
    robot: list[RobotSegment] = Field(default_factory=list, description="scripted motion; static once it ends")
    odom_noise_std: float = Field(0.02, ge=0, description="white relative error on v and w per step")
    odom_scale_std: float = Field(0.01, ge=0, description="per-sequence relative scale error of v and w")
    odom_bias_std: float = Field(0.002, ge=0, description="per-sequence bias on w, rad/s")
    people: list[PersonSpec] = Field(..., min_length=1, description="the walkers; people[0] is the target")
    obstacles: list[Obstacle] = Field(default_factory=list, description="static occluders (world frame)")
    noise: RenderNoise = Field(default_factory=RenderNoise, description="the simulated detector's noise")
    depth: DepthScanSim | None = Field(None, description="also simulate the depth camera's leg-height scan of every "
                                       "frame (rpfd.sim.depth), as a robot with the close-range path on "
                                       "(perception.legs) gets it; null = no depth (the presets)")
    feature_dim: int = Field(32, ge=2, le=4096, description="length of the appearance vectors")
    feature_noise: float = Field(0.15, ge=0, description="per-frame appearance noise")
    feature_drift: float = Field(0.2, ge=0, description="stationary std of the slow appearance drift")
    feature_drift_tau: float = Field(20.0, gt=0, description="time constant of the drift, s")
    frame_drop: float = Field(0.0, ge=0, lt=1, description="probability a camera frame is lost (no frame, no truth "
                              "line: the tracker sees a longer time step)")

    @model_validator(mode="after")
    def _target_first(self) -> "ScenarioConfig":
        check_target_first(self.people)
        return self


@dataclass
class Sequence:
    """A generated sequence: the camera, one FrameObservations and one GroundTruth per frame."""

    camera: CameraModel
    frames: list[FrameObservations]
    truth: list[GroundTruth]
    config: ScenarioConfig
    seed: int
    people: list[P.Person] = field(default_factory=list)
    robot_poses: list[Pose2D] = field(default_factory=list)  # true poses, one per frame


def robot_trajectory(segments: list[RobotSegment], times: np.ndarray) -> list[Pose2D]:
    """Exact integration of the scripted (v, w) segments at the given times (unicycle arcs)."""
    poses = []
    bounds = np.cumsum([0.0] + [s.duration for s in segments])
    for t in times:
        x = y = yaw = 0.0
        for k, s in enumerate(segments):
            dt = min(max(t - bounds[k], 0.0), s.duration)
            if dt <= 0:
                break
            if abs(s.w) < 1e-9:
                x += s.v * dt * math.cos(yaw)
                y += s.v * dt * math.sin(yaw)
            else:
                x += s.v / s.w * (math.sin(yaw + s.w * dt) - math.sin(yaw))
                y -= s.v / s.w * (math.cos(yaw + s.w * dt) - math.cos(yaw))
            yaw += s.w * dt
        poses.append(Pose2D(x, y, (yaw + math.pi) % (2 * math.pi) - math.pi))
    return poses


def _segment_at(segments: list[RobotSegment], t: float) -> tuple[float, float]:
    acc = 0.0
    for s in segments:
        if t < acc + s.duration:
            return s.v, s.w
        acc += s.duration
    return 0.0, 0.0


def noisy_odometry(segments: list[RobotSegment], times: np.ndarray, cfg: ScenarioConfig,
                   rng: np.random.Generator) -> list[Pose2D]:
    """Dead-reckoned odometry with scale, white and bias errors (module docstring)."""
    s_v, s_w = rng.normal(0.0, cfg.odom_scale_std, 2)
    b_w = rng.normal(0.0, cfg.odom_bias_std)
    x = y = yaw = 0.0
    out = [Pose2D(0.0, 0.0, 0.0)]
    sub = 10  # sub-steps per frame interval
    for k in range(1, len(times)):
        dt = (times[k] - times[k - 1]) / sub
        for j in range(sub):
            v, w = _segment_at(segments, times[k - 1] + (j + 0.5) * dt)
            if v == 0.0 and w == 0.0:
                continue  # a standing robot's encoders do not move: no drift at rest
            n_v, n_w = rng.normal(0.0, cfg.odom_noise_std, 2)
            v_m = v * (1 + s_v + n_v)
            w_m = w * (1 + s_w + n_w) + b_w
            x += v_m * dt * math.cos(yaw + 0.5 * w_m * dt)
            y += v_m * dt * math.sin(yaw + 0.5 * w_m * dt)
            yaw += w_m * dt
        out.append(Pose2D(x, y, (yaw + math.pi) % (2 * math.pi) - math.pi))
    return out


def build_people(cfg: ScenarioConfig, rng: np.random.Generator) -> list[P.Person]:
    """The scenario's people with their random body, jittered path and appearance."""
    out: list[P.Person] = []
    target_base = None
    for i, spec in enumerate(cfg.people):
        shape = BodyShape.random(rng)
        extra = spec.body.model_dump() if spec.body is not None else {}
        shape = BodyShape(spec.stature or shape.stature, spec.width or shape.width, **extra)
        wp = np.asarray(spec.waypoints, dtype=float)
        if spec.jitter > 0:
            wp = wp + rng.normal(0.0, spec.jitter, wp.shape)
        walker = P.Walker(
            i, shape, wp, speed=spec.speed * float(rng.uniform(0.95, 1.05)), dwell=spec.dwell,
            start_time=spec.start_time, turn_rate=spec.turn_rate, present=spec.present,
            duration=cfg.duration + 1.0,
            initial_heading=None if spec.initial_heading_deg is None else math.radians(spec.initial_heading_deg),
            face_last=None if spec.final_heading_deg is None else math.radians(spec.final_heading_deg),
        )
        if spec.role == "lookalike" and target_base is not None:
            base = P.lookalike_of(target_base, spec.lookalike_cosine, rng)
        else:
            base = P.random_unit(rng, cfg.feature_dim)
        if spec.role == "target":
            target_base = base
        app = P.Appearance(base, cfg.feature_noise, cfg.feature_drift, cfg.feature_drift_tau)
        out.append(P.Person(i, shape, walker, app, spec.role))
    return out


def body_truth(shape: BodyShape, view) -> dict:
    """The body's truth keys: stature (head top, shoes on), width, M_J above the ankle; for a
    non-standard body also its heights above the ground, its foot and this frame's sole offset."""
    out = {"stature": shape.head_top, "width": shape.width, "prior": shape.model_heights()}
    if not shape.is_default():
        out.update(heights=shape.ground_heights(), foot={"toe": shape.toe, "heel": shape.heel},
                   sole_offset=view.sole_offset)
    return out


def generate(cfg: ScenarioConfig, seed: int = 0) -> Sequence:
    """Generate the sequence of a scenario; the same (cfg, seed) gives the same sequence."""
    rng = np.random.default_rng(seed)
    rng_people, rng_odom, rng_render = (np.random.default_rng(s) for s in rng.integers(0, 2**63, 3))
    camera = cfg.camera.model()
    n = int(math.floor(cfg.duration * cfg.fps + 1e-9)) + 1
    times = np.arange(n) / cfg.fps
    poses = robot_trajectory(cfg.robot, times)
    odom = noisy_odometry(cfg.robot, times, cfg, rng_odom)
    people = build_people(cfg, rng_people)
    frames: list[FrameObservations] = []
    truth: list[GroundTruth] = []
    target_named = False
    kept: list[Pose2D] = []
    rng_drop = np.random.default_rng(rng.integers(0, 2**63))
    # Drawn last: a scenario with depth keeps every other draw of the same scenario without it.
    rng_depth = np.random.default_rng(rng.integers(0, 2**63))
    scanner = LegScanSim(camera, cfg.depth) if cfg.depth is not None else None
    for k, t in enumerate(times):
        if k > 0 and cfg.frame_drop > 0 and rng_drop.random() < cfg.frame_drop:
            continue
        res = render_frame(camera, poses[k], people, float(t), rng_render, cfg.noise, odom=odom[k],
                           obstacles=cfg.obstacles, scanner=scanner, scan_rng=rng_depth)
        tv = res.views.get(0)
        if not target_named and tv is not None and tv.detection_index is not None:
            res.frame.target = tv.detection_index
            target_named = True
        tgt = None
        if tv is not None and tv.full_box is not None:
            tgt = TargetTruth(x=tv.base_xy[0], y=tv.base_xy[1], box=tv.full_box,
                              visible_fraction=round(tv.visible_fraction * tv.in_image_fraction, 4),
                              detection_index=tv.detection_index, **body_truth(people[0].shape, tv))
        crowd = [PersonTruth(pid, v.base_xy[0], v.base_xy[1], v.full_box,
                             round(v.visible_fraction * v.in_image_fraction, 4), **body_truth(people[pid].shape, v))
                 for pid, v in sorted(res.views.items()) if v.full_box is not None]
        frames.append(res.frame)
        truth.append(GroundTruth(t=float(t), target=tgt, robot=poses[k], detection_ids=list(res.person_ids),
                                 people=crowd))
        kept.append(poses[k])
    return Sequence(camera, frames, truth, cfg, seed, people, kept)


# -- presets -------------------------------------------------------------------

DINGO = CameraConfig()  # 0.19 m high, pitch -17.5 deg (looking up), 640x480, fx 380
CHEST = CameraConfig(position=(0.0, 0.0, 1.0), pitch_deg=0.0)


def _path_ahead(segments: list[RobotSegment], lead: float, extend: float, step: float = 0.5) -> list[tuple[float, float]]:
    """The robot's own scripted path from ``lead`` m ahead of its start, extended ``extend`` m past its end.

    A target walking it at the robot's speed stays about ``lead`` m ahead along the path.
    """
    dur = sum(s.duration for s in segments)
    ts = np.arange(0.0, dur + 0.05, 0.05)
    poses = robot_trajectory(segments, ts)
    xy = np.array([[p.x, p.y] for p in poses])
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    end = poses[-1]
    out = [(float(lead), 0.0)]
    for s_ in np.arange(lead + step, arc[-1], step):
        i = int(np.searchsorted(arc, s_))
        out.append((float(xy[i, 0]), float(xy[i, 1])))
    for d in np.arange(step, extend + 1e-9, step):
        out.append((end.x + d * math.cos(end.yaw), end.y + d * math.sin(end.yaw)))
    return out


def _moving_robot() -> ScenarioConfig:
    v = 0.5
    segs = [RobotSegment(duration=3, v=0.0), RobotSegment(duration=10, v=v),
            RobotSegment(duration=8, v=v, w=0.2), RobotSegment(duration=8, v=v),
            RobotSegment(duration=6, v=v, w=-0.3), RobotSegment(duration=5, v=0.0)]
    dur = sum(s.duration for s in segs)
    return ScenarioConfig(
        name="moving-robot",
        description="Dingo camera on a robot driving straight and turning at 0.5 m/s (odometry with noise) "
                    "behind a target walking its path about 2 m ahead; a passer-by crosses.",
        camera=DINGO, duration=dur, robot=segs,
        people=[
            PersonSpec(role="target", waypoints=_path_ahead(segs, 2.2, 2.0), speed=v, start_time=3.0, jitter=0.03),
            PersonSpec(waypoints=[(9.0, 4.0), (9.0, -4.0)], speed=1.2, start_time=12.0),
        ],
    )


def _crowd(n: int, duration: float = 30.0) -> ScenarioConfig:
    """Target plus n - 1 people wandering 1.5..8 m ahead (benchmarks)."""
    rng = np.random.default_rng(1234 + n)
    people = [PersonSpec(role="target", waypoints=back_and_forth_pts(1.5, 4.5), speed=0.9)]
    for _ in range(n - 1):
        pts = [(float(rng.uniform(1.5, 8.0)), float(rng.uniform(-3.5, 3.5))) for _ in range(6)]
        people.append(PersonSpec(waypoints=pts, speed=float(rng.uniform(0.6, 1.4)), dwell=float(rng.uniform(0, 2))))
    return ScenarioConfig(name=f"crowd-{n}", description=f"target and {n - 1} wandering people (benchmark)",
                          camera=DINGO, duration=duration, people=people)


def back_and_forth_pts(near: float, far: float) -> list[tuple[float, float]]:
    return [tuple(p) for p in P.back_and_forth(near, far, 0.0, repeats=3, wander=0.6).tolist()]


def crowd(n_people: int, duration: float = 30.0) -> ScenarioConfig:
    """A scenario with ``n_people`` (target included) for benchmarks."""
    if n_people < 1:
        raise ValueError("n_people must be >= 1")
    return _crowd(n_people, duration)


PRESETS: dict[str, ScenarioConfig] = {
    "dingo-pl": ScenarioConfig(
        name="dingo-pl",
        description="PL-like: Dingo camera (0.19 m, looking up 17.5 deg), static robot; the target walks "
                    "between 0.5 and 6 m, stopping close (legs only in view) and far.",
        camera=DINGO, duration=45.0,
        people=[PersonSpec(
            role="target", speed=0.9,
            waypoints=[(2.2, 0.0), (0.55, 0.1), (3.0, 0.5), (6.0, -0.2), (3.0, -0.5), (0.6, 0.0),
                       (1.2, 0.5), (4.0, 0.8), (2.0, 0.0)],
            dwell=[2.0, 2.0, 0.0, 1.5, 0.0, 2.5, 0.0, 1.0, 0.0])],
    ),
    "chest-close": ScenarioConfig(
        name="chest-close",
        description="Chest-height camera (1.0 m, level): the target comes as close as 0.5 m, hips at the "
                    "camera's height, feet out of view.",
        camera=CHEST, duration=35.0,
        people=[PersonSpec(
            role="target", speed=0.8,
            waypoints=[(2.5, 0.0), (0.55, 0.0), (1.5, 0.6), (3.0, 0.0), (0.7, -0.3), (1.0, 0.3), (2.2, 0.0)],
            dwell=[2.0, 2.5, 0.0, 1.0, 2.5, 0.0, 0.0])],
    ),
    "dingo-far-start": ScenarioConfig(
        name="dingo-far-start",
        description="Dingo camera, static robot: the target stands 5.5 m away for 5 s (far views fix the "
                    "prior's scale), then walks to 1 m, waits, and back to 3 m.",
        camera=DINGO, duration=25.0,
        people=[PersonSpec(role="target", speed=0.9, jitter=0.05,
                           waypoints=[(5.5, 0.3), (1.0, 0.0), (3.0, -0.3)], dwell=[5.0, 3.0, 0.0],
                           initial_heading_deg=180.0)],
    ),
    "chest-table": ScenarioConfig(
        name="chest-table",
        description="Chest-height camera (1.0 m); the target walks behind a 0.75 m table 1.3 m ahead: legs hidden, "
                    "the box bottom is the table's edge, not the feet; then comes round it.",
        camera=CHEST, duration=35.0,
        obstacles=[Obstacle(x1=1.3, y1=1.0, x2=1.3, y2=-1.0, height=0.75)],
        people=[PersonSpec(
            role="target", speed=0.8,
            waypoints=[(3.0, 0.0), (2.3, 0.9), (2.3, -0.9), (3.5, -0.5), (3.2, 0.6), (2.0, 1.4), (1.0, 1.2),
                       (0.8, 0.5), (0.8, -0.5), (1.0, -1.2), (2.3, -1.3), (3.0, 0.0)],
            dwell=[2.0, 0.0, 1.5, 0.0, 1.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0, 0.0])],
    ),
    "dingo-crates": ScenarioConfig(
        name="dingo-crates",
        description="Dingo camera; crates 0.35 m high, 1.2 m ahead, hide the target's feet and knees while it "
                    "walks 2..4 m away behind them.",
        camera=DINGO, duration=35.0,
        obstacles=[Obstacle(x1=1.2, y1=0.7, x2=1.2, y2=-0.7, height=0.35)],
        people=[PersonSpec(
            role="target", speed=0.7,
            waypoints=[(2.5, 0.0), (4.0, 0.5), (3.0, -0.6), (2.0, 0.3), (3.5, 0.0), (2.5, 1.6), (2.5, -1.6),
                       (3.0, 0.0)],
            dwell=[2.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])],
    ),
    "crowd-occlusion": ScenarioConfig(
        name="crowd-occlusion",
        description="Dingo camera; the target walks 2.5..5 m ahead while four people walk between it and the robot.",
        camera=DINGO, duration=40.0,
        people=[
            PersonSpec(role="target", speed=0.7,
                       waypoints=[(3.0, 0.0), (4.5, 1.0), (5.0, -1.0), (3.0, -0.8), (2.5, 0.8), (3.5, 0.0)],
                       dwell=[2.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
            PersonSpec(waypoints=[(1.5, 3.0), (1.5, -3.0)], speed=1.1, start_time=3.0),
            PersonSpec(waypoints=[(1.8, -3.5), (2.0, 3.5)], speed=0.9, start_time=9.0),
            PersonSpec(waypoints=[(1.2, 2.5), (1.4, 0.2), (1.6, -2.5)], speed=0.8, dwell=[0, 1.5, 0], start_time=17.0),
            PersonSpec(waypoints=[(1.0, -2.5), (1.2, 2.5), (1.1, -2.5)], speed=1.3, start_time=25.0),
            # Walks in circles behind the target (a turning walker).
            PersonSpec(waypoints=[tuple(p) for p in P.circle((6.5, 0.0), 1.0, 0.0, 720.0, 24).tolist()], speed=0.8),
        ],
    ),
    "moving-robot": _moving_robot(),
    "ident-crossing": ScenarioConfig(
        name="ident-crossing",
        description="Identification: people cross the target's path; a standing person and a walking "
                    "companion hide the target completely for about 0.5..2 s.",
        camera=DINGO, duration=40.0,
        people=[
            PersonSpec(role="target", speed=0.6,
                       waypoints=[(4.0, 0.6), (4.0, 2.0), (4.0, -2.4), (4.0, 0.4), (3.5, 0.0)],
                       dwell=[3.0, 1.0, 1.0, 0.0, 0.0]),
            # Two people stand chatting in front of the target's path: the target walks behind them
            # (hidden about 1..2 s on each pass).
            PersonSpec(waypoints=[(1.6, -0.1), (1.6, -0.35)], speed=0.6, dwell=[0, 60], final_heading_deg=-90.0,
                       jitter=0.02),
            PersonSpec(waypoints=[(1.7, -0.85), (1.65, -0.6)], speed=0.6, dwell=[0, 60], final_heading_deg=90.0,
                       jitter=0.02),
            # Crosses between the robot and the target.
            PersonSpec(waypoints=[(2.2, 3.5), (2.2, -3.5)], speed=1.2, start_time=14.0, jitter=0.05),
            PersonSpec(waypoints=[(5.5, -3.5), (5.5, 3.5)], speed=1.0, start_time=20.0, jitter=0.05),
            # Walks alongside, nearer the robot, for a while.
            PersonSpec(waypoints=[(2.0, -3.0), (2.0, 0.5), (2.0, 3.0)], speed=0.8, start_time=24.0, jitter=0.03),
        ],
    ),
    "ident-lookalike": ScenarioConfig(
        name="ident-lookalike",
        description="Identification: a look-alike (appearance cosine 0.92) walks near the target and swaps sides.",
        camera=DINGO, duration=40.0,
        people=[
            PersonSpec(role="target", speed=0.8,
                       waypoints=[(3.0, 0.0), (3.5, -1.2), (4.5, 1.0), (3.0, 1.2), (2.5, -0.8), (3.0, 0.0)],
                       dwell=[2.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
            PersonSpec(role="lookalike", speed=0.8, start_time=3.0,
                       waypoints=[(4.0, 2.5), (3.5, 1.0), (4.2, -1.2), (3.0, -1.5), (2.8, 1.0), (4.0, 2.0)]),
            PersonSpec(waypoints=[(6.0, -3.0), (6.0, 3.0), (6.0, -3.0)], speed=0.9, start_time=6.0),
        ],
    ),
    "ident-reenter": ScenarioConfig(
        name="ident-reenter",
        description="Identification: the target walks out of the camera's view and comes back twice; "
                    "another person enters meanwhile.",
        camera=DINGO, duration=45.0,
        people=[
            PersonSpec(role="target", speed=1.0,
                       waypoints=[(3.0, 0.0), (3.0, 4.5), (3.0, 0.3), (2.5, -4.0), (2.8, 0.0)],
                       dwell=[3.0, 3.0, 2.0, 4.0, 0.0]),
            PersonSpec(waypoints=[(4.0, -4.0), (3.5, -0.5), (4.5, 0.5), (4.0, 4.5)], speed=0.9, start_time=6.0,
                       dwell=[0, 3.0, 2.0, 0]),
            PersonSpec(waypoints=[(5.0, 4.0), (5.0, -4.0)], speed=1.1, start_time=22.0),
        ],
    ),
    "crowd-5": _crowd(5),
    "crowd-20": _crowd(20),
}
