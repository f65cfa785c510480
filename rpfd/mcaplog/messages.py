"""Topics of an rpfd log and the messages Foxglove shows for them.

Well-known Foxglove schemas are encoded as protobuf by foxglove-sdk
(``foxglove.messages.X(...).encode()`` with ``X.get_schema()``); rpfd's own
records (raw observations, estimates, commands, status, diagnostics, sim truth)
are JSON with a JSON Schema, which Foxglove also decodes.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from foxglove import messages as fm

from rpfd.types import COCO17, FrameObservations, Odometry, Pose2D, TargetEstimate, Track

# topic -> (schema name, kind) ; kind "proto" = foxglove well-known, "json" = rpfd JSON
TOPICS: dict[str, tuple[str, str]] = {
    "/camera/image": ("foxglove.CompressedImage", "proto"),
    "/camera/calibration": ("foxglove.CameraCalibration", "proto"),
    "/camera/depth": ("foxglove.RawImage", "proto"),
    "/camera/depth/calibration": ("foxglove.CameraCalibration", "proto"),
    "/camera/depth_scale": ("rpfd.DepthScale", "json"),
    "/imu": ("rpfd.Imu", "json"),
    "/perception/annotations": ("foxglove.ImageAnnotations", "proto"),
    "/perception/observations": ("rpfd.FrameObservations", "json"),
    "/tracking/estimate": ("rpfd.Estimate", "json"),
    "/tracking/scene": ("foxglove.SceneUpdate", "proto"),
    "/target/pose": ("foxglove.PoseInFrame", "proto"),
    "/tracking/obstacles": ("rpfd.Obstacles", "json"),
    "/control/cmd_vel": ("rpfd.Command", "json"),
    "/odom": ("foxglove.Odometry", "proto"),
    "/odom/json": ("rpfd.Odometry", "json"),
    "/tf": ("foxglove.FrameTransforms", "proto"),
    "/driver/status": ("rpfd.DriverStatus", "json"),
    "/diagnostics": ("rpfd.Diagnostics", "json"),
    "/diagnostics/frame_timing": ("rpfd.FrameTiming", "json"),
    "/sim/truth": ("rpfd.SimTruth", "json"),
    "/sim/scene": ("foxglove.SceneUpdate", "proto"),
}

# The daemon's stages in /diagnostics (rpfd.daemon.health), listed so that plots can autocomplete them.
STAGES = ("source", "frames", "control")

_NUM = {"type": "number"}
_NUMN = {"type": ["number", "null"]}

JSON_SCHEMAS: dict[str, dict] = {
    "rpfd.FrameObservations": {
        "type": "object", "description": "one frame of detections, rpfd.observations/1 frame form",
        "properties": {
            "t": _NUM,
            "detections": {"type": "array", "items": {"type": "object", "properties": {
                "box": {"type": "array", "items": _NUM}, "score": _NUM,
                "keypoints": {"type": "array", "items": {"type": "array", "items": _NUM}},
                "feature": {"type": "array", "items": _NUM}}}},
            "odom": {"type": "object", "properties": {"x": _NUM, "y": _NUM, "yaw": _NUM}},
            "target": {"type": "integer"},
            "image_size": {"type": "array", "items": {"type": "integer"}},
        },
    },
    "rpfd.Estimate": {
        "type": "object", "description": "target in base_link at the frame time, tracks in odom",
        "properties": {"t": _NUM, "target": {"type": ["object", "null"]}, "state": {"type": "string"},
                       "confidence": _NUMN, "tracks": {"type": "array", "items": {"type": "object"}}},
    },
    "rpfd.Command": {
        "type": "object", "description": "velocity command sent to the driver (base_link) and why",
        "properties": {"t": _NUM, "vx": _NUM, "vy": _NUM, "wz": _NUM, "reason": {"type": "string"},
                       "latency_ms": _NUMN, "mode": {"type": "string"}, "yield_to": {"type": ["integer", "null"]},
                       "obstacle_m": {**_NUMN, "description": "depth stop: distance along the path to the "
                                                               "obstacle the speed was limited for"}},
    },
    "rpfd.Obstacles": {
        "type": "object", "description": "the depth stop's input of a frame with a depth scan: the scan's clusters "
                                         "that no track owns, base_link at t, nearest first",
        "properties": {"t": _NUM, "obstacles": {"type": "array", "items": {"type": "object", "properties": {
            "x": _NUMN, "y": _NUMN, "cx": _NUMN, "cy": _NUMN, "width": _NUMN, "points": {"type": "integer"},
            "kind": {"type": "string", "enum": ["legs", "surface"]}, "vx": _NUMN, "vy": _NUMN}, "additionalProperties": False}}},
        "additionalProperties": False,
    },
    "rpfd.FrameTiming": {
        "type": "object", "description": "where one frame's latency went (rpfd.daemon.timing), ms; "
                                         "the stages add up to total_ms, the frame-to-command latency",
        "properties": {"index": {"type": "integer"}, "total_ms": _NUMN,
                       "stages_ms": {"type": "object", "properties": {k: _NUMN for k in (
                           "queue", "infer_handoff", "perceive", "infer_return", "track_handoff", "track",
                           "track_return", "command_wait")}},
                       "parts_ms": {"type": "object", "properties": {k: _NUMN for k in (
                           "detect", "infer", "appearance", "scan")}},
                       "read_ms": _NUMN, "perceive_cpu_ms": _NUMN, "track_cpu_ms": _NUMN, "gc_ms": _NUMN,
                       "gc_count": {"type": "integer"}},
    },
    "rpfd.Odometry": {"type": "object", "properties": {k: _NUM for k in ("t", "x", "y", "yaw", "vx", "vy", "wz")}},
    "rpfd.DepthScale": {"type": "object", "properties": {"t": _NUM, "metres_per_unit": _NUMN}},
    "rpfd.Imu": {"type": "object", "properties": {"t": _NUM, "kind": {"type": "string"}, "x": _NUM, "y": _NUM,
                                                  "z": _NUM}},
    "rpfd.DriverStatus": {
        "type": "object", "description": "drivers.DriverStatus: may the wheels be driven, and each wheel's state",
        "properties": {
            "t": _NUM, "ok": {"type": "boolean", "description": "connected, configured, no e-stop, no error"},
            "connected": {"type": "boolean"}, "configured": {"type": "boolean"},
            "estop": {"type": "boolean", "description": "hardware e-stop engaged"},
            "errors": {"type": "array", "items": {"type": "string"}},
            "counters": {"type": "object", "additionalProperties": {"type": "integer"},
                         "description": "frames sent/received, bad frames, reconfigurations..."},
            "wheels": {"type": "array", "items": {"type": "object", "properties": {
                "name": {"type": "string"}, "can_id": {"type": ["integer", "null"]},
                "speed_rads": _NUM, "position_rad": _NUM, "current_a": _NUMN, "temperature_c": _NUMN,
                "bus_voltage_v": _NUMN, "duty": _NUMN, "faults": {"type": "integer"},
                "fault_names": {"type": "array", "items": {"type": "string"}}, "configured": {"type": "boolean"},
                "mode": {"type": ["integer", "null"]}, "age_s": _NUMN}, "additionalProperties": False}},
        },
        "additionalProperties": False,
    },
    "rpfd.Diagnostics": {
        "type": "object", "description": "the daemon's health at 1 Hz: per-stage rate, age and duration, drops, "
                                         "safety stops, logging, the source",
        "properties": {
            "t": _NUM,
            "stages": {"type": "object", "properties": {k: {"$ref": "#/$defs/stage"} for k in STAGES},
                       "additionalProperties": {"$ref": "#/$defs/stage"}},
            "frames_dropped": {"type": "integer"},
            "target": {"type": ["object", "null"], "properties": {
                "track_id": {"type": "integer"}, "x": _NUM, "y": _NUM, "state": {"type": "string"}}},
            "safety": {"type": "object", "additionalProperties": {"type": "integer"},
                       "description": "stop ticks by reason"},
            "events": {"type": "array", "items": {"type": "string"}, "description": "the latest events"},
            "logging": {"type": "object", "properties": {
                "level": {"type": "string"}, "messages": {"type": "integer"}, "dropped_queue": {"type": "integer"},
                "dropped_disk": {"type": "integer"}, "files": {"type": "integer"},
                "error": {"type": ["string", "null"]}}},
            "live": {"type": "object", "properties": {
                "url": {"type": "string"}, "published": {"type": "integer"}}},
            "source": {"type": "object", "description": "the source's own status (RealSense reconnects...)"},
        },
        "$defs": {"stage": {"type": "object", "properties": {
            "count": {"type": "integer"}, "rate_hz": _NUM, "age_s": _NUMN, "median_ms": _NUMN, "p95_ms": _NUMN},
            "additionalProperties": False}},
        "additionalProperties": False,
    },
    "rpfd.SimTruth": {"type": "object", "description": "simulated ground truth: robot and people in odom"},
}


def ts(t_ns: int) -> fm.Timestamp:
    return fm.Timestamp(sec=int(t_ns // 1_000_000_000), nsec=int(t_ns % 1_000_000_000))


def _quat_yaw(yaw: float) -> fm.Quaternion:
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


_QUAT_CACHE: dict[bytes, tuple[float, float, float, float]] = {}


def _quat_matrix(r: np.ndarray) -> fm.Quaternion:
    # The camera's mounting rotation is logged with every odometry tick (/tf): convert it once.
    key = np.ascontiguousarray(r, dtype=float).tobytes()
    q = _QUAT_CACHE.get(key)
    if q is None:
        from scipy.spatial.transform import Rotation

        x, y, z, w = Rotation.from_matrix(r).as_quat()
        q = (float(x), float(y), float(z), float(w))
        if len(_QUAT_CACHE) < 64:
            _QUAT_CACHE[key] = q
    return fm.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])


def compressed_image(t_ns: int, jpeg: bytes) -> fm.CompressedImage:
    return fm.CompressedImage(timestamp=ts(t_ns), frame_id="camera_optical", data=jpeg, format="jpeg")


def raw_depth(t_ns: int, depth: np.ndarray) -> fm.RawImage:
    d = np.ascontiguousarray(depth, dtype=np.uint16)
    return fm.RawImage(timestamp=ts(t_ns), frame_id="camera_depth_optical", width=int(d.shape[1]),
                       height=int(d.shape[0]), encoding="16UC1", step=int(d.shape[1] * 2), data=d.tobytes())


# A camera's distortion model (RealSense's rs2_distortion names, or the log's own) -> the
# CameraCalibration model with the same equations (Foxglove's and ROS's names); the coefficients are
# the camera's, in its order (k1 k2 p1 p2 k3 for the Brown-Conrady family, k1..k4 for Kannala-Brandt).
# The RealSense's modified/inverse Brown-Conrady and f-theta models have no CameraCalibration
# equivalent: they keep their own name (Foxglove then draws the image undistorted).
_DISTORTION_MODELS = {"none": "plumb_bob", "brown_conrady": "plumb_bob", "kannala_brandt4": "kannala_brandt"}


def distortion(model: str | None, coeffs) -> tuple[str, list[float]]:
    """(CameraCalibration distortion_model, D) of a camera's own model and coefficients."""
    if model is None:
        return "plumb_bob", [0.0] * 5
    name = _DISTORTION_MODELS.get(model, model)
    d = [float(c) for c in (coeffs or [])]
    if model == "none":
        d = [0.0] * 5
    elif name == "kannala_brandt":
        d = (d + [0.0] * 4)[:4]
    return name, d


