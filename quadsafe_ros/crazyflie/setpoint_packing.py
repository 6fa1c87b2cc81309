"""Full-state setpoints for the Crazyflie from differential flatness, and their radio packing.

The onboard mode of the link streams, at trajectory time t, the flat states of thesis 2.5
(eqs 2.44-2.63 via :func:`quadsafe_ros.model.flatness.flat_states`): position p_d, velocity v_d,
acceleration a_d, attitude R (2.45) as a quaternion and body rates omega (2.53, 2.54, 2.63).

cflib's ``Commander.send_full_state_setpoint(pos, vel, acc, orientation, rollrate,
pitchrate, yawrate)`` packs them as ``struct.pack('<BhhhhhhhhhIhhh', 6, ...)`` with every
value ``int(v * 1000)`` and the quaternion compressed to 32 bits (smallest three, 9 bits
each: ``cflib/utils/encoding.py``). The firmware (``crtp_commander_generic.c``,
``fullStateDecoder``) reads position in mm, velocity in mm/s, acceleration in mm/s^2 and
the rates in **milliradians/s**, so the rates must be passed to cflib in rad/s (its
docstring says degrees/s, but only rad/s times 1000 is what the firmware decodes).

Consequences, enforced here:

- every value must satisfy -32768 <= int(1000 v) <= 32767, i.e. |p| < 32.768 m,
  |v| < 32.768 m/s, |a| < 32.768 m/s^2, |omega| < 32.768 rad/s. Out of range, cflib's
  ``struct.pack`` raises, and a hand-rolled packer would wrap around: both are refused
  here first with a :class:`SetpointRangeError` naming the field;
- ``int()`` truncates toward zero (up to 1 mm of error); :meth:`FullStateSetpoint.cflib_args`
  pre-biases each value by half a unit so that cflib's truncation yields the nearest
  integer: the quantisation error is at most 0.5 mm, 0.5 mm/s, 0.5 mm/s^2, 0.5 mrad/s;
- the quaternion loses about 1.4e-3 per component (9 bits over [0, 1/sqrt 2]).

:func:`decode_full_state` is the firmware's decoder (incl. ``quatdecompress`` of
``quatcompress.h``), used by the loopback tests to check what arrives;
:func:`encode_full_state` is the packet cflib builds from :meth:`FullStateSetpoint.cflib_args`
(with ``quatcompress``, :func:`compress_quaternion`), so ``decode_full_state(encode_full_state(sp))``
is what the firmware receives of ``sp`` (the simulated radio of the onboard mode).

Two setpoints of the onboard failsafe (the ground's counterpart of the link's ``land``):
:func:`landing_setpoint` descends from where the failsafe began to the floor along a
rest-to-rest curve (peak speed at most ``LANDING_SPEED``, 0.5 m/s, by default), and :func:`idle_setpoint` holds the vehicle on the floor with the
desired acceleration -g e3, for which the firmware's Lee law commands zero thrust at rest
there (``F_d = acc_d + g e3 + feedback``): the motors idle.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from quadsafe_ros.control.abort import LANDING_SPEED, SMOOTHSTEP9_PEAK  # the abort lands the same way
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.geometry.so3 import quaternion_from_rotation
from quadsafe_ros.model.flatness import flat_states
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.trajectories.flat_output import DesiredTrajectory, FlatOutput
from quadsafe_ros.trajectories.reference import Polynomial
from quadsafe_ros.values import finite_number, vec3

__all__ = [
    "INT16_MIN",
    "INT16_MAX",
    "FULL_STATE_TYPE",
    "FULL_STATE_FORMAT",
    "SetpointRangeError",
    "FullStateSetpoint",
    "full_state_setpoint",
    "full_state_from_flat",
    "packed_values",
    "decode_full_state",
    "decompress_quaternion",
    "compress_quaternion",
    "encode_full_state",
    "hover_setpoint",
    "landing_setpoint",
    "landing_duration",
    "LANDING_SPEED",
    "idle_setpoint",
]

INT16_MIN = -32768
INT16_MAX = 32767
FULL_STATE_TYPE = 6
"""Packet type of the full-state setpoint on the generic commander port (crtp_commander_generic.c)."""
FULL_STATE_FORMAT = "<BhhhhhhhhhIhhh"
"""The payload layout cflib packs (type, x, y, z, vx, vy, vz, ax, ay, az, quat, rates)."""

_SQRT1_2 = 1.0 / math.sqrt(2.0)  # M_SQRT1_2 of quatcompress.h
_FIELDS = ("position", "velocity", "acceleration", "body_rate")
_UNITS = {"position": "m", "velocity": "m/s", "acceleration": "m/s^2", "body_rate": "rad/s"}


class SetpointRangeError(ParameterError):
    """A setpoint value that the int16 packing cannot carry (it would be refused by cflib or wrap)."""


@dataclass(frozen=True)
class FullStateSetpoint:
    """One full-state setpoint in SI units, world frame (ENU) except ``body_rate`` (body frame).

    ``quaternion`` is (x, y, z, w), unit. Construction validates finiteness and the packing
    range, so an instance can always be sent.
    """

    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    acceleration: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    body_rate: tuple[float, float, float]

    def __post_init__(self) -> None:
        for name in _FIELDS:
            vec = getattr(self, name)
            if len(vec) != 3:
                raise ParameterError(f"setpoint.{name}", f"needs 3 values, got {len(vec)}")
            for axis, v in zip("xyz", vec, strict=True):
                _check_packable(f"setpoint.{name}.{axis}", v, _UNITS[name])
        q = self.quaternion
        if len(q) != 4 or not all(math.isfinite(c) for c in q):
            raise ParameterError("setpoint.quaternion", f"needs 4 finite values, got {q!r}")
        if abs(math.sqrt(sum(c * c for c in q)) - 1.0) > 1e-6:
            raise ParameterError("setpoint.quaternion", f"is not a unit quaternion: {q!r}")

    def cflib_args(self) -> tuple[list[float], list[float], list[float], list[float], float, float, float]:
        """Arguments for ``Commander.send_full_state_setpoint`` (rates in rad/s: see the module docstring),
        biased so that cflib's ``int(1000 v)`` gives the nearest integer."""
        pos, vel, acc = (
            [_nearest_for_truncation(v) for v in vec] for vec in (self.position, self.velocity, self.acceleration)
        )
        rr, pr, yr = (_nearest_for_truncation(v) for v in self.body_rate)
        return pos, vel, acc, list(self.quaternion), rr, pr, yr


