"""The paper's metrics (ALE, recall, WLE, 50-px box accuracy) on hand-made cases with known answers."""

import json
import math

import numpy as np
import pytest

from rpfd.cli import main
from rpfd.errors import InputFormatError
from rpfd.evaluation import evaluate, scores
from rpfd.io.observations import EstimateFrame, GroundTruth, TargetTruth, write_estimates, write_ground_truth
from rpfd.types import TargetEstimate


def _est(t, x=None, y=None, box=None, tid=1):
    if x is None:
        return EstimateFrame(t, None)
    return EstimateFrame(t, TargetEstimate(t, tid, x, y, 0.0, 0.0, np.eye(2) * 0.01,
                                           None if box is None else np.array(box, float)))


def _gt(t, x=None, y=None, box=None):
    return GroundTruth(t, None if x is None else TargetTruth(x, y, None if box is None else np.array(box, float)))


def test_ale_recall_wle_known_values():
    truth = [_gt(0.0, 1.0, 0.0), _gt(0.1, 2.0, 0.0), _gt(0.2, 3.0, 0.0), _gt(0.3, 4.0, 0.0)]
    est = [_est(0.0, 1.3, 0.4), _est(0.1, 2.0, 0.1), _est(0.2), _est(0.3, 4.0, -0.2)]
    ev = evaluate(est, truth)
    o = ev.overall
    assert o.frames == 4 and o.reported == 3
    assert o.ale == pytest.approx((0.5 + 0.1 + 0.2) / 3)
    assert o.recall == pytest.approx(0.75)
    assert o.wle == pytest.approx(o.ale / 0.75)
    assert o.box_accuracy is None  # no boxes in the estimates


def test_bands_by_true_range():
    truth = [_gt(0.0, 0.7, 0.0), _gt(0.1, 1.2, 0.0), _gt(0.2, 2.0, 0.0), _gt(0.3, 5.0, 0.0), _gt(0.4, 0.0, 6.0)]
    est = [_est(0.0, 0.8, 0.0), _est(0.1), _est(0.2, 2.0, 0.3), _est(0.3, 5.5, 0.0), _est(0.4, 0.0, 6.0)]
    ev = evaluate(est, truth)
    b = ev.bands
    assert b["0.5-1m"].frames == 1 and b["0.5-1m"].ale == pytest.approx(0.1)
    assert b["1-1.5m"].frames == 1 and b["1-1.5m"].reported == 0 and b["1-1.5m"].ale is None
    assert b["1-1.5m"].wle == math.inf and b["1-1.5m"].recall == 0.0
    assert b["1.5-3m"].ale == pytest.approx(0.3)
    assert b["3-6m"].frames == 2  # 6.0 m exactly belongs to the last band
    assert b["3-6m"].ale == pytest.approx(0.25)


def test_box_accuracy_50px():
    box = [100, 100, 200, 300]  # centre (150, 200)
    truth = [_gt(0.0, 2, 0, box), _gt(0.1, 2, 0, box), _gt(0.2, 2, 0, box), _gt(0.3, 2, 0, None), _gt(0.4, 2, 0, box)]
    est = [
        _est(0.0, 2, 0, [130, 130, 230, 330]),  # centre offset (30, 30): 42.4 px -> hit
        _est(0.1, 2, 0, [140, 100, 240, 300]),  # 40 px -> hit
        _est(0.2, 2, 0, [100, 151, 200, 351]),  # 51 px -> miss
        _est(0.3, 2, 0, [0, 0, 10, 10]),  # no true box: ignored
        _est(0.4),  # not reported: a miss
    ]
    ev = evaluate(est, truth)
    assert ev.overall.box_frames == 4
    assert ev.overall.box_accuracy == pytest.approx(0.5)


def test_out_of_view_reports_id_changes_missing_lines():
    truth = [_gt(0.0, 1, 0), _gt(0.1), _gt(0.2, 1, 0), _gt(0.3, 1, 0)]
    est = [_est(0.0, 1, 0, tid=1), _est(0.1, 1, 0, tid=1), _est(0.2, 1, 0, tid=2)]
    ev = evaluate(est, truth)
    assert ev.out_of_view_reports == 1
    assert ev.target_id_changes == 1
    assert ev.missing_estimates == 1
    assert ev.overall.frames == 3 and ev.overall.reported == 2


