"""Full-state setpoints: flat states at time t, and what cflib really puts on the radio.

The packing checks run cflib's own Commander.send_full_state_setpoint (the packet it
builds is captured at the link, the layer below) and decode it as the firmware does
(crtp_commander_generic.c fullStateDecoder, quatcompress.h).
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.crazyflie.firmware_gains import lee_firmware_control, lee_firmware_gains
from quadsafe_ros.crazyflie.setpoint_packing import (
    FULL_STATE_FORMAT,
    LANDING_SPEED,
    FullStateSetpoint,
    SetpointRangeError,
    compress_quaternion,
    decode_full_state,
    decompress_quaternion,
    encode_full_state,
    full_state_setpoint,
    hover_setpoint,
    idle_setpoint,
    landing_duration,
    landing_setpoint,
    packed_values,
)
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import exp_so3, quaternion_from_rotation, rotation_from_quaternion
from quadsafe_ros.model.flatness import flat_states
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.trajectories.reference import Circle


class _CapturingCf:
    """The two attributes cflib's Commander touches on a Crazyflie: send_packet and platform."""

    class _Platform:
        def get_protocol_version(self) -> int:
            return 12

    def __init__(self) -> None:
        self.packets: list[Any] = []
        self.platform = self._Platform()

    def send_packet(self, pk: Any) -> None:
        self.packets.append(pk)


def _cflib_payload(sp: FullStateSetpoint) -> tuple[int, int, bytes]:
    commander_mod = pytest.importorskip("cflib.crazyflie.commander", reason="cflib (extra 'hardware') not installed")
    cf = _CapturingCf()
    commander_mod.Commander(cf).send_full_state_setpoint(*sp.cflib_args())
    (pk,) = cf.packets
    return pk.port, pk.channel, bytes(pk.data)


def _unit_quaternion(v: np.ndarray) -> tuple[float, float, float, float]:
    q = quaternion_from_rotation(exp_so3(v))
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def test_setpoint_is_the_flat_state_of_the_trajectory() -> None:
    traj = Circle(center=(0.0, 0.0), radius=0.5, period=6.0, height=1.0, psi=0.3, ramp=2.0)
    for t in (0.0, 1.3, 4.0, traj.duration):
        sp = full_state_setpoint(traj, t, CRAZYFLIE_21)
        flat = traj.flat_output(np.array([t]))
        fs = flat_states(flat, CRAZYFLIE_21)
        np.testing.assert_allclose(sp.position, flat.p[0], atol=1e-15)
        np.testing.assert_allclose(sp.velocity, flat.v[0], atol=1e-15)
        np.testing.assert_allclose(sp.acceleration, flat.a[0], atol=1e-15)
        np.testing.assert_allclose(rotation_from_quaternion(sp.quaternion), fs.R[0], atol=1e-12)
        np.testing.assert_allclose(sp.body_rate, fs.omega[0], atol=1e-15)


def test_outside_the_trajectory_the_end_points_are_held_at_rest() -> None:
    traj = Circle(center=(0.0, 0.0), radius=0.5, period=6.0, height=1.0, psi=0.3, ramp=2.0)
    before = full_state_setpoint(traj, -5.0, CRAZYFLIE_21)
    after = full_state_setpoint(traj, traj.duration + 5.0, CRAZYFLIE_21)
    np.testing.assert_allclose(before.position, traj.flat_output(np.array([0.0])).p[0], atol=1e-15)
    np.testing.assert_allclose(after.position, traj.flat_output(np.array([traj.duration])).p[0], atol=1e-12)
    for sp in (before, after):
        assert sp.velocity == (0.0, 0.0, 0.0) and sp.acceleration == (0.0, 0.0, 0.0) and sp.body_rate == (0.0, 0.0, 0.0)
        np.testing.assert_allclose(rotation_from_quaternion(sp.quaternion), exp_so3(np.array([0, 0, 0.3])), atol=1e-12)
    with pytest.raises(ParameterError, match=r"^t:"):
        full_state_setpoint(traj, float("nan"), CRAZYFLIE_21)


