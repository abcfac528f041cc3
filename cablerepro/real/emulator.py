"""A Dynamixel protocol 2.0 bus of XM430 servos, emulated on a pseudo-terminal.

`BusEmulator` opens a pty pair and serves instruction packets arriving on the master side
in a thread; the real `dynamixel_sdk.PortHandler` opens the slave's path (`emu.port`) as
if it were a USB serial adapter.  Supported: ping, read, write, sync read, sync write,
reboot; the Dynamixel CRC-16 and byte stuffing both ways; status error bytes (CRC, access,
data limit, alert).  Faults can be injected: dropped instruction packets, corrupted status
packets, status error numbers, hardware error flags (latched until a reboot), a dead servo
that answers nothing (`kill`) and a vanished adapter (`unplug`: the pty's master side closes,
so the port's file descriptor fails with EIO, as when a USB adapter is pulled out).  A reboot
clears the hardware error, resets the RAM area and keeps the servo silent for `reboot_s`.

Every goal position that arrives is recorded in `goal_log`; one outside `allowed` ticks (the
range of motion the test considers safe) also lands in `violations`, which tests assert
stays empty.  Present position moves toward the goal, instantly or at profile velocity.
"""

from __future__ import annotations

import os
import select
import sys
import threading
import time
import tty
from collections.abc import Iterable
from dataclasses import dataclass, field

from . import tables as T

BROADCAST_ID = 0xFE
INST_PING, INST_READ, INST_WRITE = 0x01, 0x02, 0x03
INST_REBOOT, INST_STATUS = 0x08, 0x55
INST_SYNC_READ, INST_SYNC_WRITE = 0x82, 0x83
HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16(data: Iterable[int]) -> int:
    """The Dynamixel protocol 2.0 CRC-16 (polynomial 0x8005, initial value 0, no reflection)."""
    crc = 0
    for b in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Byte stuffing: after every FF FF FD inside the packet body insert an extra FD."""
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove byte stuffing (FF FF FD FD -> FF FF FD)."""
    out = bytearray()
    i = 0
    while i < len(body):
        out.append(body[i])
        if (body[i] == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF
                and i + 1 < len(body) and body[i + 1] == 0xFD):
            i += 1  # skip the stuffed FD
        i += 1
    return bytes(out)


def make_packet(dxl_id: int, instruction: int, params: bytes = b"") -> bytes:
    """A complete, stuffed packet with its CRC (used for status packets and in tests)."""
    body = stuff(bytes([instruction]) + params)
    length = len(body) + 2
    pkt = HEADER + bytes([dxl_id, length & 0xFF, length >> 8]) + body
    crc = crc16(pkt)
    return pkt + bytes([crc & 0xFF, crc >> 8])


@dataclass
class Servo:
    """One emulated XM430: its control table and motion state."""

    dxl_id: int
    memory: bytearray = field(default_factory=lambda: bytearray(T.TABLE_SIZE))
    position: float = float(T.CENTRE_TICKS)  # present position, ticks (fractional while moving)
    last_update: float = field(default_factory=time.monotonic)

    def __post_init__(self) -> None:
        for name, f in T.XM430.items():
            self.set(name, f.initial)
        self.set("id", self.dxl_id)
        self.set("present_position", int(round(self.position)))
        self.set("goal_position", int(round(self.position)))

    def get(self, name: str) -> int:
        f = T.XM430[name]
        raw = bytes(self.memory[f.address:f.address + f.size])
        return int.from_bytes(raw, "little", signed=f.signed)

    def set(self, name: str, value: int) -> None:
        f = T.XM430[name]
        self.memory[f.address:f.address + f.size] = int(value).to_bytes(
            f.size, "little", signed=f.signed)


@dataclass(frozen=True)
class GoalRecord:
    """A goal position as it arrived at a servo."""

    dxl_id: int
    ticks: int
    via: str  # "write" or "sync_write"
    allowed: bool


