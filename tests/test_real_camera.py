"""The camera path with synthetic frames through pyrealsense2's software device, and the
calibration file."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from cablerepro import imaging
from cablerepro.real.calibration import (
    ArmCalibration,
    Calibration,
    CalibrationError,
    CameraCalibration,
    otsu_threshold,
)
from cablerepro.real.camera import Camera, CameraError
from cablerepro.real.synthetic import (
    SoftwareCamera,
    example_corners,
    raw_view,
    render_workspace,
)

FRAME = (848, 480)
POSE = np.array([25.0, -40.0, 30.0])


def _camera_cal(threshold: int = 90) -> CameraCalibration:
    return CameraCalibration(example_corners(FRAME), FRAME, threshold)


def test_homography_maps_the_corners():
    cal = _camera_cal()
    h = cal.homography()
    for (x, y), (u, v) in zip(cal.corners_px, [(0, 0), (640, 0), (640, 420), (0, 420)],
                              strict=True):
        p = h @ np.array([x, y, 1.0])
        np.testing.assert_allclose(p[:2] / p[2], (u, v), atol=1e-3)


def test_software_device_frames_give_the_expected_grid():
    cal = _camera_cal()
    rect = render_workspace(POSE)
    raw = raw_view(rect, cal)
    assert raw.shape == (FRAME[1], FRAME[0], 3)
    sw = SoftwareCamera(lambda: raw, FRAME, fps=100).start()
    cam = Camera(sw.source, cal, warmup=3, timeout_ms=500)
    cam.start()
    try:
        obs = cam.observe(POSE)
    finally:
        cam.stop()
        sw.stop()
    assert obs.rgb.shape == (imaging.CAMERA_H, imaging.CAMERA_W, 3)
    expected = imaging.rgb_to_grid(rect, 90)
    assert obs.image.shape == imaging.GRID_SHAPE
    assert expected.sum() > 10
    # two resamplings (into the perspective view and back) move the cable by < 1 px
    assert int((obs.image != expected).sum()) <= 3
    # the raw frame itself is keystoned: without the homography the grid is wrong
    naive = imaging.rgb_to_grid(np.ascontiguousarray(raw[:420, :640]), 90)
    assert int((naive != expected).sum()) > 10
    np.testing.assert_array_equal(obs.joints, POSE)


def test_otsu_threshold_keeps_only_the_cable():
    rect = render_workspace(POSE)
    t = otsu_threshold(rect)
    assert 28 < t <= 128  # between the cable's grey level and the arm base's
    # the same model-grid image as the renderer's nominal threshold
    np.testing.assert_array_equal(imaging.rgb_to_grid(rect, t), imaging.rgb_to_grid(rect, 90))
    assert not np.array_equal(imaging.rgb_to_grid(rect, 140), imaging.rgb_to_grid(rect, 90))


def test_lost_stream_raises_after_bounded_retries():
    cal = _camera_cal()
    sw = SoftwareCamera(lambda: raw_view(render_workspace(POSE), cal), FRAME, fps=100).start()
    cam = Camera(sw.source, cal, warmup=1, retries=2, timeout_ms=100)
    cam.start()
    try:
        cam.rgb()
        sw.paused.set()  # the stream stops delivering
        t0 = time.monotonic()
        with pytest.raises(CameraError, match="camera stream lost: 3 tries failed"):
            cam.rgb()
        assert time.monotonic() - t0 < 1.5
        sw.paused.clear()  # it comes back: the next capture works again
        assert cam.rgb().shape == (420, 640, 3)
    finally:
        cam.stop()
        sw.stop()


def test_wrong_frame_size_is_refused():
    cal = _camera_cal()
    with pytest.raises(CalibrationError, match="calibration was made for 848x480"):
        cal.rectify(np.zeros((720, 1280, 3), np.uint8))


def test_calibration_file_round_trip(tmp_path):
    cal = Calibration(_camera_cal(77), ArmCalibration((2040, 2050, 2060), (1, -1, 1)), notes="x")
    path = cal.save(tmp_path / "sub" / "cal.json")
    assert [p.name for p in path.parent.iterdir()] == ["cal.json"]  # no temporary left
    back = Calibration.load(path)
    assert back.camera == cal.camera and back.arm == cal.arm and back.notes == "x"
    d = json.loads(path.read_text())
    assert d["format"] == "cablerepro-real-calibration" and d["camera"]["threshold"] == 77


def test_bad_calibration_files(tmp_path):
    with pytest.raises(CalibrationError, match="does not exist"):
        Calibration.load(tmp_path / "missing.json")
    p = tmp_path / "c.json"
    p.write_text("{not json")
    with pytest.raises(CalibrationError, match="not valid JSON"):
        Calibration.load(p)
    good = Calibration(_camera_cal()).to_dict()
    for key, value, msg in [("camera", {"corners_px": [[0, 0]]}, "malformed"),
                            ("arm", {"zero_ticks": [100, 2048, 2048], "direction": [1, 1, 1]},
                             "no room"),
                            ("arm", {"zero_ticks": [2048] * 3, "direction": [1, 2, 1]},
                             "direction"),
                            ("version", 99, "version")]:
        d = dict(good, **{key: value})
        p.write_text(json.dumps(d))
        with pytest.raises(CalibrationError, match=msg):
            Calibration.load(p)
    with pytest.raises(CalibrationError, match="order"):  # corners given anticlockwise
        CameraCalibration(tuple(reversed(example_corners(FRAME))), FRAME, 90)
    with pytest.raises(CalibrationError, match="convex"):
        CameraCalibration(((0, 0), (100, 100), (100, 0), (0, 100)), FRAME, 90)