def _check_packable(name: str, value: float, unit: str) -> None:
    v = float(value)
    if not math.isfinite(v):
        raise SetpointRangeError(name, f"is not finite ({v}); refusing to command the vehicle")
    n = round(v * 1000.0)
    if not INT16_MIN <= n <= INT16_MAX:
        raise SetpointRangeError(
            name,
            f"{v:g} {unit} is outside what the int16 packing carries "
            f"([{INT16_MIN / 1000:g}, {INT16_MAX / 1000:g}] {unit}); refusing rather than wrapping",
        )


def _nearest_for_truncation(v: float) -> float:
    """A value whose ``int(1000 x)`` is round(1000 v): half a unit away from zero, towards v's side."""
    n = round(float(v) * 1000.0)
    if n == 0:
        return 0.0
    return (n + math.copysign(0.5, n)) / 1000.0


def packed_values(sp: FullStateSetpoint) -> tuple[int, ...]:
    """The integers cflib puts on the wire for ``sp`` (x..az, then the three rates; quaternion excluded)."""
    pos, vel, acc, _, rr, pr, yr = sp.cflib_args()
    return tuple(int(v * 1000) for v in (*pos, *vel, *acc, rr, pr, yr))


def full_state_from_flat(flat: FlatOutput, vehicle: VehicleParams) -> list[FullStateSetpoint]:
    """Full-state setpoints of K flat-output samples (2.44-2.63); FlatnessSingularity where none exists."""
    fs = flat_states(flat, vehicle)
    q = quaternion_from_rotation(fs.R)
    out = []
    for k in range(flat.k):
        out.append(
            FullStateSetpoint(
                position=_t3(fs.p[k]),
                velocity=_t3(fs.v[k]),
                acceleration=_t3(flat.a[k]),
                quaternion=(float(q[k, 0]), float(q[k, 1]), float(q[k, 2]), float(q[k, 3])),
                body_rate=_t3(fs.omega[k]),
            )
        )
    return out


