"""MCAP logs of rpfd runs: a rotating, crash-tolerant writer and a checking reader."""

from rpfd.mcaplog.reader import LogFormatError, LogInfo, LogMessage, LogReader
from rpfd.mcaplog.writer import LogStats, McapLogger

__all__ = ["LogFormatError", "LogInfo", "LogMessage", "LogReader", "LogStats", "McapLogger"]
