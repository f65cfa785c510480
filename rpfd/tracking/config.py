"""Profile section of this stage (placeholder until the stage lands)."""

from rpfd.config import Section


class TrackerConfig(Section):
    """Tracking (people location, UKF, association) parameters."""
