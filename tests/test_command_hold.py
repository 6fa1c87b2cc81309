"""The command path of the simulated vehicle (quadsafe_ros.sim.command_hold): hold, watchdog, motor clamp."""

from __future__ import annotations

import numpy as np
import pytest

from quadsafe_ros.errors import ParameterError
from quadsafe_ros.model.motor_mixing import pwm_command, pwm_to_wrench
from quadsafe_ros.model.vehicle import VehicleParams
from quadsafe_ros.sim import CommandHold, clamp_to_motors

VEHICLE = VehicleParams()
M_G = VEHICLE.mass * VEHICLE.gravity


def test_nothing_before_the_first_command_then_the_latest_is_held() -> None:
    hold = CommandHold(0.5)
    assert hold.output(0.0) is None and hold.output(10.0) is None and not hold.stale(10.0)
    assert hold.age(1.0) is None
    hold.receive(0.1, 0.3, [1e-4, 0.0, 0.0], t=0.1)
    for t in (0.1, 0.2, 0.6):
        out = hold.output(t)
        assert out is not None and out[0] == 0.3 and out[1].tolist() == [1e-4, 0.0, 0.0]
    hold.receive(0.15, 0.2, np.zeros(3), t=0.62)  # newer arrival, older stamp (out of order)
    out = hold.output(0.7)
    assert out is not None and out[0] == 0.2
    assert hold.stamp == 0.15 and hold.received_at == 0.62
    hold.receive(0.05, 0.2, np.zeros(3), t=0.63)
    assert hold.stamp == 0.15  # the newest stamp seen


def test_a_command_older_than_the_timeout_means_motors_off() -> None:
    hold = CommandHold(0.5)
    hold.receive(1.0, M_G, [0.0, 0.0, 1e-5], t=1.0)
    assert not hold.stale(1.5) and hold.output(1.5) == (M_G, hold.tau)  # exactly the timeout: still held
    assert hold.stale(1.5 + 1e-6)
    f, tau = hold.output(1.6) or (None, None)
    assert f == 0.0 and tau is not None and tau.tolist() == [0.0, 0.0, 0.0]
    assert hold.age(1.6) == pytest.approx(0.6)
    hold.receive(1.6, M_G, np.zeros(3), t=1.6)  # commands are back
    assert not hold.stale(1.6) and hold.output(1.6) is not None and hold.output(1.6)[0] == M_G  # type: ignore[index]


def test_cut_holds_zero_until_the_next_command() -> None:
    hold = CommandHold(0.5)
    hold.receive(0.0, 1.0, [1.0, 1.0, 1.0], t=0.0)
    hold.cut()
    out = hold.output(0.1)
    assert out is not None and out[0] == 0.0 and out[1].tolist() == [0.0, 0.0, 0.0]
    hold.receive(0.2, M_G, np.zeros(3), t=0.2)
    assert hold.output(0.2) is not None and hold.output(0.2)[0] == M_G  # type: ignore[index]


def test_the_timeout_must_be_positive() -> None:
    for bad in (0.0, -1.0, float("nan"), "0.5"):
        with pytest.raises(ParameterError) as exc:
            CommandHold(bad)  # type: ignore[arg-type]
        assert exc.value.field == "command_timeout_s"


@pytest.mark.parametrize("frame", ["x", "plus"])
def test_clamp_to_motors_is_the_pwm_path(frame: str) -> None:
    for f, tau in ((M_G, [1e-5, -2e-5, 3e-6]), (2.0, [0.0, 0.0, 0.0]), (0.0, [1e-3, 0.0, 0.0])):
        cmd = pwm_command(f, np.asarray(tau), VEHICLE, frame=frame)  # type: ignore[arg-type]
        f_ref, tau_ref = pwm_to_wrench(cmd.pwm, VEHICLE, frame=frame)  # type: ignore[arg-type]
        f_out, tau_out = clamp_to_motors(f, tau, VEHICLE, frame=frame)  # type: ignore[arg-type]
        assert isinstance(f_out, float) and f_out == float(f_ref)
        np.testing.assert_array_equal(tau_out, tau_ref)


def test_clamp_to_motors_caps_the_thrust_and_keeps_a_feasible_command() -> None:
    f_full = VEHICLE.pwm_max / VEHICLE.kappa_pwm  # all four motors at full PWM (thesis 5.3.3)
    f_out, tau_out = clamp_to_motors(2.0, np.zeros(3), VEHICLE, frame="x")
    assert f_out == pytest.approx(f_full, rel=1e-12) and np.allclose(tau_out, 0.0, atol=1e-12)
    # Within the motors' range only the PWM rounding remains: half a unit per motor.
    f_out, tau_out = clamp_to_motors(M_G, [1e-6, -1e-6, 0.0], VEHICLE, frame="x")
    assert f_out == pytest.approx(M_G, abs=0.5 / VEHICLE.kappa_pwm + 1e-12)
