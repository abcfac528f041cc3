"""Faults on the emulated bus: each ends in a named error, a bounded time, torque off where
the bus still reaches, and a report of the servos that may still hold torque."""

from __future__ import annotations

import logging
import time

import numpy as np
import pytest

from cablerepro.cli import main
from cablerepro.kinematics import JointTargetError
from cablerepro.real import (
    CameraError,
    DynamixelError,
    EepromLockedError,
    LatchedHardwareError,
    PortError,
    RigFaultError,
    TorqueOffError,
    open_rig,
)
from cablerepro.real import tables as T
from cablerepro.real.dynamixel import ArmDriver
from cablerepro.real.emulator import INST_WRITE, BusEmulator
from cablerepro.real.synthetic import EMULATED_DIRECTION, EMULATED_ZERO_TICKS, allowed_ticks

ZERO, DIRECTION, ALLOWED = EMULATED_ZERO_TICKS, EMULATED_DIRECTION, allowed_ticks()


@pytest.fixture
def rig(setup):
    r = open_rig(setup.calibration_path, **setup.rig_options())
    r.reset()
    yield r
    r.close()


# --- a vanished adapter -------------------------------------------------------------------

def test_unplugged_adapter_is_a_port_error_naming_the_port(emu, arm, caplog):
    arm.move_to([10.0, 0.0, 0.0], unit="deg", timeout_s=3.0)
    emu.unplug()
    t0 = time.monotonic()
    with caplog.at_level(logging.ERROR, logger="cablerepro.real"):
        with pytest.raises(PortError, match=f"I/O error on port {emu.port}") as e:
            arm.move_to([20.0, 0.0, 0.0], unit="deg", timeout_s=3.0)
    assert time.monotonic() - t0 < 1.0
    assert e.value.port_name == emu.port
    assert e.value.holding == (1, 2, 3)  # torque-off was tried, and could not reach anyone
    assert "may still hold torque" in str(e.value)
    assert any("may still hold torque" in r.getMessage() for r in caplog.records)
    with pytest.raises(PortError):
        arm.read(1, "present_position")
    with pytest.raises(TorqueOffError, match="servo ID 1, servo ID 2, servo ID 3, which may "
                       "still hold torque.*remove power") as off:
        arm.close()  # the port is dead: no servo could be switched off, and the caller hears it
    assert off.value.holding == (1, 2, 3)
    assert arm.port is None
    arm.close()  # closing again does nothing


def test_unplugged_adapter_on_the_rig(setup, rig):
    setup.emulator.unplug()
    with pytest.raises(PortError, match=setup.emulator.port):
        rig.move([10.0, 0.0, 0.0], unit="deg")
    with pytest.raises(RigFaultError, match="reset"):
        rig.move([10.0, 0.0, 0.0], unit="deg")
    with pytest.raises(TorqueOffError, match="may still hold torque"):
        rig.close()


# --- targets at the driver ----------------------------------------------------------------

@pytest.mark.parametrize("bad", [[1, [2], 3], ["30", "0", "0"], [True, False, True],
                                 np.array([30 + 1j, 0, 0]), np.array([30, 0, 0], "m8[s]"),
                                 [2 ** 1024, 0, 0], None, {"a": 1}])
def test_driver_validates_its_targets(emu, arm, bad):
    before = len(emu.packets)
    with pytest.raises(JointTargetError):
        arm.move_to(bad, unit="deg")
    with pytest.raises(JointTargetError, match="unit"):
        arm.move_to([1.0, 2.0, 3.0])  # the unit must be named
    assert len(emu.packets) == before
    assert emu.torque() == {1: 1, 2: 1, 3: 1}  # a refusal changes nothing


# --- a dead servo and the torque-off report -----------------------------------------------

def test_dead_servo_is_reported_as_still_holding(setup, rig, caplog):
    setup.emulator.kill(2)
    t0 = time.monotonic()
    with caplog.at_level(logging.ERROR, logger="cablerepro.real"):
        with pytest.raises(DynamixelError, match="servo ID 2") as e:
            rig.move([20.0, 10.0, 0.0], unit="deg")
    assert time.monotonic() - t0 < 2.0
    assert e.value.holding == (2,)
    assert "torque off FAILED for servo ID 2, which may still hold torque" in str(e.value)
    assert [r for r in caplog.records if "servo ID 2, which may still hold torque" in r.getMessage()]
    torque = setup.emulator.torque()
    assert (torque[1], torque[3]) == (0, 0)  # the reachable servos are off
    setup.emulator.revive(2)
    rig.reset()
    assert setup.emulator.torque() == {1: 1, 2: 1, 3: 1}


