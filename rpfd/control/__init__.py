"""Control stage: the following controller and the safety monitor (see docs/motion.md)."""

from rpfd.control.controller import ControllerInfo, FollowController
from rpfd.control.safety import SafetyDecision, SafetyMonitor, stop_and_close

__all__ = ["FollowController", "ControllerInfo", "SafetyMonitor", "SafetyDecision", "stop_and_close"]
