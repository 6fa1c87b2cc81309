"""The Crazyflie firmware's side of the interface (bitcraze/crazyflie-firmware), as pure functions.

Firmware gain mapping (:mod:`~quadsafe_ros.crazyflie.firmware_gains`)
    lee_firmware_gains, LeeFirmwareGains     certified SI gains (2.23) -> ``ctrlLee.*`` parameters
    certified_gains_from_lee                 the inverse, to check a vehicle's parameters
    lee_firmware_control, LeeFirmwareOutput  the firmware's Lee controller (controller_lee.c), for checks
    LEE_CONTROLLER, FIRMWARE_GRAVITY
Legacy PWM packets (:mod:`~quadsafe_ros.crazyflie.pwm_packet`)
    legacy_pwm_packet                        four motor PWMs in the modified firmware's packet
Full-state setpoints (:mod:`~quadsafe_ros.crazyflie.setpoint_packing`)
    full_state_from_flat, full_state_setpoint, FullStateSetpoint   from differential flatness
    hover_setpoint, landing_setpoint, landing_duration, idle_setpoint, LANDING_SPEED
                                             hover, the onboard failsafe's landing, idle on the floor
    packed_values, encode_full_state, decode_full_state             the radio packing (int16 mm, ...)
    compress_quaternion, decompress_quaternion                      quatcompress.h, both ways
    SetpointRangeError, FULL_STATE_TYPE, FULL_STATE_FORMAT, INT16_MIN, INT16_MAX
Crazyswarm2's crazyflie_server (:mod:`~quadsafe_ros.crazyflie.server_parameters`)
    lee_server_parameters                    ``<name>.params.ctrlLee.*`` + stabilizer.controller = 5
    server_parameter_name, split_server_parameter, server_landing, LandRequest
    CONTROLLER_PARAMETER, NOTIFY_REMAIN_VALID_MS, LAND_HEIGHT_ABOVE_FLOOR
The stand-in server for the SIL (:mod:`~quadsafe_ros.crazyflie.standin_server`)
    StandInServer, SupervisorInfo, FIRMWARE_PARAMETERS   parameters, arming, Lee only, high-level landing
The onboard loop (:mod:`~quadsafe_ros.crazyflie.onboard_firmware`), for the SIL
    OnboardFirmware                          setpoints and extposes in; ctrlLee on a gyro at the firmware rate
    firmware_lee_law                         ctrlLee of certified bounds as the sampled loop's onboard law
"""

from quadsafe_ros.crazyflie.firmware_gains import (
    FIRMWARE_GRAVITY,
    LEE_CONTROLLER,
    LeeFirmwareGains,
    LeeFirmwareOutput,
    certified_gains_from_lee,
    lee_firmware_control,
    lee_firmware_gains,
)
from quadsafe_ros.crazyflie.onboard_firmware import OnboardFirmware, firmware_lee_law
from quadsafe_ros.crazyflie.pwm_packet import legacy_pwm_packet
from quadsafe_ros.crazyflie.server_parameters import (
    CONTROLLER_PARAMETER,
    LAND_HEIGHT_ABOVE_FLOOR,
    NOTIFY_REMAIN_VALID_MS,
    LandRequest,
    lee_server_parameters,
    server_landing,
    server_parameter_name,
    split_server_parameter,
)
from quadsafe_ros.crazyflie.setpoint_packing import (
    FULL_STATE_FORMAT,
    FULL_STATE_TYPE,
    INT16_MAX,
    INT16_MIN,
    LANDING_SPEED,
    FullStateSetpoint,
    SetpointRangeError,
    compress_quaternion,
    decode_full_state,
    decompress_quaternion,
    encode_full_state,
    full_state_from_flat,
    full_state_setpoint,
    hover_setpoint,
    idle_setpoint,
    landing_duration,
    landing_setpoint,
    packed_values,
)
from quadsafe_ros.crazyflie.standin_server import FIRMWARE_PARAMETERS, StandInServer, SupervisorInfo

__all__ = [
    "CONTROLLER_PARAMETER",
    "FIRMWARE_PARAMETERS",
    "LAND_HEIGHT_ABOVE_FLOOR",
    "NOTIFY_REMAIN_VALID_MS",
    "LandRequest",
    "StandInServer",
    "SupervisorInfo",
    "lee_server_parameters",
    "server_landing",
    "server_parameter_name",
    "split_server_parameter",
    "FIRMWARE_GRAVITY",
    "FULL_STATE_FORMAT",
    "FULL_STATE_TYPE",
    "INT16_MAX",
    "INT16_MIN",
    "LANDING_SPEED",
    "LEE_CONTROLLER",
    "FullStateSetpoint",
    "LeeFirmwareGains",
    "LeeFirmwareOutput",
    "OnboardFirmware",
    "firmware_lee_law",
    "SetpointRangeError",
    "certified_gains_from_lee",
    "compress_quaternion",
    "decode_full_state",
    "decompress_quaternion",
    "encode_full_state",
    "full_state_from_flat",
    "full_state_setpoint",
    "hover_setpoint",
    "idle_setpoint",
    "landing_duration",
    "landing_setpoint",
    "lee_firmware_control",
    "lee_firmware_gains",
    "legacy_pwm_packet",
    "packed_values",
]
