
"""The protocol 2.0 emulator, driven by the real dynamixel_sdk through a pseudo-terminal."""

from __future__ import annotations

import random
import termios
import time

import pytest
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
)

from cablerepro.real import tables as T
from cablerepro.real.bus import LatencyPort
from cablerepro.real.emulator import BusEmulator, crc16, make_packet, stuff, unstuff


@pytest.fixture
def bus():
    emu = BusEmulator((1, 2, 3), allowed=(1024, 3072), instant=True).start()
    port = LatencyPort(emu.port, latency_ms=60)  # generous: the test machine may be busy
    assert port.openPort() and port.setBaudRate(57600)
    yield emu, port, PacketHandler(2.0)
    port.closePort()
    emu.stop()


def test_crc_matches_the_sdk():
    ph = PacketHandler(2.0)
    rng = random.Random(0)
    for n in (1, 7, 50, 200):
        data = [rng.randrange(256) for _ in range(n)]
        assert crc16(data) == ph.updateCRC(0, data, n)
    # the e-Manual's example: ping to ID 1 has CRC 0x4E19 (bytes 19 4E)
    assert make_packet(1, 0x01)[-2:] == bytes([0x19, 0x4E])


def test_byte_stuffing_round_trip():
    raw = bytes([0x10, 0xFF, 0xFF, 0xFD, 0x01, 0xFF, 0xFF, 0xFD])
    stuffed = stuff(raw)
    assert stuffed == bytes([0x10, 0xFF, 0xFF, 0xFD, 0xFD, 0x01, 0xFF, 0xFF, 0xFD, 0xFD])
    assert unstuff(stuffed) == raw


def test_ping_read_write(bus):
    emu, port, ph = bus
    model, result, error = ph.ping(port, 2)
    assert (model, result, error) == (T.MODEL_NUMBER_XM430_W350, COMM_SUCCESS, 0)
    assert ph.ping(port, 9)[1] == COMM_RX_TIMEOUT  # nobody at ID 9
    assert ph.read1ByteTxRx(port, 1, 11) == (3, COMM_SUCCESS, 0)  # position mode
    assert ph.write4ByteTxRx(port, 1, 112, 123) == (COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 1, 112) == (123, COMM_SUCCESS, 0)


def test_status_errors(bus):
    emu, port, ph = bus
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (COMM_SUCCESS, 0)
    # EEPROM is locked while torque is on: access error (7)
    assert ph.write1ByteTxRx(port, 1, 11, 1) == (COMM_SUCCESS, 7)
    # writing a read-only field: access error
    assert ph.write4ByteTxRx(port, 1, 132, 5)[1] == 7
    # a goal beyond Max Position Limit: data limit error (6), and the goal is not taken
    ph.write1ByteTxRx(port, 1, 64, 0)
    assert ph.write4ByteTxRx(port, 1, 48, 3000) == (COMM_SUCCESS, 0)
    assert ph.write4ByteTxRx(port, 1, 116, 3050) == (COMM_SUCCESS, 6)
    assert ph.read4ByteTxRx(port, 1, 116)[0] == 2048
    assert [r.ticks for r in emu.violations] == []  # 3050 is inside the test's allowed range


def test_sync_write_and_sync_read(bus):
    emu, port, ph = bus
    for i in (1, 2, 3):
        ph.write1ByteTxRx(port, i, 64, 1)
    sw = GroupSyncWrite(port, ph, 116, 4)
    goals = {1: 1500, 2: 2500, 3: 3000}
    for i, g in goals.items():
        sw.addParam(i, list(g.to_bytes(4, "little")))
    assert sw.txPacket() == COMM_SUCCESS
    sr = GroupSyncRead(port, ph, 132, 4)
    for i in goals:
        sr.addParam(i)
    assert sr.txRxPacket() == COMM_SUCCESS
    assert {i: sr.getData(i, 132, 4) for i in goals} == goals
    assert [(r.dxl_id, r.ticks, r.via) for r in emu.goal_log] == [
        (1, 1500, "sync_write"), (2, 2500, "sync_write"), (3, 3000, "sync_write")]