def calibration(t_ns: int, camera, frame_id: str = "camera_optical", model: str | None = None,
                coeffs=None) -> fm.CameraCalibration:
    """foxglove.CameraCalibration of a camera (anything with width, height, fx, fy, cx, cy) and its
    distortion (:func:`distortion`; none given = zero-distortion plumb_bob)."""
    k = [camera.fx, 0.0, camera.cx, 0.0, camera.fy, camera.cy, 0.0, 0.0, 1.0]
    p = [camera.fx, 0.0, camera.cx, 0.0, 0.0, camera.fy, camera.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    name, d = distortion(model, coeffs)
    return fm.CameraCalibration(timestamp=ts(t_ns), frame_id=frame_id, width=int(camera.width),
                                height=int(camera.height), distortion_model=name, D=d, K=k,
                                R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], P=p)


def calibration_fields(c) -> tuple[dict[str, float], dict[str, Any]]:
    """(intrinsics, colour distortion) read back from a logged foxglove.CameraCalibration."""
    intr = {"width": int(c.width), "height": int(c.height), "fx": float(c.K[0]), "fy": float(c.K[4]),
            "cx": float(c.K[2]), "cy": float(c.K[5])}
    return intr, {"model": str(c.distortion_model) or None, "coeffs": [float(v) for v in c.D]}


