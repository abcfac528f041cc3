"""Steps on the arm alone (no camera), from the calibration file: the logic of `cablerepro arm`.

- `cablerepro arm check-direction --calibration rig.json --joint 2 --deg 20`: torque on, home
  (0, 0, 0), then +20 deg on one joint, hold, report what the servo measured, back home,
  torque off.  Seen from the camera (from above) a positive angle turns counter-clockwise;
  a joint that turns clockwise needs its direction flipped (`cablerepro calibrate --update
  --no-camera --directions ...`).
- `cablerepro arm reboot --calibration rig.json [--ids 3]`: protocol 2.0 Reboot, the way to
  clear a latched hardware error (overload, overheating, ...) without a power cycle; the
  Hardware Error Status is shown before and after.  Torque stays off.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..kinematics import N_JOINTS, JointTargetError
from . import tables as T
from .calibration import CalibrationError
from .faults import DynamixelError
from .rig import RigFaultError

ERRORS = (CalibrationError, DynamixelError, JointTargetError, RigFaultError, OSError)


def _bus(args: Any) -> dict:
    return {k: v for k, v in (("port", args.port), ("baud", args.baud), ("ids", args.ids))
            if v is not None}


def check_direction(args: Any) -> int:
    """Command +deg on each chosen joint in turn from home; print what was measured."""
    from . import open_rig

    joints = [args.joint] if args.joint else list(range(1, N_JOINTS + 1))
    if any(not 1 <= j <= N_JOINTS for j in joints):
        raise JointTargetError(f"--joint must be 1..{N_JOINTS}, got {args.joint}")
    with open_rig(args.calibration, arm_only=True, settle_s=0.0, cadence_s=0.0,
                  **_bus(args)) as rig:
        rig.rearm()
        home = rig.move_joints(rig.home_deg, unit="deg")
        for j in joints:
            target = np.array(rig.home_deg, dtype=float)
            target[j - 1] += args.deg
            measured = rig.move_joints(target, unit="deg")
            ticks = rig.arm.present_ticks()
            turned = measured[j - 1] - home[j - 1]
            print(f"joint {j} (servo ID {rig.arm.ids[j - 1]}): commanded {args.deg:+g} deg, "
                  f"measured {turned:+.1f} deg (present position {int(ticks[j - 1])} ticks, "
                  f"direction {int(rig.arm.direction[j - 1]):+d})", flush=True)
            sense = "counter-clockwise" if args.deg > 0 else "clockwise"
            print(f"  seen from above it must have turned {sense}; "
                  "if it turned the other way, flip this joint's direction with `cablerepro "
                  "calibrate --out FILE --update --no-camera --directions ...`", flush=True)
            time.sleep(args.hold)
            home = rig.move_joints(rig.home_deg, unit="deg")
    print("done: torque is off", flush=True)
    return 0


def reboot(args: Any) -> int:
    """Reboot the chosen servos and show their Hardware Error Status before and after."""
    from . import make_arm, parse_ids

    arm = make_arm(args.calibration, **{k: v for k, v in _bus(args).items() if k != "ids"},
                   ids=args.ids)
    only = parse_ids(args.only) if args.only else arm.ids
    arm.connect()
    try:
        before = arm.hardware_errors()
        arm.reboot(only)
        after = arm.hardware_errors()
    finally:
        arm.close()
    for i in arm.ids:
        b, a = before[i], after[i]
        what = "rebooted" if i in only else "not rebooted"
        print(f"servo ID {i}: {what}; hardware error before: "
              f"{T.describe_hardware_error(b) if b else 'none'}, after: "
              f"{T.describe_hardware_error(a) if a else 'none'}")
    print("torque is off; `reset()` (or the next collect) configures the servos again")
    return 0
