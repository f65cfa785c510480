"""Profile sections of the daemon (placeholder until the stage lands)."""

from rpfd.config import Section


class SourceConfig(Section):
    """Frame source: RealSense, video, image folder, MCAP log or the simulated world."""


class LoggingConfig(Section):
    """MCAP logging."""


class DaemonConfig(Section):
    """Daemon loop rates, queues and health."""


class SimConfig(Section):
    """Simulated world (people, robot, duration)."""