# Skeleton edges (COCO-17) drawn on the image.
_EDGES = [(5, 6), (5, 7), (7, 9), (6, 8), (8, 10), (5, 11), (6, 12), (11, 12), (11, 13), (13, 15), (12, 14), (14, 16),
          (0, 5), (0, 6)]
_GREEN = fm.Color(r=0.1, g=0.9, b=0.2, a=1.0)
_RED = fm.Color(r=1.0, g=0.2, b=0.1, a=1.0)
_GREY = fm.Color(r=0.7, g=0.7, b=0.7, a=1.0)
_BLUE = fm.Color(r=0.2, g=0.5, b=1.0, a=0.8)


def image_annotations(t_ns: int, fo: FrameObservations, target_box: np.ndarray | None = None,
                      kp_conf: float = 0.3) -> fm.ImageAnnotations:
    """Boxes (the target's in red), skeleton lines and scores over the image."""
    points, texts = [], []
    for d in fo.detections:
        x1, y1, x2, y2 = (float(v) for v in d.box)
        is_target = target_box is not None and np.allclose(np.asarray(target_box, float), d.box, atol=0.5)
        color = _RED if is_target else _GREEN
        points.append(fm.PointsAnnotation(
            timestamp=ts(t_ns), type=fm.PointsAnnotationType.LineLoop, outline_color=color, thickness=2.0,
            points=[fm.Point2(x=x1, y=y1), fm.Point2(x=x2, y=y1), fm.Point2(x=x2, y=y2), fm.Point2(x=x1, y=y2)]))
        kp = np.asarray(d.keypoints, float)
        seg = []
        for a, b in _EDGES:
            if kp[a, 2] >= kp_conf and kp[b, 2] >= kp_conf:
                seg += [fm.Point2(x=float(kp[a, 0]), y=float(kp[a, 1])), fm.Point2(x=float(kp[b, 0]), y=float(kp[b, 1]))]
        if seg:
            points.append(fm.PointsAnnotation(timestamp=ts(t_ns), type=fm.PointsAnnotationType.LineList,
                                              outline_color=_BLUE, thickness=1.5, points=seg))
        texts.append(fm.TextAnnotation(timestamp=ts(t_ns), position=fm.Point2(x=x1, y=max(0.0, y1 - 4)),
                                       text=f"{d.score:.2f}", font_size=14.0, text_color=color,
                                       background_color=fm.Color(r=0, g=0, b=0, a=0.5)))
    return fm.ImageAnnotations(timestamp=ts(t_ns), points=points, texts=texts)


