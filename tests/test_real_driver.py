"""ArmDriver against the emulated bus: configuration, motion, unit conversion, faults."""

from __future__ import annotations

import time

import numpy as np
import pytest

from cablerepro.kinematics import JointTargetError
from cablerepro.real import tables as T
from cablerepro.real.dynamixel import ArmDriver
from cablerepro.real.emulator import BusEmulator
from cablerepro.real.faults import DynamixelError, UnsafeTargetError
from cablerepro.real.synthetic import EMULATED_DIRECTION, EMULATED_ZERO_TICKS, allowed_ticks

ZERO, DIRECTION, ALLOWED = EMULATED_ZERO_TICKS, EMULATED_DIRECTION, allowed_ticks()


def test_open_configures_every_servo(emu, arm):
    for i, z in zip((1, 2, 3), ZERO, strict=True):
        s = emu.servos[i]
        assert s.get("operating_mode") == 3
        assert s.get("torque_enable") == 1
        assert (s.get("min_position_limit"), s.get("max_position_limit")) == (z - 1024, z + 1024)
        assert s.get("profile_velocity") == 200 and s.get("profile_acceleration") == 100


def test_units_and_direction(arm):
    ticks = arm.deg_to_ticks([90.0, 45.0, -90.0])
    assert ticks.tolist() == [2048 + 1024, 2100 - 512, 2000 - 1024]
    np.testing.assert_allclose(arm.ticks_to_deg(ticks), [90.0, 45.0, -90.0])


def test_move_reaches_the_goal(emu, arm):
    target = np.array([30.0, -20.0, 10.0])
    reached = arm.move_to(target, unit="deg", timeout_s=3.0)
    np.testing.assert_allclose(reached, target, atol=arm.tolerance_ticks * T.DEG_PER_TICK)
    assert [r.ticks for r in emu.goal_log[-3:]] == arm.deg_to_ticks(target).tolist()
    np.testing.assert_allclose(arm.present_deg(), reached)


@pytest.mark.parametrize("bad", [[91.0, 0, 0], [0, -90.2, 0], [np.nan, 0, 0],
                                 [0, np.inf, 0], [0, 0], [[0, 0, 0]]])
def test_driver_refuses_unsafe_goals_before_sending(emu, arm, bad):
    before = len(emu.packets)
    with pytest.raises(JointTargetError):
        arm.move_to(bad, unit="deg")
    assert len(emu.packets) == before
    with pytest.raises(UnsafeTargetError):
        arm.check_ticks(np.array([2048, 2100, 3100]))  # joint 3 beyond +90 deg


def test_lost_and_corrupt_packets_are_retried(emu, arm):
    emu.inject("drop", count=2)
    emu.inject("corrupt", count=1)
    assert arm.read(2, "operating_mode") == 3
    emu.inject("drop", count=1, ids=[3])  # the sync write to servo 3 is lost: sent again
    arm.move_to([10.0, 10.0, 10.0], unit="deg", timeout_s=3.0)
    assert emu.servos[3].get("goal_position") == 2000 + round(10 / T.DEG_PER_TICK)


def test_persistent_timeout_names_the_servo(emu, arm):
    emu.inject("drop", count=100, ids=[2])
    t0 = time.monotonic()
    with pytest.raises(DynamixelError, match=r"servo ID 2: .*no status packet") as e:
        arm.read(2, "present_position")
    assert e.value.dxl_id == 2
    assert time.monotonic() - t0 < 1.0  # bounded: retries + 1 timeouts of ~35 ms
    emu.clear_faults()


def test_hardware_error_is_named(emu, arm):
    emu.set_hardware_error(3, 0x20)  # overload: torque off, alert bit on every reply
    with pytest.raises(DynamixelError, match=r"servo ID 3: .*overload error"):
        arm.move_to([0.0, 0.0, 5.0], unit="deg", timeout_s=2.0)


def test_transient_alert_is_retried(emu, arm):
    emu.inject("alert", count=1, ids=[1])
    reached = arm.move_to([5.0, 0.0, 0.0], unit="deg", timeout_s=2.0)
    assert emu._peek_fault(1) is None  # the alert was met, and the move went on
    goal = arm.deg_to_ticks([5.0, 0.0, 0.0])
    assert emu.servos[1].get("goal_position") == goal[0]
    assert np.allclose(reached, [5.0, 0.0, 0.0], atol=(arm.tolerance_ticks + 1) * 360 / 4096)


def test_status_error_is_named(emu, arm):
    emu.inject("status_error", count=10, ids=[1], error=7)
    with pytest.raises(DynamixelError, match=r"servo ID 1: .*access error"):
        arm.read(1, "profile_velocity")
    emu.clear_faults()


def test_motion_timeout_names_the_servo(emu):
    slow = BusEmulator((1, 2, 3), allowed=ALLOWED, speed_scale=0.01,
                       start_ticks=dict(zip((1, 2, 3), ZERO, strict=True))).start()
    a = ArmDriver(slow.port, 57600, (1, 2, 3), zero_ticks=ZERO, direction=DIRECTION)
    a.open()
    try:
        with pytest.raises(DynamixelError, match=r"servo ID 1: did not reach goal"):
            a.move_to([60.0, 0.0, 0.0], unit="deg", timeout_s=0.2)
    finally:
        a.close()
        slow.stop()
    assert slow.torque() == {1: 0, 2: 0, 3: 0}


def test_close_switches_torque_off(emu, arm):
    assert emu.torque() == {1: 1, 2: 1, 3: 1}
    arm.close()
    assert emu.torque() == {1: 0, 2: 0, 3: 0}
    arm.close()  # idempotent


def test_wrong_model_or_missing_servo(emu):
    a = ArmDriver(emu.port, 57600, (1, 2, 7), zero_ticks=ZERO, direction=DIRECTION, retries=1)
    with pytest.raises(DynamixelError, match="servo ID 7"):
        a.open()
    assert a.port is None
    emu.servos[2].set("model_number", 1060)  # an XL430
    a = ArmDriver(emu.port, 57600, (1, 2, 3), zero_ticks=ZERO, direction=DIRECTION)
    with pytest.raises(DynamixelError, match="servo ID 2: model number 1060"):
        a.open()


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="baud"):
        ArmDriver("/dev/null", 12345)
    with pytest.raises(ValueError, match="no room"):
        ArmDriver("/dev/null", zero_ticks=(500, 2048, 2048))
    with pytest.raises(ValueError, match="direction"):
        ArmDriver("/dev/null", direction=(1, 0, 1))
    with pytest.raises(DynamixelError, match="cannot open port"):
        ArmDriver("/nonexistent/port").open()
