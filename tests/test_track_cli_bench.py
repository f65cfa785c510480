"""``rpfd bench tracking`` runs and reports its figures (no timing assertions: figures only)."""

import json

from rpfd.cli import main


def test_bench_tracking_json(capsys):
    assert main(["bench", "tracking", "--people", "1", "3", "--frames", "12", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert [(r["people"], r["method"]) for r in res] == [
        (1, "visible-joint"), (1, "single-joint"), (3, "visible-joint"), (3, "single-joint")]
    for r in res:
        assert r["frames"] == 12 and r["tracker"]["n"] == 12
        assert r["tracker"]["p95_ms"] >= r["tracker"]["median_ms"] > 0
        assert "ident" in r and r["ident"]["n"] == 12


def test_bench_tracking_table_and_bad_args(capsys):
    assert main(["bench", "tracking", "--people", "2", "--frames", "10", "--methods", "single-joint"]) == 0
    out = capsys.readouterr().out
    assert "single-joint" in out and "p95" in out
    assert main(["bench", "tracking", "--frames", "3"]) != 0
    assert "--frames" in capsys.readouterr().err


def test_bench_tracking_accuracy_json(capsys):
    assert main(["bench", "tracking", "--accuracy", "--presets", "chest-close", "--seeds", "0",
                 "--methods", "visible-joint", "--json"]) == 0
    (r,) = json.loads(capsys.readouterr().out)
    assert r["preset"] == "chest-close" and r["method"] == "visible-joint"
    o = r["overall"]
    assert o["frames"] == 351 and 0 <= o["recall"] <= 1 and o["ale"] >= 0
    assert set(r["bands"]) == {"0.5-1m", "1-1.5m", "1.5-3m", "3-6m"}
    assert main(["bench", "tracking", "--accuracy", "--presets", "nope"]) != 0
