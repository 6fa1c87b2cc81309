"""The Crazyflie's onboard loop (quadsafe_ros.crazyflie.onboard_firmware): what the firmware flies.

Checked: the setpoint is held as the radio delivers it; the estimate is the delayed pose
propagated with the estimated velocity and the gyro; each tick is controller_lee.c
(lee_firmware_control) on that estimate; and, closed with the rigid body and the mocap
and gyro models at the lab's loop (20 ms latency, 0.5 mm / 2 mrad noise, 0.01 rad/s gyro),
the loop hovers and tracks a certified trajectory within its bound L_p.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.control.velocity_estimator import VelocityEstimator
from quadsafe_ros.crazyflie import (
    FullStateSetpoint,
    OnboardFirmware,
    decode_full_state,
    encode_full_state,
    full_state_setpoint,
    hover_setpoint,
    lee_firmware_control,
    lee_firmware_gains,
)
from quadsafe_ros.errors import ParameterError
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.geometry.so3 import exp_so3
from quadsafe_ros.model.state import QuadState
from quadsafe_ros.sim import GyroModel, MocapMeasurementModel, RigidBodySim, clamp_to_motors
from quadsafe_ros.trajectories.bezier import PiecewiseBezier

LAB = load_scenario("lab")
V = LAB.vehicle
GAINS = ControlGains(kp=0.05, kv=0.03, kR=0.005, kw=0.001)  # thesis 5.1.2
FW = lee_firmware_gains(GAINS, V)
DT = 0.002


def exact_firmware(**kw: object) -> OnboardFirmware:
    return OnboardFirmware(FW, GyroModel(rng=np.random.default_rng(0)), **kw)  # type: ignore[arg-type]


def test_the_setpoint_is_held_as_the_radio_delivers_it() -> None:
    fw = exact_firmware()
    q = _unit((0.0, 0.0, 0.0998, 0.995))
    sp = FullStateSetpoint((0.12345, -0.5, 1.0), (0.1, 0.0, -0.0004), (0.0, 0.05, 0.0), q, (0.0, 0.0, 0.3))
    got = fw.receive_setpoint(sp)
    assert got == decode_full_state(encode_full_state(sp)) == fw.setpoint
    assert got.position[0] == 0.123 and got.velocity[2] == 0.0  # int16 mm, mm/s: the nearest unit
    assert exact_firmware(radio=False).receive_setpoint(sp) == sp
    assert fw.counts["setpoints"] == 1


def _unit(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    a = np.asarray(q) / np.linalg.norm(q)
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]))


def test_nothing_to_fly_before_a_setpoint_and_a_pose() -> None:
    fw = exact_firmware()
    assert fw.tick(0.0, np.zeros(3)) is None
    fw.receive_setpoint(hover_setpoint((0.0, 0.0, 1.0), 0.0))
    assert fw.tick(DT, np.zeros(3)) is None  # no pose yet: the estimate is unknown
    fw.receive_pose(2 * DT, 0.0, (0.0, 0.0, 1.0), np.eye(3))
    out = fw.tick(2 * DT, np.zeros(3))
    assert out is not None
    f, tau = out
    assert f == pytest.approx(V.mass * 9.81) and np.allclose(tau, 0.0)  # at the setpoint, at rest: hover


def test_the_estimate_is_the_delayed_pose_propagated_with_velocity_and_gyro() -> None:
    fw = exact_firmware(radio=False)
    w = np.array([0.2, -0.1, 0.4])  # a constant body rate, read exactly
    est = VelocityEstimator()
    R0 = exp_so3([0.05, 0.0, 0.3])
    for k in range(6):  # poses 10 ms apart, moving at 0.3 m/s in x, arriving 20 ms after measurement
        tm = 0.01 * k
        p = np.array([0.3 * tm, 0.0, 1.0])
        fw.receive_pose(tm + 0.02, tm, p, R0)
        ref = est.update(tm, p, R0)
    t_arr = 0.05 + 0.02
    fw.receive_setpoint(hover_setpoint((0.0, 0.0, 1.0), 0.0))
    for j in range(5):  # ticks until the next pose: propagated, never re-measured
        t = t_arr + j * DT
        assert fw.tick(t, w) is not None
        s = fw.last_estimate
        assert s is not None
        np.testing.assert_allclose(s.p[0], ref.p + ref.v * (t - t_arr), atol=1e-12)
        np.testing.assert_allclose(s.v[0], ref.v, atol=1e-12)
        np.testing.assert_allclose(s.R[0], R0 @ exp_so3(w * (t - t_arr)), atol=1e-12)  # exact for a constant rate
        np.testing.assert_array_equal(s.w[0], w)
    # Each tick is controller_lee.c on that estimate and the held setpoint.
    sp = fw.setpoint
    assert sp is not None and fw.last_output is not None
    ref_out = lee_firmware_control(fw.last_estimate, FW, sp.position, sp.velocity, sp.acceleration, 0.0, 0.0)
    np.testing.assert_array_equal(fw.last_output.torque, ref_out.torque)
    np.testing.assert_array_equal(fw.last_output.thrust, ref_out.thrust)
    # A new pose replaces the propagated attitude at once.
    fw.receive_pose(0.1, 0.08, (0.0, 0.0, 1.0), np.eye(3))
    fw.tick(0.1, w)
    assert fw.last_estimate is not None
    np.testing.assert_array_equal(fw.last_estimate.R[0], np.eye(3))


def test_the_yaw_comes_from_the_setpoint_quaternion_and_the_yaw_rate_from_its_body_rate() -> None:
    fw = exact_firmware(radio=False)
    fw.receive_pose(0.0, 0.0, (0.0, 0.0, 1.0), np.eye(3))
    fw.receive_setpoint(
        FullStateSetpoint((0.0, 0.0, 1.0), (0, 0, 0), (0, 0, 0), (0.0, 0.0, np.sin(0.2), np.cos(0.2)), (0.0, 0.0, 0.5))
    )
    fw.tick(0.0, np.zeros(3))
    assert fw.last_output is not None
    state = QuadState.from_arrays([0.0, 0.0, 1.0])
    ref = lee_firmware_control(state, FW, (0.0, 0.0, 1.0), (0, 0, 0), (0, 0, 0), 0.4, 0.5)
    np.testing.assert_allclose(fw.last_output.torque, ref.torque, atol=1e-15)
    np.testing.assert_allclose(fw.last_output.R_des, ref.R_des, atol=1e-12)


def test_bad_inputs_are_refused_by_name() -> None:
    with pytest.raises(ParameterError, match="^gains"):
        OnboardFirmware(GAINS, GyroModel(rng=np.random.default_rng(0)))  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="^gyro"):
        OnboardFirmware(FW, None)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="^firmware_rate"):
        exact_firmware(rate=0.0)
    fw = exact_firmware()
    with pytest.raises(ParameterError, match="^extpose.t_measured"):
        fw.receive_pose(0.0, 0.01, (0.0, 0.0, 1.0), np.eye(3))
    with pytest.raises(ParameterError, match="^setpoint"):
        fw.receive_setpoint((0.0, 0.0, 1.0))  # type: ignore[arg-type]


def fly_the_lab_loop(curve: PiecewiseBezier, hover_s: float, seed: int) -> tuple[list[float], list[float]]:
    """The onboard loop at the lab's LoopParams, closed in numpy: (hover errors, tracking errors)."""
    loop = LAB.loop
    rng = np.random.default_rng(seed)
    fw = OnboardFirmware(FW, GyroModel.from_error_bound(loop.gyro_noise, rng=np.random.default_rng([seed, 1])))
    mocap = MocapMeasurementModel(
        rng=rng, position_noise=loop.position_noise, attitude_noise=loop.attitude_noise, latency_s=loop.latency
    )
    p0 = curve.flat_output(0.0).p[0]
    sim = RigidBodySim(QuadState.from_arrays(p0), V, max_substep=DT)
    mocap.reset(sim.state, 0.0)
    per_pose = round(1.0 / (loop.pose_rate * DT))
    hover, tracking = [], []
    for i in range(round((hover_s + curve.duration + 0.5) / DT)):
        t = i * DT
        if i % per_pose == 0:
            sample = mocap.measure(t)
            if sample is not None:
                fw.receive_pose(t, sample.t, sample.p, sample.R)
            tt = t - hover_s
            sp = hover_setpoint(p0, 0.0) if tt < 0 else full_state_setpoint(curve, tt + loop.latency, V)
            fw.receive_setpoint(sp)
        out = fw.tick(t, sim.state.w[0])
        if out is not None:  # held (on a stand) until the firmware has its first pose, as the sim node
            sim.step(*clamp_to_motors(out[0], out[1], V, frame="x"), DT)
        mocap.record(t + DT, sim.state)
        tt = t + DT - hover_s
        desired = curve.flat_output(min(max(tt, 0.0), curve.duration)).p[0]
        (hover if tt < 0 else tracking).append(float(np.linalg.norm(sim.state.p[0] - desired)))
    return hover, tracking


@pytest.mark.slow
def test_closed_with_the_lab_loop_it_hovers_and_tracks_within_L_p() -> None:
    """Onboard, as on hardware: the firmware's Lee on gyro rates and the 20 ms old, noisy pose.
    The hover holds within millimetres and tracking stays inside the certified L_p (4.58)."""
    bounds = uniform_bounds(V, GAINS, 0.5468, 0.6124, LAB.limits.a_max, LAB.initial_set)
    a, b = np.array([-0.5, -0.5, 1.0]), np.array([-0.2, -0.6, 1.1])
    curve = PiecewiseBezier(np.array([a] * 5 + [b] * 5)[None], [3.0])
    hover, tracking = fly_the_lab_loop(curve, hover_s=1.0, seed=3)
    assert max(hover) < 0.005
    # Inside L_p; the firmware's Lee lacks (2.23)'s attitude feed-forward, so it lags a brisk
    # curve more than the thesis's law: about 5.6 cm here, about 0.1 mm for (2.23) itself.
    assert max(tracking) < bounds.L_p
