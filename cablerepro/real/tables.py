"""The Dynamixel XM430-W350 control table (protocol 2.0) as plain data.

Addresses, sizes and access follow the ROBOTIS e-Manual for the XM430-W350-T/R.  Only data
lives here; the driver (`dynamixel.py`) and the emulator (`emulator.py`) both read it, so a
wrong address can only be wrong in one place.
"""

from __future__ import annotations

from dataclasses import dataclass

MODEL_NUMBER_XM430_W350 = 1020
TICKS_PER_REV = 4096  # position 0..4095 = 0..360 deg
CENTRE_TICKS = 2048  # the horn's centre mark
DEG_PER_TICK = 360.0 / TICKS_PER_REV
PROFILE_VELOCITY_RPM = 0.229  # rev/min per unit of Profile Velocity / Present Velocity
PROFILE_ACCELERATION_RPM2 = 214.577  # rev/min^2 per unit of Profile Acceleration
EEPROM_END = 64  # addresses below this are EEPROM: writable only with torque off
OPERATING_MODE_POSITION = 3
BAUD_CODES = {9600: 0, 57600: 1, 115200: 2, 1_000_000: 3, 2_000_000: 4, 3_000_000: 5,
              4_000_000: 6, 4_500_000: 7}


@dataclass(frozen=True)
class Field:
    """One control-table entry."""

    address: int
    size: int  # bytes, little-endian
    access: str  # "R" or "RW"
    initial: int = 0
    signed: bool = False


XM430: dict[str, Field] = {
    # EEPROM area
    "model_number": Field(0, 2, "R", MODEL_NUMBER_XM430_W350),
    "model_information": Field(2, 4, "R", 0),
    "firmware_version": Field(6, 1, "R", 48),
    "id": Field(7, 1, "RW", 1),
    "baud_rate": Field(8, 1, "RW", 1),  # 1 = 57600 bps
    "return_delay_time": Field(9, 1, "RW", 250),  # 2 us per unit
    "drive_mode": Field(10, 1, "RW", 0),
    "operating_mode": Field(11, 1, "RW", OPERATING_MODE_POSITION),
    "secondary_id": Field(12, 1, "RW", 255),
    "protocol_type": Field(13, 1, "RW", 2),
    "homing_offset": Field(20, 4, "RW", 0, signed=True),
    "moving_threshold": Field(24, 4, "RW", 10),
    "temperature_limit": Field(31, 1, "RW", 80),
    "max_voltage_limit": Field(32, 2, "RW", 160),
    "min_voltage_limit": Field(34, 2, "RW", 95),
    "pwm_limit": Field(36, 2, "RW", 885),
    "current_limit": Field(38, 2, "RW", 1193),
    "velocity_limit": Field(44, 4, "RW", 200),
    "max_position_limit": Field(48, 4, "RW", 4095),
    "min_position_limit": Field(52, 4, "RW", 0),
    "shutdown": Field(63, 1, "RW", 52),
    # RAM area
    "torque_enable": Field(64, 1, "RW", 0),
    "led": Field(65, 1, "RW", 0),
    "status_return_level": Field(68, 1, "RW", 2),
    "registered_instruction": Field(69, 1, "R", 0),
    "hardware_error_status": Field(70, 1, "R", 0),
    "velocity_i_gain": Field(76, 2, "RW", 1920),
    "velocity_p_gain": Field(78, 2, "RW", 100),
    "position_d_gain": Field(80, 2, "RW", 0),
    "position_i_gain": Field(82, 2, "RW", 0),
    "position_p_gain": Field(84, 2, "RW", 800),
    "bus_watchdog": Field(98, 1, "RW", 0),
    "goal_pwm": Field(100, 2, "RW", 885, signed=True),
    "goal_current": Field(102, 2, "RW", 1193, signed=True),
    "goal_velocity": Field(104, 4, "RW", 0, signed=True),
    "profile_acceleration": Field(108, 4, "RW", 0),
    "profile_velocity": Field(112, 4, "RW", 0),
    "goal_position": Field(116, 4, "RW", CENTRE_TICKS, signed=True),
    "realtime_tick": Field(120, 2, "R", 0),
    "moving": Field(122, 1, "R", 0),
    "moving_status": Field(123, 1, "R", 0),
    "present_pwm": Field(124, 2, "R", 0, signed=True),
    "present_current": Field(126, 2, "R", 0, signed=True),
    "present_velocity": Field(128, 4, "R", 0, signed=True),
    "present_position": Field(132, 4, "R", CENTRE_TICKS, signed=True),
    "velocity_trajectory": Field(136, 4, "R", 0, signed=True),
    "position_trajectory": Field(140, 4, "R", 0, signed=True),
    "present_input_voltage": Field(144, 2, "R", 120),
    "present_temperature": Field(146, 1, "R", 30),
}
TABLE_SIZE = 147

# Hardware Error Status (address 70) bits.
HARDWARE_ERROR_BITS = {
    0: "input voltage error",
    2: "overheating error",
    3: "motor encoder error",
    4: "electrical shock error",
    5: "overload error",
}

# Status packet error byte: bit 7 is the Alert flag (see Hardware Error Status), the low
# seven bits an error number.
STATUS_ALERT = 0x80
STATUS_ERRORS = {
    1: "result fail",
    2: "instruction error",
    3: "CRC error",
    4: "data range error",
    5: "data length error",
    6: "data limit error",
    7: "access error",
}

# The block the driver polls while waiting for a motion: Goal Position (116) up to and
# including Present Position (132..135), 20 bytes in one sync read.
POLL_START = XM430["goal_position"].address
POLL_LENGTH = XM430["present_position"].address + 4 - POLL_START


def describe_hardware_error(bits: int) -> str:
    """Names of the set bits of Hardware Error Status, e.g. 'overload error'."""
    names = [name for bit, name in HARDWARE_ERROR_BITS.items() if bits & (1 << bit)]
    return ", ".join(names) if names else f"hardware error status 0x{bits:02x}"


def describe_status_error(error: int) -> str:
    """The meaning of a status packet's error byte."""
    parts = []
    if error & STATUS_ALERT:
        parts.append("alert (hardware error)")
    num = error & 0x7F
    if num:
        parts.append(STATUS_ERRORS.get(num, f"unknown error number {num}"))
    return ", ".join(parts) if parts else "no error"


def field_at(address: int) -> tuple[str, Field] | None:
    """The field that starts at `address`, if any."""
    for name, f in XM430.items():
        if f.address == address:
            return name, f
    return None
