"""`rpfd bench pipeline` runs end to end and reports what it claims (figures are not asserted: timings
belong to benchmarks, not tests)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from rpfd.bench.stats import scheduling_probe


def test_scheduling_probe_reports_its_task():
    r = scheduling_probe(0.3, work_ms=1.0, period_ms=5.0)
    assert r["n"] >= 10
    assert 0 < r["task_median_ms"] <= r["task_p99_ms"] <= r["task_max_ms"]
    assert r["stalls_over_30ms_per_s"] <= r["stalls_over_10ms_per_s"]


@pytest.mark.slow
@pytest.mark.realdata
def test_bench_pipeline_frames_json():
    out = subprocess.run([sys.executable, "-m", "rpfd", "bench", "pipeline", "--only", "frames", "--seconds", "3",
                          "--probe-seconds", "0.5", "--json"], capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    f = d["frames"]
    assert (f["runtime"], f["precision"], f["input_size"]) == ("openvino", "bf16", 256)
    assert f["frames"] >= 25 and f["frame_to_command"]["n"] >= 20  # 10 fps log, the first frames may be dropped
    fc = f["frame_to_command"]
    assert 0 < fc["median_ms"] <= fc["p95_ms"] <= fc["p99_ms"]
    assert 50 < f["rss_mb_start"] <= f["rss_mb_max"] and f["rss_mb_end"] <= f["rss_mb_max"]
    # the per-frame breakdown: every commanded frame timed, the detector's inference inside its perception
    b = f["breakdown"]
    assert b["n"] == fc["n"] and b["total"]["p50"] == pytest.approx(fc["median_ms"], rel=1e-6)
    st = b["stages"]
    assert 0 < st["infer"]["p50"] <= st["detect"]["p50"] <= st["perceive"]["p50"]
    assert f["precision_effective"] in ("bf16", "f32") and f["gc"]["collections"] >= 0
    for k in ("probe_before", "probe_after"):
        assert d[k]["n"] > 0


@pytest.mark.slow
@pytest.mark.realdata
def test_size_recall_people_tall_in_the_input_are_found():
    from rpfd.bench.perception import size_recall
    from rpfd.perception.config import PerceptionConfig

    rows = size_recall(PerceptionConfig(), [256], every=50, zooms=(1.0, 2.0, 3.0))
    assert rows and all(0.0 <= r["recall"] <= 1.0 and r["input_size"] == 256 for r in rows)
    tall = [r for r in rows if r["height_px"][0] >= 40]
    found, people = sum(r["found"] for r in tall), sum(r["people"] for r in tall)
    assert people >= 30 and found / people >= 0.9  # the docs' table: >= 0.97 from 40 px


@pytest.mark.slow
@pytest.mark.realdata
def test_bench_pipeline_viewer_runs_the_three_cases():
    out = subprocess.run([sys.executable, "-m", "rpfd", "bench", "pipeline", "--only", "viewer", "--seconds", "3",
                          "--rounds", "1", "--probe-seconds", "0", "--json"], capture_output=True, text=True,
                         timeout=400)
    assert out.returncode == 0, out.stderr
    v = json.loads(out.stdout)["viewer"]
    runs = {r["viewer"]: r for r in v["runs"]}
    assert set(runs) == {"none", "absent", "stalled"}
    assert runs["none"]["live_published"] == 0 and runs["absent"]["live_published"] == 0
    # (counts loose on purpose: on a loaded machine most frames of a 3 s run are dropped)
    assert runs["stalled"]["stalled_subscribed"] >= 2 and runs["stalled"]["live_published"] > 0
    assert all(r["frame_to_command"]["n"] >= 3 for r in runs.values())
    assert set(v["ratios"]) == {"absent", "stalled"}
