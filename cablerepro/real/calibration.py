"""The real rig's calibration file (JSON): camera corners and threshold, joint zeros.

The four corners are the workspace's corners in the raw camera frame (pixels, x right,
y down) in the order top-left, top-right, bottom-right, bottom-left *of the rectified view*:
table points (0, 515), (785, 515), (785, 0), (0, 0) mm, the arm's base being at the middle
of the bottom edge.  A homography maps them onto the 640 x 420 view the model sees.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import cv2
import numpy as np

from ..imaging import CAMERA_H, CAMERA_W, DEFAULT_THRESHOLD, check_rgb
from . import tables as T

FORMAT = "cablerepro-real-calibration"
VERSION = 1
# The corners' destinations in the rectified view (continuous pixel coordinates, the same
# convention as imaging.mm_to_px).
RECTIFIED_CORNERS = ((0.0, 0.0), (float(CAMERA_W), 0.0), (float(CAMERA_W), float(CAMERA_H)),
                     (0.0, float(CAMERA_H)))


class CalibrationError(ValueError):
    """A calibration file that is missing, corrupt or inconsistent."""


@dataclass(frozen=True)
class CameraCalibration:
    """Workspace corners in the raw frame, raw frame size, binarisation threshold."""

    corners_px: tuple[tuple[float, float], ...] = RECTIFIED_CORNERS
    frame_size: tuple[int, int] = (CAMERA_W, CAMERA_H)  # raw frame (width, height)
    threshold: int = DEFAULT_THRESHOLD

    def __post_init__(self) -> None:
        c = np.asarray(self.corners_px, dtype=np.float64)
        if c.shape != (4, 2) or not np.all(np.isfinite(c)):
            raise CalibrationError(
                f"corners must be four (x, y) pixel pairs, got {self.corners_px!r}")
        if not cv2.isContourConvex(c.astype(np.float32).reshape(-1, 1, 2)):
            raise CalibrationError(f"corners {c.tolist()} do not form a convex quadrilateral")
        # top-left, top-right, bottom-right, bottom-left in image coordinates: clockwise on
        # screen, i.e. a positive signed area with y pointing down
        x, y = c[:, 0], c[:, 1]
        area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
        if area <= 0:
            raise CalibrationError(f"corners {c.tolist()} are not in the order top-left, "
                                   "top-right, bottom-right, bottom-left")
        if not 0 < int(self.threshold) < 256:
            raise CalibrationError(f"threshold must be in 1..255, got {self.threshold}")
        w, h = self.frame_size
        if w <= 0 or h <= 0:
            raise CalibrationError(f"frame size must be positive, got {self.frame_size}")

    def homography(self) -> np.ndarray:
        """3x3 matrix from raw frame pixels to the rectified 640 x 420 view."""
        src = np.asarray(self.corners_px, dtype=np.float32)
        dst = np.asarray(RECTIFIED_CORNERS, dtype=np.float32)
        return cv2.getPerspectiveTransform(src, dst)

    def rectify(self, raw: np.ndarray) -> np.ndarray:
        """Warp a raw RGB frame to the workspace view, (CAMERA_H, CAMERA_W, 3) uint8."""
        raw = check_rgb(raw)
        h, w = raw.shape[:2]
        if (w, h) != tuple(self.frame_size):
            raise CalibrationError(f"frame is {w}x{h} px but the calibration was made for "
                                   f"{self.frame_size[0]}x{self.frame_size[1]}")
        return cv2.warpPerspective(raw, self.homography(), (CAMERA_W, CAMERA_H),
                                   flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


@dataclass(frozen=True)
class ArmCalibration:
    """Per joint: the servo tick value at 0 deg and the sense of rotation (+1 / -1, +1
    meaning a positive angle is counter-clockwise seen from the camera)."""

    zero_ticks: tuple[int, ...] = (T.CENTRE_TICKS,) * 3
    direction: tuple[int, ...] = (1, 1, 1)

    def __post_init__(self) -> None:
        if len(self.zero_ticks) != len(self.direction):
            raise CalibrationError("zero_ticks and direction must have one entry per joint")
        for z in self.zero_ticks:
            if not 1024 <= int(z) <= 3071:
                raise CalibrationError(f"zero tick {z} leaves no room for +-90 deg in 0..4095; "
                                       "re-mount the horn nearer its centre mark (2048)")
        if any(d not in (1, -1) for d in self.direction):
            raise CalibrationError(f"direction must be +1 or -1, got {self.direction}")


@dataclass(frozen=True)
class BusSettings:
    """Where the servos are: serial port, baud rate, IDs from base to tip.  `open_rig` uses
    these unless it is given others."""

    port: str = "/dev/ttyUSB0"
    baud: int = 57600
    ids: tuple[int, ...] = (1, 2, 3)

    def __post_init__(self) -> None:
        if int(self.baud) not in T.BAUD_CODES:
            raise CalibrationError(f"baud rate {self.baud} is not one the XM430 supports")
        if len(set(self.ids)) != len(self.ids):
            raise CalibrationError(f"servo IDs must be distinct, got {self.ids}")


@dataclass(frozen=True)
class Calibration:
    camera: CameraCalibration = field(default_factory=CameraCalibration)
    arm: ArmCalibration = field(default_factory=ArmCalibration)
    created: str = ""
    notes: str = ""
    bus: BusSettings = field(default_factory=BusSettings)

    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "created": self.created or datetime.now(UTC).isoformat(timespec="seconds"),
            "notes": self.notes,
            "camera": {
                "corners_px": [list(map(float, c)) for c in self.camera.corners_px],
                "frame_size": list(map(int, self.camera.frame_size)),
                "threshold": int(self.camera.threshold),
            },
            "arm": {
                "zero_ticks": list(map(int, self.arm.zero_ticks)),
                "direction": list(map(int, self.arm.direction)),
            },
            "bus": {"port": self.bus.port, "baud": int(self.bus.baud),
                    "ids": list(map(int, self.bus.ids))},
        }

    @classmethod
    def from_dict(cls, d: dict) -> Calibration:
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise CalibrationError(f"not a {FORMAT} file")
        if d.get("version") != VERSION:
            raise CalibrationError(f"calibration version {d.get('version')!r}, expected {VERSION}")
        try:
            cam, arm = d["camera"], d["arm"]
            camera = CameraCalibration(
                corners_px=tuple((float(x), float(y)) for x, y in cam["corners_px"]),
                frame_size=(int(cam["frame_size"][0]), int(cam["frame_size"][1])),
                threshold=int(cam["threshold"]),
            )
            arm_cal = ArmCalibration(zero_ticks=tuple(int(z) for z in arm["zero_ticks"]),
                                     direction=tuple(int(s) for s in arm["direction"]))
            b = d.get("bus", {})
            bus = BusSettings(port=str(b.get("port", BusSettings.port)),
                              baud=int(b.get("baud", BusSettings.baud)),
                              ids=tuple(int(i) for i in b.get("ids", BusSettings.ids)))
        except (KeyError, TypeError, ValueError, IndexError) as e:
            if isinstance(e, CalibrationError):
                raise
            raise CalibrationError(f"malformed calibration: {e!r}") from e
        return cls(camera, arm_cal, str(d.get("created", "")), str(d.get("notes", "")), bus)

    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically (`cablerepro.store.atomic_write_text`)."""
        from .. import store

        return store.atomic_write_text(path, json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> Calibration:
        path = Path(path)
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise CalibrationError(f"calibration file {path} does not exist; "
                                   "run `cablerepro calibrate` first") from None
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise CalibrationError(f"calibration file {path} is not valid JSON: {e}") from e
        try:
            return cls.from_dict(d)
        except CalibrationError as e:
            raise CalibrationError(f"{path}: {e}") from e


def _otsu(hist: np.ndarray, lo: int, hi: int) -> int:
    """Otsu's threshold t on the grey levels lo..hi-1: classes [lo, t] and [t+1, hi-1]."""
    h = hist[lo:hi].astype(np.float64)
    levels = np.arange(lo, hi, dtype=np.float64)
    w0 = np.cumsum(h)
    m0 = np.cumsum(h * levels)
    total, mtotal = w0[-1], m0[-1]
    w1 = total - w0
    with np.errstate(divide="ignore", invalid="ignore"):
        between = (m0 * total - mtotal * w0) ** 2 / (w0 * w1)
    between[~np.isfinite(between)] = -1
    return lo + int(np.argmax(between))


def otsu_threshold(rgb: np.ndarray) -> int:
    """Binarisation threshold for `imaging.binarise` (pixels with grey level below it are
    cable) by Otsu's method on a calibration frame showing the cable on the table.

    When the dark class Otsu finds holds a second, distinct mode (the arm's base or another
    mid-grey object beside the dark cable), the threshold moves to the valley between the
    cable and that mode, so only the cable remains."""
    grey = cv2.cvtColor(check_rgb(rgb), cv2.COLOR_RGB2GRAY)
    hist = np.bincount(grey.ravel(), minlength=256)
    t1 = _otsu(hist, 0, 256)
    t = t1
    if hist[:t1 + 1].sum() > 0:
        t2 = _otsu(hist, 0, t1 + 1)
        smooth = np.convolve(hist, np.ones(5) / 5, mode="same")
        upper = smooth[t2 + 1:t1 + 1]
        if upper.size and upper.max() > 3 * max(smooth[t2], 1.0):
            t = t2
    return int(min(255, max(1, t + 1)))  # class 0 is grey <= t
