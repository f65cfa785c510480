"""Per-person prior model M_J (eq. 2): multi-frame robust bounded fit with a weak anthropometric prior."""

import numpy as np
import pytest

from rpfd.geometry import CameraModel
from rpfd.tracking.config import PriorConfig, TrackerConfig
from rpfd.tracking.joints import CueNoise, extract
from rpfd.tracking.measurement import CameraProjector
from rpfd.tracking.prior import PersonPrior, fit_prior
from rpfd.tracking.synthetic import RATIOS, render_person
from rpfd.types import KP

CAM = CameraModel(640, 480, 380, 380, 320, 240, (0, 0, 0.19), 0, -17.5, 0)
CFG = TrackerConfig()


def observations(stature, width, n, seed, kp_sigma=1.5, outliers=0.0, ranges=(0.8, 4.0)):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        x, y = rng.uniform(*ranges), rng.uniform(-0.6, 0.6)
        d = render_person(CAM, x, y, stature, width, rng=rng, kp_sigma=kp_sigma, box_sigma=1.0)
        if d is None:
            continue
        if outliers and rng.random() < outliers:
            j = KP[str(rng.choice(["left_knee", "left_hip", "left_shoulder", "left_ankle"]))]
            d.keypoints[j, 1] += 60.0  # a mis-detected joint, 60 px low
            d.keypoints[j + 1, :2] = d.keypoints[j, :2]
        o = extract(d, (640, 480), CFG.joints)
        if o.anchored:
            out.append(o)
    return out


def fit(obs, cfg=None):
    cfg = cfg or CFG.prior
    return fit_prior(obs, CameraProjector(CAM), cfg, CueNoise.from_config(CFG.joints),
                     PersonPrior.default(cfg), CFG.joints.width_ref_height_frac)


def true_heights(stature):
    return np.array([RATIOS["shoulder"], RATIOS["hip"], RATIOS["knee"], RATIOS["ankle"]]) * stature


def test_default_prior_is_anthropometric():
    p = PersonPrior.default(PriorConfig())
    assert p.heights == pytest.approx(np.array([0.82, 0.53, 0.285, 0.04]) * 1.70)
    assert not p.fitted and np.all(p.height_std > 0)


@pytest.mark.parametrize("stature", [1.58, 1.90])
def test_recovers_known_heights_from_noisy_frames(stature):
    # 0.8..4 m: close views (legs only, steep sole ray) fix the scale, far full views the head.
    # With a 0.19 m camera the sole ray is the only scale anchor and it is shallow, so the
    # population stature prior (1.70 +- 0.10 m) is not negligible: use a wide one here to
    # test that the data alone recover the model; the default's pull is tested below.
    cfg = PriorConfig(stature_sigma_m=0.3, window=40, fit_frames=30)
    f = fit(observations(stature, 0.5, 15, seed=1), cfg)
    assert f is not None and f.success
    assert f.prior.stature == pytest.approx(stature, abs=0.04)
    np.testing.assert_allclose(f.prior.heights, true_heights(stature), atol=0.04)
    assert f.prior.width == pytest.approx(0.5, abs=0.06)
    assert f.prior.fitted and f.prior.n_frames == 15
    # The reported std is honest: the error lies within 3 std.
    assert np.all(np.abs(f.prior.heights - true_heights(stature)) < 3 * f.prior.height_std)


def test_default_prior_pull_fades_with_more_frames():
    obs = observations(1.90, 0.5, 40, seed=5)
    cfg = PriorConfig(window=40, fit_frames=40)
    few = abs(fit(obs[:5], cfg).prior.stature - 1.90)
    many = abs(fit(obs, cfg).prior.stature - 1.90)
    assert many < few


def test_robust_to_outlier_joints():
    obs = observations(1.80, 0.5, 15, seed=2, outliers=0.3)
    robust = fit(obs)
    linear = fit(obs, PriorConfig(loss="linear"))
    err_r = np.abs(robust.prior.heights - true_heights(1.80)).max()
    err_l = np.abs(linear.prior.heights - true_heights(1.80)).max()
    assert err_r < 0.05
    assert err_r < err_l


