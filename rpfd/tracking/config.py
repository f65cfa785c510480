"""Profile section ``tracker``: every parameter of the tracking stage.

Each key has its default, its bounds and a description (``rpfd profile --doc``
prints them). Sub-sections follow the pipeline of the paper, section III:
``joints`` (III-A, observation), ``prior`` (III-B, eq. 2), ``ukf`` (III-C,
eq. 4-5), ``association`` (III-D, eq. 6-7), ``lifecycle`` (birth / confirmation /
deletion) and ``single_joint`` (the Koide 2020 baseline).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from rpfd.config import Section


class JointsConfig(Section):
    """Joint observations from COCO-17 keypoints and the person box (paper III-A)."""

    min_confidence: float = Field(0.3, ge=0.0, le=1.0, description="keypoint confidence below which a keypoint is not seen")
    border_margin_px: float = Field(
        3.0, ge=0.0, le=100.0,
        description="keypoints / box edges closer than this to the image border are rejected (cut by the border)")
    pair_max_dv_frac: float = Field(
        0.25, ge=0.0, le=2.0,
        description="a left/right pair whose v differ by more than this fraction of the box height keeps the side "
                    "with higher confidence only (one side is a mis-detection)")
    sigma_px: tuple[float, float, float, float] = Field(
        (3.0, 3.0, 3.0, 3.0), description="pixel noise std of neck, hip, knee, ankle keypoints, constant part, px")
    sigma_rel: float = Field(
        0.012, ge=0.0, le=0.5,
        description="shoulder keypoint pixel noise std per px of box height (detector error scales with size)")
    sigma_rel_factor: tuple[float, float, float, float] = Field(
        (1.0, 1.35, 1.10, 1.13),
        description="sigma_rel of neck, hip, knee, ankle relative to the shoulders': COCO's per-keypoint "
                    "annotation spreads (OKS sigmas .079 / .107 / .087 / .089): hips are hardest to place")
    sigma_height_m: tuple[float, float, float, float] = Field(
        (0.03, 0.03, 0.04, 0.05),
        description="std of the joint's height about its prior (posture, sway; ankle: up to 10 cm swing), m")
    sigma_horizontal_m: tuple[float, float, float, float] = Field(
        (0.06, 0.05, 0.06, 0.08),
        description="std of the joint's horizontal offset from the person location (lean, stride), m")
    single_side_extra_m: float = Field(
        0.12, ge=0.0, le=0.5,
        description="extra lateral std when u comes from one side of a pair only and the box is cut, m")
    use_box_bottom: bool = Field(True, description="use the box bottom edge as a sole-on-ground cue (Hoiem 2008)")
    bottom_sigma_px: float = Field(3.0, ge=0.1, le=100.0, description="pixel noise std of the box bottom edge, constant part, px")
    box_sigma_rel: float = Field(0.025, ge=0.0, le=0.5, description="box top/bottom edge noise std per px of box height")
    bottom_toward_camera_m: float = Field(
        0.0, ge=0.0, le=1.0,
        description="the box bottom is the nearest sole point, this far nearer the camera than the person location, m. "
                    "Physically 0.1..0.45 m (toes; in a stride the leading or trailing foot), but with a 0.19 m camera "
                    "the simulated sequences are best with 0 (the spread goes into bottom_sigma_horizontal_m); "
                    "with a chest-height camera 0.1 is better (chest-close ALE 0.031 m instead of 0.059 m)")
    bottom_sigma_horizontal_m: float = Field(0.12, ge=0.0, le=1.0, description="horizontal std of that sole point, m")
    bottom_offset_px: float = Field(
        0.0, ge=-20.0, le=20.0, description="the detector's box bottom lies this far below the sole's pixel, px")
    bottom_sigma_height_m: float = Field(0.03, ge=0.0, le=0.5, description="height std of the lowest sole point, m")
    bottom_max_below_ankle_frac: float = Field(
        0.2, ge=0.0, le=1.0,
        description="the box bottom is a ground cue only when it lies within this fraction of the box height "
                    "below the lowest confident ankle (otherwise legs are occluded or the box is wrong)")
    use_box_top: bool = Field(True, description="use the box top edge (head top, at stature) when the border does not cut it")
    top_sigma_px: float = Field(3.0, ge=0.1, le=100.0, description="pixel noise std of the box top edge, constant part, px")
    top_sigma_height_m: float = Field(0.04, ge=0.0, le=0.5, description="height std of the head top about stature, m")
    use_box_width: bool = Field(True, description="use the box width as a range cue, w = fx * M_W / z (eq. 6)")
    width_rel_sigma: float = Field(
        0.15, ge=0.01, le=1.0, description="relative std of the box width about fx * M_W / z (arm swing, pose)")
    width_ref_height_frac: float = Field(
        0.7, ge=0.0, le=1.0,
        description="height, as a fraction of stature, of the body point whose depth z scales w (the widest part, "
                    "arms and shoulders)")


class PriorConfig(Section):
    """Per-person prior model M_J of eq. 2 (joint heights, width), fitted by robust least squares."""

    stature_default_m: float = Field(1.70, ge=1.0, le=2.2, description="stature assumed before a person is seen whole, m")
    stature_sigma_m: float = Field(
        0.15, gt=0.0, le=1.0,
        description="std of the stature prior, m: weak (adults spread ~0.1 m) so that the data, not the prior, set "
                    "the scale once close views of the sole have been seen")
    stature_bounds_m: tuple[float, float] = Field((1.0, 2.15), description="bounds of the fitted stature, m")
    ratios: tuple[float, float, float, float] = Field(
        (0.82, 0.53, 0.285, 0.04),
        description="anthropometric neck, hip, knee, ankle heights as fractions of stature (weak prior)")
    ratio_sigma: float = Field(0.02, gt=0.0, le=0.5, description="std of each height ratio about its prior, of stature")
    width_default_m: float = Field(0.56, ge=0.2, le=1.5, description="person width M_W before a fit, m (public code 0.56)")
    width_sigma_m: float = Field(0.10, gt=0.0, le=1.0, description="std of the person width prior, m")
    width_bounds_m: tuple[float, float] = Field((0.25, 1.2), description="bounds of the fitted person width, m")
    window: int = Field(60, ge=3, le=500, description="frames (sole + >= 2 joints seen) kept per person for the fit")
    window_bands_m: tuple[float, ...] = Field(
        (1.0, 2.0, 3.5),
        description="range band edges of the fit window, m: each band keeps window / n_bands frames, so the close "
                    "views (steep sole ray: they fix the scale with a low camera) are not forgotten")
    fit_frames: int = Field(
        16, ge=3, le=500,
        description="frames of the window used by one fit, spread over the bands, newest included (bounds its cost)")
    min_frames: int = Field(5, ge=1, le=500, description="such frames needed before the first fit")
    refit_every: int = Field(10, ge=1, le=1000, description="refit after this many new such frames (the gap doubles after each refit, up to 16x)")
    loss: Literal["soft_l1", "huber", "cauchy", "linear"] = Field("soft_l1", description="robust loss of the fit")
    loss_scale: float = Field(2.0, gt=0.0, le=100.0, description="residual (in noise std) where the robust loss bends")
    max_nfev: int = Field(60, ge=5, le=10000, description="maximum function evaluations of one fit")
    max_fits_per_frame: int = Field(1, ge=1, le=100, description="prior fits run per frame at most (others wait): bounds latency")
    fit_interval_frames: int = Field(
        4, ge=1, le=1000,
        description="frames between two fits, all people together (a fit costs a few ms): with many people the "
                    "fits queue, first fits first, instead of landing on most frames")
    recenter: bool = Field(
        True, description="after a refit scale the track's range by the change of the model's scale (and widen its std)")
    average_fits: bool = Field(
        True, description="the person's model is the inverse-variance mean of all their fits, not the latest alone")
    depth_views: bool = Field(
        True, description="a view whose range the depth scan measured (the person's legs, tracker.legs) joins the fit "
                          "window without the sole: the range fixes the scale, so a person never seen whole (feet "
                          "below the image at following distance) still gets their own model")
    depth_view_min_cues: int = Field(
        2, ge=1, le=4, description="such a view needs at least this many of neck, hip, knee, head top seen")

    @model_validator(mode="after")
    def _check(self) -> "PriorConfig":
        lo, hi = self.stature_bounds_m
        if not lo < self.stature_default_m < hi:
            raise ValueError("stature_default_m must lie inside stature_bounds_m")
        lo, hi = self.width_bounds_m
        if not lo < self.width_default_m < hi:
            raise ValueError("width_default_m must lie inside width_bounds_m")
        r = self.ratios
        if not r[0] > r[1] > r[2] > r[3] >= 0.0:
            raise ValueError("ratios must decrease: neck > hip > knee > ankle >= 0")
        if self.min_frames > self.window:
            raise ValueError("min_frames must not exceed window")
        return self


class UkfConfig(Section):
    """One UKF per person, state [x, y, vx, vy] in odom (paper III-C)."""

    accel_std: float = Field(
        1.0, gt=0.0, le=20.0, description="white-acceleration std of the constant-velocity model, m/s^2")
    max_speed: float = Field(3.0, gt=0.0, le=20.0, description="person speeds above this are clamped, m/s")
    init_vel_std: float = Field(0.8, gt=0.0, le=10.0, description="initial velocity std, m/s")
    init_pos_min_std: float = Field(0.05, gt=0.0, le=5.0, description="lower bound of the initial position std, m")
    alpha: float = Field(0.5, gt=0.0, le=1.0, description="Merwe sigma-point spread alpha")
    beta: float = Field(2.0, ge=0.0, le=10.0, description="Merwe beta (2 is optimal for Gaussians)")
    kappa: float = Field(0.0, ge=-3.0, le=10.0, description="Merwe kappa")
    gate_prob: float = Field(
        0.999, gt=0.5, lt=1.0, description="per-cue Mahalanobis gate: chi-square probability; cues outside are rejected")
    max_dt: float = Field(1.0, gt=0.0, le=10.0, description="a larger time step is clamped (dropped frames), s")


class AssociationConfig(Section):
    """Detection-to-track association in box space (paper III-D, eq. 6-7), solved optimally."""

    edge_sigma_px: float = Field(6.0, gt=0.0, le=200.0, description="pixel std of a box side edge about its expectation")
    edge_rel_sigma: float = Field(0.10, ge=0.0, le=1.0, description="extra edge std as a fraction of the expected width")
    bottom_sigma_px: float = Field(
        8.0, gt=0.0, le=200.0, description="pixel std of the box bottom / top about the projected sole / head top")
    gate_prob: float = Field(0.9999, gt=0.5, lt=1.0, description="chi-square probability of the association gate")
    use_bottom: bool = Field(True, description="also compare the box bottom with the projected ground point")
    use_top: bool = Field(True, description="also compare the box top with the projected head top (stature)")
    use_joint_rows: bool = Field(
        True, description="also compare the visible joints' image rows with the track's predicted rows (its prior "
        "heights): tells a person crossing close in front, box cut at top and bottom, from the far person behind")
    birth_iou: float = Field(
        0.3, ge=0.0, le=1.0, description="an unmatched detection overlapping a track's box above this IoU spawns no track")
    birth_min_dist_m: float = Field(
        0.35, ge=0.0, le=5.0, description="an unmatched detection located closer than this to a track spawns no track, m")
    min_score: float = Field(0.2, ge=0.0, le=1.0, description="detections with a lower score are ignored ...")
    depth_min_score: float = Field(
        0.15, ge=0.0, le=1.0, description="... unless their score is at least this and the depth scan shows legs "
        "under their box (tracker.legs): a person close in front, seen from behind or cut by the border, scores "
        "low (0.15-0.2 measured at 1.2 m from behind)")


class LifecycleConfig(Section):
    """Track birth, confirmation and deletion."""

    confirm_hits: int = Field(3, ge=1, le=100, description="hits needed before a track is confirmed")
    coast_s: float = Field(
        1.5, gt=0.0, le=60.0, description="a confirmed track unseen (occluded, missed by the detector, out of view) "
        "is kept for less than this, predicted with its covariance growing, and re-associated under its id when "
        "the person re-appears near the prediction; unseen this long, it is deleted, s")
    tentative_max_misses: int = Field(2, ge=1, le=1000, description="a tentative track is deleted after this many consecutive misses")
    max_pos_std_m: float = Field(1.5, gt=0.0, le=100.0, description="a track whose position std exceeds this is deleted, m")
    merge_dist_m: float = Field(0.25, ge=0.0, le=5.0, description="two tracks closer than this ...")
    merge_frames: int = Field(5, ge=1, le=1000, description="... for this many frames in a row: the younger is deleted")
    max_range_m: float = Field(15.0, gt=0.5, le=100.0, description="detections located beyond this range spawn no track, m")

    @model_validator(mode="before")
    @classmethod
    def _renamed(cls, data):
        if isinstance(data, dict) and "max_misses" in data:
            raise ValueError("max_misses (frames) was replaced by coast_s (seconds a confirmed track is kept "
                             "unseen, default 1.5): at 10 frames/s, max_misses 15 is coast_s 1.5")
        return data


class SingleJointConfig(Section):
    """Single-joint baseline (Koide 2020): neck (+ ankle), state [x, y, h, vx, vy] in odom."""

    use_ankle: bool = Field(
        False, description="also use the ankle, taken on the ground (h = 0), when it is seen; off by default: with "
                            "a 0.19 m camera the ankle bone (~7 cm up) read as h = 0 biases range by ~+50 %")
    r_px2: float = Field(100.0, gt=0.0, le=1e4, description="measurement variance per pixel coordinate, px^2")
    neck_height_default_m: float = Field(1.40, ge=0.5, le=2.0, description="initial neck height (public code 1.4), m")
    neck_height_std_m: float = Field(0.15, gt=0.0, le=1.0, description="initial neck height std, m")
    height_process_std: float = Field(0.01, ge=0.0, le=1.0, description="random-walk std of the neck height per sqrt(s), m")
    gate_px: float = Field(80.0, gt=0.0, le=1000.0, description="association gate on the neck pixel distance, px")


class LegsTrackingConfig(Section):
    """Close-range path: locate tracks from the leg cluster of the frame's depth scan (when it has one)."""

    enabled: bool = Field(True, description="use the frame's leg-height depth scan when there is one (perception.legs)")
    max_range_m: float = Field(4.0, gt=0, description="tracks predicted farther than this are not looked for in the "
                               "scan, m (the fix's noise grows as range^2, depth_sigma_rel)")
    radius_m: float = Field(
        0.35, gt=0, description="cluster radius around the (moving) centre, m: half a stride plus a leg's width")
    clear_m: float = Field(
        0.25, ge=0, description="isolation ring beyond radius_m: legs stand free, a wall or furniture does not, m")
    max_ring_frac: float = Field(
        0.5, ge=0, description="the cluster is rejected if its isolation ring holds more than this share of its points")
    min_points: int = Field(4, ge=1, description="fewest scan points (bearing bins) a cluster needs")
    box_margin: float = Field(
        0.1, ge=0, le=1, description="a track matched to a detection looks for its legs only among the scan points "
                                     "under that detection's box, widened by this fraction of its width on each side "
                                     "(two people side by side are two clusters, not one between them)")
    iterations: int = Field(4, ge=1, le=20, description="mean-shift steps from the predicted position")
    range_quantile: float = Field(
        0.75, ge=0.5, le=1.0, description="the fix's range is this quantile of the cluster points' ranges: the scan "
                                          "keeps each bearing's nearest surface at any height, so the cluster's mean "
                                          "lies 0.07 m (standing) to 0.2 m (walking, side-on) in front of the person, "
                                          "its far part ~0.05-0.1 m in every pose")
    surface_offset_m: float = Field(
        0.08, ge=0, le=0.3, description="the person's ground point lies this much farther along the line of sight "
                                        "than the range_quantile of their legs' surface from 1.5 m on, where the "
                                        "band shows thighs and hips (a thigh's edge, the back leg's hip), m")
    surface_offset_near_m: float = Field(
        0.04, ge=0, le=0.3, description="the same at 0.5 m, where the low camera sees only shins and knees (0.66 of a "
                                        "shin's ~0.055 m radius); linear in range between 0.5 and 1.5 m, m")
    sigma_m: float = Field(
        0.08, gt=0, description="std of the cluster centre about the person's ground point (stride, leg shape), m")
    depth_sigma_rel: float = Field(
        0.01, ge=0, description="stereo depth error std per m^2 of range (RealSense D435: ~1 % at 1 m, as range^2)")


