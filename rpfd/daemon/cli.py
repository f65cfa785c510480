"""``rpfd run [--profile configs/NAME.yaml]``: the daemon (default: the simulated world, configs/sim.yaml)."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

import yaml
from pydantic import ValidationError

from rpfd.config import format_validation_error
from rpfd.errors import ProfileError
from rpfd.profile import load_profile, parse_profile

_REPO_CONFIGS = Path(__file__).resolve().parents[2] / "configs"
DEFAULT_PROFILE = _REPO_CONFIGS / "sim.yaml"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", "-p", help="robot profile YAML (default: configs/sim.yaml, the simulated world)")
    p.add_argument("--duration", type=float, help="stop after this many seconds (sim: simulated seconds)")
    p.add_argument("--realtime", dest="realtime", action="store_true", default=None,
                   help="sim: run at wall-clock speed")
    p.add_argument("--fast", dest="realtime", action="store_false",
                   help="sim: run as fast as possible on the simulated clock")
    p.add_argument("--seed", type=int, help="sim: random seed")
    p.add_argument("--log-dir", help="write MCAP logs here (overrides logging.directory)")
    p.add_argument("--no-log", action="store_true", help="do not write an MCAP log")
    p.add_argument("--live", nargs="?", const="", metavar="[ADDRESS:]PORT",
                   help="serve the live view to Foxglove (logging.live; default 127.0.0.1:8765, or the "
                        "profile's address and port)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("-v", "--verbose", action="store_true", help="log stage events to stderr")


def resolve_profile(path: str | None):
    """(profile, its YAML text, its name for messages). No path: configs/sim.yaml if present, else the
    built-in defaults (which are the simulated world too)."""
    if path is None:
        if DEFAULT_PROFILE.is_file():
            path = str(DEFAULT_PROFILE)
        else:
            prof = parse_profile({"name": "sim"}, "<embedded sim defaults>")
            return prof, yaml.safe_dump(prof.model_dump(mode="json"), sort_keys=False), "<embedded>"
    prof = load_profile(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:  # pragma: no cover - load_profile read it just before
        raise ProfileError(f"{path}: {e}") from None
    return prof, text, path


def apply_overrides(prof, args: argparse.Namespace) -> None:
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise ProfileError(f"--duration must be a finite number of seconds > 0 (got {args.duration})")
    try:
        if args.duration is not None:
            if prof.source.simulated:
                prof.sim.duration_s = args.duration
            else:
                prof.daemon.duration_s = args.duration
        if args.realtime is not None:
            prof.sim.realtime = args.realtime
        if args.seed is not None:
            prof.sim.seed = args.seed
        if args.log_dir:
            prof.logging.directory = args.log_dir
        if args.no_log:
            prof.logging.enabled = False
        if getattr(args, "live", None) is not None:
            live = prof.logging.live
            live.enabled = True
            addr, _, port = args.live.rpartition(":")
            if port:
                try:
                    live.port = int(port)
                except ValueError:
                    raise ProfileError(f"command line: --live {args.live!r}: expected [ADDRESS:]PORT") from None
            if addr:
                live.address = addr.strip("[]")
    except ProfileError:
        raise
    except ValidationError as e:  # pydantic validation on assignment
        raise ProfileError(format_validation_error(e, "command line")) from None


def _num(v, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def format_summary(s: dict) -> str:
    lines = [f"rpfd run: {s['reason']} after {s['clock_s']:.1f} s ({s['wall_s']:.1f} s wall), exit {s['exit_code']}",
             f"  frames {s['frames']} (dropped {s['frames_dropped']}), control ticks {s['control_ticks']} "
             f"(stopped {s['stop_ticks']})"]
    if s.get("depth_missing"):
        lines.append(f"  frames without their depth image while the scan was wanted: {s['depth_missing']} "
                     "(the depth stop held the last scan's obstacles up to tracker.obstacles.hold_s)")
    if "latency_p50_ms" in s and s.get("clock") == "wall":  # on the simulated clock processing takes no time
        lines.append(f"  frame-to-command latency p50 {s['latency_p50_ms']:.1f} ms, p99 {s['latency_p99_ms']:.1f} ms")
    sim = s.get("sim")
    if sim:
        lines += [
            f"  following distance error: mean {_num(sim['mean_distance_error_m'], '.3f')} m, "
            f"worst {_num(sim['worst_distance_error_m'], '.3f')} m",
            f"  target lost {sim['target_lost_s']:.1f} s, on the wrong person {sim['wrong_person_s']:.1f} s, "
            f"identity switches {sim['identity_switches']}",
            f"  minimum distance to anybody {_num(sim['min_distance_m'], '.2f')} m "
            f"({_num(sim['min_distance_driving_m'], '.2f')} m while driving toward them), "
            f"target location error {_num(sim['mean_location_error_m'], '.3f')} m",
        ]
        if "min_distance_target_m" in sim:
            lines.append(f"  minimum distance to the target {_num(sim['min_distance_target_m'], '.2f')} m "
                         f"({_num(sim['min_distance_target_driving_m'], '.2f')} m driving), to anybody else "
                         f"{_num(sim['min_distance_others_m'], '.2f')} m "
                         f"({_num(sim['min_distance_others_driving_m'], '.2f')} m driving)")
    for f in s.get("log_files", []):
        lines.append(f"  log: {f}")
    if s.get("live_url"):
        lines.append(f"  live view: {s['live_url']}")
    if s.get("log_level") not in (None, "full", "disabled") or s.get("log_failures"):
        lines.append(f"  logging degraded: {s['log_level']} ({s.get('log_dropped', 0)} messages dropped"
                     + (f"; failed {s['log_failures']} time(s), last: {s.get('log_error')}" if s.get("log_failures")
                        else "") + ")")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from rpfd.daemon import clock
    from rpfd.daemon.pipeline import Daemon

    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, stream=sys.stderr,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    prof, text, _ = resolve_profile(args.profile)
    apply_overrides(prof, args)
    virtual = prof.source.simulated and not prof.sim.realtime
    from drivers.base import DriverError
    from rpfd.daemon.pipeline import EXIT_DRIVER, EXIT_SOURCE
    from rpfd.sources.base import SourceError

    daemon = Daemon(prof, profile_text=text, virtual_clock=virtual)
    try:
        result = clock.run(daemon.run(), virtual=virtual)
    except DriverError as e:  # the wheels could not be brought up: systemd retries (Restart=on-failure)
        print(f"rpfd run: error: {e}", file=sys.stderr)
        return EXIT_DRIVER
    except SourceError as e:
        print(f"rpfd run: error: {e}", file=sys.stderr)
        return EXIT_SOURCE
    if args.json:  # strict JSON: an undefined figure is null, never NaN
        from rpfd.mcaplog.messages import to_jsonable

        print(json.dumps(to_jsonable(result.summary), indent=2, allow_nan=False))
    else:
        print(format_summary(result.summary))
    return result.exit_code
