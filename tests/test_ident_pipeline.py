"""Identification behind the real tracker, on the harness's generated identification sequences."""

import pytest

from rpfd.ident.evaluation import run_sequence
from rpfd.sim.scenario import PRESETS, generate


def run(name, seed):
    r = run_sequence(generate(PRESETS[name], seed=seed))
    s = r.score
    return r, s, f"{name} seed {seed}: {s.as_dict()} events {[(e.t, e.kind, e.track_id, e.detail) for e in r.events]}"


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("name", ["ident-crossing", "ident-lookalike"])
def test_tracker_plus_identifier_keeps_the_target(name, seed):
    r, s, msg = run(name, seed)
    assert s.scored > 200, msg
    assert s.accuracy >= 0.97, msg
    assert s.wrong_max_s <= 1.0, msg


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_leaving_and_reentering_target_is_reidentified(seed):
    """The target leaves the view twice; it must be found again and the wrong person never followed > 1 s.

    Accuracy is position-based (0.5 m): after a re-entry the tracker sometimes hands the
    target's detections to another person's coasting track, whose filtered position lags
    by about 1 m for a few frames; that is a tracking error, so the bar here is lower.
    """
    r, s, msg = run("ident-reenter", seed)
    assert sum(e.kind == "reid" for e in r.events) >= 2, msg
    assert s.wrong_max_s <= 1.0, msg
    # Identity: on the frames where the target is seen, the reported track is the target's.
    seen = [i for i, g in enumerate(r.truth) if g["target"] is not None and g["target"]["box"] is not None]
    on_target = sum(r.reported_person[i] == 0 for i in seen) / len(seen)
    assert on_target >= 0.95, f"identity {on_target:.3f}; {msg}"
    assert s.accuracy >= 0.85, msg
