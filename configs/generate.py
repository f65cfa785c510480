"""Regenerate configs/*.yaml from the live profile schema: every key listed and documented.

    python3 configs/generate.py

Keys a profile sets are live; the others are commented out with their current default.
Run it after a stage adds or renames a key (tests/test_daemon_profiles.py checks every key is listed).
"""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
os.chdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from rpfd.daemon.template import profile_yaml
HDR_COMMON = """
Every key of the profile is listed: keys set here are live, the others are commented out
with their default (uncomment to change). Each key's meaning follows it; `rpfd profile --doc`
prints the same. Validate with `rpfd profile configs/{name}.yaml`.
"""


def dingo(model: str, camera_x: float, **extra) -> dict:
    """A Dingo robot profile: RealSense D435 at 1280x720, the Pumas over SocketCAN, logs in /var/lib/rpfd."""
    return {
        "name": model,
        "camera": {"width": 1280, "height": 720, "fx": 910.0, "fy": 910.0, "cx": 640.0, "cy": 360.0,
                   "position": [camera_x, 0.0, 0.19], "pitch_deg": -17.5},
        # depth: the close-range path (perception.legs) locates the target from its legs when it is close,
        # and the scan made while the robot moves is the controller's depth stop (controller.depth_stop)
        "source": {"kind": "realsense", "realsense": {"width": 1280, "height": 720, "fps": 30,
                                                       "use_device_intrinsics": True, "depth": True}},
        # 16:9 frames: the detector's input only as large as the frame needs (0.69x the inference at 1280x720)
        "perception": {"legs": {"enabled": True, "scan_while_moving": True}, "movenet": {"square_input": False}},
        "driver": {"name": "dingo", "model": model, "can": {"interface": "socketcan", "channel": "vcan0"}},
        **extra,
        # depth_every 0: raw depth (25-55 MB/s) is not logged; the leg-height scans are, with the detections
        "logging": {"directory": "/var/lib/rpfd/logs", "prefix": model, "image_every": 2, "depth_every": 0,
                    "rotate_mb": 1024.0, "min_free_mb": 2000.0, "keep_files": 20, "jpeg_quality": 70},
        "daemon": {"control_hz": 30.0, "on_driver_error": "exit", "watchdog": True},
    }


profiles = {
 "sim": ({
    "name": "sim",
    "source": {"kind": "sim"},
    "driver": {"name": "mock", "model": "dingo-d"},
    "logging": {"enabled": True, "directory": "logs", "prefix": "sim"},
    "daemon": {"control_hz": 30.0},
    "sim": {"duration_s": 60.0, "realtime": False, "seed": 0, "camera_fps": 30.0},
 }, """rpfd profile: the simulated world (the embedded default of `rpfd run`).

A Dingo-D with the paper's low camera (0.19 m, looking up 17.5 deg) follows the target
(sim.people[0]) for sim.duration_s while two other people cross its path; the robot is the
mock driver, the camera the harness's simulated pose detector (perception is bypassed).
Runs on a simulated clock, faster than real time (`rpfd run --realtime` for wall-clock speed),
writes an MCAP log to logs/ and prints the summary (distance error, lost time, identity
switches, minimum distance)."""),
 "sim-pixels": ({
    "name": "sim-pixels",
    "camera": {"width": 640, "height": 480, "fx": 615.0, "fy": 615.0, "cx": 320.0, "cy": 240.0,
               "position": [0.0, 0.0, 0.19], "pitch_deg": -17.5},
    "source": {"kind": "pixels"},
    "driver": {"name": "mock", "model": "dingo-d"},
    "logging": {"enabled": True, "directory": "logs", "prefix": "sim-pixels"},
    "daemon": {"control_hz": 30.0},
    "perception": {"legs": {"enabled": True, "scan_while_moving": True}},
    "sim": {"duration_s": 40.0, "realtime": False, "seed": 0, "camera_fps": 15.0,
            "pixels": {"scene": "follow-away"}},
 }, """rpfd profile: the simulated world seen through real pixels (`rpfd run --profile configs/sim-pixels.yaml`).

The Dingo-D's RealSense colour stream at 640x480 (f 615, 0.19 m high, looking up 17.5 deg) sees
photographed people rendered as billboards from the robot's pose (sim.pixels.scene, docs/pixels.md):
the real detector (MoveNet), tracker, identifier and controller run in the loop; the robot is the
mock driver. The default scene is the following case: the target walks away. Runs on a simulated
clock (inference costs no simulated time), writes an MCAP log (frames, depth, everything) and prints
the sim's summary (distance error, lost time, identity switches, minimum distance)."""),
 "dingo-d": (dingo("dingo-d", camera_x=0.2), """rpfd profile: Clearpath Dingo-D (differential) with an Intel RealSense D435 colour camera.

Used by the systemd service (systemd/rpfd.service runs `rpfd run --profile /etc/rpfd/profile.yaml`,
a copy of this file). The camera intrinsics below are overwritten by the device's own
(source.realsense.use_device_intrinsics); its pose must be measured on your robot. The Pumas
are reached over SocketCAN vcan0 (the MCU's SLCAN tunnel, docs/motion.md)."""),
 "dingo-o": (dingo("dingo-o", camera_x=0.25, safety={"holonomic_lateral": True}), """rpfd profile: Clearpath Dingo-O (mecanum, holonomic: it strafes) with an Intel RealSense D435.

As configs/dingo-d.yaml, with the four-motor mecanum base (driver.model dingo-o) and lateral
motion allowed (safety.holonomic_lateral)."""),
}
for name, (vals, hdr) in profiles.items():
    text = profile_yaml(vals, hdr + "\n" + HDR_COMMON.format(name=name))
    open(f"configs/{name}.yaml", "w").write(text)

# sim.yaml: the people written out as an editable block.
import re
text = open("configs/sim.yaml").read()
block = """  people:  # the people; people[0] is the target. Waypoints in odom (= the world), m; the robot starts at the origin facing +x
    - role: target          # the person to follow (named to the tracker on the first frame it is seen)
      waypoints: [[2.0, 0.0], [6.0, 0.0], [8.0, 3.0], [6.0, 6.0], [2.0, 6.5], [0.0, 3.0], [2.0, 0.5], [6.0, 0.0]]
      dwell: [2.0, 1.0, 0.0, 1.5, 0.0, 0.0, 1.0, 2.0]   # seconds standing at each waypoint
      speed: 0.8            # cruise speed, m/s
      stature: 1.70         # m
      width: 0.52           # body width with the arms, m
      jitter: 0.0           # per-seed waypoint jitter std, m
    - role: other           # a passer-by crossing the target's path ahead of the robot
      waypoints: [[7.5, -3.0], [7.5, 4.0], [8.5, 6.5], [4.0, 8.0], [3.5, 2.0], [6.0, -2.0]]
      start_time: 4.0       # stands at the first waypoint until then, s
      speed: 1.0
      stature: 1.82
      width: 0.55
      jitter: 0.0
    - role: other           # someone walking across the room later
      waypoints: [[9.5, 8.0], [3.0, 4.0], [-1.5, 1.0]]
      start_time: 20.0
      speed: 0.9
      stature: 1.62
      width: 0.48
      jitter: 0.0
    # more PersonSpec keys: present [t_enter, t_exit], turn_rate, lookalike_cosine (role lookalike),
    # initial_heading_deg, final_heading_deg (rpfd/sim/scenario.py)"""
text = re.sub(r"^  # people: .*$", lambda m: block, text, count=1, flags=re.M)
open("configs/sim.yaml", "w").write(text)
