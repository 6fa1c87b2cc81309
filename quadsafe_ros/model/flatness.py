"""Differential flatness of the quadrotor, thesis 2.5 (eqs 2.44-2.78).

From the flat output sigma = (p, psi) and its derivatives (p up to snap, psi up
to its second derivative) this recovers the states R, omega, omega_dot and the
inputs f, tau that make the model (2.5)-(2.8) follow sigma exactly:

    z_C = a + g e3,  x_C = (cos psi, sin psi, 0),  y_C = (-sin psi, cos psi, 0)      (2.46)
    z_B = z_C / ||z_C||,  x_B = y_C x z_B / ||y_C x z_B||,  y_B = z_B x x_B         (2.45)
    f = m (a + g e3) . z_B = m ||z_C||,   f_dot = m j . z_B                         (2.47, 2.48)
    w_x = -(m/f) j . y_B,  w_y = (m/f) j . x_B                                       (2.50)
    w_z = (psi_dot x_C . x_B + w_y y_C . z_B) / ||y_C x z_B||                        (2.50, 2.63)
    tau = J w_dot + w x J w                                                         (2.78)

omega is the body-frame angular velocity (omega_BW = w_x x_B + w_y y_B + w_z z_B).
omega_dot solves the linear system (2.77), here with the sign of its second row's
last term corrected (it follows from (2.67); the printed (2.77) has -f/m w_y w_z,
the printed closed form (2.64) is garbled in w_z_dot and in the sign of w_y's last term):

    (f/m) w_y_dot                              = x_B . s - (2/m) f_dot w_y - (f/m) w_x w_z
    (f/m) w_x_dot                              = -y_B . s - (2/m) f_dot w_x + (f/m) w_y w_z
    -(y_C . z_B) w_y_dot + ||y_C x z_B|| w_z_dot = psi_ddot x_C . x_B + 2 psi_dot w_z x_C . y_B
                                                 - 2 psi_dot w_y x_C . z_B - w_x w_y y_C . y_B - w_x w_z y_C . z_B

(2.66) and (2.67) come from projecting the snap (2.65) on x_B and y_B; the third row
differentiates w_z ||x~_B|| = psi_dot x_C . x_B + w_y y_C . z_B (2.68-2.76).

The flat attitude is the controller's ``attitude="yaw"`` R_d (2.45); at zero tracking
error the controller reproduces these states and inputs (tests/test_flatness.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.errors import QuadsafeError
from quadsafe_ros.geometry.vectors import cross, dot
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.trajectories.flat_output import FlatOutput
from quadsafe_ros.values import Array

__all__ = ["FlatStates", "FlatnessSingularity", "flat_states", "THRUST_TOL", "HEADING_TOL"]

THRUST_TOL = 1e-9
"""||a + g e3|| below THRUST_TOL * g: free fall, the thrust direction z_B is undefined."""

HEADING_TOL = 1e-9
"""||y_C x z_B|| below this: z_B lies along y_C and x_B (2.45) is undefined."""


class FlatnessSingularity(QuadsafeError):  # noqa: N818 (named like ControllerSingularity)
    """The flat output has no state at some sample (free fall, or thrust along y_C); ``samples`` lists them."""

    def __init__(self, message: str, samples: NDArray[np.intp]) -> None:
        super().__init__(message)
        self.samples = samples


@dataclass
class FlatStates:
    """States and inputs of K flat-output samples: p, v (K,3), R (K,3,3), omega,
    omega_dot (K,3) (body frame), thrust f and its rate f_dot (K,), torque tau (K,3)."""

    p: Array
    v: Array
    R: Array
    omega: Array
    omega_dot: Array
    f: Array
    f_dot: Array
    tau: Array

    def to_state(self) -> QuadState:
        """The (validated) 18-dimensional states (p, v, R, omega) of the K samples."""
        return QuadState.from_arrays(self.p, self.v, self.R, self.omega)


def _refuse(mask: NDArray[np.bool_], what: str) -> None:
    idx = np.flatnonzero(mask)
    where = f"sample {idx[0]}" if idx.size == 1 else f"{idx.size} samples (first: sample {idx[0]})"
    raise FlatnessSingularity(f"flat output has no state at {where}: {what}", idx)


def flat_states(flat: FlatOutput, vehicle: VehicleParams) -> FlatStates:
    """States and inputs along a flat output, eqs (2.44)-(2.78); see the module docstring."""
    m, g = vehicle.mass, vehicle.gravity
    k = flat.p.shape[0]
    psi = np.broadcast_to(np.asarray(flat.psi, dtype=float), (k,))
    psi_dot = np.broadcast_to(np.asarray(flat.psi_dot, dtype=float), (k,))
    psi_ddot = np.broadcast_to(np.asarray(flat.psi_ddot, dtype=float), (k,))
    z_c = np.array(flat.a, dtype=float)
    z_c[:, 2] += g
    norm_zc = np.sqrt(dot(z_c, z_c))
    if np.any(norm_zc <= THRUST_TOL * g):
        _refuse(norm_zc <= THRUST_TOL * g, "a_d = -g e3 (free fall), so f = 0 and z_B is undefined (2.45-2.47)")
    z_b = z_c / norm_zc[:, None]
    c, s = np.cos(psi), np.sin(psi)
    zero = np.zeros(k)
    x_c = np.column_stack([c, s, zero])
    y_c = np.column_stack([-s, c, zero])
    xt = cross(y_c, z_b)  # x~_B (2.56)
    norm_xt = np.sqrt(dot(xt, xt))
    if np.any(norm_xt <= HEADING_TOL):
        _refuse(norm_xt <= HEADING_TOL, "z_B is parallel to y_C, so x_B (2.45) is undefined")
    x_b = xt / norm_xt[:, None]
    y_b = cross(z_b, x_b)
    R = np.stack([x_b, y_b, z_b], axis=-1)  # R = [x_B y_B z_B]

    f = m * norm_zc  # (2.47): (a + g e3) . z_B = ||z_C||
    f_dot = m * dot(flat.j, z_b)  # (2.48); its second term is (f/m) z_B . z_B_dot = 0
    m_f = m / f
    w_x = -m_f * dot(flat.j, y_b)  # (2.53)
    w_y = m_f * dot(flat.j, x_b)  # (2.54)
    yc_zb = dot(y_c, z_b)
    w_z = (psi_dot * dot(x_c, x_b) + w_y * yc_zb) / norm_xt  # (2.63)
    omega = np.column_stack([w_x, w_y, w_z])

    # The linear system (2.77) in (w_x_dot, w_y_dot, w_z_dot), second row's sign corrected.
    f_m = f / m
    A = np.zeros((k, 3, 3))
    A[:, 0, 1] = f_m
    A[:, 1, 0] = f_m
    A[:, 2, 1] = -yc_zb
    A[:, 2, 2] = norm_xt
    rhs = np.column_stack(
        [
            dot(x_b, flat.s) - (2.0 / m) * f_dot * w_y - f_m * w_x * w_z,
            -dot(y_b, flat.s) - (2.0 / m) * f_dot * w_x + f_m * w_y * w_z,
            psi_ddot * dot(x_c, x_b)
            + 2.0 * psi_dot * w_z * dot(x_c, y_b)
            - 2.0 * psi_dot * w_y * dot(x_c, z_b)
            - w_x * w_y * dot(y_c, y_b)
            - w_x * w_z * yc_zb,
        ]
    )
    omega_dot = np.asarray(np.linalg.solve(A, rhs[..., None])[..., 0], dtype=np.float64)
    J = vehicle.J
    tau = omega_dot @ J.T + cross(omega, omega @ J.T)  # (2.78)
    return FlatStates(np.array(flat.p, dtype=float), np.array(flat.v, dtype=float), R, omega, omega_dot, f, f_dot, tau)