def test_failed_torque_off_after_another_fault_is_in_the_error(setup, rig):
    def lost(joints):
        setup.emulator.kill(3)
        raise CameraError("camera stream lost")

    rig.camera.observe = lost
    with pytest.raises(CameraError) as e:
        rig.move([10.0, 0.0, 0.0], unit="deg")
    assert e.value.holding == (3,)
    assert any("servo ID 3, which may still hold torque" in n for n in e.value.__notes__)
    assert setup.emulator.torque()[1] == 0 and setup.emulator.torque()[2] == 0
    with pytest.raises(TorqueOffError, match="servo ID 3, which may still hold torque"):
        rig.close()  # servo 3 is still silent: closing says so too


def test_persistent_packet_loss_names_the_servo(setup, rig):
    setup.emulator.inject("drop", count=1000, ids=[1])
    with pytest.raises(DynamixelError, match="servo ID 1") as e:
        rig.move([10.0, 0.0, 0.0], unit="deg")
    setup.emulator.clear_faults()
    assert e.value.holding == (1,)  # its torque-off was lost too
    rig.reset()
    setup.emulator.inject("corrupt", count=1000, ids=[2])
    with pytest.raises(DynamixelError, match="servo ID 2"):
        rig.move([10.0, 0.0, 0.0], unit="deg")
    setup.emulator.clear_faults()


# --- a latched hardware error and the reboot path ----------------------------------------

def test_hardware_error_says_reboot_and_reboot_clears_it(setup, rig):
    emu = setup.emulator
    emu.set_hardware_error(3, 0x20)  # overload: torque off, alert on every reply
    t0 = time.monotonic()
    with pytest.raises(DynamixelError, match=r"servo ID 3: .*overload error.*reboot") as e:
        rig.move([0.0, 0.0, 10.0], unit="deg")
    assert time.monotonic() - t0 < 0.5  # no retries of what a retry cannot cure
    assert e.value.holding == ()
    assert emu.torque() == {1: 0, 2: 0, 3: 0}
    with pytest.raises(DynamixelError, match="cablerepro arm reboot"):
        rig.reset()  # fails, and says what to do
    rig.reboot()
    assert emu.servos[3].get("hardware_error_status") == 0
    assert emu.torque() == {1: 0, 2: 0, 3: 0}  # a reboot leaves torque off
    obs = rig.reset()
    np.testing.assert_allclose(obs.joints, 0.0, atol=1.0)
    rig.move([0.0, 0.0, 10.0], unit="deg")
    assert (INST_WRITE, 3) in {(inst, i) for i, inst in emu.packets}


def test_reboot_cli_step(setup, capsys):
    emu = setup.emulator
    emu.set_hardware_error(3, 0x04)  # overheating
    assert main(["arm", "reboot", "--calibration", str(setup.calibration_path),
                 "--only", "3"]) == 0
    out = capsys.readouterr().out
    assert "servo ID 3: rebooted; hardware error before: overheating error, after: none" in out
    assert "servo ID 1: not rebooted" in out
    assert emu.servos[3].get("hardware_error_status") == 0
    assert emu.torque() == {1: 0, 2: 0, 3: 0}
    assert emu.packets.count((3, 0x08)) == 1 and emu.packets.count((1, 0x08)) == 0


# --- a bare ArmDriver is safe on its own ----------------------------------------------------

def test_bare_driver_switches_torque_off_after_a_fault(emu, arm):
    emu.set_hardware_error(3, 0x20)
    with pytest.raises(DynamixelError, match="overload"):
        arm.move_to([0.0, 0.0, 5.0], unit="deg", timeout_s=2.0)
    assert emu.torque() == {1: 0, 2: 0, 3: 0}
    assert not arm.torque_on


