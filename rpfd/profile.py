"""The robot profile: one YAML file describing the camera, every stage's parameters and the driver.

``load_profile(path)`` validates the whole file; an unknown key, a wrong type or
an out-of-range value raises :class:`rpfd.errors.ProfileError` naming the file
and the key path (``configs/x.yaml: tracker.ukf.r_px2: ...``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, ValidationError, field_validator

from rpfd.config import Section, format_validation_error
from rpfd.errors import ProfileError
from rpfd.geometry import CameraModel


class CameraConfig(Section):
    """Pinhole intrinsics and the camera body's pose in base_link (REP-103)."""

    width: int = Field(640, gt=0, description="image width, px")
    height: int = Field(480, gt=0, description="image height, px")
    fx: float = Field(380.0, gt=0, description="focal length x, px")
    fy: float = Field(380.0, gt=0, description="focal length y, px")
    cx: float = Field(320.0, description="principal point x, px")
    cy: float = Field(240.0, description="principal point y, px")
    position: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.19), description="camera optical centre in base_link, m (x forward, y left, z up)")
    roll_deg: float = Field(0.0, ge=-180, le=180, description="roll of the camera body, deg")
    pitch_deg: float = Field(-17.5, ge=-89, le=89, description="pitch, deg; > 0 looks down (Dingo: about -17.5, up)")
    yaw_deg: float = Field(0.0, ge=-180, le=180, description="yaw, deg")

    @field_validator("position")
    @classmethod
    def _height_positive(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if v[2] <= 0.0:
            raise ValueError("camera height position[2] must be > 0 m (the ground is z = 0)")
        return v

    def model(self) -> CameraModel:
        return CameraModel.from_dict(self.model_dump())


def _sections() -> dict[str, type[Section]]:
    # Imported here so that loading a profile does not pull heavy stage code at import time.
    from drivers.config import DriverConfig
    from rpfd.control.config import ControllerConfig, SafetyConfig
    from rpfd.daemon.config import DaemonConfig, LoggingConfig, SimConfig, SourceConfig
    from rpfd.ident.config import IdentificationConfig
    from rpfd.perception.config import PerceptionConfig
    from rpfd.tracking.config import TrackerConfig

    return {
        "camera": CameraConfig,
        "tracker": TrackerConfig,
        "perception": PerceptionConfig,
        "identification": IdentificationConfig,
        "controller": ControllerConfig,
        "safety": SafetyConfig,
        "driver": DriverConfig,
        "source": SourceConfig,
        "logging": LoggingConfig,
        "daemon": DaemonConfig,
        "sim": SimConfig,
    }


def _build_profile_class():
    from pydantic import create_model

    fields: dict[str, Any] = {
        "name": (str, Field("unnamed", description="profile name, logged with every run")),
    }
    for key, cls in _sections().items():
        fields[key] = (cls, Field(default_factory=cls, description=(cls.__doc__ or "").strip().splitlines()[0]))
    return create_model("Profile", __base__=Section, **fields)


_PROFILE_CLS = None


def profile_class():
    global _PROFILE_CLS
    if _PROFILE_CLS is None:
        _PROFILE_CLS = _build_profile_class()
    return _PROFILE_CLS


def parse_profile(data: dict | None, source: str = "<profile>"):
    """Validate a mapping as a profile; errors name ``source`` and the key path."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ProfileError(f"{source}: <top>: a profile must be a mapping of sections, got {type(data).__name__}")
    try:
        return profile_class().model_validate(data)
    except ValidationError as e:
        raise ProfileError(format_validation_error(e, source)) from None


def load_profile(path: str | Path | None):
    """Load and validate a YAML profile; ``None`` gives the embedded defaults."""
    if path is None:
        return parse_profile({}, "<defaults>")
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ProfileError(f"{p}: profile file not found") from None
    except OSError as e:
        raise ProfileError(f"{p}: cannot read profile: {e.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f":{mark.line + 1}:{mark.column + 1}" if mark else ""
        raise ProfileError(f"{p}{where}: invalid YAML: {getattr(e, 'problem', e)}") from None
    return parse_profile(data, str(p))


def profile_doc() -> str:
    """Every key with its default and description, for ``rpfd profile --doc``."""
    out: list[str] = []

    def walk(cls: type[Section], prefix: str, indent: int) -> None:
        for name, f in cls.model_fields.items():
            ann = f.annotation
            pad = "  " * indent
            if isinstance(ann, type) and issubclass(ann, Section):
                out.append(f"{pad}{name}:  # {f.description or ''}")
                walk(ann, f"{prefix}{name}.", indent + 1)
            else:
                default = f.get_default(call_default_factory=True)
                out.append(f"{pad}{name}: {default!r}  # {f.description or ''}")

    walk(profile_class(), "", 0)
    return "\n".join(out)
