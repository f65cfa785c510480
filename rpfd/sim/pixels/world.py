"""The closed-loop real-pixel world (``source.kind: pixels``): the sim world, seen through real pixels.

Like :class:`rpfd.sim.world.SimWorld` (whose stepping, refereeing and summary it reuses), the
robot is the ``mock`` driver advanced by the world from the daemon's own commands, and the
people are walkers; but they are photographs (a :class:`rpfd.sim.pixels.scenes.PixelScene`,
``sim.pixels.scene``), and every camera frame is an **image** rendered from the robot's true
pose into the profile's camera (plus its exact depth), so the daemon's real perception
(MoveNet), tracker, identifier and controller run on it. The frame carries the driver's
odometry, as on the robot. The target is named on the first frame where a detection overlaps
its true box (``sim.pixels.name_target``), as ``rpfd detect --target-truth`` does.
"""

from __future__ import annotations

import numpy as np

from rpfd.geometry import CameraModel
from rpfd.sim.pixels.render import pixel_rays, render_billboards, stereo_noise
from rpfd.sim.pixels.scenes import PRESETS, build_actors
from rpfd.sim.pixels.backdrops import make_backdrop
from rpfd.sim.world import SimMetrics, SimWorld
from rpfd.sources.base import Frame
from rpfd.types import FrameObservations


class PixelWorld(SimWorld):
    """People as billboards of real photographs + the mock robot + a camera that renders images."""

    def __init__(self, profile, driver, camera: CameraModel) -> None:  # noqa: D107 - see the class
        cfg = profile.sim
        pc = cfg.pixels
        if pc.scene_file:
            from rpfd.sim.pixels.cli import load_scene

            scene = load_scene(None, pc.scene_file)
        else:
            scene = PRESETS[pc.scene].model_copy(deep=True)
        scene.duration = cfg.duration_s + 2.0
        self.cfg, self.driver, self.camera, self.pixel_scene = cfg, driver, camera, scene
        rng = np.random.default_rng(cfg.seed)
        self.actors = build_actors(scene, np.random.default_rng(rng.integers(0, 2**63)))
        self._rng_depth = np.random.default_rng([cfg.seed, 2])  # the stereo noise's own stream
        self.people = [a for a in self.actors if a.key >= 0]  # the referee's people (panels are nobody)
        self.backdrop = make_backdrop(scene.room)
        self.rays = pixel_rays(camera)
        self.t = 0.0
        self.frame_index = 0
        self._target_named = not pc.name_target
        self.metrics = SimMetrics(follow_distance=profile.controller.follow_distance_m, settle_s=cfg.settle_s,
                                  match_radius=cfg.match_radius_m, frame_dt=1.0 / cfg.camera_fps)
        self._frame_truth = {}

    @property
    def provides_depth(self) -> bool:
        return self.cfg.pixels.depth  # rendered with every frame when on

    # SimWorld's people_xy/scene read ``p.state(t)``, ``p.person_id`` and ``p.shape.stature``: the actors have
    # the walker and the stature; expose the same through small views.
    def people_xy(self, t: float | None = None) -> list[tuple[int, float, float]]:
        t = self.t if t is None else t
        out = []
        for a in self.people:
            s = a.walker.state(t)
            if s.present:
                out.append((a.key, s.x, s.y))
        return out

    def scene(self) -> list[tuple[str, float, float, float, bool]]:
        return [(str(pid), x, y, self.people[pid].stature, pid == 0) for pid, x, y in self.people_xy()]

    def frame(self, t_pipeline: float) -> Frame:
        """The camera's image now (from the true pose), with depth and the driver's odometry."""
        pose = self.robot_pose()
        odom = self.driver.odometry().pose
        bbs = [b for b in (a.billboard(self.t) for a in self.actors) if b is not None]
        fr = render_billboards(self.camera, pose, self.backdrop, bbs, self.rays)
        t = float(t_pipeline)
        v0 = fr.views.get(0)
        self._frame_truth[t] = (pose, self.people_xy(), None if v0 is None else v0.box)
        if len(self._frame_truth) > 256:
            for k in sorted(self._frame_truth)[:64]:
                del self._frame_truth[k]
        self.frame_index += 1
        depth = None
        if self.cfg.pixels.depth:
            noisy = stereo_noise(fr.depth, self._rng_depth, self.pixel_scene.depth_subpixel)
            depth = np.clip(np.round(noisy * 1000.0), 0, 65535).astype(np.uint16)
        return Frame(index=self.frame_index, media_t=self.t, image=fr.image, t=t, odom=odom, depth=depth,
                     depth_scale=0.001 if depth is not None else None)

    def name_target(self, fo: FrameObservations) -> None:
        """Until the target is named: the detection that best overlaps its true box of the same frame."""
        from rpfd.cli.detect import best_overlap

        truth = self._frame_truth.get(fo.t)
        if self._target_named or truth is None or truth[2] is None:
            return
        k = best_overlap(fo.detections, truth[2])
        if k is not None:
            fo.target = k
            self._target_named = True
