"""The command path of the simulated vehicle: zero-order hold, setpoint watchdog, motor clamp.

- Zero-order hold: the latest command (f, tau) is applied until the next one arrives, as
  a real vehicle receives setpoints, not functions of time.
- Watchdog: once commands have flowed, one older than ``timeout`` (the Crazyflie
  firmware's 0.5 s setpoint watchdog) means motors off, (f, tau) = (0, 0). Before the
  first command there is nothing to apply (:meth:`CommandHold.output` is None).
- Motor clamp (:func:`clamp_to_motors`): what four clamped motors deliver of a commanded
  (f, tau), through the uint16 PWM command (thesis 5.3.3); applied once per command,
  which the hold then applies for as long as it is the latest.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.model.motor_mixing import Frame
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.sim.input_hooks import _saturate
from quadsafe_ros.values import Array, finite_number

__all__ = ["CommandHold", "clamp_to_motors"]

AGE_TOL = 1e-9
"""s: a command exactly ``timeout`` old (up to rounding of sim time) is still held."""


def clamp_to_motors(f: float, tau: ArrayLike, vehicle: VehicleParams, *, frame: Frame) -> tuple[float, Array]:
    """(f, tau) as the four motors deliver it: each motor's PWM clamped to 0..pwm_max and rounded.

    ``frame`` is the frame of tau ("x": the Crazyflie's body frame).
    """
    f_out, tau_out, _ = _saturate(f, tau, vehicle, frame)
    return float(f_out), np.asarray(tau_out, dtype=float)


class CommandHold:
    """The latest command, held; stale after ``timeout`` seconds of sim time (module docstring)."""

    def __init__(self, timeout: float) -> None:
        self.timeout = finite_number("command_timeout_s", timeout, positive=True)
        self.f = 0.0
        self.tau: Array = np.zeros(3)
        self.stamp = -math.inf
        """The newest stamp of the commands received (they may arrive out of order)."""
        self.received_at: float | None = None
        """Sim time the latest command arrived; None before the first."""

    def receive(self, stamp: float, f: float, tau: ArrayLike, t: float) -> None:
        """Command (f, tau), stamped ``stamp``, arriving at sim time ``t``: the one held from now on."""
        self.f, self.tau = f, np.asarray(tau, dtype=float)
        self.stamp = max(self.stamp, stamp)
        self.received_at = t

    def cut(self) -> None:
        """Motors off until the next command (for a command the plant refused)."""
        self.f, self.tau = 0.0, np.zeros(3)

    def age(self, t: float) -> float | None:
        """Seconds since the latest command arrived, at sim time ``t``; None before the first."""
        return None if self.received_at is None else t - self.received_at

    def stale(self, t: float) -> bool:
        """Whether the latest command is older than the timeout at sim time ``t`` (False before the first)."""
        age = self.age(t)
        return age is not None and age > self.timeout + AGE_TOL

    def output(self, t: float) -> tuple[float, Array] | None:
        """(f, tau) applied at sim time ``t``: the latest command, zeros once stale, None before the first."""
        if self.received_at is None:
            return None
        if self.stale(t):
            return 0.0, np.zeros(3)
        return self.f, self.tau
