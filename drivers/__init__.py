"""Wheel drivers: one narrow abstract class, every backend a plugin found by name or entry point."""
