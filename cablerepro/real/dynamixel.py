"""The arm's bus: three XM430-W350 servos through `dynamixel_sdk` (protocol 2.0).

`ArmDriver` puts every servo in position mode with a fast profile, sends goal positions by
one sync write and reads them back with present positions by one sync read.  Degrees are
converted to ticks with the per-joint zero and direction of the calibration, and every tick
value is range-checked again here before it is sent, whatever the caller checked before.

Timeouts, corrupt status packets and status packets with an error byte (hardware alert,
data limit, ...) are retried `retries` times; then `DynamixelError` names the servo ID and
the fault.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from dynamixel_sdk import (
    COMM_SUCCESS,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

from ..kinematics import JOINT_LIMIT_DEG, JointTargetError
from . import tables as T

DEFAULT_PORT = "/dev/ttyUSB0"
DEFAULT_BAUD = 57600
DEFAULT_IDS = (1, 2, 3)


class DynamixelError(RuntimeError):
    """A servo that keeps failing: `dxl_id` and `fault` say which and how."""

    def __init__(self, dxl_id: int | None, fault: str) -> None:
        self.dxl_id = dxl_id
        self.fault = fault
        who = f"servo ID {dxl_id}" if dxl_id is not None else "Dynamixel bus"
        super().__init__(f"{who}: {fault}")


class UnsafeTargetError(JointTargetError):
    """A goal in ticks outside the joint's range of motion; refused before sending."""


class LatencyPort(PortHandler):
    """A PortHandler whose status-packet timeout uses `latency_ms` for the USB adapter's
    latency timer (the SDK assumes the FTDI default of 16 ms)."""

    def __init__(self, port_name: str, latency_ms: float = 16.0) -> None:
        super().__init__(port_name)
        self.latency_ms = float(latency_ms)

    def setPacketTimeout(self, packet_length):  # noqa: N802 - the SDK's name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.latency_ms * 2.0 + 2.0


@dataclass(frozen=True)
class ServoState:
    """One poll of a servo: commanded goal, Moving flag and present position (ticks)."""

    goal: int
    moving: bool
    present: int


def _le(value: int, size: int) -> list[int]:
    return list(int(value).to_bytes(size, "little", signed=value < 0))


def _from_le(data: Sequence[int], signed: bool) -> int:
    return int.from_bytes(bytes(data), "little", signed=signed)


