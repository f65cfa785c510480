"""Real-pixel scenes: who walks where in front of which camera, rendered frame by frame, with ground truth.

A :class:`PixelScene` is like a :class:`rpfd.sim.scenario.ScenarioConfig` (the same walkers,
robot script and odometry noise) whose people are photographs (:mod:`rpfd.sim.pixels.photos`)
and whose world is a real room (:mod:`rpfd.sim.pixels.backdrops`). :func:`render_scene` renders
every frame (image, depth, truth); :func:`write_scene` writes the folder that ``rpfd detect``
-> ``rpfd track`` -> ``rpfd eval`` consume::

    OUT/frames/000000.jpg ...   colour frames (JPEG, quality 95), timed by index / fps
    OUT/depth/000000.png ...    (--depth) aligned depth, uint16 mm (RealSense z16, scale 0.001), 0 = none
    OUT/truth.jsonl             ground truth (docs/formats.md): target + everyone in view, robot pose
    OUT/odom.jsonl              the robot's noisy odometry per frame ({"t", "x", "y", "yaw"})
    OUT/scene.json              the scene, seed, camera, photos (with their cut-outs' input hashes)
    OUT/profile.yaml            a profile with the scene's camera, for ``rpfd detect --profile``

The same scene and seed give the same frames, byte for byte, on one machine (the cut-outs
are cached; the detector's floating point may differ slightly between machines).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Literal

import cv2
import numpy as np
from pydantic import Field, model_validator

from rpfd.config import Section
from rpfd.errors import RpfdError
from rpfd.io.observations import GroundTruth, PersonTruth, TargetTruth
from rpfd.camera import CameraConfig
from rpfd.sim.body import BodyShape
from rpfd.sim.people import Walker
from rpfd.sim.pixels.backdrops import RoomSpec, make_backdrop
from rpfd.sim.pixels.photos import PHOTOS, Cutout, CutoutFrame, load_cutout
from rpfd.sim.pixels.render import Billboard, FrameRender, pixel_rays, render_billboards, stereo_noise
from rpfd.sim.scenario import PersonSpec, RobotSegment, noisy_odometry, robot_trajectory
from rpfd.types import Pose2D

# The camera the issue measured with: the Dingo's RealSense colour stream at 640x480 (fx = fy = 615).
DINGO_615 = CameraConfig(width=640, height=480, fx=615.0, fy=615.0, cx=320.0, cy=240.0,
                         position=(0.0, 0.0, 0.19), pitch_deg=-17.5)
PANEL_TEXTURE = "leuvenB.jpg"


class PixelPerson(PersonSpec):
    """A walker shown by a photograph (``photo``), or an occluding panel (``kind: panel``)."""

    photo: str = Field("bus-black", description="cut-out name (rpfd.sim.pixels.photos.PHOTOS)")
    kind: Literal["person", "panel"] = Field("person", description="a person, or a textured panel (an occluder "
                                             "that is nobody: not in the truth)")
    mirror: bool = Field(False, description="show the photo mirrored (a look-alike of the same person)")
    panel_width: float = Field(1.0, gt=0, le=5, description="panel: width, m")
    panel_height: float = Field(1.9, gt=0, le=5, description="panel: height, m")

    @model_validator(mode="after")
    def _photo_known(self) -> "PixelPerson":
        if self.kind == "person" and self.photo not in PHOTOS:
            raise ValueError(f"unknown photo {self.photo!r}; known: {', '.join(PHOTOS)}")
        return self


class PixelScene(Section):
    """A real-pixel scene (see the module docstring)."""

    name: str = Field("custom", description="scene name")
    description: str = Field("", description="one line, shown by --list")
    camera: CameraConfig = Field(default_factory=lambda: DINGO_615.model_copy(), description="the camera "
                                 "(a profile's camera section); default: the Dingo's at 640x480, f 615")
    duration: float = Field(30.0, gt=0, le=3600, description="s")
    fps: float = Field(10.0, gt=0, le=60, description="frame rate, Hz")
    robot: list[RobotSegment] = Field(default_factory=list, description="scripted motion; static once it ends")
    odom_noise_std: float = Field(0.02, ge=0, description="white relative error on v and w per step")
    odom_scale_std: float = Field(0.01, ge=0, description="per-sequence relative scale error of v and w")
    odom_bias_std: float = Field(0.002, ge=0, description="per-sequence bias on w, rad/s")
    people: list[PixelPerson] = Field(..., min_length=1, description="people[0] is the target")
    room: RoomSpec = Field(default_factory=RoomSpec, description="the backdrop")
    stature_range: tuple[float, float] = Field((1.6, 1.9), description="random stature of people without one, m")
    depth_subpixel: float = Field(0.1, ge=0, le=2.0, description="stereo depth's disparity error, px (the depth "
                                  "error grows as range^2: a D435's baseline 0.05 m and depth focal ~400 px give 5 mm at "
                                  "1 m, 8 cm at 4 m with 0.1); 0 = exact depth")
    feet: bool = Field(True, description="draw each person's feet on a ramp to their nearest sole, nearer the camera "
                       "than their location by a random foot of their stature and photo's facing (toes facing the "
                       "camera, heels facing away, half the feet's spacing side-on); false: the whole photo in one "
                       "plane, the sole under the body")

    @model_validator(mode="after")
    def _target_first(self) -> "PixelScene":
        roles = [p.role for p in self.people]
        if roles[0] != "target" or roles.count("target") != 1 or self.people[0].kind != "person":
            raise ValueError("people[0] must be the one person (kind person) with role 'target'")
        return self


@dataclass
class Actor:
    """A walker with its sprite(s)."""

    key: int  # person id (>= 0, the target is 0), or a panel (< 0)
    spec: PixelPerson
    walker: Walker
    stature: float
    cutout: Cutout | None  # None for a panel
    panel: CutoutFrame | None = None
    sole_offset: float = 0.0  # m: the nearest sole nearer the camera than the location (render.Billboard)

    def billboard(self, t: float) -> Billboard | None:
        st = self.walker.state(t)
        if not st.present:
            return None
        if self.cutout is None:
            return Billboard(self.key, (st.x, st.y), self.panel, self.spec.panel_height, 1.0, False)
        return Billboard(self.key, (st.x, st.y), self.cutout.frame(st.phase), self.stature,
                         self.cutout.spec.height_fraction, self.spec.mirror, self.sole_offset)


def sole_offset(facing: str, stature: float, rng: np.random.Generator) -> float:
    """How much nearer the camera than the body's ground point a person's nearest sole lies, m, drawn for one
    person from anthropometry (not from the tracker's prior): the foot is ~0.15 of stature long with the
    ankle a quarter of it from the heel, so ankle to toe 0.10-0.12 and ankle to heel 0.03-0.045 of stature,
    shoes adding 0-3 cm; side-on, half the feet's spacing and half a foot's width, 0.03-0.06 of stature."""
    shoe = float(rng.uniform(0.0, 0.03))
    if facing == "camera":
        return float(rng.uniform(0.10, 0.12)) * stature + shoe
    if facing == "away":
        return float(rng.uniform(0.03, 0.045)) * stature + 0.5 * shoe
    return float(rng.uniform(0.03, 0.06)) * stature


def panel_sprite(width: float, height: float, texture_name: str = PANEL_TEXTURE) -> CutoutFrame:
    """A rectangular opaque sprite (an occluder), cut from a real photo at the panel's aspect."""
    from rpfd.sim.pixels.backdrops import texture

    tex = texture(texture_name)
    th, tw = tex.shape[:2]
    ph = th // 2
    pw = min(tw, int(round(ph * width / height)))
    crop = tex[th // 4:th // 4 + ph, (tw - pw) // 2:(tw - pw) // 2 + pw]
    rgba = np.dstack([crop, np.full(crop.shape[:2], 255, np.uint8)])
    return CutoutFrame(rgba=rgba, sole_row=float(ph), head_row=0.0, foot_x=pw / 2.0, keypoints=np.zeros((17, 3)))


def build_actors(scene: PixelScene, rng: np.random.Generator, perception=None) -> list[Actor]:
    """The scene's walkers with their random stature and waypoint jitter (from ``rng``) and their cut-outs."""
    out: list[Actor] = []
    person_id, panel_id = 0, -1
    for spec in scene.people:
        stature = spec.stature or float(rng.uniform(*scene.stature_range))
        wp = np.asarray(spec.waypoints, float)
        if spec.jitter > 0:
            wp = wp + rng.normal(0.0, spec.jitter, wp.shape)
        walker = Walker(person_id if spec.kind == "person" else panel_id, BodyShape(stature, 0.5), wp,
                        speed=spec.speed * float(rng.uniform(0.95, 1.05)), dwell=spec.dwell,
                        start_time=spec.start_time, turn_rate=spec.turn_rate, present=spec.present,
                        duration=scene.duration + 1.0,
                        initial_heading=None if spec.initial_heading_deg is None else math.radians(spec.initial_heading_deg),
                        face_last=None if spec.final_heading_deg is None else math.radians(spec.final_heading_deg))
        if spec.kind == "panel":
            out.append(Actor(panel_id, spec, walker, spec.panel_height, None,
                             panel_sprite(spec.panel_width, spec.panel_height)))
            panel_id -= 1
        else:
            cut = load_cutout(spec.photo, perception)
            # Its own generator (from the person and stature): the scene's stream, and so every other draw, is unchanged.
            foot_rng = np.random.default_rng([person_id, int(round(stature * 1e6))])
            foot = sole_offset(cut.spec.facing, stature, foot_rng) if scene.feet else 0.0
            out.append(Actor(person_id, spec, walker, stature, cut, sole_offset=foot))
            person_id += 1
    return out


@dataclass
class RenderedFrame:
    t: float
    image: np.ndarray
    depth: np.ndarray
    truth: GroundTruth
    odom: Pose2D
    render: FrameRender = field(repr=False, default=None)


def frame_truth(t: float, fr: FrameRender, actors: list[Actor], robot: Pose2D) -> GroundTruth:
    """Ground truth of one rendered frame: the target (person 0) and everyone in view (panels are nobody)."""
    people = []
    target = None
    for a in actors:
        v = fr.views.get(a.key)
        if a.key < 0 or v is None or v.box is None:
            continue
        vis = round(v.visible, 4)
        people.append(PersonTruth(a.key, v.base_xy[0], v.base_xy[1], v.box, vis, a.stature, round(v.width_m, 3)))
        if a.key == 0:
            target = TargetTruth(x=v.base_xy[0], y=v.base_xy[1], box=v.box, visible_fraction=vis,
                                 stature=a.stature, width=round(v.width_m, 3))
    return GroundTruth(t=float(t), target=target, robot=robot, people=people)


class SceneRenderer:
    """Renders a scene frame by frame (lazily: the closed loop and the writer share it)."""

    def __init__(self, scene: PixelScene, seed: int = 0, perception=None) -> None:
        self.scene, self.seed = scene, seed
        rng = np.random.default_rng(seed)
        rng_people, self._rng_odom = (np.random.default_rng(s) for s in rng.integers(0, 2**63, 2))
        self._rng_depth = np.random.default_rng([seed, 2])  # its own stream: the scene's draws are unchanged
        self.camera = scene.camera.model()
        self.rays = pixel_rays(self.camera)
        self.backdrop = make_backdrop(scene.room)
        self.actors = build_actors(scene, rng_people, perception)

    def render_at(self, pose: Pose2D, t: float) -> FrameRender:
        bbs = [b for b in (a.billboard(t) for a in self.actors) if b is not None]
        return render_billboards(self.camera, pose, self.backdrop, bbs, self.rays)

    def frames(self) -> Iterator[RenderedFrame]:
        sc = self.scene
        n = int(math.floor(sc.duration * sc.fps + 1e-9)) + 1
        times = np.arange(n) / sc.fps
        poses = robot_trajectory(sc.robot, times)
        odom = noisy_odometry(sc.robot, times, sc, self._rng_odom)
        for k, t in enumerate(times):
            fr = self.render_at(poses[k], float(t))
            depth = stereo_noise(fr.depth, self._rng_depth, sc.depth_subpixel)
            yield RenderedFrame(float(t), fr.image, depth, frame_truth(float(t), fr, self.actors, poses[k]),
                                odom[k], fr)


def depth_to_z16(depth: np.ndarray) -> np.ndarray:
    """Metres -> uint16 millimetres (RealSense z16 at depth_scale 0.001); 0 stays 0 (no surface)."""
    return np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)


def write_camera_profile(path: Path, scene: PixelScene) -> None:
    """A minimal robot profile holding the scene's camera (everything else at its default)."""
    import yaml

    text = (f"# rpfd profile written by `rpfd pixels render`: the camera of scene {scene.name!r}; other keys default\n"
            + yaml.safe_dump({"name": f"pixels-{scene.name}", "camera": scene.camera.model_dump(mode="json")},
                             sort_keys=False))
    path.write_text(text)


def write_scene(scene: PixelScene, seed: int, out: str | Path, depth: bool = False, quiet: bool = True,
                perception=None) -> Path:
    """Render ``scene`` into the folder ``out`` (module docstring); returns the folder."""
    from rpfd.io.observations import GroundTruthWriter

    out = Path(out)
    (out / "frames").mkdir(parents=True, exist_ok=True)
    if depth:
        (out / "depth").mkdir(exist_ok=True)
    for old in (out / "frames").glob("*.jpg"):
        old.unlink()
    r = SceneRenderer(scene, seed, perception)
    meta = {"format": "rpfd.pixels/1", "scene": scene.model_dump(mode="json"), "seed": seed,
            "camera": r.camera.to_dict(), "fps": scene.fps, "depth_scale": 0.001 if depth else None,
            "photos": {a.spec.photo: getattr(a.cutout, "_digest", None) for a in r.actors if a.cutout is not None},
            "statures": {str(a.key): a.stature for a in r.actors if a.key >= 0},
            "sole_offsets": {str(a.key): round(a.sole_offset, 4) for a in r.actors if a.key >= 0}}
    (out / "scene.json").write_text(json.dumps(meta, indent=1))
    write_camera_profile(out / "profile.yaml", scene)
    n = 0
    with GroundTruthWriter(out / "truth.jsonl") as gt, open(out / "odom.jsonl", "w") as od:
        for k, f in enumerate(r.frames()):
            if not cv2.imwrite(str(out / "frames" / f"{k:06d}.jpg"), f.image, [cv2.IMWRITE_JPEG_QUALITY, 95]):
                raise RpfdError(f"{out}: cannot write frame {k}")
            if depth:
                cv2.imwrite(str(out / "depth" / f"{k:06d}.png"), depth_to_z16(f.depth))
            gt.write(f.truth)
            od.write(json.dumps({"t": round(f.t, 6), "x": round(f.odom.x, 6), "y": round(f.odom.y, 6),
                                 "yaw": round(f.odom.yaw, 7)}) + "\n")
            n += 1
    if not quiet:
        print(f"rpfd pixels: {scene.name} seed {seed}: {n} frames -> {out}")
    return out


# -- presets -----------------------------------------------------------------------

def _crossers(times, distance, photos, speed=1.1, half=3.5, **kw) -> list[PixelPerson]:
    out = []
    for i, t0 in enumerate(times):
        a, b = (half, -half) if i % 2 == 0 else (-half, half)
        out.append(PixelPerson(photo=photos[i % len(photos)], waypoints=[(distance, a), (distance, b)], speed=speed,
                               start_time=t0, present=(t0 - 0.01, t0 + 2 * half / speed + 1.0), jitter=0.05, **kw))
    return out


def _moving_robot() -> PixelScene:
    from rpfd.sim.scenario import _path_ahead

    v = 0.5
    segs = [RobotSegment(duration=3, v=0.0), RobotSegment(duration=8, v=v), RobotSegment(duration=6, v=v, w=0.2),
            RobotSegment(duration=6, v=v), RobotSegment(duration=5, v=v, w=-0.25), RobotSegment(duration=3, v=0.0)]
    return PixelScene(
        name="moving-robot", description="the robot drives (0.5 m/s, turns; odometry with noise) behind the target "
        "walking its path ~2.2 m ahead; a passer-by crosses",
        duration=sum(s.duration for s in segs), robot=segs, room=RoomSpec(x_max=24.0, y_min=-10.0, y_max=10.0),
        people=[PixelPerson(role="target", photo="vtest-away", waypoints=_path_ahead(segs, 2.2, 2.0), speed=v,
                            start_time=3.0, jitter=0.03),
                PixelPerson(photo="bus-coat", waypoints=[(8.0, 4.0), (8.0, -4.0)], speed=1.1, start_time=9.0)])


PRESETS: dict[str, PixelScene] = {s.name: s for s in (
    PixelScene(
        name="approach", description="the target walks from 6 m to 0.5 m, stands, and back to 6 m (legs only close "
        "up, head cut at following distance)", duration=22.0,
        people=[PixelPerson(role="target", photo="bus-black", waypoints=[(6.0, 0.1), (0.5, 0.0), (6.0, -0.1)],
                            dwell=[1.0, 2.0, 0.0], speed=0.7, jitter=0.05)]),
    PixelScene(
        name="head-cut", description="the target stays at following distance (1-1.5 m), moving a little: the head is "
        "cut by the top border", duration=20.0, room=RoomSpec(front="home.jpg"),
        people=[PixelPerson(role="target", photo="bus-coat", speed=0.5, jitter=0.03,
                            waypoints=[(1.5, 0.0), (1.05, 0.2), (1.4, -0.25), (1.1, -0.05), (1.45, 0.2), (1.2, 0.0)],
                            dwell=[1.5, 1.5, 1.0, 1.5, 1.0, 2.0])]),
    PixelScene(
        name="crossing", description="the target walks 2.5-3.5 m ahead; a person crosses between every ~7 s at "
        "1.5 m (short full occlusions)", duration=30.0,
        people=[PixelPerson(role="target", photo="person", speed=0.4, jitter=0.05,
                            waypoints=[(3.0, 0.0), (3.4, 0.3), (2.6, -0.3), (3.0, 0.0)], dwell=[2.0, 3.0, 3.0, 3.0]),
                *_crossers((4.0, 11.0, 18.0, 25.0), 1.5, ("bus-coat", "basketball1", "vtest-toward", "bus-black"))]),
    PixelScene(
        name="crossing-many", description="the target at 3.5 m; people cross at 1.4-2.2 m one after the other, and "
        "pairs walking side by side (full occlusions up to ~1 s)", duration=30.0, room=RoomSpec(front="leuvenA.jpg"),
        people=[PixelPerson(role="target", photo="bus-black", speed=0.3, jitter=0.05,
                            waypoints=[(3.5, 0.0), (3.7, 0.4), (3.3, -0.4), (3.5, 0.0)], dwell=[2.0, 2.0, 2.0, 2.0]),
                *_crossers((4.0, 22.0), 1.4, ("messi", "vtest-toward"), speed=1.0),
                *_crossers((4.8, 23.2), 2.2, ("basketball2", "person"), speed=1.2),
                *_crossers((10.0,), 1.4, ("bus-coat",), speed=0.7), *_crossers((10.0,), 1.4, ("basketball1",), speed=0.7,
                                                                                half=3.9),
                *_crossers((15.0,), 1.6, ("person",), speed=0.6), *_crossers((15.0,), 1.6, ("vtest-toward",), speed=0.6,
                                                                                half=3.9)]),
    PixelScene(
        name="crossing-wide", description="the target at 3 m; 1 m-wide panels cross at 1.5 m every ~7 s "
        "(0.6-1 s of full occlusion each)", duration=30.0,
        people=[PixelPerson(role="target", photo="bus-coat", speed=0.3, jitter=0.05,
                            waypoints=[(3.0, 0.0), (3.2, 0.3), (2.8, -0.3), (3.0, 0.0)], dwell=[2.0, 3.0, 3.0, 3.0]),
                *_crossers((4.0, 11.0, 18.0, 25.0), 1.5, ("person",), speed=0.9, kind="panel")]),
    PixelScene(
        name="never-close", description="the target is first seen at 6 m and walks back and forth between 6 m and "
        "2.2 m, never closer: no close view ever fixes their scale", duration=28.0, room=RoomSpec(front="leuvenB.jpg"),
        people=[PixelPerson(role="target", photo="bus-black", speed=0.6, jitter=0.05,
                            waypoints=[(6.0, 0.3), (2.2, -0.2), (4.5, 0.5), (2.4, 0.0), (6.0, -0.3)],
                            dwell=[1.0, 1.0, 1.0, 1.0, 0.0])]),
    PixelScene(
        name="lookalike", description="the same person, mirrored, walks near the target and swaps sides with it",
        duration=30.0, room=RoomSpec(front="leuvenB.jpg", right="building.jpg"),
        people=[PixelPerson(role="target", photo="bus-black", speed=0.6, jitter=0.05,
                            waypoints=[(3.0, 0.0), (3.4, -1.0), (4.2, 0.8), (2.8, 1.0), (2.5, -0.6), (3.0, 0.0)],
                            dwell=[2.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
                PixelPerson(role="lookalike", photo="bus-black", mirror=True, speed=0.6, start_time=3.0, jitter=0.05,
                            waypoints=[(4.0, 2.2), (3.6, 0.9), (4.3, -1.0), (3.2, -1.3), (2.9, 0.9), (4.0, 1.8)])]),
    PixelScene(
        name="walk-away", description="the following case, robot standing: the target (walking, seen from behind) "
        "walks away from 1.2 m to 6 m and comes back to 2 m", duration=20.0,
        people=[PixelPerson(role="target", photo="vtest-away", speed=0.8, jitter=0.05,
                            waypoints=[(1.2, 0.0), (6.0, 0.2), (2.0, 0.0)], dwell=[1.0, 1.0, 0.0])]),
    _moving_robot(),
    PixelScene(
        name="follow-away", description="for the closed loop (configs/sim-pixels.yaml): the target stands 2 m ahead, "
        "then walks away (seen from behind) along a gentle curve for 13 m and stops; a passer-by crosses far ahead",
        duration=40.0, room=RoomSpec(x_max=26.0, y_min=-10.0, y_max=10.0, front="leuvenA.jpg"),
        people=[PixelPerson(role="target", photo="vtest-away", speed=0.7, jitter=0.05,
                            waypoints=[(2.0, 0.0), (6.0, 0.3), (10.0, -0.5), (14.0, 0.2), (15.0, 0.2)],
                            dwell=[3.0, 0.0, 0.0, 0.0, 5.0]),
                PixelPerson(photo="bus-coat", waypoints=[(13.0, 5.0), (13.0, -5.0)], speed=1.0, start_time=16.0,
                            present=(15.9, 40.0))]),
    PixelScene(
        name="step-back", description="for the closed loop: the target stands 2 m ahead, steps back toward the "
        "robot to 0.6 m (legs only), stays, then walks away to 3 m: the robot must see them close and keep off",
        duration=24.0, room=RoomSpec(front="home.jpg"),
        people=[PixelPerson(role="target", photo="bus-coat", speed=0.5, jitter=0.03,
                            waypoints=[(2.0, 0.0), (0.6, 0.05), (3.0, -0.1)], dwell=[4.0, 4.0, 6.0])]),
)}


__all__ = ["PixelScene", "PixelPerson", "PRESETS", "SceneRenderer", "write_scene", "render_billboards",
           "DINGO_615", "frame_truth", "build_actors", "depth_to_z16", "Billboard"]
