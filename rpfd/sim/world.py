"""The closed-loop simulated world: people walk, the robot moves by its own commands, the camera sees.

Pieces of the harness are reused: walkers and bodies (:mod:`rpfd.sim.people`,
:mod:`rpfd.sim.body`, built from ``sim.people`` like an open-loop scenario by
:func:`rpfd.sim.scenario.build_people`) and the simulated pose detector
(:func:`rpfd.sim.render.render_frame`: perception-level detections with noise,
partial views and occlusion). The robot is the ``mock`` driver: the daemon's
commands go through it exactly as through the Dingo driver, the world advances its
kinematics (``MockDriver.advance``) at ``sim.physics_hz`` and renders a frame at
``sim.camera_fps`` from the *true* pose while the frame carries the driver's
odometry, as on the robot.

The world is also the referee (:class:`SimMetrics`): following-distance error
``| |p_target - p_robot| - d_follow |`` sampled at every physics step after
``settle_s``, time the target was lost, identity switches, and the minimum distance
to anybody: overall, and while the robot was driving toward that person (the people
do not avoid the robot: one walking into it standing still is not the robot's doing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rpfd.geometry import CameraModel
from rpfd.sim.render import RenderResult, render_frame
from rpfd.sim.scenario import PRESETS, ScenarioConfig, build_people
from rpfd.sources.base import Frame
from rpfd.types import FrameObservations, Pose2D, TargetEstimate


@dataclass
class SimMetrics:
    """What a simulated run is judged on (see the module docstring)."""

    follow_distance: float
    settle_s: float
    match_radius: float
    # running aggregates, not lists: a long soak must not grow memory
    dist_n: int = 0
    dist_sum: float = 0.0
    dist_max: float = 0.0
    min_distance: float = math.inf
    min_distance_driving: float = math.inf  # while the robot moved toward that person (> DRIVING_MPS)
    min_target: float = math.inf  # the same two for the target alone, and for everybody else
    min_target_driving: float = math.inf
    min_others: float = math.inf
    min_others_driving: float = math.inf
    frames: int = 0
    frames_lost: int = 0  # target not reported, or reported on nobody
    frames_wrong: int = 0  # reported on another person
    frame_dt: float = 1 / 30
    id_switches: int = 0
    loc_n: int = 0  # estimate vs truth of the target, m
    loc_sum: float = 0.0
    _last_person: int | None = None
    _last_robot: tuple[float, float, float] | None = None  # (t, x, y)

    DRIVING_MPS = 0.05  # robot speed toward a person above which it counts as driving toward them, m/s

    def physics(self, t: float, robot: Pose2D, people_xy: list[tuple[int, float, float]]) -> None:
        vx = vy = 0.0
        if self._last_robot is not None and t > self._last_robot[0]:
            dt = t - self._last_robot[0]
            vx, vy = (robot.x - self._last_robot[1]) / dt, (robot.y - self._last_robot[2]) / dt
        self._last_robot = (t, robot.x, robot.y)
        for pid, x, y in people_xy:
            d = math.hypot(x - robot.x, y - robot.y)
            self.min_distance = min(self.min_distance, d)
            if pid == 0:
                self.min_target = min(self.min_target, d)
            else:
                self.min_others = min(self.min_others, d)
            # a person walking into a standing robot is theirs; this is the robot's own approach
            if d > 1e-9 and (vx * (x - robot.x) + vy * (y - robot.y)) / d > self.DRIVING_MPS:
                self.min_distance_driving = min(self.min_distance_driving, d)
                if pid == 0:
                    self.min_target_driving = min(self.min_target_driving, d)
                else:
                    self.min_others_driving = min(self.min_others_driving, d)
            if pid == 0 and t >= self.settle_s:
                e = abs(d - self.follow_distance)
                self.dist_n += 1
                self.dist_sum += e
                self.dist_max = max(self.dist_max, e)

    def estimate(self, est: TargetEstimate, robot: Pose2D, people_xy: list[tuple[int, float, float]]) -> int | None:
        """Attribute the estimate to the nearest person (world frame); count losses and switches."""
        self.frames += 1
        person = None
        if est.found:
            ex, ey = robot.to_odom(float(est.x), float(est.y))
            best = None
            for pid, x, y in people_xy:
                d = math.hypot(ex - x, ey - y)
                if d <= self.match_radius and (best is None or d < best[0]):
                    best = (d, pid)
                if pid == 0:
                    self.loc_n += 1
                    self.loc_sum += d
            person = None if best is None else best[1]
        if person is None:
            self.frames_lost += 1
        elif person != 0:
            self.frames_wrong += 1
        if person is not None:
            if self._last_person is not None and person != self._last_person:
                self.id_switches += 1
            self._last_person = person
        return person

    def summary(self) -> dict:
        """The figures; None where a figure is undefined (a run shorter than ``settle_s``, nobody in
        the world, the target never reported), so that the summary stays valid JSON."""
        def finite(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "mean_distance_error_m": self.dist_sum / self.dist_n if self.dist_n else None,
            "worst_distance_error_m": self.dist_max if self.dist_n else None,
            "target_lost_s": self.frames_lost * self.frame_dt,
            "wrong_person_s": self.frames_wrong * self.frame_dt,
            "identity_switches": int(self.id_switches),
            "min_distance_m": finite(self.min_distance),
            "min_distance_driving_m": finite(self.min_distance_driving),
            "min_distance_target_m": finite(self.min_target),
            "min_distance_target_driving_m": finite(self.min_target_driving),
            "min_distance_others_m": finite(self.min_others),
            "min_distance_others_driving_m": finite(self.min_others_driving),
            "mean_location_error_m": self.loc_sum / self.loc_n if self.loc_n else None,
            "frames": int(self.frames),
        }


class SimWorld:
    """People + robot (a ``MockDriver`` with ``mock.realtime: false``) + the simulated camera."""

    def __init__(self, profile, driver, camera: CameraModel) -> None:
        cfg = profile.sim
        self.cfg = cfg
        self.driver = driver
        self.camera = camera
        people, noise, obstacles = list(cfg.people), cfg.noise, []
        if cfg.scenario is not None:
            preset = PRESETS[cfg.scenario]
            people, noise, obstacles = list(preset.people), preset.noise, list(preset.obstacles)
        scen = ScenarioConfig(name=cfg.scenario or "closed-loop", camera=profile.camera, duration=cfg.duration_s + 2.0,
                              fps=cfg.camera_fps, people=people, noise=noise, feature_dim=cfg.feature_dim)
        rng = np.random.default_rng(cfg.seed)
        rng_people, self._rng_render = (np.random.default_rng(s) for s in rng.integers(0, 2**63, 2))
        self.people = build_people(scen, rng_people)
        self.noise = noise
        self.obstacles = obstacles  # static occluders of a preset scene (world frame)
        self.t = 0.0
        self.frame_index = 0
        self._target_named = False
        self.metrics = SimMetrics(follow_distance=profile.controller.follow_distance_m, settle_s=cfg.settle_s,
                                  match_radius=cfg.match_radius_m, frame_dt=1.0 / cfg.camera_fps)
        # frame time -> (true robot pose, people) so that estimates can be judged against that instant
        self._frame_truth: dict[float, tuple[Pose2D, list[tuple[int, float, float]]]] = {}

    @property
    def provides_depth(self) -> bool:
        """As :attr:`rpfd.sources.base.FrameSource.provides_depth`: this world's frames are detections, no depth."""
        return False

    # -- truth ---------------------------------------------------------------
    def robot_pose(self) -> Pose2D:
        p = self.driver.true_pose
        return Pose2D(p.x, p.y, p.yaw)

    def people_xy(self, t: float | None = None) -> list[tuple[int, float, float]]:
        t = self.t if t is None else t
        out = []
        for p in self.people:
            s = p.state(t)
            if s.present:
                out.append((p.person_id, s.x, s.y))
        return out

    def scene(self) -> list[tuple[str, float, float, float, bool]]:
        out = []
        for p in self.people:
            s = p.state(self.t)
            if s.present:
                out.append((str(p.person_id), s.x, s.y, p.shape.stature, p.person_id == 0))
        return out

    # -- stepping --------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance the robot (through the mock driver) and the clock by dt, then referee."""
        self.driver.advance(dt)
        self.t += dt
        self.metrics.physics(self.t, self.robot_pose(), self.people_xy())

    def render(self, t_pipeline: float) -> tuple[FrameObservations, RenderResult]:
        """The camera's detections now; ``t_pipeline`` stamps the frame on the pipeline clock."""
        pose = self.robot_pose()
        odom = self.driver.odometry().pose
        res = render_frame(self.camera, pose, self.people, self.t, self._rng_render, self.noise, odom=odom,
                           obstacles=self.obstacles)
        fo = res.frame
        fo.t = float(t_pipeline)
        tv = res.views.get(0)
        if not self._target_named and tv is not None and tv.detection_index is not None:
            fo.target = tv.detection_index  # names the person to follow, as the observation format does
            self._target_named = True
        self._frame_truth[fo.t] = (pose, self.people_xy())
        if len(self._frame_truth) > 256:
            for k in sorted(self._frame_truth)[:64]:
                del self._frame_truth[k]
        self.frame_index += 1
        return fo, res

    def frame(self, t_pipeline: float) -> Frame:
        """The camera's frame now, as the daemon's source delivers it (detections, perception bypassed)."""
        fo, _ = self.render(t_pipeline)
        return Frame(index=self.frame_index, media_t=self.t, observations=fo, t=fo.t, odom=fo.odom)

    def name_target(self, fo: FrameObservations) -> None:
        """Frames from perception only (the pixels world); here the render names the target itself."""

    def judge(self, est: TargetEstimate, frame_t: float) -> int | None:
        truth = self._frame_truth.get(frame_t)
        if truth is None:
            return None
        return self.metrics.estimate(est, truth[0], truth[1])

    def truth_record(self) -> dict:
        r = self.robot_pose()
        return {"t": self.t, "robot": {"x": r.x, "y": r.y, "yaw": r.yaw},
                "people": [{"id": pid, "x": x, "y": y} for pid, x, y in self.people_xy()]}
