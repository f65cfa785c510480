"""JSON forms of the pipeline messages, lossless for replay (floats keep Python's repr).

``FrameObservations`` are logged in the ``rpfd.observations/1`` per-frame form of the
observation file, unrounded and with ``image_size``
(:func:`rpfd.io.observations.frame_to_json` with ``exact=True``; read back by
:func:`rpfd.io.observations.frame_from_json`, the file's own parser), so a log's
detections can be re-tracked exactly (``rpfd replay --from detections``). Estimates use
the estimate file form: ``{"t", "target": {...} | null, "tracks": [...]}``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rpfd.types import Obstacle, Odometry, TargetEstimate, Track, Twist


def _f(v: Any) -> float | None:
    """A JSON-safe float (NaN/inf have no JSON form: null)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _arr(a: np.ndarray | None) -> list | None:
    if a is None:
        return None
    return np.where(np.isfinite(a), a, 0.0).astype(float).tolist()


def track_to_json(tr: Track) -> dict:
    return {"track_id": int(tr.track_id), "x": _f(tr.x), "y": _f(tr.y), "vx": _f(tr.vx), "vy": _f(tr.vy),
            "cov": _arr(np.asarray(tr.cov, float)) if tr.cov is not None else None,
            "confirmed": bool(tr.confirmed), "hits": int(tr.hits), "misses": int(tr.misses),
            "box": _arr(np.asarray(tr.box, float)) if tr.box is not None else None,
            "detection_index": tr.detection_index}


def target_to_json(te: TargetEstimate) -> dict | None:
    if not te.found:
        return None
    return {"track_id": int(te.track_id), "x": _f(te.x), "y": _f(te.y), "vx": _f(te.vx), "vy": _f(te.vy),
            "cov": _arr(np.asarray(te.cov, float)) if te.cov is not None else None,
            "box": _arr(np.asarray(te.box, float)) if te.box is not None else None,
            "state": te.state, "confidence": _f(te.confidence)}


def estimate_to_json(t: float, target: TargetEstimate, tracks: list[Track]) -> dict:
    """The estimate-file line: target in base_link at the frame, tracks in odom."""
    return {"t": float(t), "target": target_to_json(target), "state": target.state,
            "confidence": _f(target.confidence), "tracks": [track_to_json(tr) for tr in tracks]}


def obstacles_to_json(t: float, obstacles: list[Obstacle]) -> dict:
    """``/tracking/obstacles``: the depth stop's input of one frame (base_link at ``t``, nearest first)."""
    return {"t": float(t), "obstacles": [
        {"x": _f(o.x), "y": _f(o.y), "cx": _f(o.cx), "cy": _f(o.cy), "width": _f(o.width), "points": int(o.points),
         "kind": o.kind, "vx": _f(o.vx), "vy": _f(o.vy)} for o in obstacles]}


def twist_to_json(t: float, tw: Twist, **extra: Any) -> dict:
    return {"t": float(t), "vx": float(tw.vx), "vy": float(tw.vy), "wz": float(tw.wz), **extra}


def odometry_to_json(od: Odometry) -> dict:
    return {"t": float(od.t), "x": float(od.pose.x), "y": float(od.pose.y), "yaw": float(od.pose.yaw),
            "vx": float(od.twist.vx), "vy": float(od.twist.vy), "wz": float(od.twist.wz)}
