"""The arm bus's named faults: what went wrong, on which servo, and what to do.

Every fault of the driver (`cablerepro.real.dynamixel`) is a `DynamixelError` naming the
servo ID and the fault; its subclasses say which kind a caller may want to handle: an I/O
error of the port (`PortError`), an EEPROM write refused while torque is on
(`EepromLockedError`), a move refused while a servo holds a latched hardware error
(`LatchedHardwareError`), a torque-off that failed at close (`TorqueOffError`).  A goal
outside the range of motion is an `UnsafeTargetError`, refused before any packet.
"""

from __future__ import annotations

from ..kinematics import JointTargetError
from . import tables as T

try:  # pyserial's POSIX backend lets termios.error (not an OSError) out of a flush
    import termios

    PORT_ERRORS: tuple[type[BaseException], ...] = (OSError, termios.error)
except ImportError:  # not POSIX
    PORT_ERRORS = (OSError,)

REBOOT_ADVICE = ("the servo keeps torque off until it is rebooted: remove the cause (load, "
                 "heat, supply), then run `cablerepro arm reboot --calibration FILE` (or call "
                 "ArmDriver.reboot() / RealRig.reboot()) and reset the rig")

# Status error numbers a retry cannot change: the servo refused the instruction.
FINAL_ERRORS = {2, 4, 5, 6, 7}


class DynamixelError(RuntimeError):
    """A servo that keeps failing: `dxl_id` and `fault` say which and how.

    After the driver's torque-off that follows a fault, `torque_faults` lists the servos
    whose torque-off failed and `holding` their IDs (they may still hold torque); both are
    also in the message."""

    def __init__(self, dxl_id: int | None, fault: str) -> None:
        self.dxl_id = dxl_id
        self.fault = fault
        self.torque_faults: list[str] | None = None  # None: no torque-off was attempted yet
        self.holding: tuple[int, ...] = ()
        who = f"servo ID {dxl_id}" if dxl_id is not None else "Dynamixel bus"
        super().__init__(f"{who}: {fault}")

    def add_torque_report(self, faults: list[str], holding: tuple[int, ...]) -> None:
        """Record the torque-off that followed this fault (and say so in the message)."""
        self.torque_faults, self.holding = list(faults), tuple(holding)
        self.args = (f"{self.args[0]}; {torque_report(faults, holding)}",)


class PortError(DynamixelError):
    """An I/O error of the serial port itself (the adapter was unplugged, ...)."""

    def __init__(self, port: str, what: str, error: BaseException) -> None:
        self.port_name = port
        super().__init__(None, f"I/O error on port {port} during {what}: {error!r}; is the "
                               "USB adapter still plugged in?")


class EepromLockedError(DynamixelError):
    """An EEPROM write refused before sending: the servo locks EEPROM while torque is on."""


class LatchedHardwareError(DynamixelError):
    """A move refused before any goal was sent: a servo holds a latched hardware error
    (Hardware Error Status not 0: overload, overheating, ...).  `errors`: servo ID -> its
    error bits, for every servo that holds one."""

    def __init__(self, errors: dict[int, int]) -> None:
        self.errors = dict(sorted(errors.items()))
        held = "; ".join(f"servo ID {i}: {T.describe_hardware_error(b)} (0x{b:02x})"
                         for i, b in self.errors.items())
        super().__init__(next(iter(self.errors)), f"hardware error latched before the move "
                         f"({held}); no goal position was sent; {REBOOT_ADVICE}")


class TorqueOffError(DynamixelError):
    """`close()` could not switch torque off on every servo: `holding` names the servos that
    may still hold torque, `torque_faults` why.  The port is closed all the same."""

    def __init__(self, port: str, faults: list[str], holding: tuple[int, ...]) -> None:
        super().__init__(None, f"closing {port}: {torque_report(faults, holding)}")
        self.torque_faults, self.holding = list(faults), tuple(holding)


def torque_report(faults: list[str], holding: tuple[int, ...]) -> str:
    """One sentence on the torque-off after a fault."""
    if not holding:
        return "torque is off on every servo"
    who = ", ".join(f"servo ID {i}" for i in holding)
    return (f"torque off FAILED for {who}, which may still hold torque "
            f"({'; '.join(faults)}): remove power from the arm if it does")


class UnsafeTargetError(JointTargetError):
    """A goal in ticks outside the joint's range of motion; refused before sending."""