def test_scores_empty_and_no_common_time():
    s = scores([], [])
    assert s.frames == 0 and s.ale is None and s.recall is None
    with pytest.raises(InputFormatError, match="no frame time in common"):
        evaluate([_est(5.0, 1, 0)], [_gt(0.0, 1, 0)])


def test_eval_cli_json_and_table(tmp_path, capsys):
    truth = [_gt(0.1 * k, 2.0, 0.0, [100, 100, 150, 250]) for k in range(10)]
    est = [_est(0.1 * k, 2.0 + 0.1, 0.0, [100, 100, 150, 250]) if k < 8 else _est(0.1 * k) for k in range(10)]
    pe, pg = tmp_path / "e.jsonl", tmp_path / "g.jsonl"
    write_estimates(pe, est)
    write_ground_truth(pg, truth)
    assert main(["eval", str(pe), str(pg), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["overall"]["ale"] == pytest.approx(0.1)
    assert out["overall"]["recall"] == pytest.approx(0.8)
    assert out["overall"]["wle"] == pytest.approx(0.125)
    assert out["overall"]["box_accuracy"] == pytest.approx(0.8)
    assert out["bands"]["0.5-1m"]["frames"] == 0 and out["bands"]["0.5-1m"]["wle"] is None
    assert main(["eval", str(pe), str(pg)]) == 0
    table = capsys.readouterr().out
    assert "ALE" in table and "0.100" in table


def test_eval_cli_bad_file(tmp_path, capsys):
    pe, pg = tmp_path / "e.jsonl", tmp_path / "g.jsonl"
    write_ground_truth(pg, [_gt(0.0, 1, 0)])
    pe.write_text('{"t": 0.0, "target": {"track_id": 1, "x": 1.0}}\n')
    rc = main(["eval", str(pe), str(pg)])
    err = capsys.readouterr().err
    assert rc != 0
    assert f"{pe}:1: field 'target.y'" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_wrong_person_from_simulator_truth():
    from rpfd.io.observations import TrackOut

    def est(t, det):
        e = _est(t, 2.0, 0.0, tid=7)
        e.tracks = [TrackOut(7, 2.0, 0.0, 0, 0, None, True, None, det), TrackOut(8, 3.0, 0.0, 0, 0, None, True, None, 0)]
        return e

    truth = [GroundTruth(0.0, TargetTruth(2.0, 0.0, None, 1.0, 1), detection_ids=[1, 0]),  # target is detection 1
             GroundTruth(0.1, TargetTruth(2.0, 0.0, None, 1.0, 1), detection_ids=[1, 0]),
             GroundTruth(0.2, TargetTruth(2.0, 0.0, None, 0.1, None), detection_ids=[1]),  # target hidden
             GroundTruth(0.3, TargetTruth(2.0, 0.0, None, 1.0, 0), detection_ids=[0])]
    ests = [est(0.0, 1), est(0.1, 0), est(0.2, 0), est(0.3, None)]
    ev = evaluate(ests, truth)
    assert ev.identity_frames == 3  # the last frame's track has no detection: identity unknown
    assert ev.wrong_person == 2  # frame 0.1 (other person's detection) and 0.2 (target hidden)
    assert ev.to_dict()["wrong_person_rate"] == pytest.approx(2 / 3)
    # Without simulator truth (no detection_ids) identity is not scored.
    plain = [GroundTruth(g.t, g.target) for g in truth]
    assert evaluate(ests, plain).identity_frames == 0


def test_eval_plot(tmp_path, capsys):
    import cv2

    truth = [_gt(0.1 * k, 2.0 + 0.05 * k, 0.1 * k) if k < 15 else _gt(0.1 * k) for k in range(20)]
    est = [_est(0.1 * k, 2.0 + 0.05 * k + 0.1, 0.1 * k) if k % 4 else _est(0.1 * k) for k in range(20)]
    pe, pg, png = tmp_path / "e.jsonl", tmp_path / "g.jsonl", tmp_path / "p.png"
    write_estimates(pe, est)
    write_ground_truth(pg, truth)
    assert main(["eval", str(pe), str(pg), "--plot", str(png)]) == 0
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] == 1200
    assert (img < 250).any()  # something was drawn
    assert main(["eval", str(pe), str(pg), "--plot", str(tmp_path / "p.unknownext")]) != 0
    assert "cannot write the plot" in capsys.readouterr().err


def test_clear_mot_known_values():
    from rpfd.evaluation import mot
    from rpfd.io.observations import PersonTruth, TrackOut

    def tr(tid, x, y, confirmed=True):
        return TrackOut(tid, x, y, 0.0, 0.0, None, confirmed)

    def gt(t, *people):
        return GroundTruth(t, None, people=[PersonTruth(pid, x, y) for pid, x, y in people])

    truth = [
        gt(0.0, (0, 2.0, 0.0), (1, 3.0, 1.0)),
        gt(0.1, (0, 2.0, 0.0), (1, 3.0, 1.0)),
        gt(0.2, (0, 2.0, 0.0), (1, 3.0, 1.0)),  # tracks swap here
        gt(0.3, (0, 2.0, 0.0)),                  # person 1 left the view
    ]
    est = [
        EstimateFrame(0.0, None, [tr(1, 2.1, 0.0), tr(2, 3.0, 1.2)]),
        EstimateFrame(0.1, None, [tr(1, 2.0, 0.0), tr(9, 6.0, 0.0), tr(5, 3.0, 1.0, confirmed=False)]),
        EstimateFrame(0.2, None, [tr(2, 2.0, 0.0), tr(1, 3.0, 1.0)]),
        EstimateFrame(0.3, None, [tr(2, 2.0, 0.3), tr(1, 3.0, 1.0)]),
    ]
    m = mot(est, truth, gate=1.0)
    assert m.objects == 7
    assert m.matches == 6  # frame 0.1: person 1 has no confirmed track near (track 9 is 3 m away)
    assert m.misses == 1
    assert m.false_tracks == 2  # track 9 at 0.1, track 1 at 0.3
    assert m.id_switches == 2  # both people change track at 0.2
    assert m.mota == pytest.approx(1 - (1 + 2 + 2) / 7)
    assert m.motp == pytest.approx((0.1 + 0.2 + 0.0 + 0.0 + 0.0 + 0.3) / 6)
    assert mot(est, [GroundTruth(0.0, None)]) is None  # no people truth: not scored


def test_oracle_tracking_only_scores():
    from rpfd.io.observations import TrackOut

    def tr(tid, x, det, confirmed=True):
        return TrackOut(tid, x, 0.0, 0.0, 0.0, None, confirmed, None, det)

    truth = [GroundTruth(0.1 * k, TargetTruth(2.0, 0.0, None, 1.0, det)) for k, det in enumerate([0, 1, None, 0, 0])]
    est = [
        EstimateFrame(0.0, None, [tr(3, 2.1, 0), tr(4, 5.0, 1)]),  # track 3 on the target's detection: err 0.1
        EstimateFrame(0.1, None, [tr(3, 2.2, None), tr(4, 5.0, 1)]),  # target (det 1) taken by track 4: a switch
        EstimateFrame(0.2, None, [tr(4, 2.0, None)]),  # target hidden: track 4 predicted, err 0.0
        EstimateFrame(0.3, None, [tr(4, 2.3, 0, confirmed=False)]),  # tentative: not reported
        EstimateFrame(0.4, None, []),  # no track: not reported
    ]
    ev = evaluate(est, truth)
    assert ev.oracle.frames == 5 and ev.oracle.reported == 3
    assert ev.oracle.ale == pytest.approx((0.1 + 3.0 + 0.0) / 3)
    assert ev.oracle_switches == 1
    assert ev.overall.reported == 0  # the target-estimate scores are separate (no target reported)
    assert evaluate(est, [GroundTruth(g.t, TargetTruth(2.0, 0.0)) for g in truth]).oracle is None