def test_violations_are_recorded(bus):
    emu, port, ph = bus
    ph.write4ByteTxRx(port, 2, 116, 4000)  # outside the allowed 1024..3072
    deadline = time.monotonic() + 2.0  # on a loaded machine the reply may time out first
    while not emu.violations and time.monotonic() < deadline:
        time.sleep(0.01)
    assert [(r.dxl_id, r.ticks) for r in emu.violations] == [(2, 4000)]


def test_motion_at_profile_velocity():
    with BusEmulator((1,), speed_scale=1.0) as emu:
        port = LatencyPort(emu.port, latency_ms=60)
        assert port.openPort()
        ph = PacketHandler(2.0)
        ph.write4ByteTxRx(port, 1, 112, 100)  # 22.9 rev/min = 1563 ticks/s
        ph.write1ByteTxRx(port, 1, 64, 1)
        ph.write4ByteTxRx(port, 1, 116, 3048)
        moving, _, _ = ph.read1ByteTxRx(port, 1, 122)
        assert moving == 1
        assert 2048 <= ph.read4ByteTxRx(port, 1, 132)[0] < 3048
        port.closePort()


def test_fault_injection(bus):
    emu, port, ph = bus
    emu.inject("drop")
    assert ph.ping(port, 1)[1] == COMM_RX_TIMEOUT
    emu.inject("corrupt")
    assert ph.ping(port, 1)[1] == COMM_RX_CORRUPT
    emu.inject("status_error", error=1)
    assert ph.ping(port, 1)[1:] == (COMM_SUCCESS, 1)
    emu.inject("alert", ids=[2])
    assert ph.ping(port, 1)[2] == 0
    assert ph.ping(port, 2)[2] == T.STATUS_ALERT
    emu.set_hardware_error(3, 0x20)  # overload
    assert ph.ping(port, 3)[2] & T.STATUS_ALERT
    assert ph.read1ByteTxRx(port, 3, 70)[0] == 0x20
    assert ph.ping(port, 1) == (T.MODEL_NUMBER_XM430_W350, COMM_SUCCESS, 0)  # faults are spent


def test_the_sdk_port_handler_opens_the_pty_by_path():
    from dynamixel_sdk import PortHandler

    with BusEmulator((1,)) as emu:
        assert emu.port.startswith("/dev/pts/")
        port = PortHandler(emu.port)
        assert port.openPort() and port.setBaudRate(57600) and port.getBaudRate() == 57600
        ph = PacketHandler(2.0)
        results = [ph.ping(port, 1)[1] for _ in range(5)]
        assert COMM_SUCCESS in results  # the SDK's own 34 ms timeout may be missed when busy
        port.closePort()


def test_dead_servo_unplugged_adapter_and_reboot(bus):
    emu, port, ph = bus
    emu.kill(2)
    assert ph.ping(port, 2)[1] == COMM_RX_TIMEOUT
    assert ph.ping(port, 1)[1] == COMM_SUCCESS
    emu.revive(2)
    assert ph.ping(port, 2)[1] == COMM_SUCCESS
    # a reboot answers, clears the hardware error, resets RAM and is silent a while
    ph.write4ByteTxRx(port, 3, 112, 123)
    emu.set_hardware_error(3, 0x20)
    assert ph.reboot(port, 3)[0] == COMM_SUCCESS  # the reply still carries the alert bit
    assert ph.ping(port, 3)[1] == COMM_RX_TIMEOUT  # still booting (reboot_s)
    time.sleep(emu.reboot_s + 0.02)
    assert ph.read1ByteTxRx(port, 3, 70) == (0, COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 3, 112)[0] == 0  # profile velocity back at its default
    emu.unplug()
    with pytest.raises(termios.error):
        port.clearPort()  # the SDK's own calls fail with EIO, like a pulled-out adapter