def test_cflib_packet_decodes_to_the_setpoint_within_half_a_unit() -> None:
    sp = FullStateSetpoint(
        position=(1.2344, -0.0006, 2.0),
        velocity=(0.1239, 0.0, -0.75),
        acceleration=(0.0, 0.0101, -9.0),
        quaternion=_unit_quaternion(np.array([0.1, -0.2, 0.7])),
        body_rate=(0.5, -1.25, 3.0),
    )
    port, channel, payload = _cflib_payload(sp)
    assert (port, channel) == (7, 0)  # COMMANDER_GENERIC, setpoint channel
    assert struct.unpack(FULL_STATE_FORMAT, payload)[0] == 6
    got = decode_full_state(payload)
    for name in ("position", "velocity", "acceleration", "body_rate"):
        np.testing.assert_allclose(getattr(got, name), getattr(sp, name), atol=0.5e-3 + 1e-12, err_msg=name)
    # nearest, not truncated: 1.2344 -> 1234 mm, -0.0006 -> -1 mm (cflib's int() alone gives 1234 and 0)
    assert got.position[:2] == (1.234, -0.001)
    # the rates travel as milliradians/s: 0.5 rad/s is 500 on the wire
    assert struct.unpack(FULL_STATE_FORMAT, payload)[11:] == (500, -1250, 3000)
    np.testing.assert_allclose(
        rotation_from_quaternion(got.quaternion), rotation_from_quaternion(sp.quaternion), atol=4e-3
    )


finite = st.floats(-32.7674, 32.7674, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(vals=st.lists(finite, min_size=12, max_size=12), rot=st.lists(st.floats(-3, 3), min_size=3, max_size=3))
def test_any_packable_setpoint_arrives_to_half_a_unit(vals: list[float], rot: list[float]) -> None:
    sp = FullStateSetpoint(
        tuple(vals[0:3]), tuple(vals[3:6]), tuple(vals[6:9]), _unit_quaternion(np.array(rot)), tuple(vals[9:12])
    )  # type: ignore[arg-type]
    ints = packed_values(sp)
    assert ints == tuple(round(v * 1000) for v in vals)
    got = decode_full_state(_cflib_payload(sp)[2])
    flat = (*got.position, *got.velocity, *got.acceleration, *got.body_rate)
    np.testing.assert_allclose(flat, vals, atol=0.5e-3 + 1e-9)


@settings(max_examples=100, deadline=None)
@given(
    field=st.sampled_from(["position", "velocity", "acceleration", "body_rate"]),
    axis=st.integers(0, 2),
    value=st.one_of(st.floats(32.768, 1e300), st.floats(-1e300, -32.769), st.just(math.nan), st.just(math.inf)),
)
def test_unpackable_values_are_refused_never_wrapped(field: str, axis: int, value: float) -> None:
    kwargs: dict[str, Any] = {
        "position": [0.0, 0.0, 1.0],
        "velocity": [0.0] * 3,
        "acceleration": [0.0] * 3,
        "body_rate": [0.0] * 3,
        "quaternion": (0.0, 0.0, 0.0, 1.0),
    }
    kwargs[field][axis] = value
    kwargs = {k: tuple(v) for k, v in kwargs.items()}
    with pytest.raises(SetpointRangeError, match=rf"setpoint\.{field}\.{'xyz'[axis]}"):
        FullStateSetpoint(**kwargs)


def test_range_edges() -> None:
    q = (0.0, 0.0, 0.0, 1.0)
    edge = FullStateSetpoint((32.767, -32.768, 0.0), (0.0,) * 3, (0.0,) * 3, q, (0.0,) * 3)  # type: ignore[arg-type]
    assert packed_values(edge)[:2] == (32767, -32768)
    with pytest.raises(SetpointRangeError, match=r"position\.x.*refusing rather than wrapping"):
        FullStateSetpoint((32.7676, 0.0, 0.0), (0.0,) * 3, (0.0,) * 3, q, (0.0,) * 3)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="setpoint.quaternion.*unit"):
        FullStateSetpoint((0.0,) * 3, (0.0,) * 3, (0.0,) * 3, (0.0, 0.0, 0.0, 2.0), (0.0,) * 3)  # type: ignore[arg-type]


@settings(max_examples=200, deadline=None)
@given(rot=st.lists(st.floats(-3.2, 3.2), min_size=3, max_size=3))
def test_quaternion_compression_round_trip(rot: list[float]) -> None:
    """cflib's compress_quaternion followed by the firmware's quatdecompress: the same rotation to < 0.3 deg.

    Each small component is quantised to (1/sqrt 2) / 511 / 2 = 6.9e-4; the recomputed largest
    one amplifies that, and about 0.2 deg is the worst seen over random rotations."""
    encoding = pytest.importorskip("cflib.utils.encoding", reason="cflib (extra 'hardware') not installed")
    R = exp_so3(np.array(rot))
    q = quaternion_from_rotation(R)
    back = np.array(decompress_quaternion(int(encoding.compress_quaternion(list(q)))))
    Rb = rotation_from_quaternion(back / np.linalg.norm(back))
    angle = math.acos(max(-1.0, min(1.0, (np.trace(R.T @ Rb) - 1.0) / 2.0)))
    assert angle < math.radians(0.3)


