"""One bus of XM430 servos through `dynamixel_sdk` (protocol 2.0): ping, read and write
of one control-table field, one sync read of every servo, each retried, and the fail-safe
around every public operation (book/real_rig.md, section Faults).

`ServoBus` knows the protocol and the faults, not the arm: `cablerepro.real.dynamixel`'s
`ArmDriver` adds the calibration (degrees to ticks), goals and motion on top.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Iterator, Sequence

from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, PacketHandler, PortHandler

from ..kinematics import JointTargetError
from . import tables as T
from .faults import (
    FINAL_ERRORS,
    PORT_ERRORS,
    REBOOT_ADVICE,
    DynamixelError,
    EepromLockedError,
    PortError,
    torque_report,
)

log = logging.getLogger("cablerepro.real")

DEFAULT_PORT = "/dev/ttyUSB0"
DEFAULT_BAUD = 57600
DEFAULT_IDS = (1, 2, 3)


class LatencyPort(PortHandler):
    """A PortHandler whose status-packet timeout uses `latency_ms` for the USB adapter's
    latency timer (the SDK assumes the FTDI default of 16 ms)."""

    def __init__(self, port_name: str, latency_ms: float = 16.0) -> None:
        super().__init__(port_name)
        self.latency_ms = float(latency_ms)

    def setPacketTimeout(self, packet_length) -> None:  # noqa: N802 - the SDK's name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.latency_ms * 2.0 + 2.0


def le_bytes(value: int, size: int) -> list[int]:
    """`value` as `size` little-endian bytes (a control-table field's wire form)."""
    return list(int(value).to_bytes(size, "little", signed=value < 0))


def from_le(data: Sequence[int], signed: bool) -> int:
    """The integer that little-endian `data` holds."""
    return int.from_bytes(bytes(data), "little", signed=signed)


class ServoBus:
    """The servos `ids` on the serial port `port` at `baud`: every transfer retried
    `retries` times, then a `DynamixelError` naming the servo and the fault; after any fault
    of a public operation, torque off on every servo it can reach (`holding` names those it
    could not).  latency_ms: the USB adapter's latency timer, which sets the status-packet
    timeout."""

    def __init__(self, port: str = DEFAULT_PORT, baud: int = DEFAULT_BAUD,
                 ids: Sequence[int] = DEFAULT_IDS, *, retries: int = 3, latency_ms: float = 16.0,
                 port_factory: Callable[[str], PortHandler] | None = None) -> None:
        self.ids = tuple(int(i) for i in ids)
        if len(self.ids) != len(set(self.ids)) or not all(0 <= i <= 252 for i in self.ids):
            raise ValueError(f"servo IDs must be distinct integers in 0..252, got {ids!r}")
        self.port_name = port
        self.baud = int(baud)
        if self.baud not in T.BAUD_CODES:
            raise ValueError(f"baud rate {baud} is not one the XM430 supports: "
                             f"{sorted(T.BAUD_CODES)}")
        self.retries = int(retries)
        self._port_factory = port_factory or (lambda name: LatencyPort(name, latency_ms))
        self.port: PortHandler | None = None
        self.ph = PacketHandler(2.0)
        self.torque_on = False
        self.holding: tuple[int, ...] = ()  # servos whose last torque-off failed
        self._depth = 0  # nesting of public operations (only the outermost one cleans up)

    # --- fail-safe ----------------------------------------------------------------
    @contextlib.contextmanager
    def _failsafe(self) -> Iterator[None]:
        """Around every public operation: on a fault (Ctrl-C included) switch torque off on
        every servo, log and report which could not be reached, and re-raise.  A refusal
        before any packet (a bad target, a locked EEPROM) changes nothing."""
        self._depth += 1
        try:
            yield
        except (JointTargetError, EepromLockedError):
            raise
        except BaseException as e:
            if self._depth == 1 and self.port is not None:
                self._after_fault(e)
            raise
        finally:
            self._depth -= 1

    def _after_fault(self, e: BaseException) -> None:
        if isinstance(e, DynamixelError) and e.torque_faults is not None:
            return
        faults = self.torque_off_best_effort()
        report = torque_report(faults, self.holding)
        (log.error if self.holding else log.warning)("%s: %s; %s", self.port_name, e, report)
        if isinstance(e, DynamixelError):
            e.add_torque_report(faults, self.holding)
        else:
            e.torque_faults, e.holding = faults, self.holding  # type: ignore[attr-defined]
            e.add_note(report)

    def _io(self, what: str, fn: Callable, *args):
        """One SDK call; an I/O error of the port becomes a `PortError` naming the port."""
        try:
            return fn(*args)
        except DynamixelError:
            raise
        except PORT_ERRORS as e:  # pyserial's SerialException is an OSError
            raise PortError(self.port_name, what, e) from e

    def torque_off_best_effort(self) -> list[str]:
        """Switch torque off on every servo, trying each a few times (not at all once the
        port itself has failed); returns the faults of servos that could not be reached
        (never raises) and keeps their IDs in `holding`."""
        faults: list[str] = []
        holding: list[int] = []
        if self.port is None:
            return faults
        port_dead = False
        for i in self.ids:
            self.port.is_using = False
            if port_dead:
                faults.append(f"servo ID {i}: not tried, the port is gone")
                holding.append(i)
                continue
            try:
                self._write_field(i, "torque_enable", 0, ignore_alert=True)
            except Exception as e:  # noqa: BLE001 - best effort, reported to the caller
                faults.append(f"servo ID {i}: {e.fault}" if isinstance(e, DynamixelError)
                              else f"servo ID {i}: {e}")
                holding.append(i)
                port_dead = isinstance(e, PortError)
        self.torque_on = False
        self.holding = tuple(holding)
        return faults

    # --- single-servo transfers ---------------------------------------------------

    def _require_port(self) -> PortHandler:
        if self.port is None:
            raise DynamixelError(None, "port is not open")
        return self.port

    def _fault(self, dxl_id: int, result: int, error: int) -> tuple[str, bool]:
        """Describe a failed transfer and whether retrying is pointless; for an alert, read
        which hardware error it is (a latched one needs a reboot)."""
        if result != COMM_SUCCESS:
            return self.ph.getTxRxResult(result).strip(), False
        text = T.describe_status_error(error)
        final = (error & 0x7F) in FINAL_ERRORS
        if error & T.STATUS_ALERT:
            bits = self._hardware_error(dxl_id)
            if bits:
                return f"{text}: {T.describe_hardware_error(bits)}; {REBOOT_ADVICE}", True
            if bits is not None:
                text += ": hardware error status 0x00 (transient)"
        return text, final

    def _hardware_error(self, dxl_id: int) -> int | None:
        port = self._require_port()
        f = T.XM430["hardware_error_status"]
        for _ in range(2):
            port.is_using = False
            value, result, _ = self._io("read hardware error status", self.ph.read1ByteTxRx,
                                        port, dxl_id, f.address)
            if result == COMM_SUCCESS:
                return int(value)
        return None

    def _retry(self, dxl_id: int, what: str, attempt: Callable[[], tuple[object, int, int]],
               ignore_alert: bool = False):
        faults = []
        for _ in range(self.retries + 1):
            value, result, error = self._io(what, attempt)
            if ignore_alert:
                error &= ~T.STATUS_ALERT
            if result == COMM_SUCCESS and error == 0:
                return value
            text, final = self._fault(dxl_id, result, error)
            faults.append(text)
            if final:
                raise DynamixelError(dxl_id, f"{what} refused: {text}")
            self._recover()
        raise DynamixelError(dxl_id, f"{what} failed {len(faults)} times: {faults[-1]}")

    def _recover(self) -> None:
        time.sleep(0.002)
        port = self._require_port()
        port.is_using = False
        self._io("clear port", port.clearPort)

    def ping(self, dxl_id: int) -> int:
        """Model number of `dxl_id` (an alert bit does not fail a ping)."""
        with self._failsafe():
            port = self._require_port()
            return int(self._retry(dxl_id, "ping", lambda: self.ph.ping(port, dxl_id),
                                   ignore_alert=True))

    def read(self, dxl_id: int, name: str, ignore_alert: bool = False) -> int:
        """Read one control-table field."""
        f = T.XM430[name]
        with self._failsafe():
            port = self._require_port()

            def attempt():
                data, result, error = self.ph.readTxRx(port, dxl_id, f.address, f.size)
                value = from_le(data, f.signed) if result == COMM_SUCCESS else None
                return value, result, error

            return int(self._retry(dxl_id, f"read {name}", attempt, ignore_alert=ignore_alert))

    def write(self, dxl_id: int, name: str, value: int, ignore_alert: bool = False) -> None:
        """Write one control-table field (goal positions go through `move_to` only).  An
        EEPROM field (address < 64) is refused with `EepromLockedError`, before any write,
        while torque is on: the servo would refuse it."""
        if name == "goal_position":
            raise ValueError("goal positions are sent by move_to, which range-checks them")
        f = T.XM430[name]
        if "W" not in f.access:
            raise ValueError(f"{name} is read-only")
        with self._failsafe():
            if f.address < T.EEPROM_END:
                on = self.torque_on or self.read(dxl_id, "torque_enable", ignore_alert=True)
                if on:
                    raise EepromLockedError(dxl_id, f"{name} is in EEPROM, which the servo "
                                            "locks while torque is on; nothing was sent: "
                                            "switch torque off first (set_torque(False))")
            self._write_field(dxl_id, name, value, ignore_alert=ignore_alert)

    def _write_field(self, dxl_id: int, name: str, value: int, ignore_alert: bool = False) -> None:
        port = self._require_port()
        f = T.XM430[name]
        data = le_bytes(value, f.size)

        def attempt():
            result, error = self.ph.writeTxRx(port, dxl_id, f.address, f.size, data)
            return None, result, error

        self._retry(dxl_id, f"write {name}={value}", attempt, ignore_alert=ignore_alert)

    # --- group transfers ------------------------------------------------------------

    def _sync_read(self, address: int, length: int, what: str = "sync read",
                   ignore_alert: bool = False) -> dict[int, bytes]:
        """One sync read of `length` bytes at `address` from every servo: {id: data}.
        Timeouts and corrupt packets are retried; a refusal, or (unless `ignore_alert`) a
        latched hardware error, is raised at once."""
        port = self._require_port()
        group = GroupSyncRead(port, self.ph, address, length)
        for i in self.ids:
            group.addParam(i)
        last: tuple[int, str] = (self.ids[0], "")
        for _ in range(self.retries + 1):
            out: dict[int, bytes] = {}
            port.is_using = False
            if self._io(what, group.txPacket) != COMM_SUCCESS:
                last = (self.ids[0], f"cannot send the {what}")
                self._recover()
                continue
            for i in self.ids:
                # readRx, not GroupSyncRead.rxPacket, so that the error byte is kept
                data, result, error = self._io(what, self.ph.readRx, port, i, length)
                if ignore_alert:
                    error &= ~T.STATUS_ALERT
                if result != COMM_SUCCESS or error != 0 or len(data) != length:
                    if result != COMM_SUCCESS or error:
                        text, final = self._fault(i, result, error)
                        if final:
                            port.is_using = False
                            raise DynamixelError(i, f"{what} refused: {text}")
                    else:
                        text = "short status packet"
                    last = (i, text)
                    break
                out[i] = bytes(data)
            port.is_using = False
            if len(out) == len(self.ids):
                return out
            self._recover()
        raise DynamixelError(last[0], f"{what} failed {self.retries + 1} times: {last[1]}")
