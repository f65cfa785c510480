"""Profile sections of the control stage (placeholder until the stage lands)."""

from rpfd.config import Section


class ControllerConfig(Section):
    """Following controller: distance, bearing, velocity and acceleration limits."""


class SafetyConfig(Section):
    """Safety: timeouts and stop conditions."""
