"""Desired trajectories: the flat-output contract and the curves that implement it (thesis 2.5, 3.2).

Every desired trajectory (hover, circle, polynomial, the planner's piecewise Bezier
curve) is a :class:`DesiredTrajectory`: a ``duration`` and a vectorised
``flat_output(t)`` returning p_d with four derivatives and the yaw psi_d with two, which
is what the controller (2.23) needs for omega_d and omega_d_dot (2.26)-(2.27).

The contract (:mod:`~quadsafe_ros.trajectories.flat_output`)
    FlatOutput                  p, v, a, j, s (K, 3) and psi, psi_dot, psi_ddot (K,)
    DesiredTrajectory           the protocol: duration, flat_output(t)
Piecewise Bezier curves (:mod:`~quadsafe_ros.trajectories.bezier`)
    PiecewiseBezier             the planner's p_d (3.9)-(3.11)
    bernstein_basis, derivative_control_points, difference_matrix, falling_factorial, MAX_ORDER
Reference trajectories (:mod:`~quadsafe_ros.trajectories.reference`)
    Hover, Circle, Polynomial, smoothstep9
"""

from quadsafe_ros.trajectories.bezier import (
    MAX_ORDER,
    PiecewiseBezier,
    bernstein_basis,
    derivative_control_points,
    difference_matrix,
    falling_factorial,
)
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory, FlatOutput
from quadsafe_ros.trajectories.reference import Circle, Hover, Polynomial, smoothstep9

__all__ = [
    "MAX_ORDER",
    "Circle",
    "DesiredTrajectory",
    "FlatOutput",
    "Hover",
    "PiecewiseBezier",
    "Polynomial",
    "bernstein_basis",
    "derivative_control_points",
    "difference_matrix",
    "falling_factorial",
    "smoothstep9",
]
