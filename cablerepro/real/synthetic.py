"""A synthetic RealSense: frames pushed through `pyrealsense2`'s software device.

`SoftwareCamera` owns an `rs.software_device` with one colour sensor and a thread that
renders a frame with `frame_fn()` and hands it to the sensor at `fps`; `.source` is a
`SensorSource` that `Camera` (and so `open_rig(camera=...)`) reads like the real camera.
`raw_view` puts a rectified workspace image into a camera frame seen in perspective, the
inverse of the calibration's homography, so the whole camera path is exercised.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import cv2
import numpy as np

from .. import imaging, kinematics
from .calibration import CameraCalibration
from .camera import SensorSource

CABLE_LENGTH_MM = 250.0
FLOOR_RGB = (110, 110, 110)  # outside the workspace
# The emulated arm: servo IDs, the ticks at 0 deg and the turning direction of each servo,
# and the range the emulator accepts, +-90 deg (1024 ticks) around zero.
EMULATED_IDS = (1, 2, 3)
EMULATED_ZERO_TICKS = (2048, 2100, 2000)
EMULATED_DIRECTION = (1, -1, 1)
SPAN_TICKS = 1024


def allowed_ticks(zero_ticks=EMULATED_ZERO_TICKS, ids=EMULATED_IDS) -> dict[int, tuple[int, int]]:
    """Per servo ID, the goal ticks the emulator accepts: +-90 deg around its zero."""
    return {i: (int(z) - SPAN_TICKS, int(z) + SPAN_TICKS)
            for i, z in zip(ids, zero_ticks, strict=True)}


def example_corners(frame_size: tuple[int, int] = (848, 480)) -> tuple[tuple[float, float], ...]:
    """A plausible, slightly keystoned view of the workspace in a frame of `frame_size`."""
    w, h = frame_size
    return ((0.12 * w, 0.10 * h), (0.90 * w, 0.07 * h), (0.94 * w, 0.93 * h), (0.07 * w, 0.90 * h))


def cable_points(joints_deg, n: int = 26) -> np.ndarray:
    """A resting cable for a pose: a gentle arc of 250 mm leaving the end-effector along the
    last link (mm, n x 2).  Only a stand-in for the cable the real camera sees."""
    pts = kinematics.joint_positions(joints_deg)
    d = pts[-1] - pts[-2]
    heading = np.arctan2(d[1], d[0]) + np.radians(30.0) * np.linspace(0, 1, n - 1)
    step = CABLE_LENGTH_MM / (n - 1)
    steps = np.stack([np.cos(heading), np.sin(heading)], axis=-1) * step
    return np.vstack([pts[-1], pts[-1] + np.cumsum(steps, axis=0)])


def render_workspace(joints_deg) -> np.ndarray:
    """The rectified view for a pose, by the simulator's renderer."""
    from ..simmotion import render_rgb

    return render_rgb(joints_deg, cable_points(joints_deg))


def raw_view(rect_rgb: np.ndarray, calibration: CameraCalibration) -> np.ndarray:
    """A raw camera frame showing `rect_rgb` (the 640 x 420 workspace view) where the
    calibration's corners say the workspace is."""
    hinv = np.linalg.inv(calibration.homography())
    return cv2.warpPerspective(np.ascontiguousarray(rect_rgb), hinv, tuple(calibration.frame_size),
                               flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                               borderValue=FLOOR_RGB)


