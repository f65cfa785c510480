"""The paper's claim on the harness's sequences: the visible-joint method locates the target well
at every range, and better than the single-joint baseline where the neck leaves the view.
Slow (full-length presets, three seeds); run in CI with ``-m slow``."""

import pytest

from rpfd.bench.tracking import accuracy


@pytest.mark.slow
def test_visible_joint_beats_single_joint_on_presets():
    res = {(r["preset"], r["method"]): r for r in
           accuracy(["dingo-pl", "chest-close", "moving-robot"], [0, 1, 2], ["visible-joint", "single-joint"])}
    for preset in ("dingo-pl", "chest-close", "moving-robot"):
        vj = res[(preset, "visible-joint")]["overall"]
        sj = res[(preset, "single-joint")]["overall"]
        assert vj["recall"] > 0.95, preset
        assert vj["wle"] < 0.2, (preset, vj)
        assert vj["wle"] < sj["wle"], (preset, vj, sj)
    # Close range with the Dingo camera (legs only in view): the baseline loses the target, ours does not.
    near_vj = res[("dingo-pl", "visible-joint")]["bands"]["0.5-1m"]
    near_sj = res[("dingo-pl", "single-joint")]["bands"]["0.5-1m"]
    assert near_vj["recall"] > 0.95 and near_vj["ale"] < 0.15
    assert near_sj["recall"] < near_vj["recall"]
