"""Profile section of this stage (placeholder until the stage lands)."""

from rpfd.config import Section


class IdentificationConfig(Section):
    """Identification: target choice, online appearance model, re-identification."""
