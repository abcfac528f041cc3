"""`cablerepro calibrate` from a saved frame and the emulated arm."""

from __future__ import annotations

import argparse
import json

import cv2
import numpy as np
import pytest

from cablerepro.cli.rig import add_calibrate
from cablerepro.real.calibration import Calibration
from cablerepro.real.emulator import BusEmulator
from cablerepro.real.synthetic import example_corners, raw_view, render_workspace

FRAME = (848, 480)


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="cablerepro")
    add_calibrate(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["calibrate", *argv])
    return args.func(args)


@pytest.fixture
def frame_png(tmp_path):
    from cablerepro.real.calibration import CameraCalibration

    cal = CameraCalibration(example_corners(FRAME), FRAME, 90)
    raw = raw_view(render_workspace(np.array([10.0, 30.0, -20.0])), cal)
    path = tmp_path / "raw.png"
    cv2.imwrite(str(path), cv2.cvtColor(raw, cv2.COLOR_RGB2BGR))
    return path


def _corners_arg() -> str:
    return " ".join(f"{x:.2f},{y:.2f}" for x, y in example_corners(FRAME))


def test_calibrate_camera_and_read_joint_zeros(tmp_path, frame_png, capsys):
    zeros = {1: 2030, 2: 2077, 3: 1990}  # where the arm rests, held straight by hand
    with BusEmulator((1, 2, 3), start_ticks=zeros) as emu:
        emu.servos[1].set("torque_enable", 1)
        out = tmp_path / "cal.json"
        rc = run(["--out", str(out), "--frame", str(frame_png), "--corners", _corners_arg(),
                  "--port", emu.port, "--zeros", "read", "--directions", "1,-1,1",
                  "--preview", str(tmp_path / "preview.png")])
        assert rc == 0
        assert emu.torque() == {1: 0, 2: 0, 3: 0}  # read with torque off
    cal = Calibration.load(out)
    assert cal.arm.zero_ticks == (2030, 2077, 1990) and cal.arm.direction == (1, -1, 1)
    assert (cal.bus.port, cal.bus.baud, cal.bus.ids) == (emu.port, 57600, (1, 2, 3))
    assert cal.camera.frame_size == FRAME
    np.testing.assert_allclose(cal.camera.corners_px, example_corners(FRAME), atol=0.01)
    assert 28 < cal.camera.threshold <= 128  # Otsu: the cable only, not the arm's base
    assert (tmp_path / "preview.png").exists()
    assert "threshold" in capsys.readouterr().out


def test_update_keeps_what_is_not_given(tmp_path, frame_png):
    out = tmp_path / "cal.json"
    assert run(["--out", str(out), "--frame", str(frame_png), "--corners", _corners_arg(),
                "--zeros", "2000,2048,2100"]) == 0
    first = json.loads(out.read_text())
    assert run(["--out", str(out), "--update", "--no-camera", "--threshold", "70"]) == 0
    second = json.loads(out.read_text())
    assert second["camera"]["threshold"] == 70
    assert second["camera"]["corners_px"] == first["camera"]["corners_px"]
    assert second["arm"] == first["arm"]


def test_bad_input_is_reported(tmp_path, frame_png, capsys):
    out = tmp_path / "cal.json"
    assert run(["--out", str(out), "--frame", str(frame_png), "--corners", "1,2 3,4"]) == 1
    assert "8 numbers" in capsys.readouterr().err
    assert run(["--out", str(out), "--no-camera", "--zeros", "100,2048,2048"]) == 1
    assert "no room" in capsys.readouterr().err
    assert run(["--out", str(out), "--no-camera", "--port", "/nonexistent/tty",
                "--zeros", "read"]) == 1
    assert "cannot open port" in capsys.readouterr().err
    assert not out.exists()  # nothing half-written


def test_unplugged_adapter_is_an_error_not_a_traceback(tmp_path, monkeypatch, capsys):
    from cablerepro.real.dynamixel import ArmDriver

    with BusEmulator((1, 2, 3)) as emu:
        connect = ArmDriver.connect

        def connect_then_unplug(self):
            connect(self)
            emu.unplug()  # the adapter is pulled out right after the servos answered

        monkeypatch.setattr(ArmDriver, "connect", connect_then_unplug)
        out = tmp_path / "cal.json"
        assert run(["--out", str(out), "--no-camera", "--port", emu.port, "--zeros", "read"]) == 1
        err = capsys.readouterr().err
        assert err.startswith("error: ") and f"I/O error on port {emu.port}" in err
        assert "Traceback" not in err
        assert not out.exists()