class ObstaclesConfig(Section):
    """Depth stop's input: what the frame's leg-height depth scan shows near the robot that no track owns."""

    enabled: bool = Field(True, description="hand the controller the scan's clusters that no track owns (when the "
                          "frame has a scan: perception.legs), so that it stops before them (controller.depth_stop)")
    max_range_m: float = Field(2.0, gt=0, le=10.0, description="scan points farther than this from the robot are "
                               "not obstacles, m (the depth stop needs only its braking distance and a margin)")
    join_m: float = Field(0.15, gt=0, le=1.0, description="neighbouring scan points (in bearing) closer than this "
                          "belong to one cluster, m")
    min_points: int = Field(2, ge=1, le=50, description="fewest scan points (bearing bins) a cluster needs: fewer "
                            "are taken for depth noise")
    legs_width_m: float = Field(0.45, gt=0, le=2.0, description="a cluster no wider than this is labelled legs "
                                "(logging, docs), wider ones surface, m; both stop the robot alike")
    own_radius_m: float = Field(0.45, gt=0, le=2.0, description="a cluster whose nearest point lies within this of "
                                "a track's position belongs to that track (the person's legs: half a stride, a "
                                "leg's width and the depth surface), m; the target's own legs never stop the follow")
    own_sigmas: float = Field(2.0, ge=0, le=10.0, description="the ownership radius grows by this many standard "
                              "deviations of the track's position along the line of sight (an uncertain track "
                              "owns a wider ring)")
    own_max_m: float = Field(1.0, gt=0, le=5.0, validate_default=True, description="cap of the ownership radius, m "
                             "(a long-unseen track must not hide a passer-by)")
    match_m: float = Field(0.3, gt=0, le=2.0, description="a legs obstacle is the same as the previous scan's "
                           "whose centroid lies within this (odom), m: its velocity is the centroid's motion "
                           "(a walker at 2 m/s moves 0.13 m a frame at 15 frames/s)")
    max_speed_mps: float = Field(2.5, gt=0, le=10.0, description="obstacle speeds are capped at this, m/s")
    hold_s: float = Field(0.5, ge=0, le=5.0, description="a frame that should have had a scan but came without "
                          "its depth image keeps the last scan's obstacles this long (the controller moves them "
                          "on at their velocity), s; 0 = a missing depth frame clears them, as if the path were free")

    @field_validator("own_max_m")
    @classmethod
    def _own_max(cls, v: float, info: ValidationInfo) -> float:
        r = info.data.get("own_radius_m")
        if r is not None and v < r:
            raise ValueError(f"must be at least own_radius_m ({r})")
        return v


class TrackerConfig(Section):
    """Tracking (people location, UKF, association) parameters."""

    method: Literal["visible-joint", "single-joint"] = Field(
        "visible-joint", description="tracking method: the paper's visible-joint tracker or the single-joint baseline")
    joints: JointsConfig = Field(default_factory=JointsConfig, description="joint observations (paper III-A)")
    prior: PriorConfig = Field(default_factory=PriorConfig, description="per-person prior model M_J (eq. 2)")
    ukf: UkfConfig = Field(default_factory=UkfConfig, description="UKF per person (paper III-C)")
    association: AssociationConfig = Field(default_factory=AssociationConfig, description="association (eq. 6-7)")
    lifecycle: LifecycleConfig = Field(default_factory=LifecycleConfig, description="track birth / deletion")
    single_joint: SingleJointConfig = Field(default_factory=SingleJointConfig, description="single-joint baseline")
    legs: LegsTrackingConfig = Field(default_factory=LegsTrackingConfig, description=LegsTrackingConfig.__doc__)
    obstacles: ObstaclesConfig = Field(default_factory=ObstaclesConfig, description=ObstaclesConfig.__doc__)