def test_decoder_refuses_other_packets() -> None:
    with pytest.raises(ParameterError, match="payload"):
        decode_full_state(b"\x06\x00")
    with pytest.raises(ParameterError, match="type 0"):
        decode_full_state(struct.pack(FULL_STATE_FORMAT, 0, *([0] * 9), 0, 0, 0, 0))


@settings(max_examples=150, deadline=None)
@given(vals=st.lists(finite, min_size=12, max_size=12), rot=st.lists(st.floats(-3.2, 3.2), min_size=3, max_size=3))
def test_encode_full_state_is_the_packet_cflib_sends(vals: list[float], rot: list[float]) -> None:
    """Byte for byte what cflib's Commander builds, quatcompress included (the simulated radio)."""
    sp = FullStateSetpoint(
        tuple(vals[0:3]), tuple(vals[3:6]), tuple(vals[6:9]), _unit_quaternion(np.array(rot)), tuple(vals[9:12])
    )  # type: ignore[arg-type]
    assert encode_full_state(sp) == _cflib_payload(sp)[2]
    encoding = pytest.importorskip("cflib.utils.encoding")
    assert compress_quaternion(sp.quaternion) == encoding.compress_quaternion(list(sp.quaternion))


def test_compress_refuses_a_zero_quaternion() -> None:
    with pytest.raises(ParameterError, match="^quaternion"):
        compress_quaternion((0.0, 0.0, 0.0, 0.0))


def test_hover_landing_and_idle_setpoints() -> None:
    hover = hover_setpoint((0.1, -0.2, 1.0), 0.4)
    assert hover.velocity == hover.acceleration == hover.body_rate == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(rotation_from_quaternion(hover.quaternion), exp_so3(np.array([0, 0, 0.4])), atol=1e-12)
    # The landing: straight down to the floor, rest to rest, never faster than LANDING_SPEED.
    start = np.array([0.3, 0.2, 1.2])
    T = landing_duration(1.2, 0.0, 2.0)
    assert pytest.approx(max(2.0, 315 / 128 * 1.2 / LANDING_SPEED)) == T
    assert landing_duration(1.2, 0.0, 10.0) == 10.0 and landing_duration(-0.1, 0.0, 0.0) == 0.0
    speeds = []
    for t in np.linspace(0.0, T, 60):
        sp = landing_setpoint(start, 0.4, 0.0, 2.0, float(t), CRAZYFLIE_21)
        assert sp.position[:2] == pytest.approx((0.3, 0.2)) and 0.0 <= sp.position[2] <= 1.2
        speeds.append(abs(sp.velocity[2]))
    assert max(speeds) <= LANDING_SPEED + 1e-9
    end = landing_setpoint(start, 0.4, 0.0, 2.0, T + 1.0, CRAZYFLIE_21)
    assert end.position == pytest.approx((0.3, 0.2, 0.0)) and end.velocity == (0.0, 0.0, 0.0)
    assert landing_setpoint((0.0, 0.0, -0.5), 0.0, 0.0, 2.0, 0.0, CRAZYFLIE_21).position == (0.0, 0.0, -0.5)
    # Idle on the floor: the firmware's Lee law commands zero thrust at rest there.
    idle = idle_setpoint((0.3, 0.2, 0.0), 0.4, CRAZYFLIE_21.gravity)
    fw = lee_firmware_gains(ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001), CRAZYFLIE_21)
    out = lee_firmware_control(
        QuadState.from_arrays([0.3, 0.2, 0.0], R=exp_so3(np.array([0, 0, 0.4]))),
        fw,
        idle.position,
        idle.velocity,
        idle.acceleration,
        0.4,
    )
    assert abs(float(out.thrust[0])) < 1e-12
    with pytest.raises(ParameterError, match="^landing.duration"):
        landing_setpoint(start, 0.0, 0.0, -1.0, 0.0, CRAZYFLIE_21)
