"""The XL430-W250 control table (Protocol 2.0) as data, from the ROBOTIS e-manual.

Addresses and sizes in bytes; ``unit`` converts raw values to SI where one applies. Position
is 4096 ticks per revolution with 2048 at zero.

>>> XL430_W250["goal_position"].address, XL430_W250["goal_position"].size
(116, 4)
>>> round(ticks_to_radians(3072), 4)
1.5708
>>> radians_to_ticks(0.0)
2048
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Register", "XL430_W250", "MODEL_NUMBER", "TICKS_PER_REV", "ZERO_TICK", "ticks_to_radians",
           "radians_to_ticks", "OPERATING_MODES", "HARDWARE_ERROR_BITS"]

MODEL_NUMBER = 1060
TICKS_PER_REV = 4096
ZERO_TICK = 2048


@dataclass(frozen=True)
class Register:
    name: str
    address: int
    size: int  # bytes
    access: str  # "R" or "RW"
    eeprom: bool  # EEPROM area: writable only with torque off
    unit: float | None = None  # SI per raw unit
    signed: bool = False
    low: int | None = None
    high: int | None = None


_RPM = 0.229 * 2 * math.pi / 60  # rad/s per raw velocity unit
_TABLE = [
    Register("model_number", 0, 2, "R", True),
    Register("firmware_version", 6, 1, "R", True),
    Register("id", 7, 1, "RW", True, low=0, high=252),
    Register("baud_rate", 8, 1, "RW", True, low=0, high=7),
    Register("return_delay_time", 9, 1, "RW", True, 2e-6, low=0, high=254),
    Register("drive_mode", 10, 1, "RW", True, low=0, high=5),
    Register("operating_mode", 11, 1, "RW", True, low=0, high=16),
    Register("protocol_type", 13, 1, "RW", True, low=1, high=2),
    Register("homing_offset", 20, 4, "RW", True, 2 * math.pi / TICKS_PER_REV, True, -1044479, 1044479),
    Register("temperature_limit", 31, 1, "RW", True, 1.0, low=0, high=100),
    Register("max_voltage_limit", 32, 2, "RW", True, 0.1, low=60, high=140),
    Register("min_voltage_limit", 34, 2, "RW", True, 0.1, low=60, high=140),
    Register("velocity_limit", 44, 4, "RW", True, _RPM, low=0, high=1023),
    Register("max_position_limit", 48, 4, "RW", True, 2 * math.pi / TICKS_PER_REV, low=0, high=4095),
    Register("min_position_limit", 52, 4, "RW", True, 2 * math.pi / TICKS_PER_REV, low=0, high=4095),
    Register("shutdown", 63, 1, "RW", True),
    Register("torque_enable", 64, 1, "RW", False, low=0, high=1),
    Register("led", 65, 1, "RW", False, low=0, high=1),
    Register("status_return_level", 68, 1, "RW", False, low=0, high=2),
    Register("hardware_error_status", 70, 1, "R", False),
    Register("position_d_gain", 80, 2, "RW", False, low=0, high=16383),
    Register("position_i_gain", 82, 2, "RW", False, low=0, high=16383),
    Register("position_p_gain", 84, 2, "RW", False, low=0, high=16383),
    Register("goal_position", 116, 4, "RW", False, 2 * math.pi / TICKS_PER_REV, True, 0, 4095),
    Register("moving", 122, 1, "R", False),
    Register("present_load", 126, 2, "R", False, 0.001, True),  # 0.1 % of the maximum load
    Register("present_velocity", 128, 4, "R", False, _RPM, True),
    Register("present_position", 132, 4, "R", False, 2 * math.pi / TICKS_PER_REV, True),
    Register("present_input_voltage", 144, 2, "R", False, 0.1),
    Register("present_temperature", 146, 1, "R", False, 1.0),
]
XL430_W250: dict[str, Register] = {r.name: r for r in _TABLE}

OPERATING_MODES = {"velocity": 1, "position": 3, "extended_position": 4, "pwm": 16}

#: Hardware Error Status bits (address 70).
HARDWARE_ERROR_BITS = {0: "input voltage error", 2: "overheating error", 3: "motor encoder error",
                       4: "electrical shock error", 5: "overload error"}


def ticks_to_radians(ticks: int) -> float:
    """A position in ticks (2048 at zero) in radians."""
    return (ticks - ZERO_TICK) * 2 * math.pi / TICKS_PER_REV


def radians_to_ticks(angle: float) -> int:
    """An angle in radians as the nearest tick (2048 at zero), clamped to 0..4095."""
    if not math.isfinite(angle):
        raise ValueError(f"angle must be finite, got {angle!r}")
    return max(0, min(TICKS_PER_REV - 1, ZERO_TICK + round(angle * TICKS_PER_REV / (2 * math.pi))))
