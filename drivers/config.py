"""Profile section of the driver layer (placeholder until the stage lands)."""

from rpfd.config import Section


class DriverConfig(Section):
    """Wheel driver: backend name and its settings."""
