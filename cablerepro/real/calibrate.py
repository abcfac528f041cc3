"""Make or update the real rig's calibration file (the logic of `cablerepro calibrate`).

Camera: the workspace's four corners in the raw frame (given on the command line, read off a
frame saved with --save-frame) and the binarisation threshold (Otsu on the rectified frame,
or a number).  Arm: each joint's zero (the present positions read with torque off while the
arm is held straight into the workspace, or numbers) and its direction.  The file is written
atomically.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .. import imaging
from .calibration import (
    ArmCalibration,
    BusSettings,
    Calibration,
    CalibrationError,
    CameraCalibration,
    otsu_threshold,
)
from .camera import CameraError, RealSenseSource
from .dynamixel import ArmDriver
from .faults import DynamixelError


def parse_corners(text: str) -> tuple[tuple[float, float], ...]:
    """'x1,y1 x2,y2 x3,y3 x4,y4' (or eight numbers) to four (x, y) pairs."""
    nums = text.replace(",", " ").split()
    try:
        vals = [float(v) for v in nums]
    except ValueError:
        raise CalibrationError(f"corners must be numbers, got {text!r}") from None
    if len(vals) != 8:
        raise CalibrationError(f"corners need four x,y pairs (8 numbers), got {len(vals)}")
    return tuple((vals[2 * i], vals[2 * i + 1]) for i in range(4))


def _ints(text: str, what: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.replace(",", " ").split())
    except ValueError:
        raise CalibrationError(f"{what} must be integers, got {text!r}") from None


def read_zero_ticks(port: str, baud: int, ids: tuple[int, ...]) -> tuple[int, ...]:
    """Torque off, then the present position of every servo: the arm's zero pose, held by
    hand straight into the workspace."""
    drv = ArmDriver(port, baud, ids, zero_ticks=(2048,) * len(ids), direction=(1,) * len(ids),
                    write_limits=False)
    drv.connect()
    try:
        faults = drv.torque_off_best_effort()
        if faults:
            raise DynamixelError(drv.holding[0], "cannot switch torque off to read the zeros: "
                                 + "; ".join(faults))
        return tuple(int(drv.read(i, "present_position")) for i in ids)
    finally:
        drv.close()


def capture_frame(args: Any) -> np.ndarray:
    """A raw RGB frame: from --frame, or from the RealSense after warm-up."""
    if args.frame:
        bgr = cv2.imread(str(args.frame), cv2.IMREAD_COLOR)
        if bgr is None:
            raise CalibrationError(f"cannot read image {args.frame}")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    src = RealSenseSource(serial=args.serial, width=args.width, height=args.height, fps=args.fps)
    src.start()
    try:
        frame = None
        for _ in range(args.warmup + 1):
            frame = src.read(1000)
        if frame is None:
            raise CameraError("no frame from the RealSense within 1 s")
        return frame
    finally:
        src.stop()


def calibrate(args: Any) -> Calibration | None:
    """Build the calibration the arguments ask for (the options of `cablerepro calibrate`);
    None when only a frame was to be saved."""
    out = Path(args.out)
    cal = Calibration.load(out) if args.update and out.exists() else Calibration()
    camera, arm = cal.camera, cal.arm
    if not args.no_camera:
        raw = capture_frame(args)
        if args.save_frame:
            cv2.imwrite(str(args.save_frame), cv2.cvtColor(raw, cv2.COLOR_RGB2BGR))
            print(f"raw frame saved to {args.save_frame} ({raw.shape[1]}x{raw.shape[0]})")
        h, w = raw.shape[:2]
        if args.corners:
            corners = parse_corners(args.corners)
        elif args.update and out.exists() and tuple(camera.frame_size) == (w, h):
            corners = camera.corners_px
        elif args.save_frame:
            return None  # only the frame was asked for: read the corners off it, then rerun
        else:
            raise CalibrationError("give the workspace corners with --corners (read them off "
                                   "a frame saved with --save-frame)")
        camera = CameraCalibration(corners_px=corners, frame_size=(w, h),
                                   threshold=camera.threshold)
        rect = camera.rectify(raw)
        threshold = otsu_threshold(rect) if args.threshold == "otsu" else int(args.threshold)
        camera = replace(camera, threshold=threshold)
        if args.preview:
            proc = imaging.process(rect, threshold)
            mask = cv2.cvtColor(proc.dilated, cv2.COLOR_GRAY2RGB)
            cv2.imwrite(str(args.preview), cv2.cvtColor(np.hstack([rect, mask]), cv2.COLOR_RGB2BGR))
    elif args.corners or args.threshold != "otsu":
        corners = parse_corners(args.corners) if args.corners else camera.corners_px
        threshold = camera.threshold if args.threshold == "otsu" else int(args.threshold)
        camera = CameraCalibration(corners, camera.frame_size if args.frame_size is None
                                   else tuple(_ints(args.frame_size, "--frame-size")), threshold)
    if args.port is None:
        args.port = cal.bus.port
    if args.baud is None:
        args.baud = cal.bus.baud
    ids = _ints(args.ids, "--ids") if args.ids else cal.bus.ids
    directions = _ints(args.directions, "--directions") if args.directions else arm.direction
    if args.zeros == "read":
        zeros = read_zero_ticks(args.port, args.baud, ids)
    elif args.zeros:
        zeros = _ints(args.zeros, "--zeros")
    else:
        zeros = arm.zero_ticks
    if len(zeros) != len(ids) or len(directions) != len(ids):
        raise CalibrationError(f"{len(ids)} servo IDs need as many zeros and directions "
                               f"(got {len(zeros)} and {len(directions)})")
    arm = ArmCalibration(zero_ticks=tuple(zeros), direction=tuple(directions))
    bus = BusSettings(port=args.port, baud=args.baud, ids=ids)
    return Calibration(camera=camera, arm=arm, notes=args.notes or cal.notes, bus=bus)
