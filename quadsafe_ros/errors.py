"""Exceptions shared by the core. Each message names the field and the problem.

Messages are for people: a field or a problem quoting a hostile value (a 10 MB string, a list
of a million numbers) is cut to :data:`MAX_PROBLEM_CHARS` / :data:`MAX_FIELD_CHARS` with a note
of how much was left out, so that an error never floods a terminal or a node's log.
"""

from __future__ import annotations

__all__ = [
    "MAX_FIELD_CHARS",
    "MAX_MESSAGE_CHARS",
    "MAX_PROBLEM_CHARS",
    "FileError",
    "ParameterError",
    "QuadsafeError",
    "shorten",
]

MAX_FIELD_CHARS = 120
"""Longest field (key) name quoted in a message."""
MAX_PROBLEM_CHARS = 600
"""Longest problem text of a :class:`ParameterError`."""
MAX_MESSAGE_CHARS = 2000
"""Longest message the CLI and the nodes print for one error."""


def shorten(text: str, limit: int) -> str:
    """``text`` cut to about ``limit`` characters, saying how many were left out."""
    if len(text) <= limit:
        return text
    keep = max(limit - 40, 10)
    return f"{text[:keep]}... ({len(text) - keep} more characters)"


class QuadsafeError(Exception):
    """Base class of every error the core raises on purpose."""


class ParameterError(QuadsafeError, ValueError):
    """An invalid parameter (vehicle, gains, certificate, planner...)."""

    def __init__(self, field: str, problem: str) -> None:
        field, problem = shorten(str(field), MAX_FIELD_CHARS), shorten(str(problem), MAX_PROBLEM_CHARS)
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


class FileError(ParameterError):
    """A bad input file; the message reads ``<file>: <key>: <problem>``.

    ``key`` is the offending key (dotted path), a position (``line 3, column 5``) or
    ``(file)`` / ``(document)`` for the file as a whole.
    """

    def __init__(self, file: str, key: str, problem: str) -> None:
        super().__init__(key, problem)
        self.file = str(file)
        self.key = self.field
        self.args = (f"{self.file}: {self.key}: {self.problem}",)

    def __reduce__(self) -> tuple[type[FileError], tuple[str, str, str]]:
        # Exceptions pickle through ``args``; keep the three parts (multiprocessing, logging).
        return (type(self), (self.file, self.key, self.problem))
