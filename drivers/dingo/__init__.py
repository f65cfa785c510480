"""Clearpath Dingo base (Puma motor drivers on CAN): protocol, driver and device emulator."""

from drivers.dingo.driver import DingoDriver

__all__ = ["DingoDriver"]
