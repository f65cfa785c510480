"""A randomised family of bodies, detector box conventions and walks, for accuracy figures that
do not hold for one simulated body only.

Every tracker constant tuned on one body is tuned to that body. The family draws, per sequence,
a person from population ranges (not from the tracker's defaults):

* stature 1.50..1.95 m, width with the arms 0.35..0.65 m; joint heights (leg length) within
  the adult spread: shoulders 0.80..0.84, hips 0.50..0.56, knees 0.52..0.56 of the hip height,
  ankle bones 0.035..0.05 of stature;
* feet: ankle bone to toe tip 0.12..0.30 m, to heel back 0.03..0.10 m (shoes included), so
  that the sole nearest the camera lies 0..0.3 m (plus the stride) in front of or behind
  the body centre depending on whether the person faces the camera or walks away;
* swing lift of the ankle 0.05..0.14 m, stride 0.85..1.15 of the average, side-on width
  0.55..0.80 of the frontal one; shoes with a 1..4 cm sole (barefoot one time in six);
* two children (stature 1.10..1.30 m, width 0.28..0.36 m, shorter legs);

and a detector box convention, in turn: the silhouette's extent; the keypoints' extent plus a
margin (boxes made from pose annotations, whose bottom is not the sole); a loose detector
(edges 1.5..3 % of the height outside the silhouette); a tight one (inside). Walks, in turn:
approach from 6 m to 0.5 m and back; standing far first; never closer than 2.2 m; wandering
0.7..5.5 m with stops facing away.

The fixed regression set is members 0..``FAMILY_SIZE - 1``: member i is drawn from its own seed,
so adding members never changes the others. Camera: the Dingo's D435 (1280 x 720, f 910 px,
0.19 m high, pitch -17.5 deg, as in ``configs/dingo-o.yaml``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rpfd.camera import CameraConfig
from rpfd.sim.depth import DepthScanSim
from rpfd.sim.render import RenderNoise
from rpfd.sim.scenario import BodySpec, PersonSpec, ScenarioConfig

FAMILY_SIZE = 32
FAMILY_SEED = 15_000  # member i draws from default_rng(FAMILY_SEED + i)
CHILDREN = (13, 29)  # members that are children

D435_DINGO = CameraConfig(width=1280, height=720, fx=910.0, fy=910.0, cx=640.0, cy=360.0,
                          position=(0.25, 0.0, 0.19), pitch_deg=-17.5)
SIM_DINGO = CameraConfig()  # the presets' 640 x 480 Dingo camera
CAMERAS = {"d435": D435_DINGO, "sim": SIM_DINGO}

CONVENTIONS = ("silhouette", "joints", "loose", "tight")
WALKS = ("approach", "far-start", "never-close", "wander")


@dataclass(frozen=True)
class FamilyMember:
    """One sequence of the family: its index, the scenario (body, walk, detector) and a summary."""

    index: int
    config: ScenarioConfig
    convention: str
    walk: str
    child: bool

    @property
    def seed(self) -> int:
        return self.index

    def describe(self) -> str:
        p = self.config.people[0]
        b = p.body
        return (f"#{self.index:02d} {'child' if self.child else 'adult'} H {p.stature:.2f} W {p.width:.2f} "
                f"toe {b.toe_m:.2f} heel {b.heel_m:.2f} shoe {b.shoe_m:.3f} lift {b.ankle_lift:.2f} "
                f"box {self.convention} walk {self.walk}")


def _body(rng: np.random.Generator, child: bool) -> tuple[float, float, BodySpec]:
    u = rng.uniform
    if child:
        stature, width = u(1.10, 1.30), u(0.28, 0.36)
        hip = u(0.47, 0.50)
        spec = dict(shoulder_frac=u(0.78, 0.81), hip_frac=hip, knee_frac=hip * u(0.52, 0.56),
                    ankle_frac=u(0.04, 0.05), toe_m=u(0.10, 0.16), heel_m=u(0.03, 0.05),
                    ankle_lift=u(0.04, 0.09))
    else:
        stature, width = u(1.50, 1.95), u(0.35, 0.65)
        hip = u(0.50, 0.56)
        spec = dict(shoulder_frac=u(0.80, 0.84), hip_frac=hip, knee_frac=hip * u(0.52, 0.56),
                    ankle_frac=u(0.035, 0.05), toe_m=u(0.12, 0.30), heel_m=u(0.03, 0.10),
                    ankle_lift=u(0.05, 0.14))
    shoe = 0.0 if rng.random() < 1 / 6 else u(0.01, 0.04)
    spec.update(shoe_m=shoe, stride_scale=u(0.85, 1.15), side_width=u(0.55, 0.80))
    return float(stature), float(width), BodySpec(**{k: float(v) for k, v in spec.items()})


def _noise(convention: str, rng: np.random.Generator) -> RenderNoise:
    u = rng.uniform
    if convention == "joints":
        return RenderNoise(box_convention="joints",
                           box_joint_margin=(u(0.06, 0.12), u(0.08, 0.14), u(0.06, 0.12), u(0.02, 0.08)))
    if convention == "loose":
        return RenderNoise(box_bias_rel=(u(0.01, 0.03), u(0.015, 0.03), u(0.01, 0.03), u(0.01, 0.025)))
    if convention == "tight":
        return RenderNoise(box_bias_rel=(-u(0.01, 0.03), -u(0.005, 0.02), -u(0.01, 0.03), -u(0.005, 0.015)))
    return RenderNoise()


def _walk(kind: str, rng: np.random.Generator) -> tuple[dict, float]:
    """Target keys (waypoints, dwell, speed, headings) and the duration of a walk of this kind."""
    u = rng.uniform
    speed = float(u(0.6, 1.4))
    if kind == "approach":
        near = u(0.5, 0.65)
        wp = [(u(5.5, 6.0), u(-0.3, 0.3)), (near, u(-0.1, 0.1)), (u(3.0, 3.5), u(-0.6, 0.6)),
              (u(5.6, 6.0), u(-0.5, 0.5)), (u(1.2, 1.6), u(-0.3, 0.3)), (u(2.5, 3.0), 0.0)]
        dwell = [1.0, 2.0, 0.0, 1.5, 1.0, 0.0]
        return dict(waypoints=wp, dwell=dwell, speed=speed, initial_heading_deg=180.0), 45.0
    if kind == "far-start":
        wp = [(u(5.2, 5.8), u(-0.5, 0.5)), (u(0.8, 1.1), u(-0.2, 0.2)), (u(2.5, 3.5), u(-0.5, 0.5)),
              (u(0.55, 0.8), 0.0)]
        dwell = [u(4.0, 6.0), 2.0, 1.0, 2.0]
        return dict(waypoints=wp, dwell=dwell, speed=speed, initial_heading_deg=180.0), 35.0
    if kind == "never-close":
        wp = [(u(4.5, 6.0), u(-1.0, 1.0)), (u(2.3, 2.6), u(-0.4, 0.4)), (u(4.0, 5.8), u(-1.2, 1.2)),
              (u(2.3, 3.0), u(-0.6, 0.6)), (u(5.0, 6.0), 0.0)]
        dwell = [1.0, 2.0, 1.0, 1.5, 0.0]
        return dict(waypoints=wp, dwell=dwell, speed=speed, initial_heading_deg=180.0, final_heading_deg=0.0), 40.0
    # wander: stops at random places, the last one facing away from the robot
    n = 6
    wp = [(u(0.7, 5.5), 0.0) for _ in range(n)]
    wp = [(x, float(np.clip(u(-0.5, 0.5) * x, -1.5, 1.5))) for x, _ in wp]
    dwell = [float(u(0.0, 2.5)) for _ in range(n)]
    return dict(waypoints=wp, dwell=dwell, speed=speed, final_heading_deg=0.0), 40.0


def member(index: int, camera: str = "d435", depth: bool = False) -> FamilyMember:
    """Member ``index`` of the family (the same for ever: drawn from its own seed); ``depth``: the frames also
    carry the depth camera's leg-height scan (:mod:`rpfd.sim.depth`; the same detections)."""
    if index < 0:
        raise ValueError(f"family member index must be >= 0, got {index}")
    if camera not in CAMERAS:
        raise ValueError(f"unknown family camera {camera!r}; known: {', '.join(CAMERAS)}")
    rng = np.random.default_rng(FAMILY_SEED + index)
    child = index in CHILDREN
    stature, width, body = _body(rng, child)
    convention = CONVENTIONS[index % len(CONVENTIONS)]
    walk = WALKS[(index // len(CONVENTIONS)) % len(WALKS)]
    noise = _noise(convention, rng)
    keys, duration = _walk(walk, rng)
    target = PersonSpec(role="target", stature=stature, width=width, body=body, jitter=0.05, **keys)
    cfg = ScenarioConfig(
        name=f"family-{index:02d}",
        description=f"randomised body #{index}: {walk} walk, {convention} boxes",
        camera=CAMERAS[camera], duration=duration, people=[target], noise=noise,
        depth=DepthScanSim() if depth else None)
    return FamilyMember(index, cfg, convention, walk, child)


def family(n: int = FAMILY_SIZE, camera: str = "d435", depth: bool = False) -> list[FamilyMember]:
    """The fixed regression set: members 0..n-1."""
    return [member(i, camera, depth) for i in range(n)]