def track_scene(t_ns: int, tracks: list[Track], target_id: int | None) -> fm.SceneUpdate:
    """Tracks as cylinders in odom, the target in red, with id labels."""
    ents = []
    for tr in tracks:
        rgb = (1.0, 0.2, 0.1) if tr.track_id == target_id else ((0.1, 0.9, 0.2) if tr.confirmed else (0.7, 0.7, 0.7))
        col = fm.Color(r=rgb[0], g=rgb[1], b=rgb[2], a=1.0)
        pose = fm.Pose(position=fm.Vector3(x=float(tr.x), y=float(tr.y), z=0.85), orientation=_quat_yaw(0.0))
        ents.append(fm.SceneEntity(
            timestamp=ts(t_ns), frame_id="odom", id=f"track/{tr.track_id}", lifetime=fm.Duration(sec=0, nsec=500_000_000),
            cylinders=[fm.CylinderPrimitive(pose=pose, size=fm.Vector3(x=0.5, y=0.5, z=1.7), bottom_scale=1.0,
                                            top_scale=1.0, color=fm.Color(r=rgb[0], g=rgb[1], b=rgb[2], a=0.5))],
            texts=[fm.TextPrimitive(pose=fm.Pose(position=fm.Vector3(x=float(tr.x), y=float(tr.y), z=1.9),
                                                 orientation=_quat_yaw(0.0)),
                                    billboard=True, font_size=14.0, scale_invariant=True, color=col,
                                    text=f"{tr.track_id}{' target' if tr.track_id == target_id else ''}")]))
    return fm.SceneUpdate(entities=ents)


def people_scene(t_ns: int, people: list[tuple[str, float, float, float, bool]]) -> fm.SceneUpdate:
    """Simulated people (name, x, y, stature, is_target) in odom."""
    ents = []
    for name, x, y, h, tgt in people:
        c = fm.Color(r=1.0, g=0.6, b=0.0, a=0.8) if tgt else fm.Color(r=0.5, g=0.5, b=0.9, a=0.8)
        ents.append(fm.SceneEntity(timestamp=ts(t_ns), frame_id="odom", id=f"person/{name}",
                                   cubes=[], spheres=[], cylinders=[fm.CylinderPrimitive(
                                       pose=fm.Pose(position=fm.Vector3(x=x, y=y, z=h / 2), orientation=_quat_yaw(0)),
                                       size=fm.Vector3(x=0.3, y=0.3, z=h), bottom_scale=1.0, top_scale=1.0, color=c)]))
    return fm.SceneUpdate(entities=ents)


