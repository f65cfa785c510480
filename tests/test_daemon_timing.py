"""The per-frame latency breakdown (rpfd.daemon.timing): its stages add up to the frame-to-command
latency, the tail summary names the stage that made it, the collector's pauses are counted, and the
daemon fills and logs a timing for every frame it commands on."""

from __future__ import annotations

import gc
import json
import math
import time

import pytest

from daemon_helpers import StallingSource, sim_driver, sim_profile
from rpfd.daemon import clock
from rpfd.daemon.pipeline import Daemon
from rpfd.daemon.timing import MARKS, STAGES, FrameTiming, GcPauses, breakdown, format_breakdown
from rpfd.mcaplog import LogReader


def _timing(index: int, durations_ms: dict[str, float], t0: float = 100.0) -> FrameTiming:
    ft = FrameTiming(index, t0, read_s=0.003)
    t = t0
    for mark, stage in zip(MARKS[1:], STAGES):
        t += durations_ms.get(stage, 1.0) / 1e3
        ft.mark(mark, t)
    return ft


def test_stages_add_up_to_the_frame_to_command_latency():
    ft = _timing(7, {"queue": 12.0, "perceive": 20.0, "track": 3.0, "command_wait": 0.5})
    st = ft.stages()
    assert list(st) == list(STAGES)
    assert math.isclose(sum(st.values()), ft.total_s, abs_tol=1e-12)
    assert math.isclose(st["queue"], 0.012, abs_tol=1e-9) and math.isclose(st["perceive"], 0.020, abs_tol=1e-9)
    j = ft.to_json()
    assert j["index"] == 7 and math.isclose(j["total_ms"], 39.5, abs_tol=1e-3) and j["read_ms"] == 3.0
    json.dumps(j, allow_nan=False)  # a log record: no NaN


def test_a_frame_without_some_marks_has_nan_stages_and_no_nan_in_its_record():
    ft = FrameTiming(1, 5.0)
    ft.mark("dequeued", 5.01)
    assert not ft.complete and math.isnan(ft.total_s)
    st = ft.stages()
    assert math.isclose(st["queue"], 0.01, abs_tol=1e-9) and math.isnan(st["perceive"])
    j = ft.to_json()
    assert j["stages_ms"]["perceive"] is None and j["total_ms"] is None
    json.dumps(j, allow_nan=False)


def test_breakdown_names_the_stage_that_makes_the_tail():
    frames = [_timing(k, {"perceive": 20.0}) for k in range(95)]
    # five slow frames, slow because they waited in the queue
    frames += [_timing(100 + k, {"perceive": 20.0, "queue": 40.0 + k}) for k in range(5)]
    frames.append(FrameTiming(999, 0.0))  # never commanded on: not counted
    b = breakdown(frames, tail_q=95.0, slowest=3)
    assert b["n"] == 100 and b["tail_n"] == 5
    extra = {s: b["tail_mean"][s] - b["typical_mean"][s] for s in STAGES}
    assert max(extra, key=extra.get) == "queue" and extra["queue"] > 35.0
    assert abs(extra["perceive"]) < 1e-6
    assert [r["index"] for r in b["slowest"]] == [104, 103, 102]
    assert b["stages"]["perceive"]["p50"] == pytest.approx(20.0)
    text = "\n".join(format_breakdown(b))
    assert "queue" in text and "#104" in text
    assert breakdown([]) == {"n": 0} and format_breakdown({"n": 0})


def test_gc_pauses_are_counted_inside_a_frames_interval():
    g = GcPauses().install()
    try:
        t0 = time.monotonic()
        gc.collect()
        t1 = time.monotonic()
    finally:
        g.remove()
    assert g not in gc.callbacks and not g.installed
    s = g.summary()
    assert s["collections"] >= 1 and s["by_generation"].get("2", 0) >= 1
    total, n = g.within(t0, t1)
    assert n >= 1 and 0 < total <= t1 - t0
    assert g.within(t1 + 1.0, t1 + 2.0) == (0.0, 0)  # nothing after