def test_bare_driver_motion_timeout_switches_torque_off():
    slow = BusEmulator((1, 2, 3), allowed=ALLOWED, speed_scale=0.01,
                       start_ticks=dict(zip((1, 2, 3), ZERO, strict=True))).start()
    a = ArmDriver(slow.port, 57600, (1, 2, 3), zero_ticks=ZERO, direction=DIRECTION)
    a.open()
    try:
        with pytest.raises(DynamixelError, match="did not reach goal"):
            a.move_to([60.0, 0.0, 0.0], unit="deg", timeout_s=0.2)
        assert slow.torque() == {1: 0, 2: 0, 3: 0}  # before close()
    finally:
        a.close()
        slow.stop()


def test_eeprom_write_with_torque_on_is_refused_without_a_packet(emu, arm):
    writes = sum(1 for _, inst in emu.packets if inst == INST_WRITE)
    with pytest.raises(EepromLockedError, match="operating_mode is in EEPROM.*torque off first"):
        arm.write(1, "operating_mode", 3)
    assert sum(1 for _, inst in emu.packets if inst == INST_WRITE) == writes
    assert emu.torque() == {1: 1, 2: 1, 3: 1}  # a refusal changes nothing
    arm.torque_on = False  # the driver's flag is wrong: the servo is asked
    with pytest.raises(EepromLockedError):
        arm.write(2, "min_position_limit", 1000)
    assert sum(1 for _, inst in emu.packets if inst == INST_WRITE) == writes
    arm.set_torque(False)
    arm.write(1, "return_delay_time", 10)
    assert emu.servos[1].get("return_delay_time") == 10


def test_refusals_by_the_servo_are_not_retried(emu, arm):
    emu.inject("status_error", count=10, ids=[1], error=7)
    n = len(emu.packets)
    with pytest.raises(DynamixelError, match=r"servo ID 1: read profile_velocity refused: access"):
        arm.read(1, "profile_velocity")
    assert emu.packets[n] == (1, 0x02)  # one read, then the torque-off writes only
    assert sum(1 for p in emu.packets[n:] if p == (1, 0x02)) == 1
    emu.clear_faults()


# --- arm-only rig and the direction check ---------------------------------------------------

def test_arm_only_rig(setup):
    with open_rig(setup.calibration_path, arm_only=True, settle_s=0.0, cadence_s=0.0) as r:
        assert r.camera is None
        r.rearm()
        n = len(setup.emulator.packets)
        with pytest.raises(RigFaultError, match="arm-only"):
            r.move([10.0, 0.0, 0.0], unit="deg")
        with pytest.raises(RigFaultError, match="arm-only"):
            r.observe()
        assert len(setup.emulator.packets) == n
        measured = r.move_joints([0.0, 20.0, 0.0], unit="deg")
        np.testing.assert_allclose(measured, [0.0, 20.0, 0.0], atol=1.0)
    assert setup.emulator.torque() == {1: 0, 2: 0, 3: 0}