def _t3(v: ArrayLike) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float).reshape(3)
    return (float(a[0]), float(a[1]), float(a[2]))


def full_state_setpoint(trajectory: DesiredTrajectory, t: float, vehicle: VehicleParams) -> FullStateSetpoint:
    """The setpoint at trajectory time ``t``: the flat states of p_d(t), psi_d(t).

    Before 0 the start is held, after ``duration`` the final point (at rest, yaw kept):
    a setpoint stream never extrapolates the polynomial.
    """
    tf = float(t)
    if not math.isfinite(tf):
        raise ParameterError("t", f"trajectory time is not finite: {t!r}")
    duration = float(trajectory.duration)
    if 0.0 <= tf <= duration:
        flat = trajectory.flat_output(np.array([tf]))
    else:
        end = trajectory.flat_output(np.array([min(max(tf, 0.0), duration)]))
        flat = FlatOutput.constant(end.p[0], float(end.psi[0]))
    return full_state_from_flat(flat, vehicle)[0]


def compress_quaternion(q: Sequence[float]) -> int:
    """``quatcompress`` of quatcompress.h (cflib's ``compress_quaternion``): 32 bits from (x, y, z, w).

    The largest component is dropped (its index in the top two bits, its sign folded into
    the others), the other three are sent as 9-bit magnitudes over [0, 1/sqrt 2] with a sign bit.
    """
    qa = np.asarray(q, dtype=float).reshape(4)
    n = float(np.linalg.norm(qa))
    if not (math.isfinite(n) and n > 0.0):
        raise ParameterError("quaternion", f"cannot compress {qa.tolist()}")
    qa = qa / n
    i_largest = int(np.argmax(np.abs(qa)))  # the first of equal magnitudes, as the C loop
    negate = bool(qa[i_largest] < 0)
    comp = i_largest
    for i in range(4):
        if i != i_largest:
            negbit = int(bool(qa[i] < 0) ^ negate)
            mag = int(((1 << 9) - 1) * (abs(float(qa[i])) / _SQRT1_2) + 0.5)
            comp = (comp << 10) | (negbit << 9) | mag
    return comp


def encode_full_state(sp: FullStateSetpoint) -> bytes:
    """The generic-commander payload cflib's ``send_full_state_setpoint(*sp.cflib_args())`` sends."""
    values = packed_values(sp)
    return struct.pack(FULL_STATE_FORMAT, FULL_STATE_TYPE, *values[:9], compress_quaternion(sp.quaternion), *values[9:])


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def hover_setpoint(position: ArrayLike, yaw: float) -> FullStateSetpoint:
    """At rest at ``position`` [m] with heading ``yaw`` [rad]."""
    p = vec3("setpoint.position", np.asarray(position, dtype=float).reshape(-1))
    y = finite_number("setpoint.yaw", yaw)
    return FullStateSetpoint(p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), _yaw_quaternion(y), (0.0, 0.0, 0.0))


def landing_duration(start_z: float, floor_z: float, duration: float, max_speed: float = LANDING_SPEED) -> float:
    """How long :func:`landing_setpoint` takes: ``duration``, longer if needed to stay under ``max_speed``."""
    h = max(finite_number("landing.start_z", start_z) - finite_number("landing.floor_z", floor_z), 0.0)
    d = finite_number("landing.duration", duration, nonneg=True)
    return max(d, SMOOTHSTEP9_PEAK * h / finite_number("landing.max_speed", max_speed, positive=True))


