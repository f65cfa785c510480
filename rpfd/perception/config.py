"""Profile section of this stage (placeholder until the stage lands)."""

from rpfd.config import Section


class PerceptionConfig(Section):
    """Perception: detector backend, model cache and appearance features."""
