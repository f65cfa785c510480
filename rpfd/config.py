"""Base class for profile sections and the error formatting shared by all of them.

Each stage owns the pydantic model of its own profile section (for example
``rpfd.tracking.config.TrackerConfig``); :mod:`rpfd.profile` composes them.
Every field carries its default and a description, which is the documentation
of that key (``rpfd profile --doc`` prints them).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, ValidationError


class Section(BaseModel):
    """A profile section: unknown keys are errors, values are validated on assignment too."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


def format_validation_error(err: ValidationError, source: str, prefix: str = "") -> str:
    """One line per problem: ``file: key.path: message (got value)``."""
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in (prefix.split(".") if prefix else []) + list(e["loc"]))
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        got = e.get("input")
        got_s = "" if e["type"] in ("missing",) else f" (got {got!r})"
        if isinstance(got, dict) and e["type"] != "extra_forbidden":
            got_s = ""
        lines.append(f"{source}: {loc or '<top>'}: {msg}{got_s}")
    return "\n".join(lines)