def landing_setpoint(
    start: ArrayLike,
    yaw: float,
    floor_z: float,
    duration: float,
    t: float,
    vehicle: VehicleParams,
    max_speed: float = LANDING_SPEED,
) -> FullStateSetpoint:
    """The landing at time ``t`` [s] since it began: from ``start`` straight down to ``floor_z``.

    A rest-to-rest curve (:meth:`Polynomial.rest_to_rest`, C^4) keeping x, y and the yaw, over
    :func:`landing_duration` (at least ``duration``, peak speed at most ``max_speed``); after
    it, the floor point at rest. A start at or below the floor lands in place.
    """
    a = np.asarray(vec3("landing.start", np.asarray(start, dtype=float).reshape(-1)), dtype=float)
    z = finite_number("landing.floor_z", floor_z)
    b = np.array([a[0], a[1], min(z, float(a[2]))])
    T = landing_duration(float(a[2]), z, duration, max_speed)
    if T <= 0.0:
        return hover_setpoint(b, yaw)
    curve = Polynomial.rest_to_rest(a, b, T, yaw, yaw)
    return full_state_setpoint(curve, t, vehicle)


def idle_setpoint(position: ArrayLike, yaw: float, gravity: float) -> FullStateSetpoint:
    """On the floor at ``position`` with acceleration -g e3: the Lee law's thrust is zero at rest there."""
    p = vec3("setpoint.position", np.asarray(position, dtype=float).reshape(-1))
    g = finite_number("gravity", gravity, positive=True)
    return FullStateSetpoint(
        p, (0.0, 0.0, 0.0), (0.0, 0.0, -g), _yaw_quaternion(finite_number("yaw", yaw)), (0.0, 0.0, 0.0)
    )


def decompress_quaternion(comp: int) -> tuple[float, float, float, float]:
    """``quatdecompress`` of the firmware's quatcompress.h: (x, y, z, w) from 32 bits."""
    small_max = 1.0 / math.sqrt(2.0)
    mask = (1 << 9) - 1
    i_largest = comp >> 30
    q = [0.0, 0.0, 0.0, 0.0]
    sum_squares = 0.0
    for i in (3, 2, 1, 0):
        if i != i_largest:
            mag = comp & mask
            negbit = (comp >> 9) & 0x1
            comp >>= 10
            q[i] = small_max * mag / mask * (-1.0 if negbit else 1.0)
            sum_squares += q[i] * q[i]
    q[i_largest] = math.sqrt(max(0.0, 1.0 - sum_squares))
    return (q[0], q[1], q[2], q[3])


def decode_full_state(payload: bytes | Sequence[int]) -> FullStateSetpoint:
    """The firmware's ``fullStateDecoder``: a generic-commander payload (type byte first) -> SI setpoint."""
    data = bytes(payload)
    if len(data) != struct.calcsize(FULL_STATE_FORMAT):
        raise ParameterError(
            "payload", f"a full-state setpoint has {struct.calcsize(FULL_STATE_FORMAT)} bytes, got {len(data)}"
        )
    typ, x, y, z, vx, vy, vz, ax, ay, az, quat, rr, pr, yr = struct.unpack(FULL_STATE_FORMAT, data)
    if typ != FULL_STATE_TYPE:
        raise ParameterError("payload", f"packet type {typ} is not a full-state setpoint ({FULL_STATE_TYPE})")
    q = decompress_quaternion(quat)
    n = math.sqrt(sum(c * c for c in q))
    return FullStateSetpoint(
        position=(x / 1000.0, y / 1000.0, z / 1000.0),
        velocity=(vx / 1000.0, vy / 1000.0, vz / 1000.0),
        acceleration=(ax / 1000.0, ay / 1000.0, az / 1000.0),
        quaternion=(q[0] / n, q[1] / n, q[2] / n, q[3] / n),
        body_rate=(rr / 1000.0, pr / 1000.0, yr / 1000.0),
    )
