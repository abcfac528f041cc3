"""`cablerepro calibrate`, `arm` and `check-rig`: the real rig's set-up steps."""

from __future__ import annotations

import argparse
import sys

from ..real import armcli
from ..real import calibrate as real_calibrate
from ..real.bus import DEFAULT_BAUD, DEFAULT_PORT
from ..real.calibration import CalibrationError
from ..real.camera import CameraError
from ..real.faults import DynamixelError

# --- calibrate ---------------------------------------------------------------------------


def _run_calibrate(args: argparse.Namespace) -> int:
    try:
        cal = real_calibrate.calibrate(args)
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


def add_calibrate(sub) -> None:
    """Register `cablerepro calibrate`."""
    p = sub.add_parser("calibrate", help="calibrate the real rig (camera corners, threshold, "
                       "joint zeros) into a JSON file", description=real_calibrate.__doc__)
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
                     f"open_rig and collect (default: keep, else {DEFAULT_PORT})")
    arm.add_argument("--baud", type=int, default=None,
                     help=f"baud rate (default: keep, else {DEFAULT_BAUD})")
    arm.add_argument("--ids", default=None, help="servo IDs, base to tip (default: keep, "
                     "else 1,2,3)")
    arm.add_argument("--zeros", help="'read' (torque off, arm held straight, read present "
                     "positions) or the zero ticks 'T1,T2,T3'; default: keep (2048 each)")
    arm.add_argument("--directions", help="+1/-1 per joint, e.g. '1,1,-1' (default: keep)")
    p.set_defaults(func=_run_calibrate)


# --- arm ---------------------------------------------------------------------------------


def _run_arm(args: argparse.Namespace) -> int:
    try:
        return args.action(args)
    except armcli.ERRORS as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


def add_arm(sub) -> None:
    """Register `cablerepro arm`."""
    p = sub.add_parser("arm", help="arm-only steps of the real rig: direction check, reboot",
                       description=armcli.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    acts = p.add_subparsers(dest="arm_command", required=True, metavar="STEP")

    def common(q):
        q.add_argument("--calibration", required=True, help="calibration file (JSON)")
        q.add_argument("--port", help="serial port (default: from the file)")
        q.add_argument("--baud", type=int, help="baud rate (default: from the file)")
        q.add_argument("--ids", help="servo IDs base to tip (default: from the file)")
        q.set_defaults(func=_run_arm)

    d = acts.add_parser("check-direction", help="command +DEG on a joint and report what turned")
    common(d)
    d.add_argument("--joint", type=int, help="joint 1..3 (default: each in turn)")
    d.add_argument("--deg", type=float, default=20.0, help="angle to command (default 20)")
    d.add_argument("--hold", type=float, default=2.0, help="seconds to hold before going home")
    d.set_defaults(action=armcli.check_direction)
    r = acts.add_parser("reboot", help="reboot servos to clear a latched hardware error")
    common(r)
    r.add_argument("--only", help="servo IDs to reboot, e.g. '3' (default: all)")
    r.set_defaults(action=armcli.reboot)


# --- check-rig ---------------------------------------------------------------------------


def _run_check_rig(args: argparse.Namespace) -> int:
    from ..rigcheck import RigCheckError, check_rig
    from ..rigfactory import make_rig

    rig = make_rig(args.rig)
    try:
        check_rig(rig)
    except RigCheckError as e:
        print(f"error: {args.rig} does not keep the rig contract: {e}", file=sys.stderr)
        return 1
    print(f"{args.rig}: the rig contract holds (observations, moves, refused targets, close)")
    return 0


def add_check_rig(sub) -> None:
    """Register `cablerepro check-rig`."""
    p = sub.add_parser("check-rig", help="run the rig contract on a rig before a first "
                       "collection (small moves near home; refused targets move nothing)")
    p.add_argument("--rig", required=True, metavar="SPEC",
                   help="the rig: 'real:rig.json', 'sim:<level>' or 'import:<module>:<callable>'")
    p.set_defaults(func=_run_check_rig)
