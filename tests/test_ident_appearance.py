"""Online appearance model: ridge maths, memories, novelty, bad vectors."""

import numpy as np
import pytest

from rpfd.errors import InputFormatError, RpfdError
from rpfd.ident.appearance_model import AppearanceModel, normalize_feature
from rpfd.ident.config import AppearanceConfig


def unit(v):
    return v / np.linalg.norm(v)


def noisy(base, rng, s=0.15):
    return normalize_feature(base + s / np.sqrt(base.size) * rng.standard_normal(base.size))


def exact_ridge(model: AppearanceModel) -> np.ndarray:
    X = np.array([np.append(x, 1.0) for x in model.pos.all() + model.neg.all()])
    y = np.concatenate([np.ones(model.n_pos), -np.ones(model.n_neg)])
    return np.linalg.solve(X.T @ X + model.cfg.ridge_lambda * np.eye(X.shape[1]), X.T @ y)


def test_normalize_feature_rejects_missing_and_broken_vectors():
    assert normalize_feature(None) is None
    assert normalize_feature(np.zeros(8)) is None
    assert normalize_feature(np.array([1.0, np.nan])) is None
    assert normalize_feature(np.array([])) is None
    v = normalize_feature(np.array([3.0, 4.0]))
    assert np.allclose(v, [0.6, 0.8])


@pytest.mark.parametrize("refresh_every", [1000, 7])
def test_incremental_ridge_matches_exact_solution_through_evictions(refresh_every):
    rng = np.random.default_rng(0)
    cfg = AppearanceConfig(short_term=8, long_term=16, refresh_every=refresh_every)
    m = AppearanceModel(cfg)
    a, b, c = (unit(rng.standard_normal(16)) for _ in range(3))
    for _ in range(120):  # far beyond both memories: reservoir replacements remove samples
        m.learn([noisy(a, rng)], [noisy(b, rng), noisy(c, rng)])
    assert m.n_pos == 8 + 16 and m.n_neg == 8 + 16
    assert np.allclose(m._w, exact_ridge(m), atol=1e-8)


def test_memory_sizes_default_to_the_public_code():
    cfg = AppearanceConfig()
    assert (cfg.short_term, cfg.long_term, cfg.initial_samples) == (32, 256, 5)
    rng = np.random.default_rng(1)
    m = AppearanceModel(cfg)
    a, b = unit(rng.standard_normal(8)), unit(rng.standard_normal(8))
    for _ in range(400):
        m.learn([noisy(a, rng)], [noisy(b, rng)])
    assert m.n_pos == 32 + 256 and m.n_neg == 32 + 256
    assert m.pos.offered == 400 - 32


def test_long_term_memory_keeps_an_old_look():
    """A target seen in two outfits/lighting A then B: after many B samples, A is still recognised."""
    rng = np.random.default_rng(2)
    m = AppearanceModel(AppearanceConfig())
    look_a, look_b, other = (unit(rng.standard_normal(32)) for _ in range(3))
    for _ in range(150):
        m.learn([noisy(look_a, rng)], [noisy(other, rng)])
    for _ in range(150):
        m.learn([noisy(look_b, rng)], [noisy(other, rng)])
    conf = m.confidence([noisy(look_a, rng), noisy(look_b, rng), noisy(other, rng)])
    assert conf[0] > 0.6 and conf[1] > 0.6 and conf[2] < 0.35


def test_target_vs_others_and_lookalike():
    rng = np.random.default_rng(3)
    m = AppearanceModel(AppearanceConfig())
    tgt = unit(rng.standard_normal(32))
    # A look-alike: cosine 0.9 to the target.
    r = rng.standard_normal(32); r -= (r @ tgt) * tgt; r = unit(r)
    look = 0.9 * tgt + np.sqrt(1 - 0.81) * r
    other = unit(rng.standard_normal(32))
    for _ in range(60):
        m.learn([noisy(tgt, rng)], [noisy(look, rng), noisy(other, rng)])
    t_conf = m.confidence([noisy(tgt, rng) for _ in range(50)])
    l_conf = m.confidence([noisy(look, rng) for _ in range(50)])
    o_conf = m.confidence([noisy(other, rng) for _ in range(50)])
    assert np.median(t_conf) > 0.75
    assert np.median(l_conf) < 0.35 and np.median(o_conf) < 0.2
    assert (t_conf > 0.6).mean() > 0.9 and (l_conf > 0.6).mean() < 0.05


def test_only_positives_still_rejects_a_stranger():
    """With no negative ever seen, ridge alone would call everyone the target; the novelty term does not."""
    rng = np.random.default_rng(4)
    m = AppearanceModel(AppearanceConfig())
    tgt, stranger = unit(rng.standard_normal(32)), unit(rng.standard_normal(32))
    for _ in range(10):
        m.learn([noisy(tgt, rng)], [])
    assert m.n_neg == 0
    assert m.confidence([noisy(tgt, rng)])[0] > 0.6
    assert m.confidence([noisy(stranger, rng)])[0] < 0.1


def test_dimension_change_is_a_clear_error():
    m = AppearanceModel(AppearanceConfig())
    m.learn([unit(np.ones(8))], [])
    with pytest.raises(InputFormatError, match="8") as ei:
        m.learn([unit(np.ones(16))], [])
    assert isinstance(ei.value, RpfdError) and "feature" in str(ei.value)
    with pytest.raises(InputFormatError):
        m.confidence([unit(np.ones(4))])


def test_reset_forgets_and_is_reproducible():
    rng = np.random.default_rng(5)
    feats = [(noisy(np.ones(8), rng), noisy(-np.ones(8), rng)) for _ in range(300)]

    def run():
        m = AppearanceModel(AppearanceConfig(short_term=4, long_term=8))
        for p, n in feats:
            m.learn([p], [n])
        return m

    m1, m2 = run(), run()
    assert np.array_equal(m1._w, m2._w)  # seeded reservoir: same samples kept
    m1.reset()
    assert m1.n_pos == 0 and not m1.ready and m1.dim is None


def test_long_vectors_are_projected_and_still_separate():
    rng = np.random.default_rng(6)
    m = AppearanceModel(AppearanceConfig(max_dim=64))
    D = 1280
    tgt, look, other = (unit(rng.standard_normal(D)) for _ in range(3))
    look = unit(0.9 * tgt + np.sqrt(0.19) * unit(look - (look @ tgt) * tgt))
    for _ in range(60):
        m.learn([m.prepare(noisy(tgt, rng))], [m.prepare(noisy(look, rng)), m.prepare(noisy(other, rng))])
    assert m.dim == 64 and m.input_dim == D
    t_conf = m.confidence([m.prepare(noisy(tgt, rng)) for _ in range(30)])
    l_conf = m.confidence([m.prepare(noisy(look, rng)) for _ in range(30)])
    assert np.median(t_conf) > 0.7 and np.median(l_conf) < 0.4
    with pytest.raises(InputFormatError, match="1280"):
        m.prepare(np.ones(100))
    assert m.prepare(np.full(D, np.nan)) is None
    short = AppearanceModel(AppearanceConfig(max_dim=64))
    v = short.prepare(np.arange(1.0, 33.0))
    assert v.size == 32 and np.allclose(v, normalize_feature(np.arange(1.0, 33.0)))  # short vectors untouched
