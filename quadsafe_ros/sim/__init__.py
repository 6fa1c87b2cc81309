"""The simulator (thesis 5.1): the quadrotor (2.5)-(2.8) under the geometric controller (2.23).

Offline, :func:`simulate` integrates N closed-loop runs at once (the validation of
5.1.4, and the Monte Carlo check of the certificate). In the software-in-the-loop graph
the sim node steps one vehicle under the commands it receives (:class:`RigidBodySim`),
through the models here of the Crazyflie's command path, the floor and the
motion-capture system; the node itself only wires parameters, timers and topics to them.
All numpy: scipy.integrate (the "rk45" integrator, ~0.4 s to import) is imported by the
first "rk45" run only.

closed_loop: the batched closed loop
    simulate                N runs under (2.23), "lie_rk4" or "rk45"; a failing run stops alone
    DEFAULT_RECORD_DT       the default record interval [s]
result: what a simulation returns
    SimResult               states, errors (2.17)-(2.20), Psi (2.39), inputs, drift, failures
integrators: the time steppers
    lie_rk4_step            one RKMK4 step of (2.5)-(2.8); R stays on SO(3)
    INTEGRATORS             "lie_rk4", "rk45" (scipy's RK45, as the thesis's MATLAB runs, 5.1.4)
    AccelField              what a step evaluates: v_dot (2.6) and omega_dot (2.8) at its nodes
input_hooks: what the plant receives instead of the controller's command
    InputHook               (t, f, tau) -> (f, tau)
    motor_saturation        the PWM path of the Crazyflie's motors (thesis 5.3.3)
batch: ``simulate(..., workers=k)``, forked processes writing into shared memory (no public names)
rigid_body: the stepping API of the sim node
    RigidBodySim            a vehicle (or a batch) under a held (f, tau), integrated as simulate does
command_hold: the command path of the simulated vehicle
    CommandHold             zero-order hold of the latest command, with the firmware's setpoint watchdog
    clamp_to_motors         what four clamped motors deliver of (f, tau) (thesis 5.3.3)
ground_contact: the floor
    GroundContact           never below it; at rest on it, level, until the thrust lifts the vehicle
measurement: the motion-capture system
    MocapMeasurementModel   poses from the true states: noise, exact latency, dropouts (a seeded Generator)
    MocapSample             one reported pose
sampled_loop: the loop as flown (issue 11), N runs at once
    simulate_loop           zero-order hold, exact latency, bounded mocap/gyro errors, the estimator;
                            offboard (2.23) or onboard (the firmware's controller at its own rate)
    FullStateTarget         a full-state setpoint as the firmware reads it; full_state_targets
    OnboardLaw, OffboardLaw the controllers it takes (the firmware's Lee is handed in by the caller)
    DEFAULT_MAX_STEP        the longest integration sub-step between two events [s]
loop_measurement: what that loop measures
    BoundedNoise            errors within the declared bounds, one Generator per run
    NOISE_DISTRIBUTIONS     "uniform", "truncated_normal"
loop_timeline: the event times of that loop (no public names)
    TIME_TOL                two times closer than this are one instant
gyro: the vehicle's rate gyro
    GyroModel               body rates + bias + noise within a bound, for N runs (N = 1: one vehicle):
                            from_error_bound (a real gyro: walk, clipped white noise), within_bound
                            (errors sampled in the bound, the certificate's runs)
(The Crazyflie's onboard firmware that reads the gyro is in the crazyflie chapter:
quadsafe_ros.crazyflie.onboard_firmware.)
"""

from quadsafe_ros.sim.closed_loop import DEFAULT_RECORD_DT, simulate
from quadsafe_ros.sim.command_hold import CommandHold, clamp_to_motors
from quadsafe_ros.sim.ground_contact import GroundContact
from quadsafe_ros.sim.gyro import GyroModel
from quadsafe_ros.sim.input_hooks import InputHook, motor_saturation
from quadsafe_ros.sim.integrators import INTEGRATORS, AccelField, lie_rk4_step
from quadsafe_ros.sim.loop_measurement import NOISE_DISTRIBUTIONS, BoundedNoise
from quadsafe_ros.sim.measurement import TIME_TOL, MocapMeasurementModel, MocapSample
from quadsafe_ros.sim.result import SimResult
from quadsafe_ros.sim.rigid_body import RigidBodySim
from quadsafe_ros.sim.sampled_loop import (
    DEFAULT_MAX_STEP,
    FullStateTarget,
    OffboardLaw,
    OnboardLaw,
    full_state_targets,
    simulate_loop,
)

__all__ = [
    # closed_loop
    "simulate",
    "DEFAULT_RECORD_DT",
    # result
    "SimResult",
    # integrators
    "lie_rk4_step",
    "INTEGRATORS",
    "AccelField",
    # input_hooks
    "InputHook",
    "motor_saturation",
    # rigid_body
    "RigidBodySim",
    # command_hold
    "CommandHold",
    "clamp_to_motors",
    # ground_contact
    "GroundContact",
    # measurement
    "MocapMeasurementModel",
    "MocapSample",
    # sampled_loop
    "simulate_loop",
    "FullStateTarget",
    "full_state_targets",
    "OnboardLaw",
    "OffboardLaw",
    "DEFAULT_MAX_STEP",
    # loop_measurement
    "BoundedNoise",
    "NOISE_DISTRIBUTIONS",
    "TIME_TOL",
    # gyro
    "GyroModel",
]