def test_frame_step_times_perception_and_tracking():
    from rpfd.daemon.stages import FrameStep, Stages
    from rpfd.types import FrameObservations, TargetEstimate

    class Perception:
        last_parts = {"detect": 0.004, "infer": 0.003, "appearance": 0.001}

        def process(self, image, t):
            time.sleep(0.005)
            return FrameObservations(t=t, detections=[], image_size=(640, 480))

    class Tracker:
        def update(self, fo):
            return []

    class Identifier:
        def update(self, fo, tracks):
            return TargetEstimate(t=fo.t, track_id=None)

    class Rec:
        pass

    st = Stages(camera=None, tracker=Tracker(), identifier=Identifier(), controller=None, safety=None, driver=None,
                perception=Perception())
    step = FrameStep(st, Rec())
    ft = FrameTiming(0, time.monotonic())
    ft.mark("dequeued")
    fo = step.perceive(None, 0.0, timing=ft)
    ft.mark("perceived")
    step.track_only(fo, ft)
    assert ft.marks["perceive_end"] - ft.marks["perceive_start"] >= 0.005
    assert ft.parts == Perception.last_parts
    assert 0 <= ft.perceive_cpu_s < 0.005  # sleeping costs no CPU
    assert ft.marks["track_end"] >= ft.marks["track_start"] >= ft.marks["perceived"]
    assert ft.track_cpu_s >= 0
    step.perceive(None, 0.1)  # without a timing: nothing recorded, no error
    step.track_only(fo)


def test_the_daemon_times_every_frame_it_commands_on_and_logs_it(tmp_path):
    prof = sim_profile(tmp_path)
    prof.source.kind = "webcam"  # a real-time camera; the frames (detections) come from the source below
    prof.daemon.duration_s = 1.0
    src = StallingSource(stall_after=5.0)
    d = Daemon(prof, driver=sim_driver(prof), source=src, install_signals=False)
    res = clock.run(d.run())
    assert res.exit_code == 0, res.reason
    timings = list(d.control.timings)
    assert len(timings) >= 10 and len(timings) == len(d.control.latencies)
    for ft, lat in zip(timings, d.control.latencies):
        assert ft.complete
        st = ft.stages()
        assert all(v >= 0 for v in st.values()), st
        assert math.isclose(sum(st.values()), lat, abs_tol=1e-9)
        assert st["perceive"] == 0.0  # the source gives detections: no perception
        assert ft.read_s >= 0
    assert not d.gc_pauses.installed  # removed at the end of the run
    # the tracker's model refits ran after each frame's estimate was out (off the frame-to-command path)
    assert d.frame_step.defer and d.frame_step.deferred >= d.frame_step.frames - 1
    recs = [json.loads(m.data) for m in LogReader(res.log_files[0]).messages({"/diagnostics/frame_timing"})]
    assert len(recs) == len(timings)
    assert {r["index"] for r in recs} == {t.index for t in timings}
    assert set(recs[0]["stages_ms"]) == set(STAGES)


def test_the_virtual_clock_records_no_timings(tmp_path):
    from daemon_helpers import run_sim

    prof = sim_profile(tmp_path, duration=2.0)
    res, d = run_sim(prof, driver=sim_driver(prof))
    assert res.exit_code == 0 and len(d.control.latencies) > 0
    assert len(d.control.timings) == 0 and d.gc_pauses is None
    assert not d.frame_step.defer and d.frame_step.deferred == 0  # the sim's results stay those of the frame order


def test_the_log_schema_names_every_stage():
    from rpfd.mcaplog.messages import JSON_SCHEMAS, TOPICS

    assert TOPICS["/diagnostics/frame_timing"] == ("rpfd.FrameTiming", "json")
    props = JSON_SCHEMAS["rpfd.FrameTiming"]["properties"]
    assert set(props["stages_ms"]["properties"]) == set(STAGES)
    assert set(props) >= set(_timing(0, {}).to_json())


def test_effective_precision_is_what_the_sessions_run_at():
    from types import SimpleNamespace as NS

    from rpfd.perception.models import effective_precision

    assert effective_precision(NS(session=NS(precision="f32"))) == "f32"  # bf16 asked, no AMX: f32
    assert effective_precision(NS(session=NS(precision="bf16"))) == "bf16"
    assert effective_precision(NS(session=object())) == "f32"  # ONNX Runtime: the model as written
    assert effective_precision(NS(det=NS(precision="bf16"), pose=NS(precision="f32"))) == "bf16/f32"
    assert effective_precision(object()) is None
