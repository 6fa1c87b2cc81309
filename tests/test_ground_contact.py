"""Ground contact (quadsafe_ros.sim.ground_contact): never below the floor, at rest on it, lifted by thrust."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import euler_zyx_from_rotation, exp_so3, orthogonality_error
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.sim import GroundContact, RigidBodySim

VEHICLE = VehicleParams()
M_G = VEHICLE.mass * VEHICLE.gravity
E3 = np.array([0.0, 0.0, 1.0])


def random_states(seed: int, n: int, ground_z: float) -> QuadState:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-1.0, 1.0, (n, 3))
    p[:, 2] += ground_z
    # Keep the pitch away from +-90 deg, where the ZYX yaw is not defined.
    R = exp_so3(rng.uniform(-1.2, 1.2, (n, 3)) * [1.0, 1.0, 2.5])
    return QuadState(p, rng.normal(0.0, 1.0, (n, 3)), R, rng.normal(0.0, 3.0, (n, 3)))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12), ground_z=st.floats(-2.0, 2.0))
def test_never_below_the_floor_and_at_rest_level_with_its_yaw(seed: int, n: int, ground_z: float) -> None:
    s = random_states(seed, n, ground_z)
    before = s.copy()
    out, below = GroundContact(ground_z).apply(s)
    assert below.tolist() == (before.p[:, 2] < ground_z).tolist()
    assert np.all(out.p[:, 2] >= ground_z)
    above = ~below
    for name in ("p", "v", "R", "w"):
        np.testing.assert_array_equal(getattr(out, name)[above], getattr(before, name)[above])  # untouched
        np.testing.assert_array_equal(getattr(s, name), getattr(before, name))  # the input is not modified
    if np.any(below):
        assert np.all(out.p[below, 2] == ground_z)
        np.testing.assert_array_equal(out.p[below, :2], before.p[below, :2])
        assert np.all(out.v[below] == 0.0) and np.all(out.w[below] == 0.0)
        np.testing.assert_allclose(out.R[below] @ E3, np.tile(E3, (int(below.sum()), 1)), atol=1e-15)  # level
        assert np.all(orthogonality_error(out.R[below]) < 1e-14)
        yaw_in = euler_zyx_from_rotation(before.R[below])[:, 2]
        yaw_out = euler_zyx_from_rotation(out.R[below])[:, 2]
        np.testing.assert_allclose(yaw_out, yaw_in, atol=1e-14)


def test_above_the_floor_the_state_is_returned_as_it_is() -> None:
    s = QuadState.from_arrays([[0.0, 0.0, 0.5], [1.0, 2.0, 0.0]])  # on the floor counts as above
    out, below = GroundContact(0.0).apply(s)
    assert out is s and below.tolist() == [False, False]


def test_rests_on_the_floor_until_the_thrust_exceeds_the_weight() -> None:
    ground_z = 0.1
    ground = GroundContact(ground_z)
    yaw = 0.7
    sim = RigidBodySim(QuadState.from_arrays([0.2, -0.3, 0.4], R=exp_so3([0.0, 0.0, yaw])), VEHICLE)
    landed_at = None
    for k in range(200):  # motors off: free fall from 0.3 m above the floor, then at rest on it
        sim.step(0.0, [2e-7, 0.0, 0.0], 0.01)
        rest, below = ground.apply(sim.state)
        if below[0]:
            sim.reset(rest, sim.t)
            landed_at = k if landed_at is None else landed_at
        s = sim.state
        assert s.p[0, 2] >= ground_z
    assert landed_at is not None and landed_at * 0.01 == pytest.approx(np.sqrt(2 * 0.3 / VEHICLE.gravity), abs=0.02)
    s = sim.state
    assert s.p[0].tolist() == [0.2, -0.3, ground_z] and s.v[0].tolist() == [0.0, 0.0, 0.0]
    assert euler_zyx_from_rotation(s.R[0])[2] == pytest.approx(yaw, abs=1e-12)
    for f in (0.5 * M_G, 0.999 * M_G):  # not enough to lift it: still resting, still at rest
        sim.step(f, np.zeros(3), 0.01)
        rest, below = ground.apply(sim.state)
        assert below[0]
        sim.reset(rest, sim.t)
        assert sim.state.p[0, 2] == ground_z and np.all(sim.state.v == 0.0)
    heights = []
    for _ in range(20):  # 1.2 m g lifts it off at the first step and it keeps climbing
        sim.step(1.2 * M_G, np.zeros(3), 0.01)
        rest, below = ground.apply(sim.state)
        assert not below[0] and rest is not None
        heights.append(sim.state.p[0, 2])
    assert heights[0] > ground_z and np.all(np.diff(heights) > 0)


def test_the_floor_height_must_be_a_finite_number() -> None:
    for bad in (float("nan"), float("inf"), "0", True):
        with pytest.raises(ParameterError) as exc:
            GroundContact(bad)  # type: ignore[arg-type]
        assert exc.value.field == "ground_z"