class ArmDriver:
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
        self.ids = tuple(int(i) for i in ids)
        if len(self.ids) != len(set(self.ids)) or not all(0 <= i <= 252 for i in self.ids):
            raise ValueError(f"servo IDs must be distinct integers in 0..252, got {ids!r}")
        if not (len(zero_ticks) == len(direction) == len(self.ids)):
            raise ValueError("zero_ticks, direction and ids must have the same length")
        if any(d not in (1, -1) for d in direction):
            raise ValueError(f"direction must be +1 or -1 per joint, got {direction!r}")
        self.port_name = port
        self.baud = int(baud)
        if self.baud not in T.BAUD_CODES:
            raise ValueError(f"baud rate {baud} is not one the XM430 supports: "
                             f"{sorted(T.BAUD_CODES)}")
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
        self.retries = int(retries)
        self.poll_s = float(poll_s)
        self.write_limits = write_limits
        self._port_factory = port_factory or (lambda name: LatencyPort(name, latency_ms))
        self.port: PortHandler | None = None
        self.ph = PacketHandler(2.0)
        self._goal: np.ndarray | None = None
        self.torque_on = False

    # --- units ----------------------------------------------------------------
    def deg_to_ticks(self, joints_deg) -> np.ndarray:
        """Degrees to goal ticks, refusing anything non-finite or outside the range of
        motion (the second line of defence after `kinematics.check_joints`)."""
        j = np.asarray(joints_deg, dtype=np.float64)
        if j.shape != (len(self.ids),) or not np.all(np.isfinite(j)):
            raise UnsafeTargetError(f"goal {j.tolist()} deg is not {len(self.ids)} finite numbers")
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
        except BaseException:
            self.close()
            raise

    def connect(self) -> None:
        """Open the port and check that every servo answers as an XM430 (nothing written)."""
        self.port = self._port_factory(self.port_name)
        try:
            if not self.port.openPort():
                raise DynamixelError(None, f"cannot open port {self.port_name}")
        except OSError as e:  # pyserial's SerialException is an OSError
            raise DynamixelError(None, f"cannot open port {self.port_name}: {e}") from e
        if not self.port.setBaudRate(self.baud):
            raise DynamixelError(None, f"cannot set baud rate {self.baud} on {self.port_name}")
        try:
            for i in self.ids:
                model = self.ping(i)
                if model != T.MODEL_NUMBER_XM430_W350:
                    raise DynamixelError(i, f"model number {model}, expected XM430-W350 "
                                            f"({T.MODEL_NUMBER_XM430_W350})")
        except BaseException:
            self.close()
            raise

    def configure(self) -> None:
        """Position mode, position limits and profile; then torque on."""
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
        """Torque off (every servo, best effort) and close the port.  Idempotent."""
        if self.port is None:
            return
        self.port.is_using = False  # an interrupted transfer may have left it set
        try:
            self.torque_off_best_effort()
        finally:
            try:
                self.port.closePort()
            except Exception:
                pass
            self.port = None

    def torque_off_best_effort(self) -> list[str]:
        """Switch torque off on every servo, trying each a few times; returns the faults
        of servos that could not be reached (never raises)."""
        faults = []
        if self.port is None:
            return faults
        self.port.is_using = False
        for i in self.ids:
            try:
                self.write(i, "torque_enable", 0, ignore_alert=True)
            except Exception as e:  # noqa: BLE001 - best effort, reported to the caller
                faults.append(f"servo ID {i}: {e}")
        self.torque_on = False
        return faults

    # --- single-servo transfers ---------------------------------------------------
    def _require_port(self) -> PortHandler:
        if self.port is None:
            raise DynamixelError(None, "port is not open")
        return self.port

    def _fault(self, dxl_id: int, result: int, error: int) -> str:
        """Describe a failed transfer; for an alert, read which hardware error it is."""
        if result != COMM_SUCCESS:
            return self.ph.getTxRxResult(result).strip()
        text = T.describe_status_error(error)
        if error & T.STATUS_ALERT:
            bits = self._hardware_error(dxl_id)
            if bits is not None:
                text += f": {T.describe_hardware_error(bits)}"
        return text

    def _hardware_error(self, dxl_id: int) -> int | None:
        port = self._require_port()
        f = T.XM430["hardware_error_status"]
        for _ in range(2):
            value, result, _ = self.ph.read1ByteTxRx(port, dxl_id, f.address)
            if result == COMM_SUCCESS:
                return int(value)
        return None

    def _retry(self, dxl_id: int, what: str, attempt: Callable[[], tuple[object, int, int]],
               ignore_alert: bool = False):
        faults = []
        for _ in range(self.retries + 1):
            value, result, error = attempt()
            if ignore_alert:
                error &= ~T.STATUS_ALERT
            if result == COMM_SUCCESS and error == 0:
                return value
            faults.append(self._fault(dxl_id, result, error))
            self._recover()
        raise DynamixelError(dxl_id, f"{what} failed {len(faults)} times: {faults[-1]}")

    def _recover(self) -> None:
        time.sleep(0.002)
        port = self._require_port()
        port.is_using = False
        port.clearPort()

    def ping(self, dxl_id: int) -> int:
        """Model number of `dxl_id`."""
        port = self._require_port()
        return int(self._retry(dxl_id, "ping", lambda: self.ph.ping(port, dxl_id)))

    def read(self, dxl_id: int, name: str) -> int:
        """Read one control-table field."""
        port = self._require_port()
        f = T.XM430[name]

        def attempt():
            data, result, error = self.ph.readTxRx(port, dxl_id, f.address, f.size)
            value = _from_le(data, f.signed) if result == COMM_SUCCESS else None
            return value, result, error

        return int(self._retry(dxl_id, f"read {name}", attempt))

    def write(self, dxl_id: int, name: str, value: int, ignore_alert: bool = False) -> None:
        """Write one control-table field (goal positions go through `move_to` only)."""
        if name == "goal_position":
            raise ValueError("goal positions are sent by move_to, which range-checks them")
        port = self._require_port()
        f = T.XM430[name]
        if "W" not in f.access:
            raise ValueError(f"{name} is read-only")
        data = _le(value, f.size)

        def attempt():
            result, error = self.ph.writeTxRx(port, dxl_id, f.address, f.size, data)
            return None, result, error

        self._retry(dxl_id, f"write {name}={value}", attempt, ignore_alert=ignore_alert)

    def set_torque(self, on: bool) -> None:
        for i in self.ids:
            self.write(i, "torque_enable", int(on))
        self.torque_on = on

    # --- group transfers ------------------------------------------------------------
    def _sync_write_goal(self, ticks: np.ndarray) -> None:
        self.check_ticks(ticks)  # nothing unchecked is ever put on the bus
        port = self._require_port()
        f = T.XM430["goal_position"]
        group = GroupSyncWrite(port, self.ph, f.address, f.size)
        for i, t in zip(self.ids, ticks, strict=True):
            group.addParam(i, _le(int(t), f.size))
        for _ in range(self.retries + 1):
            if group.txPacket() == COMM_SUCCESS:
                return
            self._recover()
        raise DynamixelError(None, f"sync write of goal positions to {self.ids} failed")

    def poll(self) -> dict[int, ServoState]:
        """One sync read of Goal Position .. Present Position for every servo."""
        port = self._require_port()
        group = GroupSyncRead(port, self.ph, T.POLL_START, T.POLL_LENGTH)
        for i in self.ids:
            group.addParam(i)
        g = T.XM430["goal_position"].address - T.POLL_START
        m = T.XM430["moving"].address - T.POLL_START
        p = T.XM430["present_position"].address - T.POLL_START
        last: tuple[int, str] = (self.ids[0], "")
        for _ in range(self.retries + 1):
            out: dict[int, ServoState] = {}
            if group.txPacket() != COMM_SUCCESS:
                last = (self.ids[0], "cannot send the sync read")
                self._recover()
                continue
            for i in self.ids:
                # readRx, not GroupSyncRead.rxPacket, so that the error byte is kept
                data, result, error = self.ph.readRx(port, i, T.POLL_LENGTH)
                if result != COMM_SUCCESS or error != 0 or len(data) != T.POLL_LENGTH:
                    last = (i, self._fault(i, result, error) if result != COMM_SUCCESS or error
                            else "short status packet")
                    break
                out[i] = ServoState(goal=_from_le(data[g:g + 4], True), moving=bool(data[m]),
                                    present=_from_le(data[p:p + 4], True))
            port.is_using = False
            if len(out) == len(self.ids):
                return out
            self._recover()
        raise DynamixelError(last[0], f"sync read failed {self.retries + 1} times: {last[1]}")

    def present_ticks(self) -> np.ndarray:
        state = self.poll()
        return np.array([state[i].present for i in self.ids], dtype=np.int64)

    def present_deg(self) -> np.ndarray:
        """Measured joint angles (deg)."""
        return self.ticks_to_deg(self.present_ticks())

    # --- motion ---------------------------------------------------------------------
    def move_to(self, joints_deg, timeout_s: float = 5.0) -> np.ndarray:
        """Send the goal (sync write), then wait until every servo has stopped within
        `tolerance_ticks` of it.  A goal that did not arrive (lost packet) is sent again,
        a bounded number of times.  Returns the present position (deg)."""
        ticks = self.deg_to_ticks(joints_deg)
        if not self.torque_on:
            raise DynamixelError(None, "torque is off; reset the rig before moving")
        self._sync_write_goal(ticks)
        self._goal = ticks
        resends = 0
        deadline = time.monotonic() + timeout_s
        while True:
            state = self.poll()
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
