"""The stepping API of the software-in-the-loop sim node: :class:`RigidBodySim`.

It advances a vehicle (or a batch) under a constant (f, tau) per step with the same
:func:`~quadsafe_ros.sim.integrators.lie_rk4_step` as the offline simulator
(:func:`~quadsafe_ros.sim.closed_loop.simulate`), integrating (2.5)-(2.8).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.model.dynamics import dynamics_state
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.sim.input_hooks import InputHook, _apply_hook, _saturate
from quadsafe_ros.sim.integrators import _check_initial, _nonfinite_rows, lie_rk4_step
from quadsafe_ros.values import Array, finite_number

__all__ = ["RigidBodySim"]


class RigidBodySim:
    """A vehicle (or a batch) advanced under a constant (f, tau) per step, for the sim node.

    ``step(f, tau, dt)`` holds the command for ``dt`` seconds (zero-order hold,
    as a real vehicle receives commands) and integrates (2.5)-(2.8) with the
    same :func:`~quadsafe_ros.sim.integrators.lie_rk4_step` as
    :func:`~quadsafe_ros.sim.closed_loop.simulate`, in sub-steps of at most
    ``max_substep``. ``input_hook`` (t, f, tau) -> (f, tau) is applied to the
    command first; then, with ``saturate_motors``, the command goes through the
    PWM path (:func:`~quadsafe_ros.sim.input_hooks.motor_saturation`) and :attr:`last_saturated` tells whether a
    motor was capped.
    """

    def __init__(
        self,
        initial: QuadState,
        vehicle: VehicleParams | None = None,
        *,
        t0: float = 0.0,
        max_substep: float = 0.005,
        input_hook: InputHook | None = None,
        saturate_motors: bool = False,
    ) -> None:
        self.vehicle = VehicleParams() if vehicle is None else vehicle
        if not isinstance(self.vehicle, VehicleParams):
            raise ParameterError("vehicle", f"must be VehicleParams, got {type(vehicle).__name__}")
        if not (isinstance(t0, (int, float)) and math.isfinite(t0)):
            raise ParameterError("t0", f"must be a finite number, got {t0!r}")
        self.max_substep = finite_number("max_substep", max_substep, positive=True)
        if input_hook is not None and not callable(input_hook):
            raise ParameterError("input_hook", "must be callable (t, f, tau) -> (f, tau)")
        self.input_hook = input_hook
        self.saturate_motors = bool(saturate_motors)
        self._state = _check_initial(initial)
        self.last_saturated: NDArray[np.bool_] = np.zeros(self._state.n, dtype=bool)
        self._t = float(t0)

    @property
    def t(self) -> float:
        return self._t

    @property
    def state(self) -> QuadState:
        """A copy of the current state."""
        return self._state.copy()

    def reset(self, state: QuadState, t: float = 0.0) -> None:
        self._state = _check_initial(state)
        self._t = float(t)
        self.last_saturated = np.zeros(self._state.n, dtype=bool)

    def step(self, f: ArrayLike, tau: ArrayLike, dt: float) -> QuadState:
        """Hold thrust ``f`` (N,) or scalar and torque ``tau`` (N,3) or (3,) for ``dt`` s; return the new state.

        A non-finite command is refused (ParameterError), never integrated.
        """
        h = finite_number("dt", dt, positive=True)
        n = self._state.n
        try:
            f_a = np.broadcast_to(np.asarray(f, dtype=float), (n,)).copy()
            tau_a = np.broadcast_to(np.asarray(tau, dtype=float), (n, 3)).copy()
        except (ValueError, TypeError):
            raise ParameterError("f/tau", f"expected f of shape ({n},) and tau of shape ({n}, 3)") from None
        if not np.all(np.isfinite(f_a)):
            raise ParameterError("f", "contains a non-finite value")
        if not np.all(np.isfinite(tau_a)):
            raise ParameterError("tau", "contains a non-finite value")
        f_a, tau_a = _apply_hook(self.input_hook, self._t, f_a, tau_a)
        vehicle = self.vehicle
        if self.saturate_motors:
            f_a, tau_a, self.last_saturated = _saturate(f_a, tau_a, vehicle)

        def field(node: int, s: QuadState) -> tuple[Array, Array, None]:
            _, v_dot, _, w_dot = dynamics_state(s, f_a, tau_a, vehicle)
            return v_dot, w_dot, None

        m = max(1, math.ceil(h / self.max_substep - 1e-9))
        sub = h / m
        state = self._state
        with np.errstate(over="ignore", invalid="ignore"):  # checked just below
            for _substep in range(m):
                state, _ = lie_rk4_step(state, sub, field)
        if _nonfinite_rows(state.p, state.v, state.R, state.w).any():
            raise QuadsafeError("RigidBodySim.step: the state became non-finite (command too large for dt?)")
        self._state = state
        self._t += h
        return state.copy()
