"""Exceptions shared by the core. Each message names the field and the problem."""

from __future__ import annotations


class QuadsafeError(Exception):
    """Base class of every error the core raises on purpose."""


class ParameterError(QuadsafeError, ValueError):
    """An invalid parameter (vehicle, gains, certificate, planner...)."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem
