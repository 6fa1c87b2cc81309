"""Reference trajectories: consistent derivatives up to snap, rest outside [0, duration]."""

from __future__ import annotations

import numpy as np
import pytest

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory
from quadsafe_ros.trajectories.reference import Circle, Hover, Polynomial

TRAJECTORIES = {
    "hover": Hover([1.0, 2.0, 1.0], psi=0.3, duration=5.0),
    "circle": Circle((0.5, -0.5), radius=0.8, period=4.0, height=1.2, psi=0.2, turns=1.5, ramp=1.5),
    "circle_no_ramp": Circle((0.0, 0.0, 1.0), radius=0.5, period=3.0),
    "rest_to_rest": Polynomial.rest_to_rest([0.0, 0.0, 1.0], [2.0, -1.0, 2.5], 6.0, psi0=0.1, psi1=-0.7),
    "polynomial": Polynomial([[0, 1, 0.5], [1, 0, 0, 0.1], [1.0, 0.2, 0.0, 0.0, -0.01]], 4.0, yaw=[0.0, 0.3, 0.1]),
}


@pytest.mark.parametrize("name", list(TRAJECTORIES))
def test_derivatives_are_consistent_up_to_snap(name: str) -> None:
    traj = TRAJECTORIES[name]
    assert isinstance(traj, DesiredTrajectory)
    t = np.linspace(0.01, traj.duration - 0.01, 40)
    h = 1e-5
    d, dp, dm = (traj.flat_output(t + s) for s in (0.0, h, -h))
    for lo, hi in (("p", "v"), ("v", "a"), ("a", "j"), ("j", "s"), ("psi", "psi_dot"), ("psi_dot", "psi_ddot")):
        num = (getattr(dp, lo) - getattr(dm, lo)) / (2 * h)
        scale = max(1.0, float(np.abs(getattr(d, hi)).max()))
        np.testing.assert_allclose(num, getattr(d, hi), atol=1e-5 * scale, err_msg=f"{name}: d{lo}/dt != {hi}")


@pytest.mark.parametrize("name", list(TRAJECTORIES))
def test_outside_the_duration_the_endpoints_are_held_at_rest(name: str) -> None:
    traj = TRAJECTORIES[name]
    before, after = traj.flat_output(np.array([-2.0, -0.1])), traj.flat_output(np.array([traj.duration + 0.1, 1e3]))
    np.testing.assert_allclose(before.p, np.tile(traj.flat_output(0.0).p, (2, 1)), atol=1e-12)
    np.testing.assert_allclose(after.p, np.tile(traj.flat_output(traj.duration).p, (2, 1)), atol=1e-12)
    for d in (before, after):
        for fld in ("v", "a", "j", "s", "psi_dot", "psi_ddot"):
            assert np.all(getattr(d, fld) == 0.0)


@pytest.mark.parametrize("name", ["rest_to_rest", "circle", "hover"])
def test_rest_to_rest_trajectories_are_c4_at_the_ends(name: str) -> None:
    traj = TRAJECTORIES[name]
    ends = traj.flat_output(np.array([0.0, traj.duration]))
    for fld in ("v", "a", "j", "s"):
        np.testing.assert_allclose(getattr(ends, fld), 0.0, atol=1e-12, err_msg=fld)


def test_rest_to_rest_reaches_the_goal() -> None:
    traj = TRAJECTORIES["rest_to_rest"]
    end = traj.flat_output(traj.duration)
    np.testing.assert_allclose(end.p[0], [2.0, -1.0, 2.5], atol=1e-12)
    assert end.psi[0] == pytest.approx(-0.7)


def test_circle_geometry_and_turns() -> None:
    c = TRAJECTORIES["circle"]
    assert isinstance(c, Circle)
    t = np.linspace(0, c.duration, 200)
    d = c.flat_output(t)
    np.testing.assert_allclose(np.linalg.norm(d.p[:, :2] - [0.5, -0.5], axis=1), 0.8, rtol=1e-12)
    np.testing.assert_allclose(d.p[:, 2], 1.2)
    # In the middle (full rate) the speed is 2 pi r / period; 1.5 turns end on the opposite side.
    mid = c.flat_output(c.duration / 2)
    assert np.linalg.norm(mid.v) == pytest.approx(2 * np.pi * 0.8 / 4.0, rel=1e-12)
    np.testing.assert_allclose(d.p[-1, :2], [0.5 - 0.8, -0.5], atol=1e-9)


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: Hover([0, 0]), "hover.p"),
        (lambda: Hover([0, 0, np.nan]), "hover.p[2]"),
        (lambda: Circle((0, 0), radius=-1, period=2, height=1), "circle.radius"),
        (lambda: Circle((0, 0), radius=1, period=0, height=1), "circle.period"),
        (lambda: Circle((0, 0), radius=1, period=2), "circle.height"),
        (lambda: Circle((0, 0, 1), radius=1, period=2, ramp=5), "circle.ramp"),
        (lambda: Polynomial([[0], [0]], 1.0), "polynomial.axes"),
        (lambda: Polynomial.rest_to_rest([0, 0, 0], [1, 1, 1], 0.0), "polynomial.duration"),
    ],
)
def test_bad_parameters_name_the_field(make: object, field: str) -> None:
    with pytest.raises(ParameterError) as exc:
        make()  # type: ignore[operator]
    assert exc.value.field == field


def test_non_finite_times_are_refused() -> None:
    with pytest.raises(ParameterError, match="t"):
        TRAJECTORIES["circle"].flat_output([0.0, np.nan])
