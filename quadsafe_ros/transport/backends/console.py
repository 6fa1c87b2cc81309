"""The DDS backend's console logger, in ROS 2's format (rclpy's loggers on the rclpy backend)."""

from __future__ import annotations

import sys
import time

__all__ = ["StderrLogger"]

_LEVELS = {"debug": 10, "info": 20, "warn": 30, "error": 40, "fatal": 50}


class StderrLogger:
    """ROS-style console logging: ``[INFO] [<unix time>] [<logger name>]: message`` on stderr."""

    def __init__(self, name: str, level: str = "info") -> None:
        self.name = name
        self.level = _LEVELS.get(level, 20)

    def _log(self, level: int, tag: str, msg: str) -> None:
        if level < self.level:
            return
        t = time.time_ns()
        sys.stderr.write(f"[{tag}] [{t // 1_000_000_000}.{t % 1_000_000_000:09d}] [{self.name}]: {msg}\n")
        sys.stderr.flush()

    def debug(self, msg: str) -> None:
        self._log(10, "DEBUG", msg)

    def info(self, msg: str) -> None:
        self._log(20, "INFO", msg)

    def warning(self, msg: str) -> None:
        self._log(30, "WARN", msg)

    def error(self, msg: str) -> None:
        self._log(40, "ERROR", msg)