def test_direction_check_command(setup, capsys):
    emu = setup.emulator
    rc = main(["arm", "check-direction", "--calibration", str(setup.calibration_path),
               "--joint", "2", "--deg", "20", "--hold", "0"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "joint 2 (servo ID 2): commanded +20 deg, measured +20." in out
    assert "counter-clockwise" in out and "--directions" in out
    # direction -1 on joint 2: +20 deg is 228 ticks below its zero, and back home after
    goals2 = [r.ticks for r in emu.goal_log if r.dxl_id == 2]
    assert 2100 - round(20 / T.DEG_PER_TICK) in goals2 and goals2[-1] == 2100
    assert emu.torque() == {1: 0, 2: 0, 3: 0}
    assert main(["arm", "check-direction", "--calibration", str(setup.calibration_path),
                 "--joint", "5"]) == 1
    assert "--joint must be 1..3" in capsys.readouterr().err


# --- a latched hardware error before a move, and a failed torque-off at close --------------

@pytest.mark.parametrize("bits, name", [(0x20, "overload error"), (0x04, "overheating error"),
                                        (0x24, "overheating error, overload error")])
def test_a_latched_error_before_a_move_sends_no_goal(emu, arm, bits, name):
    """A servo latched a hardware error between moves (its torque went off, the others hold
    theirs): the next move reads every Hardware Error Status first and refuses by name,
    before any goal packet, so no healthy servo starts to move."""
    arm.move_to([10.0, 5.0, 0.0], unit="deg", timeout_s=3.0)
    goals, before, n0 = len(emu.goal_log), emu.positions(), len(emu.packets)
    emu.set_hardware_error(2, bits)
    with pytest.raises(LatchedHardwareError, match=rf"servo ID 2: hardware error latched before "
                       rf"the move \(servo ID 2: {name} \(0x{bits:02x}\)\); no goal position was "
                       rf"sent; .*cablerepro arm reboot") as e:
        arm.move_to([-20.0, 30.0, 15.0], unit="deg", timeout_s=3.0)
    assert e.value.errors == {2: bits} and e.value.dxl_id == 2
    assert len(emu.goal_log) == goals  # not one goal packet
    assert 0x83 not in {inst for _, inst in emu.packets[n0:]}  # no sync write either
    time.sleep(0.05)
    assert emu.positions() == before  # nothing moved
    assert emu.torque() == {1: 0, 2: 0, 3: 0}  # and the arm is stopped
    arm.reboot([2])
    arm.configure()
    arm.move_to([-20.0, 30.0, 15.0], unit="deg", timeout_s=3.0)  # rebooted, it moves again


def test_every_servo_holding_an_error_is_named(emu, arm):
    emu.set_hardware_error(1, 0x20)
    emu.set_hardware_error(3, 0x10)
    with pytest.raises(LatchedHardwareError, match="servo ID 1: overload error.*servo ID 3: "
                       "electrical shock error") as e:
        arm.move_to([0.0, 0.0, 5.0], unit="deg")
    assert e.value.errors == {1: 0x20, 3: 0x10}


def test_a_latched_error_on_the_rig_says_how_to_recover(setup, rig):
    emu = setup.emulator
    emu.set_hardware_error(3, 0x20)
    goals = len(emu.goal_log)
    with pytest.raises(LatchedHardwareError, match="cablerepro arm reboot"):
        rig.move([0.0, 10.0, 0.0], unit="deg")
    assert len(emu.goal_log) == goals
    with pytest.raises(RigFaultError, match="reset"):
        rig.move([0.0, 10.0, 0.0], unit="deg")


@pytest.mark.parametrize("how", ["silent", "result fail"])
def test_a_failed_torque_off_at_close_is_raised_naming_the_servo(emu, arm, caplog, how):
    if how == "silent":
        emu.kill(3)
    else:
        emu.inject("status_error", count=1000, ids=[3], error=1)
    with caplog.at_level(logging.ERROR, logger="cablerepro.real"):
        with pytest.raises(TorqueOffError, match=f"closing {emu.port}: torque off FAILED for "
                           "servo ID 3, which may still hold torque.*remove power") as e:
            arm.close()
    assert e.value.holding == (3,) and arm.holding == (3,)
    assert (emu.torque()[1], emu.torque()[2]) == (0, 0)
    assert arm.port is None
    arm.close()  # closing twice stays harmless
    assert any("closing" in r.getMessage() for r in caplog.records)


def test_close_after_another_error_keeps_that_error_first(emu):
    """A fault while opening closes the driver; a failed torque-off then is a note on the
    error that stopped the opening, not a new error in its place."""
    arm = ArmDriver(emu.port, 57600, (1, 2, 3), zero_ticks=ZERO, direction=DIRECTION, retries=1)
    emu.kill(3)
    with pytest.raises(DynamixelError, match="servo ID 3: ping failed") as e:
        arm.open()
    assert not isinstance(e.value, TorqueOffError)
    assert any(n.startswith(f"Dynamixel bus: closing {emu.port}: torque off FAILED for servo "
                            "ID 3") for n in e.value.__notes__)
    assert arm.port is None


def test_the_cli_prints_a_failed_torque_off(setup, capsys):
    setup.emulator.kill(2)
    code = main(["arm", "reboot", "--calibration", str(setup.calibration_path), "--only", "1"])
    err = capsys.readouterr().err
    assert code == 1
    assert "servo ID 2" in err
