"""``rpfd simulate-observations``: files, determinism, options and errors."""

import json

import numpy as np

from rpfd.cli import main
from rpfd.io.observations import read_ground_truth, read_observations
from rpfd.sim.scenario import PRESETS, generate


def test_list(capsys):
    assert main(["simulate-observations", "--list"]) == 0
    out = capsys.readouterr().out
    for name in PRESETS:
        assert name in out


def test_files_valid_and_byte_identical_for_a_seed(tmp_path):
    a, b, c, g = (tmp_path / n for n in ("a.jsonl", "b.jsonl", "c.jsonl", "g.jsonl"))
    base = ["simulate-observations", "--preset", "ident-lookalike", "--duration", "4"]
    assert main(base + ["--seed", "3", "-o", str(a), "--truth", str(g)]) == 0
    assert main(base + ["--seed", "3", "-o", str(b)]) == 0
    assert main(base + ["--seed", "4", "-o", str(c)]) == 0
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    cam, frames, _ = read_observations(a)
    truth = read_ground_truth(g)
    assert len(frames) == len(truth) == 41
    assert [f.t for f in frames] == [t.t for t in truth]
    assert frames[0].target is not None and frames[0].target == truth[0].target.detection_index
    assert json.loads(a.read_text().splitlines()[0])["preset"] == "ident-lookalike"
    assert all(d.feature is not None and d.feature.size == 32 for f in frames for d in f.detections)


def test_overrides_and_no_features(tmp_path):
    o = tmp_path / "o.jsonl"
    assert main(["simulate-observations", "--preset", "dingo-pl", "--duration", "2", "--fps", "15", "--no-features",
                 "-o", str(o)]) == 0
    _, frames, _ = read_observations(o)
    assert len(frames) == 31
    assert np.allclose(np.diff([f.t for f in frames]), 1 / 15, atol=1e-6)
    assert all(d.feature is None for f in frames for d in f.detections)


def test_errors_one_line(tmp_path, capsys):
    assert main(["simulate-observations", "--preset", "nope", "-o", str(tmp_path / "o.jsonl")]) != 0
    err = capsys.readouterr().err
    assert "unknown preset 'nope'" in err and len(err.strip().splitlines()) == 1
    assert main(["simulate-observations", "--preset", "dingo-pl"]) != 0
    assert "-o" in capsys.readouterr().err
    assert main(["simulate-observations", "--preset", "dingo-pl", "--duration", "-1", "-o", "x"]) != 0
    assert main(["simulate-observations", "--preset", "dingo-pl", "-o", str(tmp_path / "no" / "dir.jsonl")]) != 0
    assert "cannot write" in capsys.readouterr().err


def test_frame_drop_gives_longer_steps():
    cfg = PRESETS["dingo-pl"].model_copy(update={"duration": 10.0, "frame_drop": 0.2})
    seq = generate(cfg, 0)
    dt = np.diff([f.t for f in seq.frames])
    assert 60 < len(seq.frames) < 95
    assert dt.max() >= 0.2 - 1e-9 and dt.min() > 0.09
    assert len(seq.truth) == len(seq.frames) == len(seq.robot_poses)


def test_scenario_file(tmp_path, capsys):
    sc = tmp_path / "s.yaml"
    sc.write_text("name: mine\nduration: 2\nobstacles: [{x1: 1.0, y1: 0.5, x2: 1.0, y2: -0.5, height: 0.3}]\n"
                  "people:\n  - role: target\n    waypoints: [[2.5, 0.0], [3.0, 1.0]]\n")
    o = tmp_path / "o.jsonl"
    assert main(["simulate-observations", "--scenario", str(sc), "-o", str(o)]) == 0
    _, frames, r = read_observations(o)
    assert len(frames) == 21 and r.header.extra["preset"] == "mine"
    capsys.readouterr()
    sc.write_text("people:\n  - role: target\n    waypoints: [[1, 0]]\n    sped: 2\n")
    assert main(["simulate-observations", "--scenario", str(sc), "-o", str(o)]) != 0
    assert "people.0.sped: unknown key" in capsys.readouterr().err
    sc.write_text("people: [\n")
    assert main(["simulate-observations", "--scenario", str(sc), "-o", str(o)]) != 0
    assert f"{sc}:" in capsys.readouterr().err
    assert main(["simulate-observations", "--scenario", str(sc), "--preset", "dingo-pl", "-o", str(o)]) != 0