def target_pose(t_ns: int, te: TargetEstimate) -> fm.PoseInFrame:
    return fm.PoseInFrame(timestamp=ts(t_ns), frame_id="base_link", pose=fm.Pose(
        position=fm.Vector3(x=float(te.x), y=float(te.y), z=0.0),
        orientation=_quat_yaw(math.atan2(te.vy or 0.0, te.vx or 0.0) if (te.vx or te.vy) else 0.0)))


def odometry(t_ns: int, od: Odometry) -> fm.Odometry:
    return fm.Odometry(timestamp=ts(t_ns), frame_id="odom", body_frame_id="base_link",
                       pose=fm.Pose(position=fm.Vector3(x=od.pose.x, y=od.pose.y, z=0.0), orientation=_quat_yaw(od.pose.yaw)),
                       linear_velocity=fm.Vector3(x=od.twist.vx, y=od.twist.vy, z=0.0),
                       angular_velocity=fm.Vector3(x=0.0, y=0.0, z=od.twist.wz))


def transforms(t_ns: int, pose: Pose2D, camera=None, depth: dict | None = None) -> fm.FrameTransforms:
    """odom -> base_link (odometry) and, with a camera, base_link -> camera_optical; with the depth
    stream's extrinsics (``depth["rotation"]`` 3x3 row-major, ``depth["translation"]`` m: a depth point
    in the colour frame is R p + t), camera_optical -> camera_depth_optical."""
    tfs = [fm.FrameTransform(timestamp=ts(t_ns), parent_frame_id="odom", child_frame_id="base_link",
                             translation=fm.Vector3(x=pose.x, y=pose.y, z=0.0), rotation=_quat_yaw(pose.yaw))]
    if camera is not None:
        p = camera.t_base
        tfs.append(fm.FrameTransform(timestamp=ts(t_ns), parent_frame_id="base_link", child_frame_id="camera_optical",
                                     translation=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                                     rotation=_quat_matrix(camera.R_base_opt)))
        if depth is not None and depth.get("rotation") is not None:
            tr = depth["translation"]
            tfs.append(fm.FrameTransform(timestamp=ts(t_ns), parent_frame_id="camera_optical",
                                         child_frame_id="camera_depth_optical",
                                         translation=fm.Vector3(x=float(tr[0]), y=float(tr[1]), z=float(tr[2])),
                                         rotation=_quat_matrix(np.asarray(depth["rotation"], float))))
    return fm.FrameTransforms(transforms=tfs)


def channel_schema(topic: str) -> tuple[str, str, bytes, str]:
    """(schema name, schema encoding, schema data, message encoding) of a topic, for the MCAP file and
    the live view alike: Foxglove's protobuf schema, or rpfd's JSON Schema (unknown topics: any object)."""
    schema_name, kind = TOPICS.get(topic, ("rpfd.Json", "json"))
    if kind == "proto":
        name, enc, data = proto_schema(schema_name)
        return name, enc, data, "protobuf"
    return schema_name, "jsonschema", json.dumps(JSON_SCHEMAS.get(schema_name, {"type": "object"})).encode(), "json"


def proto_schema(name: str) -> tuple[str, str, bytes]:
    """(name, encoding, FileDescriptorSet bytes) of a foxglove well-known schema."""
    cls = getattr(fm, name.split(".", 1)[1])
    s = cls.get_schema()
    return s.name, s.encoding, bytes(s.data)


def keypoint_names() -> list[str]:
    return list(COCO17)


def to_jsonable(v: Any) -> Any:
    """numpy scalars/arrays and dataclass-ish values -> JSON types (for status/diagnostics dicts)."""
    if isinstance(v, dict):
        return {str(k): to_jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [to_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return to_jsonable(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (str, int, bool)) or v is None:
        return v
    if hasattr(v, "__dataclass_fields__"):
        return {k: to_jsonable(getattr(v, k)) for k in v.__dataclass_fields__}
    if hasattr(v, "model_dump"):
        return to_jsonable(v.model_dump(mode="json"))
    return str(v)