class SoftwareCamera:
    """A software colour sensor fed by `frame_fn() -> (H, W, 3) uint8` at `fps`."""

    def __init__(self, frame_fn: Callable[[], np.ndarray], frame_size: tuple[int, int] = (848, 480),
                 fps: float = 60.0) -> None:
        import pyrealsense2 as rs

        self.frame_fn, self.frame_size, self.fps = frame_fn, frame_size, fps
        w, h = frame_size
        self.device = rs.software_device()
        self.sensor = self.device.add_sensor("Color")
        intr = rs.intrinsics()
        intr.width, intr.height = w, h
        intr.fx = intr.fy = 0.9 * w
        intr.ppx, intr.ppy = w / 2, h / 2
        intr.model = rs.distortion.none
        intr.coeffs = [0.0] * 5
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid = rs.stream.color, 0, 0
        vs.width, vs.height, vs.fps, vs.bpp = w, h, 30, 3
        vs.fmt = rs.format.rgb8
        vs.intrinsics = intr
        self.profile = self.sensor.add_video_stream(vs)
        self.source = SensorSource(self.sensor, self.profile)
        self.paused = threading.Event()  # set: no frames (a lost stream)
        self.pushed = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._keep: list[np.ndarray] = []  # the sensor reads the pixels after on_video_frame

    def push(self) -> None:
        """Render one frame and hand it to the sensor."""
        import pyrealsense2 as rs

        img = np.ascontiguousarray(self.frame_fn(), dtype=np.uint8)
        w, h = self.frame_size
        if img.shape != (h, w, 3):
            raise ValueError(f"frame_fn returned {img.shape}, expected {(h, w, 3)}")
        f = rs.software_video_frame()
        f.pixels = img
        f.bpp, f.stride = 3, 3 * w
        f.timestamp = time.time() * 1000.0
        f.domain = rs.timestamp_domain.hardware_clock
        f.frame_number = self.pushed
        f.profile = self.profile.as_video_stream_profile()
        self._keep = (self._keep + [img])[-8:]
        self.sensor.on_video_frame(f)
        self.pushed += 1

    def _run(self) -> None:
        period = 1.0 / self.fps
        while not self._stop.is_set():
            if not self.paused.is_set():
                try:
                    self.push()
                except RuntimeError:
                    pass  # sensor not streaming (between a stop and a start)
            self._stop.wait(period)

    def start(self) -> SoftwareCamera:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="software-camera", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
            self._thread = None

    def __enter__(self) -> SoftwareCamera:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def expected_grid(joints_deg, threshold: int = imaging.DEFAULT_THRESHOLD) -> np.ndarray:
    """The model-grid image the rig should observe for a pose (no camera in between)."""
    return imaging.rgb_to_grid(render_workspace(joints_deg), threshold)


class EmulatedSetup:
    """The whole rig without hardware: emulated servos on a pty, a software camera that
    renders what the emulated servos report, and a calibration file in `directory`."""

    def __init__(self, directory, *, zero_ticks: tuple[int, ...] = EMULATED_ZERO_TICKS,
                 direction: tuple[int, ...] = EMULATED_DIRECTION, frame_size: tuple[int, int] = (848, 480),
                 threshold: int = imaging.DEFAULT_THRESHOLD, speed_scale: float = 20.0,
                 fps: float = 100.0) -> None:
        from pathlib import Path

        from .calibration import ArmCalibration, BusSettings, Calibration
        from .emulator import BusEmulator

        self.ids = EMULATED_IDS
        self.zero = np.asarray(zero_ticks)
        self.direction = np.asarray(direction)
        pairs = list(zip(self.ids, map(int, zero_ticks), strict=True))
        self.emulator = BusEmulator(
            self.ids, allowed=allowed_ticks(zero_ticks, self.ids),
            speed_scale=speed_scale, start_ticks=dict(pairs))
        self.calibration = Calibration(
            CameraCalibration(example_corners(frame_size), frame_size, threshold),
            ArmCalibration(tuple(zero_ticks), tuple(direction)),
            bus=BusSettings(port=self.emulator.port, baud=57600, ids=self.ids))
        self.calibration_path = self.calibration.save(Path(directory) / "calibration.json")
        self.camera = SoftwareCamera(self.frame, frame_size, fps)

    def joints_deg(self) -> np.ndarray:
        """The pose the emulated servos report now (deg)."""
        pos = self.emulator.positions()
        ticks = np.array([pos[i] for i in self.ids], dtype=np.float64)
        return (ticks - self.zero) * self.direction * (360.0 / 4096)

    def frame(self) -> np.ndarray:
        return raw_view(render_workspace(self.joints_deg()), self.calibration.camera)

    def rig_options(self, **overrides) -> dict:
        """Options for `open_rig` that point it at the software camera and make it quick
        (the emulator's port is in the calibration file)."""
        opts = dict(camera=self.camera.source, settle_s=0.01,
                    cadence_s=0.0, warmup_frames=2, motion_timeout_s=2.0, camera_timeout_ms=300)
        opts.update(overrides)
        return opts

    def start(self) -> EmulatedSetup:
        self.emulator.start()
        self.camera.start()
        return self

    def stop(self) -> None:
        self.camera.stop()
        self.emulator.stop()

    def __enter__(self) -> EmulatedSetup:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
