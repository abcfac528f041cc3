"""RealRig on the emulated arm and the software camera: safety checks and torque off."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from fractions import Fraction

import numpy as np
import pytest

from cablerepro.kinematics import JointTargetError
from cablerepro.real import CalibrationError, CameraError, RigFaultError, open_rig
from cablerepro.real.synthetic import expected_grid


@pytest.fixture
def rig(setup):
    r = open_rig(setup.calibration_path, **setup.rig_options(ids="1,2,3", baud="57600"))
    yield r
    r.close()


def test_move_observes_what_the_servos_report(setup, rig):
    obs = rig.reset()
    np.testing.assert_allclose(obs.joints, 0.0, atol=1.0)
    target = np.array([-30.0, 45.0, 20.0])
    obs = rig.move(target, unit="deg")
    np.testing.assert_allclose(obs.joints, target, atol=1.0)
    np.testing.assert_allclose(obs.joints, setup.joints_deg(), atol=1e-9)
    assert int((obs.image != expected_grid(obs.joints)).sum()) <= 3
    assert obs.rgb.shape == (420, 640, 3) and obs.image.shape == (42, 64)


@pytest.mark.parametrize("bad", [[95.0, 0.0, 0.0], [0.0, -90.5, 0.0], [np.nan, 0.0, 0.0],
                                 [0.0, 0.0, np.inf], [90.0, 90.0, 0.0], [0.0, 0.0],
                                 "left", ["30", "0", "0"], [True, False, True],
                                 np.array([30.0 + 0.5j, 0.0, 0.0]),
                                 np.array([30, 0, 0], dtype="timedelta64[s]"),
                                 [1, [2], 3], [2 ** 1024, 0, 0], [Fraction(2 ** 1100, 3), 0, 0]])
def test_unsafe_targets_are_refused_before_any_packet(setup, rig, bad):
    rig.reset()
    packets, goals = len(setup.emulator.packets), len(setup.emulator.goal_log)
    with pytest.raises(JointTargetError):
        rig.move(bad, unit="deg")
    assert len(setup.emulator.packets) == packets  # nothing was sent at all
    assert len(setup.emulator.goal_log) == goals
    assert setup.emulator.torque() == {1: 1, 2: 1, 3: 1}  # a refusal changes nothing
    rig.move([10.0, 10.0, 10.0], unit="deg")  # and the rig goes on


def test_the_unit_must_be_named(setup, rig):
    rig.reset()
    packets = len(setup.emulator.packets)
    with pytest.raises(JointTargetError, match="unit='deg'"):
        rig.move([0.5, 0.5, 0.5])  # degrees or normalised? the rig does not guess
    with pytest.raises(JointTargetError, match="unit must be one of"):
        rig.move([0.5, 0.5, 0.5], unit="rad")
    with pytest.raises(JointTargetError, match=r"outside \[0, 1\]"):
        rig.move([30.0, 0.0, 0.0], unit="normalised")
    assert len(setup.emulator.packets) == packets
    obs = rig.move([0.5, 0.75, 0.25], unit="normalised")  # (deg + 90) / 180
    np.testing.assert_allclose(obs.joints, [0.0, 45.0, -45.0], atol=1.0)


def test_exception_switches_torque_off(setup, rig):
    rig.reset()
    setup.camera.paused.set()
    with pytest.raises(CameraError, match="camera stream lost"):
        rig.move([20.0, 0.0, 0.0], unit="deg")
    assert setup.emulator.torque() == {1: 0, 2: 0, 3: 0}
    setup.camera.paused.clear()
    with pytest.raises(RigFaultError):
        rig.move([0.0, 0.0, 0.0], unit="deg")
    rig.reset()  # re-arms: torque on, back home
    assert setup.emulator.torque() == {1: 1, 2: 1, 3: 1}


def test_ctrl_c_switches_torque_off(setup, rig):
    rig.reset()
    source = setup.camera.source
    real_read = source.read

    def interrupted(timeout_ms):
        source.read = real_read
        raise KeyboardInterrupt

    source.read = interrupted
    with pytest.raises(KeyboardInterrupt):
        rig.move([-20.0, 0.0, 0.0], unit="deg")
    assert setup.emulator.torque() == {1: 0, 2: 0, 3: 0}


def test_close_and_context_manager(setup):
    with open_rig(setup.calibration_path, **setup.rig_options()) as r:
        r.move([5.0, 5.0, 5.0], unit="deg")
        assert setup.emulator.torque() == {1: 1, 2: 1, 3: 1}
    assert setup.emulator.torque() == {1: 0, 2: 0, 3: 0}
    r.close()  # twice is fine
    with pytest.raises(RigFaultError, match="closed"):
        r.observe()


def test_make_rig_checks_its_options(setup):
    with pytest.raises(CalibrationError, match="2 servo IDs"):
        open_rig(setup.calibration_path, **setup.rig_options(ids=[1, 2]))
    with pytest.raises(CalibrationError, match="does not exist"):
        open_rig(setup.calibration_path.parent / "none.json", **setup.rig_options())


CHILD = textwrap.dedent("""
    import json, sys, tempfile
    from cablerepro.real import open_rig
    from cablerepro.real.synthetic import EmulatedSetup
    s = EmulatedSetup(tempfile.mkdtemp(), speed_scale=0.2).start()
    try:
        try:
            with open_rig(s.calibration_path, **s.rig_options(motion_timeout_s=60)) as rig:
                print("ready", flush=True)
                while True:
                    rig.move([60.0, 0.0, 0.0], unit="deg")
                    rig.move([-60.0, 0.0, 0.0], unit="deg")
        except KeyboardInterrupt:
            print(json.dumps({"torque": s.emulator.torque()}), flush=True)
    finally:
        s.stop()
""")


def test_sigterm_switches_torque_off():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    p = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True,
                         env=env)
    try:
        assert p.stdout.readline().strip() == "ready"
        p.send_signal(signal.SIGTERM)
        out, _ = p.communicate(timeout=20)
    finally:
        p.kill()
    assert json.loads(out.strip().splitlines()[-1]) == {"torque": {"1": 0, "2": 0, "3": 0}}
