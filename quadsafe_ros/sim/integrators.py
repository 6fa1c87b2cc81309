"""The integrators of the simulator: (2.5)-(2.8) advanced in time, batched over N runs.

Two integrators, both batched over N runs (no Python loop over runs):

``"lie_rk4"`` (default)
    A fixed-step Runge-Kutta-Munthe-Kaas method of order 4 (RKMK4, Munthe-Kaas
    1999; Iserles et al., *Lie-group methods*, Acta Numerica 2000). p, v and
    omega live in R^9 and take classical RK4 stages; the attitude is written as
    R(t) = R_k exp(hat(theta(t))) with theta(t_k) = 0, and theta obeys

        theta_dot = dexp^-1_{theta}(omega) = omega + theta x omega / 2
                    + theta x (theta x omega) / 12 + O(|theta|^4),

    the inverse of the right Jacobian of exp (right trivialisation, because
    R_dot = R hat(omega) with omega in the body frame, eq. 2.7). The series
    truncated after the theta^2 term is enough for order 4. Every stage
    attitude is R_k exp(...), a product of rotations, so R stays on SO(3) to
    rounding: ||R^T R - I|| grows only by floating-point error (about 1e-15
    over the seed's 146 s flight), never by truncation error.

``"rk45"``
    scipy.integrate.solve_ivp(method="RK45") on the stacked (N*18) closed-loop
    system, as the thesis's MATLAB validation (5.1.4, RK45). R is integrated as
    nine independent numbers and drifts off SO(3); the drift is measured and
    reported (:attr:`~quadsafe_ros.sim.result.SimResult.orthogonality_drift`), not hidden. The controller
    is handed the integrated R as it is (no projection), as MATLAB's ode45
    does; at the default tolerances the drift stays far below the errors the
    controller acts on. Note that solve_ivp controls the RMS error of the whole
    stacked vector, so a batch of N runs takes the same steps for all runs and
    is only tolerance-equal to N single runs.

:func:`lie_rk4_step` is the step of both :func:`~quadsafe_ros.sim.closed_loop.simulate`
and :class:`~quadsafe_ros.sim.rigid_body.RigidBodySim`; the ``"rk45"`` run around the
closed loop is in :mod:`quadsafe_ros.sim.closed_loop`. Here too: the record grids of
both methods and the checks every integration starts and ends with (a valid initial
batch, the runs whose state became non-finite).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3, orthogonality_error
from quadsafe_ros.geometry.vectors import cross
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.values import Array

A = TypeVar("A")

__all__ = ["INTEGRATORS", "AccelField", "lie_rk4_step"]

INTEGRATORS = ("lie_rk4", "rk45")

AccelField = Callable[[int, QuadState], tuple[Array, Array, A]]
"""field(node, state) -> (v_dot, omega_dot, aux) at node 0, 1, 2 = t, t + h/2, t + h of a step."""


# --------------------------------------------------------------------------- RKMK4


def _dexpinv(theta: Array, omega: Array) -> Array:
    """theta_dot = J_r(theta)^-1 omega for R = R_k exp(hat theta), truncated after theta^2 (RKMK4)."""
    t_x_w = cross(theta, omega)
    return omega + 0.5 * t_x_w + (1.0 / 12.0) * cross(theta, t_x_w)  # type: ignore[no-any-return]


def lie_rk4_step(state: QuadState, h: float, field: AccelField[A]) -> tuple[QuadState, A]:
    """One RKMK4 step of length h of (2.5)-(2.8); returns the new state and the ``aux`` of node 0.

    ``field(node, state)`` returns (v_dot, omega_dot, aux) for the batched
    ``state`` at node 0 (t), 1 (t + h/2) or 2 (t + h): the accelerations (2.6)
    and (2.8) under whatever input the caller applies (closed loop, or a
    constant command). The kinematics p_dot = v (2.5) and R_dot = R hat(omega)
    (2.7) are built in: p takes RK4 stages and R is advanced through the
    exponential map (see the module docstring), so it stays on SO(3).
    """
    p0, v0, R0, w0 = state.p, state.v, state.R, state.w
    hh = 0.5 * h
    a1, b1, aux = field(0, state)
    th2 = hh * w0
    s2 = QuadState(p0 + hh * v0, v0 + hh * a1, R0 @ exp_so3(th2), w0 + hh * b1)
    a2, b2, _ = field(1, s2)
    k2 = _dexpinv(th2, s2.w)
    th3 = hh * k2
    s3 = QuadState(p0 + hh * s2.v, v0 + hh * a2, R0 @ exp_so3(th3), w0 + hh * b2)
    a3, b3, _ = field(1, s3)
    k3 = _dexpinv(th3, s3.w)
    th4 = h * k3
    s4 = QuadState(p0 + h * s3.v, v0 + h * a3, R0 @ exp_so3(th4), w0 + h * b3)
    a4, b4, _ = field(2, s4)
    k4 = _dexpinv(th4, s4.w)
    h6 = h / 6.0
    out = QuadState(
        p0 + h6 * (v0 + 2.0 * (s2.v + s3.v) + s4.v),
        v0 + h6 * (a1 + 2.0 * (a2 + a3) + a4),
        R0 @ exp_so3(h6 * (w0 + 2.0 * (k2 + k3) + k4)),
        w0 + h6 * (b1 + 2.0 * (b2 + b3) + b4),
    )
    return out, aux


# --------------------------------------------------------------------------- record grids


def _lie_grid(tf: float, h: float, stride: int) -> tuple[int, Array]:
    """Number of steps and record times of "lie_rk4".

    Step k runs from k h to (k + 1) h, the last one to tf exactly (its length is
    within (1e-6 h, (1 + 1e-6) h]); records at steps 0, stride, ... and at tf.
    """
    n_steps = max(1, math.ceil(tf / h - 1e-6))
    return n_steps, np.append(np.arange(0, n_steps, stride) * h, tf)


def _rk45_grid(tf: float, rdt: float) -> Array:
    """Record times of "rk45": multiples of rdt, and tf."""
    n_rec = math.floor(tf / rdt + 1e-9)
    t_rec: Array = np.arange(n_rec + 1, dtype=float) * rdt
    if tf - t_rec[-1] > 1e-9 * tf:
        t_rec = np.append(t_rec, tf)
    t_rec[-1] = tf
    return t_rec


# --------------------------------------------------------------------------- checks


def _check_initial(initial: Any) -> QuadState:
    if not isinstance(initial, QuadState):
        raise ParameterError("initial", f"must be a QuadState, got {type(initial).__name__}")
    n = initial.n if np.ndim(initial.p) == 2 else -1
    shapes = {"p": (n, 3), "v": (n, 3), "R": (n, 3, 3), "w": (n, 3)}
    arrays = {}
    for name, shape in shapes.items():
        arr = np.asarray(getattr(initial, name), dtype=float)
        if arr.shape != shape or n < 1:
            raise ParameterError(f"initial.{name}", f"expected shape {shape} with N >= 1, got {arr.shape}")
        bad = ~np.all(np.isfinite(arr.reshape(n, -1)), axis=1)
        if np.any(bad):
            raise ParameterError(f"initial.{name}", f"contains a non-finite value (run {int(np.argmax(bad))})")
        arrays[name] = arr
    err = orthogonality_error(arrays["R"])
    det = np.linalg.det(arrays["R"])
    bad = (err > 1e-6) | (det <= 0.0)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ParameterError(
            "initial.R",
            f"run {i} is not a rotation (||R^T R - I|| = {err[i]:.3g}, det = {det[i]:.3g}); "
            "build the state with QuadState.from_arrays to project a nearly orthogonal R",
        )
    return QuadState(arrays["p"].copy(), arrays["v"].copy(), arrays["R"].copy(), arrays["w"].copy())


def _nonfinite_rows(*arrays: Array) -> NDArray[np.bool_]:
    """(N,) True where a row of any array holds a NaN or an infinity."""
    bad = np.zeros(arrays[0].shape[0], dtype=bool)
    # Fast path, every step: a NaN or infinity anywhere makes the total non-finite.
    if math.isfinite(sum(float(np.add.reduce(a, None)) for a in arrays)):
        return bad
    for a in arrays:
        bad |= ~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1)
    return bad
