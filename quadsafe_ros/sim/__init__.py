"""sim."""

from quadsafe_ros.sim.closed_loop import DEFAULT_RECORD_DT, simulate
from quadsafe_ros.sim.command_hold import CommandHold, clamp_to_motors
from quadsafe_ros.sim.ground_contact import GroundContact
from quadsafe_ros.sim.input_hooks import InputHook, motor_saturation
from quadsafe_ros.sim.integrators import INTEGRATORS, AccelField, lie_rk4_step
from quadsafe_ros.sim.measurement import MocapMeasurementModel, MocapSample
from quadsafe_ros.sim.result import SimResult
from quadsafe_ros.sim.rigid_body import RigidBodySim

__all__ = [
    "DEFAULT_RECORD_DT",
    "INTEGRATORS",
    "AccelField",
    "CommandHold",
    "GroundContact",
    "InputHook",
    "MocapMeasurementModel",
    "MocapSample",
    "RigidBodySim",
    "SimResult",
    "clamp_to_motors",
    "lie_rk4_step",
    "motor_saturation",
    "simulate",
]
