"""The RealSense D415 colour stream, rectified to the workspace and binarised.

A `FrameSource` delivers raw RGB frames.  `RealSenseSource` is the camera through an
`rs.pipeline`; `SensorSource` reads any `rs.sensor` (a software sensor in tests, or a
device's colour sensor directly).  `Camera` adds warm-up frames, discards stale frames so
an observation is taken after the cable settled, retries a lost stream a bounded number of
times, and rectifies by the calibration's homography.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .. import imaging
from ..rig import Observation
from .calibration import CameraCalibration


class CameraError(RuntimeError):
    """The camera stream is lost or delivers frames that cannot be used."""


class FrameSource(Protocol):
    def start(self) -> None: ...
    def read(self, timeout_ms: int) -> np.ndarray | None:
        """The next RGB frame (H, W, 3) uint8, or None when none came within the timeout."""
    def drain(self) -> None:
        """Drop frames already queued, so the next read is fresh."""
    def stop(self) -> None: ...


def _frame_to_rgb(frame) -> np.ndarray:
    arr = np.asanyarray(frame.get_data())
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
        raise CameraError(f"expected an rgb8 colour frame, got {arr.shape} {arr.dtype}")
    return np.array(arr, copy=True)


class RealSenseSource:
    """A RealSense colour stream through `rs.pipeline` (rgb8)."""

    def __init__(self, serial: str | None = None, width: int = 1280, height: int = 720,
                 fps: int = 30) -> None:
        self.serial, self.width, self.height, self.fps = serial, width, height, fps
        self._pipeline = None

    def start(self) -> None:
        import pyrealsense2 as rs

        pipeline, config = rs.pipeline(), rs.config()
        if self.serial:
            config.enable_device(self.serial)
        config.enable_stream(rs.stream.color, self.width, self.height, rs.format.rgb8, self.fps)
        try:
            pipeline.start(config)
        except RuntimeError as e:
            raise CameraError(f"cannot start the RealSense colour stream "
                              f"({self.width}x{self.height} @ {self.fps} fps): {e}") from e
        self._pipeline = pipeline

    def read(self, timeout_ms: int) -> np.ndarray | None:
        if self._pipeline is None:
            raise CameraError("camera is not started")
        ok, frames = self._pipeline.try_wait_for_frames(timeout_ms)
        if not ok:
            return None
        color = frames.get_color_frame()
        return _frame_to_rgb(color) if color else None

    def drain(self) -> None:
        if self._pipeline is None:
            return
        for _ in range(64):
            ok, _ = self._pipeline.try_wait_for_frames(0)
            if not ok:
                break

    def stop(self) -> None:
        if self._pipeline is not None:
            try:
                self._pipeline.stop()
            except RuntimeError:
                pass
            self._pipeline = None


class SensorSource:
    """Frames from one `rs.sensor` and stream profile, through an `rs.frame_queue`."""

    def __init__(self, sensor, profile, queue_size: int = 4) -> None:
        self.sensor, self.profile, self.queue_size = sensor, profile, queue_size
        self._queue = None

    def start(self) -> None:
        import pyrealsense2 as rs

        self._queue = rs.frame_queue(self.queue_size)
        self.sensor.open(self.profile)
        self.sensor.start(self._queue)

    def read(self, timeout_ms: int) -> np.ndarray | None:
        if self._queue is None:
            raise CameraError("camera is not started")
        ok, frame = self._queue.try_wait_for_frame(timeout_ms)
        return _frame_to_rgb(frame) if ok else None

    def drain(self) -> None:
        if self._queue is None:
            return
        for _ in range(64):
            ok, _ = self._queue.try_wait_for_frame(0)
            if not ok:
                break

    def stop(self) -> None:
        if self._queue is None:
            return
        self._queue = None
        for call in (self.sensor.stop, self.sensor.close):
            try:
                call()
            except RuntimeError:
                pass


class Camera:
    """Rectified, binarised observations from a frame source.

    warmup: frames discarded after start (auto exposure settles).  retries: extra tries
    of `timeout_ms` each before a missing frame raises `CameraError`; from the second try on
    the stream is restarted.
    """

    def __init__(self, source: FrameSource, calibration: CameraCalibration, *,
                 warmup: int = 30, retries: int = 3, timeout_ms: int = 1000) -> None:
        self.source = source
        self.calibration = calibration
        self.warmup, self.retries, self.timeout_ms = int(warmup), int(retries), int(timeout_ms)
        self.started = False

    def start(self) -> None:
        self.source.start()
        self.started = True
        for _ in range(self.warmup):
            self.raw(fresh=False)

    def stop(self) -> None:
        if self.started:
            self.started = False
            self.source.stop()

    def raw(self, fresh: bool = True) -> np.ndarray:
        """One raw RGB frame; with `fresh`, one captured after this call started."""
        if not self.started:
            raise CameraError("camera is not started")
        if fresh:
            self.source.drain()
        errors = []
        for attempt in range(self.retries + 1):
            if attempt >= 1:
                try:
                    self.source.stop()
                    self.source.start()
                except Exception as e:  # noqa: BLE001 - report it with the lost stream
                    errors.append(f"restart failed: {e}")
            try:
                frame = self.source.read(self.timeout_ms)
            except RuntimeError as e:
                errors.append(str(e))
                continue
            if frame is not None:
                return frame
            errors.append(f"no frame within {self.timeout_ms} ms")
        raise CameraError(f"camera stream lost: {self.retries + 1} tries failed "
                          f"({'; '.join(errors[-2:])})")

    def rgb(self) -> np.ndarray:
        """A fresh frame rectified to the (CAMERA_H, CAMERA_W, 3) workspace view."""
        return self.calibration.rectify(self.raw())

    def observe(self, joints_deg) -> Observation:
        rgb = self.rgb()
        stages = imaging.process(rgb, self.calibration.threshold)
        return Observation(rgb=rgb, image=stages.grid, joints=np.asarray(joints_deg, dtype=np.float64),
                           mask=stages.dilated)
