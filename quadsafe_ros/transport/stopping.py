"""SIGINT and SIGTERM as one orderly stop of a node process, on both backends.

A node process must stop on either signal within a second, idle or busy, publish its
last command (the controller's stop) and exit 0. Three things make that hard:

- Ctrl-C in the terminal running ``ros2 launch`` sends SIGINT to the whole process
  group, and launch then forwards a SIGINT of its own to every node: each node gets two.
  A second KeyboardInterrupt during the orderly exit would cut the stop command short
  (or land in ``destroy_node``) and end the process with a traceback and status -2.
- Python runs a signal handler only between bytecodes of the main thread. Both backends
  therefore wait in C for at most 0.2 s at a time (rclpy: the executor's ``spin_once``
  with a timeout instead of ``rclpy.spin``, which waits in ``rcl_wait`` with none; DDS: a
  capped WaitSet wait), so a signal is acted on within that even when nothing else
  wakes the node.
- A KeyboardInterrupt raised in the middle of a callback would cut its outputs in two:
  the controller's thrust/torque command without the PWM one, the sim's /clock tick
  without the pose of that instant. While a node spins, a signal therefore only asks the
  spin loop to stop: the callback that runs finishes, no other starts.

:class:`StopSignals` (a context manager; ``run_node`` and both backends' ``spin()`` use it):

- the first SIGINT or SIGTERM sets ``requested`` and raises KeyboardInterrupt in the main
  thread (a node that is still starting, e.g. the planner planning, stops there), except
  inside ``spinning()``, where it only sets ``requested`` and the spin loop returns after the
  current callback. ``requested`` stays set, so a KeyboardInterrupt that library code
  swallowed (or turned into another exception) still stops the node: ``run_node`` checks it
  after building, and the spin loops return at once;
- every later one is ignored (and counted in ``received``), as are all of them once
  ``begin_exit()`` has been called (the node stopped for another reason and is exiting);
- leaving restores the handlers found on entry, unless a signal came: the process is
  then stopping, and both signals stay ignored until it has exited (a late one would
  otherwise end it with status -2 during interpreter teardown); nested use joins the
  outer one (the first entry owns the handlers), and off the main thread it installs
  nothing (Python delivers signals to the main thread only).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType, TracebackType

__all__ = ["STOP_SIGNALS", "StopSignals"]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

_active: StopSignals | None = None


class StopSignals:
    """The first SIGINT/SIGTERM stops the node, later ones are ignored (see the module docstring)."""

    def __init__(self) -> None:
        self.exiting = False
        self.requested = False
        self.received: list[int] = []
        self._previous: dict[int, object] = {}
        self._owner = False
        self._spinning = 0

    def __enter__(self) -> StopSignals:
        global _active
        if _active is not None:
            return _active
        if threading.current_thread() is not threading.main_thread():
            return self
        for sig in STOP_SIGNALS:
            self._previous[sig] = signal.getsignal(sig)
            signal.signal(sig, self._handle)
        self._owner = True
        _active = self
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        global _active
        if not self._owner:
            return
        for sig, previous in self._previous.items():
            signal.signal(sig, signal.SIG_IGN if self.received else previous)  # type: ignore[arg-type]
        self._owner = False
        _active = None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.received.append(signum)
        if self.exiting or self.requested:
            return
        if self._spinning:
            self.requested = True  # the spin loop sees it after the callback that runs now
            return
        self.exiting = True
        # Also a request: library code may swallow the KeyboardInterrupt (a C extension's import
        # turns it into an ImportError that a solver probe catches), and the node must stop anyway.
        self.requested = True
        raise KeyboardInterrupt

    @contextlib.contextmanager
    def spinning(self) -> Iterator[StopSignals]:
        """While inside, a signal sets ``requested`` instead of raising (the spin loop polls it)."""
        self._spinning += 1
        try:
            yield self
        finally:
            self._spinning -= 1

    def begin_exit(self) -> None:
        """From now on every SIGINT/SIGTERM is ignored: the orderly exit runs to its end."""
        self.exiting = True