def test_bounded_heights():
    # Every frame claims the head top 120 px higher than it is: no real stature explains it.
    obs = observations(1.75, 0.5, 10, seed=3)
    for o in obs:
        o.uv[5, 1] -= 120.0
        o.uv[0, 1] -= 80.0
    cfg = PriorConfig()
    f = fit(obs, cfg)
    lo, hi = cfg.stature_bounds_m
    assert lo <= f.prior.stature <= hi
    from rpfd.tracking.prior import _bounds

    blo, bhi = _bounds(cfg, 0)
    assert np.all(f.prior.heights <= bhi[1:5] + 1e-9) and np.all(f.prior.heights >= blo[1:5] - 1e-9)
    assert f.prior.heights[0] < 1.2 * 0.82 * hi


def test_many_frames_beat_one_frame():
    obs = observations(1.85, 0.5, 15, seed=4, kp_sigma=3.0)
    cfg = PriorConfig(stature_sigma_m=0.3)
    many = np.abs(fit(obs, cfg).prior.heights - true_heights(1.85)).max()
    singles = [np.abs(fit([o], cfg).prior.heights - true_heights(1.85)).max() for o in obs[:8]]
    assert many < np.median(singles)


def test_window_keeps_close_views_when_the_person_walks_away():
    from rpfd.tracking.prior import SampleWindow

    cfg = PriorConfig(window=20, window_bands_m=(1.0, 2.0, 3.5), fit_frames=8)
    win = SampleWindow(cfg)
    close = observations(1.75, 0.5, 3, seed=6, ranges=(0.8, 1.0))
    far = observations(1.75, 0.5, 40, seed=7, ranges=(4.0, 5.0))
    for o in close:
        win.add(o, 0.9)
    for o in far:
        win.add(o, 4.5)
    assert len(win) == 3 + 5  # each of the 4 bands keeps 5 frames
    sel = win.select(cfg.fit_frames)
    assert len(sel) == 8 and sel[-1] is far[-1]
    assert sum(any(o is c for c in close) for o in sel) == 3  # the close views all survive


def test_combined_fits_weigh_by_inverse_variance():
    from rpfd.tracking.prior import combine_fits

    a = PersonPrior(stature=1.60, heights=np.array([1.31, 0.85, 0.46, 0.06]), width=0.50, stature_std=0.02,
                    height_std=np.full(4, 0.02), width_std=0.02, fitted=True, n_frames=10)
    b = PersonPrior(stature=1.80, heights=np.array([1.47, 0.95, 0.51, 0.07]), width=0.60, stature_std=0.04,
                    height_std=np.full(4, 0.04), width_std=0.04, fitted=True, n_frames=20)
    c = combine_fits([a, b])
    assert c.stature == pytest.approx((1.60 / 0.02**2 + 1.80 / 0.04**2) / (1 / 0.02**2 + 1 / 0.04**2))
    assert c.stature_std == 0.02 and c.fitted and c.n_frames == 20
    assert combine_fits([a]) is a


def test_depth_measured_views_fix_the_scale_of_a_person_never_seen_whole():
    # At following distance a low camera loses the feet below the image: no sole, no ankle, and the
    # other rows alone leave the scale free (a taller person farther away looks the same). With the
    # legs' range measured by depth (the view's anchor) the fit finds the person's own stature.
    from dataclasses import replace

    from rpfd.tracking.joints import ANKLE, BOTTOM
    rng = np.random.default_rng(3)
    stature, views = 1.55, []
    while len(views) < 16:
        x, y = rng.uniform(1.8, 2.4), rng.uniform(-0.3, 0.3)
        d = render_person(CAM, x, y, stature, 0.5, rng=rng, kp_sigma=1.5, box_sigma=1.0)
        if d is None:
            continue
        o = extract(d, (640, 480), CFG.joints)
        valid = o.valid.copy()
        valid[[ANKLE, BOTTOM]] = False  # the feet below the image border
        o = replace(o, valid=valid)
        if o.n_scale_cues < 2:
            continue
        cov = np.diag([0.08 ** 2, 0.05 ** 2])
        xy = np.array([x, y]) + rng.multivariate_normal(np.zeros(2), cov)
        views.append((o, xy, cov))
    assert fit([o for o, _, _ in views]) is None  # no sole, no ankle: nothing fixes a location
    f = fit([replace(o, anchor=(xy, cov)) for o, xy, cov in views])
    assert f is not None and f.success
    assert f.prior.stature == pytest.approx(stature, abs=0.04)  # the default is 1.70
    np.testing.assert_allclose(f.prior.heights[:3], true_heights(stature)[:3], atol=0.04)
    # The locations follow the depth fixes.
    np.testing.assert_allclose(f.locations, np.array([xy for _, xy, _ in views]), atol=0.15)
