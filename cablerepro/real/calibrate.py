"""`cablerepro calibrate`: make or update the real rig's calibration file.

Camera: the workspace's four corners in the raw frame (given on the command line, read off a
frame saved with --save-frame) and the binarisation threshold (Otsu on the rectified frame,
or a number).  Arm: each joint's zero (the present positions read with torque off while the
arm is held straight into the workspace, or numbers) and its direction.  The file is written
atomically.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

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
from .dynamixel import DEFAULT_BAUD, DEFAULT_PORT, ArmDriver, DynamixelError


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


def capture_frame(args: argparse.Namespace) -> np.ndarray:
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


def calibrate(args: argparse.Namespace) -> Calibration | None:
    """Build the calibration the arguments ask for (see `add_cli`); None when only a frame
    was to be saved."""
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


def _cli(args: argparse.Namespace) -> int:
    try:
        cal = calibrate(args)
        if cal is None:
            print("no corners given: nothing written; rerun with --corners")
            return 0
        path = cal.save(args.out)
    except (CalibrationError, CameraError, DynamixelError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    d = cal.to_dict()
    print(f"{path}: corners {d['camera']['corners_px']} in a "
          f"{d['camera']['frame_size'][0]}x{d['camera']['frame_size'][1]} frame, threshold "
          f"{d['camera']['threshold']}; zero ticks {d['arm']['zero_ticks']}, "
          f"directions {d['arm']['direction']}")
    return 0


def add_cli(sub) -> None:
    """Register `cablerepro calibrate`."""
    p = sub.add_parser("calibrate", help="calibrate the real rig (camera corners, threshold, "
                       "joint zeros) into a JSON file", description=__doc__)
    p.add_argument("--out", required=True, help="calibration file to write (JSON)")
    p.add_argument("--update", action="store_true",
                   help="start from the existing file and change only what is given")
    p.add_argument("--notes", default="", help="free text stored in the file")
    cam = p.add_argument_group("camera")
    cam.add_argument("--corners", help="workspace corners in the raw frame, pixels: "
                     "'x,y x,y x,y x,y' as top-left, top-right, bottom-right, bottom-left "
                     "(table (0,515), (785,515), (785,0), (0,0) mm)")
    cam.add_argument("--threshold", default="otsu",
                     help="grey level below which a pixel is cable, or 'otsu' (default)")
    cam.add_argument("--frame", help="use this saved raw frame (PNG) instead of the camera")
    cam.add_argument("--save-frame", help="save the raw frame here (to read the corners off it)")
    cam.add_argument("--preview", help="save the rectified frame and its mask side by side")
    cam.add_argument("--no-camera", action="store_true", help="leave the camera part as it is "
                     "(or set it from --corners/--threshold/--frame-size without a frame)")
    cam.add_argument("--frame-size", help="raw frame 'W,H' with --no-camera")
    cam.add_argument("--serial", help="RealSense serial number (default: the first one)")
    cam.add_argument("--width", type=int, default=1280)
    cam.add_argument("--height", type=int, default=720)
    cam.add_argument("--fps", type=int, default=30)
    cam.add_argument("--warmup", type=int, default=30, help="frames discarded first")
    arm = p.add_argument_group("arm")
    arm.add_argument("--port", default=None, help=f"serial port, stored in the file for "
                     f"make_rig and collect (default: keep, else {DEFAULT_PORT})")
    arm.add_argument("--baud", type=int, default=None,
                     help=f"baud rate (default: keep, else {DEFAULT_BAUD})")
    arm.add_argument("--ids", default=None, help="servo IDs, base to tip (default: keep, "
                     "else 1,2,3)")
    arm.add_argument("--zeros", help="'read' (torque off, arm held straight, read present "
                     "positions) or the zero ticks 'T1,T2,T3'; default: keep (2048 each)")
    arm.add_argument("--directions", help="+1/-1 per joint, e.g. '1,1,-1' (default: keep)")
    p.set_defaults(func=_cli)