class BusEmulator:
    """Emulated servos behind one pseudo-terminal.

    ids: the servo IDs on the bus.  allowed: (min, max) goal ticks accepted as safe, per ID
    or one pair for all (a goal outside it is recorded as a violation).  instant: present
    position jumps to the goal; otherwise it moves at profile velocity times `speed_scale`
    (profile velocity 0 means the velocity limit).
    """

    def __init__(self, ids: Iterable[int] = (1, 2, 3), *,
                 allowed: tuple[int, int] | dict[int, tuple[int, int]] = (1024, 3072),
                 instant: bool = False, speed_scale: float = 1.0,
                 start_ticks: dict[int, int] | None = None, reboot_s: float = 0.05) -> None:
        self.servos = {i: Servo(i) for i in ids}
        for i, t in (start_ticks or {}).items():
            self.servos[i].position = float(t)
            self.servos[i].set("present_position", t)
            self.servos[i].set("goal_position", t)
        self.allowed = allowed
        self.instant = instant
        self.speed_scale = speed_scale
        self.goal_log: list[GoalRecord] = []
        self.violations: list[GoalRecord] = []
        self.packets: list[tuple[int, int]] = []  # (id, instruction) of every valid packet
        self._faults: list[dict] = []
        self._offline: dict[int, float] = {}  # servo ID -> silent until (monotonic time)
        self.reboot_s = float(reboot_s)
        self.unplugged = False
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line discipline before the SDK opens it
        self.port = os.ttyname(self._slave)
        self._thread = threading.Thread(target=self._serve, name="dxl-emulator", daemon=True)
        self._buf = bytearray()

    # --- lifecycle ---------------------------------------------------------------
    def start(self) -> BusEmulator:
        # The SDK polls the port in a busy loop; with the default 5 ms switch interval the
        # serving thread could wait that long for the GIL at every step and a status packet
        # would miss the SDK's ~35 ms timeout on a loaded machine.
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch, 0.0005))
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2)
        if hasattr(self, "_switch"):
            sys.setswitchinterval(self._switch)
            del self._switch
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> BusEmulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- fault injection ---------------------------------------------------------
    def inject(self, kind: str, count: int = 1, ids: Iterable[int] | None = None,
               error: int = 0) -> None:
        """Inject a fault for the next `count` packets addressed to `ids` (all when None).

        kind: "drop" (the instruction packet is lost: not executed, no reply), "corrupt"
        (executed, but the reply's CRC is wrong), "status_error" (the reply carries error
        number `error`, the instruction is not executed), "alert" (the reply has the alert
        bit set; the instruction is executed).
        """
        if kind not in ("drop", "corrupt", "status_error", "alert"):
            raise ValueError(f"unknown fault kind {kind!r}")
        with self._lock:
            self._faults.append({"kind": kind, "count": count,
                                 "ids": None if ids is None else set(ids), "error": error})

    def set_hardware_error(self, dxl_id: int, bits: int) -> None:
        """A persistent hardware fault: set Hardware Error Status; torque goes off, as the
        XM430's Shutdown setting does, and every reply carries the alert bit."""
        with self._lock:
            s = self.servos[dxl_id]
            s.set("hardware_error_status", bits)
            if bits & s.get("shutdown"):
                s.set("torque_enable", 0)

    def kill(self, dxl_id: int) -> None:
        """A dead servo (cable cut, burnt out): it executes and answers nothing from now on."""
        with self._lock:
            self._offline[dxl_id] = float("inf")

    def revive(self, dxl_id: int) -> None:
        with self._lock:
            self._offline.pop(dxl_id, None)

    def unplug(self) -> None:
        """The adapter vanishes: close the pty's master side and stop serving; every read,
        write and flush on the port then fails with an I/O error (EIO)."""
        self.unplugged = True
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2)
        try:
            os.close(self._master)
        except OSError:
            pass

    def _silent(self, dxl_id: int) -> bool:
        until = self._offline.get(dxl_id)
        return until is not None and time.monotonic() < until

    def clear_faults(self) -> None:
        with self._lock:
            self._faults.clear()

    def _take_fault(self, dxl_id: int) -> dict | None:
        for f in self._faults:
            if f["count"] > 0 and (f["ids"] is None or dxl_id in f["ids"]):
                f["count"] -= 1
                return f
        return None

    # --- state for tests ---------------------------------------------------------
    def positions(self) -> dict[int, int]:
        """Present positions (ticks) now, after advancing the motion model."""
        with self._lock:
            now = time.monotonic()
            for s in self.servos.values():
                self._advance(s, now)
            return {i: s.get("present_position") for i, s in self.servos.items()}

    def torque(self) -> dict[int, int]:
        with self._lock:
            return {i: s.get("torque_enable") for i, s in self.servos.items()}

    def _allowed_for(self, dxl_id: int) -> tuple[int, int]:
        if isinstance(self.allowed, dict):
            return self.allowed[dxl_id]
        return self.allowed

    # --- motion model ------------------------------------------------------------
    def _advance(self, s: Servo, now: float) -> None:
        dt = max(0.0, now - s.last_update)
        s.last_update = now
        goal = float(s.get("goal_position"))
        if not s.get("torque_enable"):
            s.set("moving", 0)
            s.set("present_velocity", 0)
            return
        if self.instant:
            s.position = goal
        else:
            units = s.get("profile_velocity") or s.get("velocity_limit") or 1
            speed = units * T.PROFILE_VELOCITY_RPM * T.TICKS_PER_REV / 60.0 * self.speed_scale
            step = speed * dt
            d = goal - s.position
            s.position = goal if abs(d) <= step else s.position + step * (1 if d > 0 else -1)
        moving = abs(goal - s.position) > 0.5
        s.set("moving", int(moving))
        s.set("moving_status", 0 if moving else 1)  # bit 0: in position
        s.set("present_velocity", 0 if not moving else int(s.get("profile_velocity")))
        s.set("present_position", int(round(s.position)))

    # --- serving -----------------------------------------------------------------
    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], 0.02)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                chunk = os.read(self._master, 4096)
            except OSError:
                return
            self._buf.extend(chunk)
            while True:
                pkt = self._next_packet()
                if pkt is None:
                    break
                with self._lock:
                    self._handle(*pkt)

    def _next_packet(self) -> tuple[int, int, bytes, bool] | None:
        """Cut the next instruction packet out of the buffer: (id, instruction, params,
        crc_ok); None while incomplete."""
        buf = self._buf
        i = buf.find(HEADER)
        if i < 0:
            del buf[:max(0, len(buf) - 3)]
            return None
        del buf[:i]
        if len(buf) < 7:
            return None
        length = buf[5] | (buf[6] << 8)
        if len(buf) < 7 + length:
            return None
        pkt = bytes(buf[:7 + length])
        del buf[:7 + length]
        crc_ok = crc16(pkt[:-2]) == (pkt[-2] | (pkt[-1] << 8))
        body = unstuff(pkt[7:-2])
        return pkt[4], body[0], body[1:], crc_ok

    def _reply(self, s: Servo, params: bytes = b"", error: int = 0) -> None:
        fault = self._take_fault(s.dxl_id)
        if s.get("hardware_error_status"):
            error |= T.STATUS_ALERT
        if fault and fault["kind"] == "alert":
            error |= T.STATUS_ALERT
        pkt = bytearray(make_packet(s.dxl_id, INST_STATUS, bytes([error]) + params))
        if fault and fault["kind"] == "corrupt":
            pkt[-1] ^= 0x5A
        os.write(self._master, bytes(pkt))

    def _handle(self, dxl_id: int, inst: int, params: bytes, crc_ok: bool) -> None:
        now = time.monotonic()
        if dxl_id == BROADCAST_ID:
            targets = [s for i, s in self.servos.items() if not self._silent(i)]
        elif dxl_id in self.servos and not self._silent(dxl_id):
            targets = [self.servos[dxl_id]]
        else:
            return  # not on this bus, dead or rebooting
        for s in targets:
            self._advance(s, now)
        if not crc_ok:
            if dxl_id != BROADCAST_ID:
                self._reply(targets[0], error=3)
            return
        self.packets.append((dxl_id, inst))
        if inst == INST_SYNC_WRITE:
            self._sync_write(params)
            return
        if inst == INST_SYNC_READ:
            self._sync_read(params)
            return
        if dxl_id == BROADCAST_ID:
            return
        s = targets[0]
        fault = self._peek_fault(s.dxl_id)
        if fault is not None and fault["kind"] in ("drop", "status_error"):
            self._take_fault(s.dxl_id)
            if fault["kind"] == "status_error":
                self._send_error(s, fault["error"])
            return
        if inst == INST_PING:
            self._reply(s, s.get("model_number").to_bytes(2, "little")
                        + bytes([s.get("firmware_version")]))
        elif inst == INST_READ:
            addr = params[0] | (params[1] << 8)
            n = params[2] | (params[3] << 8)
            if addr + n > T.TABLE_SIZE:
                self._reply(s, error=7)
            else:
                self._reply(s, bytes(s.memory[addr:addr + n]))
        elif inst == INST_WRITE:
            addr = params[0] | (params[1] << 8)
            err = self._write(s, addr, params[2:], via="write")
            self._reply(s, error=err)
        elif inst == INST_REBOOT:
            self._reply(s)  # the status packet goes out first, then the servo restarts
            self._reboot(s)
        else:
            self._reply(s, error=2)

    def _reboot(self, s: Servo) -> None:
        """Restart: hardware error cleared, RAM back to its initial values (torque off,
        goal where the horn is), silent for `reboot_s`."""
        present = int(round(s.position))
        for name, f in T.XM430.items():
            if f.address >= T.EEPROM_END:
                s.set(name, f.initial)
        s.set("present_position", present)
        s.set("goal_position", present)
        s.set("hardware_error_status", 0)
        if self.reboot_s > 0:
            self._offline[s.dxl_id] = time.monotonic() + self.reboot_s

    def _peek_fault(self, dxl_id: int) -> dict | None:
        for f in self._faults:
            if f["count"] > 0 and (f["ids"] is None or dxl_id in f["ids"]):
                return f
        return None

    def _send_error(self, s: Servo, error: int) -> None:
        os.write(self._master, make_packet(s.dxl_id, INST_STATUS, bytes([error & 0x7F])))

    def _write(self, s: Servo, addr: int, data: bytes, via: str) -> int:
        """Apply a write; returns the status error number (0 when accepted)."""
        if addr + len(data) > T.TABLE_SIZE:
            return 7
        goal_f = T.XM430["goal_position"]
        for a in range(addr, addr + len(data)):
            hit = T.field_at(a)
            if hit is not None and hit[1].access == "R":
                return 7
        if addr < T.EEPROM_END and s.get("torque_enable"):
            return 7  # EEPROM is locked while torque is on
        if addr <= goal_f.address < addr + len(data):
            off = goal_f.address - addr
            ticks = int.from_bytes(data[off:off + 4], "little", signed=True)
            lo, hi = self._allowed_for(s.dxl_id)
            rec = GoalRecord(s.dxl_id, ticks, via, lo <= ticks <= hi)
            self.goal_log.append(rec)
            if not rec.allowed:
                self.violations.append(rec)
            if not s.get("min_position_limit") <= ticks <= s.get("max_position_limit"):
                return 6  # data limit error; the goal is not taken
        if s.get("hardware_error_status") and addr <= 64 < addr + len(data) and data[64 - addr]:
            return 1  # torque cannot come back on until the fault is cleared by a reboot
        s.memory[addr:addr + len(data)] = data
        return 0

    def _sync_write(self, params: bytes) -> None:
        addr = params[0] | (params[1] << 8)
        n = params[2] | (params[3] << 8)
        rest = params[4:]
        for k in range(0, len(rest) - n, n + 1):
            sid, data = rest[k], rest[k + 1:k + 1 + n]
            s = self.servos.get(sid)
            if s is None or self._silent(sid):
                continue
            fault = self._peek_fault(sid)
            if fault is not None and fault["kind"] == "drop":
                self._take_fault(sid)
                continue
            self._write(s, addr, data, via="sync_write")

    def _sync_read(self, params: bytes) -> None:
        addr = params[0] | (params[1] << 8)
        n = params[2] | (params[3] << 8)
        for sid in params[4:]:
            s = self.servos.get(sid)
            if s is None or self._silent(sid):
                continue
            fault = self._peek_fault(sid)
            if fault is not None and fault["kind"] in ("drop", "status_error"):
                self._take_fault(sid)
                if fault["kind"] == "status_error":
                    self._send_error(s, fault["error"])
                continue
            if addr + n > T.TABLE_SIZE:
                self._reply(s, error=7)
            else:
                self._reply(s, bytes(s.memory[addr:addr + n]))
