"""The legacy PWM packet of the link's ``pwm`` mode (modified firmware only, thesis 5.3.3).

The controller's motor command M1..M4 is un-mixed into the firmware's legacy
power-distribution input (thrust, roll, pitch, yaw) = LEGACY_MIX^-1 pwm
(:data:`quadsafe_ros.model.motor_mixing.LEGACY_MIX`) and packed as a generic-commander
packet ``<BHhhh`` = (type, thrust, roll, pitch, yaw). Values the packet cannot carry
(thrust outside 0..65535, a moment outside int16) are clipped and reported, never wrapped.
"""

from __future__ import annotations

import struct

import numpy as np
from numpy.typing import NDArray

from quadsafe_ros.model.motor_mixing import LEGACY_MIX

__all__ = ["legacy_pwm_packet"]

_LEGACY_UNMIX = np.linalg.inv(LEGACY_MIX)


def legacy_pwm_packet(pwm: NDArray[np.float64] | list[float], packet_type: int) -> tuple[bytes, bool]:
    """(payload, saturated): M1..M4 PWM -> the legacy input (thrust, roll, pitch, yaw) = LEGACY_MIX^-1 pwm,
    as ``<BHhhh``; values the packet cannot carry are clipped (reported), never wrapped."""
    legacy = _LEGACY_UNMIX @ np.asarray(pwm, dtype=float)
    lo = np.array([0, -32768, -32768, -32768], dtype=float)
    hi = np.array([65535, 32767, 32767, 32767], dtype=float)
    r = np.rint(legacy)
    clipped = np.clip(r, lo, hi)
    return struct.pack("<BHhhh", packet_type, *(int(v) for v in clipped)), bool(np.any(clipped != r))
