"""The arm: three XM430-W350 servos in position mode, on a `bus.ServoBus`.

`ArmDriver` puts every servo in position mode with a fast profile, sends goal positions by
one sync write and reads them back with present positions by one sync read.  Degrees are
converted to ticks with the per-joint zero and direction of the calibration, and every tick
value is range-checked again here before it is sent, whatever the caller checked before.

Timeouts, corrupt status packets and transient alerts are retried `retries` times; then
`DynamixelError` names the servo ID and the fault.  Faults that a retry cannot cure are
raised at once: a refusal by the servo (access, data range or data limit error), a hardware
error latched in Hardware Error Status (the message says to reboot the servo, `reboot()`),
and an I/O error of the port itself (`PortError`, an unplugged adapter).  Before a move sends
its goals, one sync read of every servo's Hardware Error Status refuses the move
(`LatchedHardwareError`) while any servo holds an error, so no healthy servo starts moving;
a torque-off that fails at `close()` raises `TorqueOffError` naming the servos that may
still hold torque.  The driver is safe on its own (the bus's fail-safe): after any fault in
one of its public operations it switches torque off on every servo it can reach and reports,
in the error and in the log, the servos it could not reach (which may still hold torque).
Goals are validated (`kinematics.check_joints`) before any packet, and EEPROM writes with
torque on are refused (`EepromLockedError`) without a packet.  The faults are those of
`cablerepro.real.faults`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from dynamixel_sdk import COMM_SUCCESS, GroupSyncWrite, PortHandler

from ..kinematics import JOINT_LIMIT_DEG, JointTargetError, check_joints
from . import tables as T
from .bus import DEFAULT_BAUD, DEFAULT_IDS, DEFAULT_PORT, ServoBus, from_le, le_bytes, log
from .faults import (
    PORT_ERRORS,
    DynamixelError,
    LatchedHardwareError,
    TorqueOffError,
    UnsafeTargetError,
    torque_report,
)


@dataclass(frozen=True)
class ServoState:
    """One poll of a servo: commanded goal, Moving flag and present position (ticks)."""

    goal: int
    moving: bool
    present: int


class ArmDriver(ServoBus):
    """Position control of the arm's servos.

    zero_ticks/direction: per joint, the tick value at 0 deg and +1/-1 for the sense of
    rotation (from the calibration file).  profile_velocity/profile_acceleration are in
    XM430 units (0.229 rev/min and 214.577 rev/min^2); 0 means "as fast as the limits allow".
    latency_ms: the USB adapter's latency timer, which sets the status-packet timeout.
    """

    def __init__(self, port: str = DEFAULT_PORT, baud: int = DEFAULT_BAUD,
                 ids: Sequence[int] = DEFAULT_IDS, *,
                 zero_ticks: Sequence[int] = (T.CENTRE_TICKS,) * 3,
                 direction: Sequence[int] = (1, 1, 1),
                 limit_deg: float = JOINT_LIMIT_DEG,
                 profile_velocity: int = 200, profile_acceleration: int = 100,
                 tolerance_ticks: int = 12, retries: int = 3, poll_s: float = 0.005,
                 write_limits: bool = True, latency_ms: float = 16.0,
                 port_factory: Callable[[str], PortHandler] | None = None) -> None:
        super().__init__(port, baud, ids, retries=retries, latency_ms=latency_ms,
                         port_factory=port_factory)
        if not (len(zero_ticks) == len(direction) == len(self.ids)):
            raise ValueError("zero_ticks, direction and ids must have the same length")
        if any(d not in (1, -1) for d in direction):
            raise ValueError(f"direction must be +1 or -1 per joint, got {direction!r}")
        self.zero = np.asarray(zero_ticks, dtype=np.int64)
        self.direction = np.asarray(direction, dtype=np.int64)
        self.limit_deg = float(limit_deg)
        span = int(math.floor(self.limit_deg / T.DEG_PER_TICK + 1e-9))
        self.min_ticks = self.zero - span
        self.max_ticks = self.zero + span
        if np.any(self.min_ticks < 0) or np.any(self.max_ticks > T.TICKS_PER_REV - 1):
            raise ValueError(f"zero ticks {self.zero.tolist()} leave no room for "
                             f"+-{self.limit_deg:g} deg inside 0..4095")
        self.profile_velocity = int(profile_velocity)
        self.profile_acceleration = int(profile_acceleration)
        self.tolerance_ticks = int(tolerance_ticks)
        self.poll_s = float(poll_s)
        self.write_limits = write_limits
        self._goal: np.ndarray | None = None

    # --- units ----------------------------------------------------------------

    def deg_to_ticks(self, joints_deg, unit: str = "deg") -> np.ndarray:
        """Joint angles (`unit` "deg" or "normalised") to goal ticks, refusing anything that
        is not real numbers of the right shape, non-finite or outside the range of motion
        (`kinematics.check_joints`), then checking the ticks again."""
        j = check_joints(joints_deg, limit=self.limit_deg, unit=unit)
        if j.shape != (len(self.ids),):
            raise UnsafeTargetError(f"goal {j.tolist()} deg is not {len(self.ids)} numbers")
        ticks = self.zero + self.direction * np.rint(j / T.DEG_PER_TICK).astype(np.int64)
        self.check_ticks(ticks)
        return ticks

    def ticks_to_deg(self, ticks) -> np.ndarray:
        t = np.asarray(ticks, dtype=np.float64)
        return (t - self.zero) * self.direction * T.DEG_PER_TICK

    def check_ticks(self, ticks) -> None:
        """Raise `UnsafeTargetError` unless every goal tick is inside its joint's range."""
        t = np.asarray(ticks)
        bad = (t < self.min_ticks) | (t > self.max_ticks) | (t < 0) | (t > T.TICKS_PER_REV - 1)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise UnsafeTargetError(
                f"goal {int(t[i])} ticks for servo ID {self.ids[i]} is outside its range "
                f"{int(self.min_ticks[i])}..{int(self.max_ticks[i])}; nothing was sent")

    # --- connection -------------------------------------------------------------

    def open(self) -> None:
        """Open the port, check every servo answers as an XM430, and configure it:
        torque off, position mode, position limits, profile, torque on."""
        self.connect()
        try:
            self.configure()
        except BaseException as e:
            self.close_after(e)
            raise

    def connect(self) -> None:
        """Open the port and check that every servo answers as an XM430 (nothing written)."""
        self.port = self._port_factory(self.port_name)
        try:
            if not self.port.openPort():
                raise DynamixelError(None, f"cannot open port {self.port_name}")
        except PORT_ERRORS as e:  # pyserial's SerialException is an OSError
            self.port = None
            raise DynamixelError(None, f"cannot open port {self.port_name}: {e}") from e
        except DynamixelError:
            self.port = None
            raise
        try:
            if not self._io("set baud rate", self.port.setBaudRate, self.baud):
                raise DynamixelError(None, f"cannot set baud rate {self.baud} on {self.port_name}")
            for i in self.ids:
                model = self.ping(i)
                if model != T.MODEL_NUMBER_XM430_W350:
                    raise DynamixelError(i, f"model number {model}, expected XM430-W350 "
                                            f"({T.MODEL_NUMBER_XM430_W350})")
        except BaseException as e:
            self.close_after(e)
            raise

    def configure(self) -> None:
        """Position mode, position limits and profile; then torque on.  A servo with a
        latched hardware error is refused with the advice to reboot it."""
        with self._failsafe():
            self.set_torque(False)
            for k, i in enumerate(self.ids):
                if self.read(i, "operating_mode") != T.OPERATING_MODE_POSITION:
                    self.write(i, "operating_mode", T.OPERATING_MODE_POSITION)
                if self.write_limits:  # EEPROM: only written when it differs
                    lo, hi = sorted((int(self.min_ticks[k]), int(self.max_ticks[k])))
                    if self.read(i, "min_position_limit") != lo:
                        self.write(i, "min_position_limit", lo)
                    if self.read(i, "max_position_limit") != hi:
                        self.write(i, "max_position_limit", hi)
                self.write(i, "profile_acceleration", self.profile_acceleration)
                self.write(i, "profile_velocity", self.profile_velocity)
            self.set_torque(True)

    def close(self) -> None:
        """Torque off (every servo, best effort) and close the port.  A servo whose
        torque-off failed is logged, kept in `holding`, and reported by `TorqueOffError`,
        raised once the port is closed: the caller must hear that a servo may still hold
        torque.  Closing a closed driver does nothing."""
        if self.port is None:
            return
        self.port.is_using = False  # an interrupted transfer may have left it set
        faults: list[str] = []
        try:
            faults = self.torque_off_best_effort()
            if faults:
                log.error("%s: closing: %s", self.port_name, torque_report(faults, self.holding))
        finally:
            try:
                self.port.closePort()
            except Exception:  # noqa: BLE001 - the port may be gone already
                pass
            self.port = None
        if faults:
            raise TorqueOffError(self.port_name, faults, self.holding)

    def close_after(self, error: BaseException) -> None:
        """`close()` on the way out of another error: a failed torque-off is added to
        `error` as a note instead of replacing it."""
        try:
            self.close()
        except TorqueOffError as t:
            error.add_note(str(t))

    def set_torque(self, on: bool) -> None:
        with self._failsafe():
            if on:
                self.torque_on = True  # before the first write: a fault then switches all off
            for i in self.ids:
                self._write_field(i, "torque_enable", int(on), ignore_alert=not on)
            self.torque_on = on

    def hardware_errors(self) -> dict[int, int]:
        """Hardware Error Status of every servo (0: none); see `tables.describe_hardware_error`."""
        return {i: self.read(i, "hardware_error_status", ignore_alert=True) for i in self.ids}

    def reboot(self, ids: Sequence[int] | None = None, timeout_s: float = 3.0) -> None:
        """Protocol 2.0 Reboot of `ids` (default: every servo): the only way to clear a
        latched hardware error (overload, overheating, ...) short of a power cycle.  Waits
        until each servo answers again; torque is off afterwards and the RAM settings
        (profile, ...) are back at their defaults, so `configure()` (or `RealRig.reset()`)
        must follow.  Raises `DynamixelError` if a servo does not come back or still
        reports a hardware error."""
        ids = self.ids if ids is None else tuple(int(i) for i in ids)
        with self._failsafe():
            port = self._require_port()
            for i in ids:
                self._retry(i, "reboot", lambda i=i: (None, *self.ph.reboot(port, i)),
                            ignore_alert=True)
            self.torque_on = False
            for i in ids:
                deadline = time.monotonic() + timeout_s
                while True:
                    port.is_using = False
                    _, result, _ = self._io("ping", self.ph.ping, port, i)
                    if result == COMM_SUCCESS:
                        break
                    if time.monotonic() > deadline:
                        raise DynamixelError(i, f"did not answer within {timeout_s:g} s of a reboot")
                    time.sleep(0.02)
                bits = self.read(i, "hardware_error_status", ignore_alert=True)
                if bits:
                    raise DynamixelError(i, f"still reports {T.describe_hardware_error(bits)} "
                                            "after a reboot: the cause persists (check load, "
                                            "temperature and supply voltage)")
            self._goal = None

    # --- group transfers ------------------------------------------------------------

    def _sync_write_goal(self, ticks: np.ndarray) -> None:
        self.check_ticks(ticks)  # nothing unchecked is ever put on the bus
        port = self._require_port()
        f = T.XM430["goal_position"]
        group = GroupSyncWrite(port, self.ph, f.address, f.size)
        for i, t in zip(self.ids, ticks, strict=True):
            group.addParam(i, le_bytes(int(t), f.size))
        for _ in range(self.retries + 1):
            if self._io("sync write of goal positions", group.txPacket) == COMM_SUCCESS:
                return
            self._recover()
        raise DynamixelError(None, f"sync write of goal positions to {self.ids} failed")

    def poll(self) -> dict[int, ServoState]:
        """One sync read of Goal Position .. Present Position for every servo."""
        with self._failsafe():
            return self._poll()

    def _poll(self) -> dict[int, ServoState]:
        g = T.XM430["goal_position"].address - T.POLL_START
        m = T.XM430["moving"].address - T.POLL_START
        p = T.XM430["present_position"].address - T.POLL_START
        return {i: ServoState(goal=from_le(d[g:g + 4], True), moving=bool(d[m]),
                              present=from_le(d[p:p + 4], True))
                for i, d in self._sync_read(T.POLL_START, T.POLL_LENGTH).items()}

    def latched_errors(self) -> dict[int, int]:
        """The servos that hold a hardware error, {id: Hardware Error Status bits}, by one
        sync read of that byte from every servo (empty: none does)."""
        f = T.XM430["hardware_error_status"]
        with self._failsafe():
            data = self._sync_read(f.address, f.size, "sync read of hardware error status",
                                   ignore_alert=True)
        return {i: d[0] for i, d in data.items() if d[0]}

    def present_ticks(self) -> np.ndarray:
        state = self.poll()
        return np.array([state[i].present for i in self.ids], dtype=np.int64)

    def present_deg(self) -> np.ndarray:
        """Measured joint angles (deg)."""
        return self.ticks_to_deg(self.present_ticks())

    # --- motion ---------------------------------------------------------------------

    def move_to(self, joints, *, unit: str | None = None, timeout_s: float = 5.0) -> np.ndarray:
        """Send the goal (sync write), then wait until every servo has stopped within
        `tolerance_ticks` of it.  `unit` ("deg" or "normalised") must be given: the numbers
        alone cannot tell degrees from normalised joints.  The goal is validated before any
        packet (`JointTargetError`).  A goal that did not arrive (lost packet) is sent again,
        a bounded number of times.  Returns the present position (deg)."""
        if unit is None:
            raise JointTargetError("say which unit the target is in: move_to(joints, unit='deg') "
                                   "or unit='normalised'")
        ticks = self.deg_to_ticks(joints, unit=unit)
        if not self.torque_on:
            raise DynamixelError(None, "torque is off; reset the rig before moving")
        with self._failsafe():
            latched = self.latched_errors()  # before any goal: no servo may start moving
            if latched:
                raise LatchedHardwareError(latched)
            return self._move(ticks, float(timeout_s))

    def _move(self, ticks: np.ndarray, timeout_s: float) -> np.ndarray:
        self._sync_write_goal(ticks)
        self._goal = ticks
        resends = 0
        deadline = time.monotonic() + timeout_s
        while True:
            state = self._poll()
            goals = np.array([state[i].goal for i in self.ids])
            present = np.array([state[i].present for i in self.ids])
            if np.any(goals != ticks):
                resends += 1
                if resends > self.retries:
                    k = int(np.flatnonzero(goals != ticks)[0])
                    raise DynamixelError(self.ids[k], f"goal {int(ticks[k])} not accepted "
                                         f"(servo reports {int(goals[k])})")
                self._sync_write_goal(ticks)
                continue
            moving = [state[i].moving for i in self.ids]
            err = np.abs(present - ticks)
            if not any(moving) and np.all(err <= self.tolerance_ticks):
                return self.ticks_to_deg(present)
            if time.monotonic() > deadline:
                k = int(np.argmax(err))
                raise DynamixelError(self.ids[k], f"did not reach goal {int(ticks[k])} within "
                                     f"{timeout_s:g} s (present {int(present[k])}, "
                                     f"moving={moving[k]})")
            time.sleep(self.poll_s)
