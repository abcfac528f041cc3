"""The real rig: three Dynamixel XM430-W350-R servos and a RealSense D415 (paper IV-A).

`open_rig(calibration_path, port=..., baud=..., ids=...)` returns an opened `RealRig`
(a `cablerepro.rig.Rig`); `cablerepro collect --rig real` and `cablerepro evaluate
--rig real` call it.  `open_rig(..., arm_only=True)` opens the arm without a camera (the
calibration steps: `cablerepro arm check-direction`, `cablerepro arm reboot`).
See book/real_rig.md for wiring, calibration and the safety checks.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

from .calibration import Calibration, CalibrationError
from .camera import Camera, CameraError, FrameSource, RealSenseSource, SensorSource
from .dynamixel import ArmDriver
from .faults import (
    DynamixelError,
    EepromLockedError,
    LatchedHardwareError,
    PortError,
    TorqueOffError,
)
from .rig import RealRig, RigFaultError

__all__ = [
    "ArmDriver", "Calibration", "CalibrationError", "Camera", "CameraError", "DynamixelError",
    "EepromLockedError", "FrameSource", "LatchedHardwareError", "PortError", "RealRig",
    "RealSenseSource", "RigFaultError", "SensorSource", "TorqueOffError", "make_arm", "open_rig",
    "parse_ids",
]


def parse_ids(ids: str | Sequence[int]) -> tuple[int, ...]:
    """Servo IDs from "1,2,3" (or "1 2 3") or a sequence of integers."""
    if isinstance(ids, str):
        parts = ids.replace(",", " ").split()
        try:
            return tuple(int(p) for p in parts)
        except ValueError:
            raise ValueError(f"servo IDs must be integers, got {ids!r}") from None
    return tuple(int(i) for i in ids)


def open_rig(calibration_path, *, port: str | None = None, baud: int | str | None = None,
             ids: str | Sequence[int] | None = None, camera: FrameSource | None = None,
             serial: str | None = None, width: int = 1280, height: int = 720, fps: int = 30,
             warmup_frames: int = 30, camera_timeout_ms: int = 1000, camera_retries: int = 3,
             settle_s: float = 0.5, cadence_s: float = 1.0, motion_timeout_s: float = 5.0,
             tolerance_deg: float = 1.0, profile_velocity: int = 200,
             profile_acceleration: int = 100, retries: int = 3,
             home_deg: Sequence[float] = (0.0, 0.0, 0.0), write_limits: bool = True,
             latency_ms: float = 16.0, handle_signals: bool = True,
             arm_only: bool = False) -> RealRig:
    """Open the real rig from a calibration file (see `cablerepro calibrate`).

    port/baud/ids: the U2D2 (or other USB serial adapter) device, its baud rate and the
    servo IDs from base to tip; by default those stored in the calibration file (which
    `cablerepro calibrate --port/--baud/--ids` writes), else /dev/ttyUSB0, 57600, 1,2,3.
    camera: a frame source to use instead of the RealSense
    (tests pass a software sensor); otherwise serial/width/height/fps pick the RealSense
    stream, whose size must match the calibration's frame size.  The rest tune the motion
    (servo profile units, tolerance, timeouts), the settle wait and the cadence.
    arm_only: no camera at all (nothing camera-related is opened or checked); the rig's
    `move_joints` works, `move`/`observe` refuse.
    """
    cal = Calibration.load(calibration_path)
    description = {
        "calibration": str(calibration_path),
        "calibration_sha256": hashlib.sha256(Path(calibration_path).read_bytes()).hexdigest(),
        "options": {"port": port, "baud": baud, "ids": None if ids is None else list(parse_ids(ids)),
                    "camera": "RealSense" if camera is None else type(camera).__name__,
                    "serial": serial, "settle_s": settle_s, "cadence_s": cadence_s,
                    "motion_timeout_s": motion_timeout_s, "tolerance_deg": tolerance_deg,
                    "profile_velocity": profile_velocity,
                    "profile_acceleration": profile_acceleration, "retries": retries,
                    "home_deg": [float(h) for h in home_deg], "arm_only": arm_only}}
    arm = make_arm(cal, port=port, baud=baud, ids=ids, profile_velocity=profile_velocity,
                   profile_acceleration=profile_acceleration, tolerance_deg=tolerance_deg,
                   retries=retries, write_limits=write_limits, latency_ms=latency_ms)
    if arm_only:
        rig = RealRig(arm, None, settle_s=float(settle_s), cadence_s=float(cadence_s),
                      motion_timeout_s=float(motion_timeout_s), home_deg=home_deg,
                      handle_signals=handle_signals)
        rig.description = description
        return rig.open()
    if camera is None:
        w, h = cal.camera.frame_size
        if (int(width), int(height)) != (w, h):
            width, height = w, h  # the calibration fixes the stream size
        camera = RealSenseSource(serial=serial, width=int(width), height=int(height), fps=int(fps))
    cam = Camera(camera, cal.camera, warmup=int(warmup_frames), retries=int(camera_retries),
                 timeout_ms=int(camera_timeout_ms))
    rig = RealRig(arm, cam, settle_s=float(settle_s), cadence_s=float(cadence_s),
                  motion_timeout_s=float(motion_timeout_s), home_deg=home_deg,
                  handle_signals=handle_signals)
    rig.description = description
    return rig.open()


def make_arm(calibration, *, port: str | None = None, baud: int | str | None = None,
             ids: str | Sequence[int] | None = None, profile_velocity: int = 200,
             profile_acceleration: int = 100, tolerance_deg: float = 1.0, retries: int = 3,
             write_limits: bool = True, latency_ms: float = 16.0) -> ArmDriver:
    """An `ArmDriver` (not yet opened) from a calibration (a `Calibration` or its file);
    port/baud/ids default to the file's bus settings."""
    cal = calibration if isinstance(calibration, Calibration) else Calibration.load(calibration)
    port = cal.bus.port if port is None else port
    baud = cal.bus.baud if baud is None else baud
    ids_t = cal.bus.ids if ids is None else parse_ids(ids)
    if len(ids_t) != len(cal.arm.zero_ticks):
        raise CalibrationError(f"{len(ids_t)} servo IDs {ids_t} but the calibration has "
                               f"{len(cal.arm.zero_ticks)} joints")
    return ArmDriver(port, int(baud), ids_t, zero_ticks=cal.arm.zero_ticks,
                     direction=cal.arm.direction,
                     profile_velocity=int(profile_velocity),
                     profile_acceleration=int(profile_acceleration),
                     tolerance_ticks=max(1, round(float(tolerance_deg) / (360 / 4096))),
                     retries=int(retries), write_limits=write_limits,
                     latency_ms=float(latency_ms))
