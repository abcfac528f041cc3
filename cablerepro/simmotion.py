"""What the simulator draws and how its arm moves: the camera's frame of the table, arm and
cable (`render_rgb`, the picture `imaging` thresholds as it does the real camera's), the
servos' minimum-jerk joint trajectories (`joint_trajectory`, `servo_duration`) and the
links' poses along them (`link_poses`)."""

from __future__ import annotations

import math

import cv2
import numpy as np

from . import imaging, kinematics

# Colours of the rendered frame (RGB).  The threshold of `imaging` keeps grey levels below 90.
TABLE_RGB = (208, 206, 200)  # light table top
ARM_RGB = (150, 178, 226)  # light blue links: grey level about 177, removed by the threshold
BASE_RGB = (128, 128, 132)  # the arm's base: grey level about 128, removed by the threshold
CABLE_RGB = (28, 28, 32)  # dark cable: the only thing the threshold keeps
ARM_WIDTH_MM = 18.0
CABLE_DRAWN_MM = 5.0  # the cable's width in the frame (twice its 2.5 mm collision radius)


def render_rgb(joints_deg, cable_points_mm) -> np.ndarray:
    """An RGB camera frame (CAMERA_H x CAMERA_W x 3, uint8) of the table seen from above: the
    arm at `joints_deg` in a light colour and the cable, a polyline through `cable_points_mm`
    (n x 2, mm), in a dark one, so `imaging`'s threshold keeps only the cable (Fig. 1).

    The cable is drawn over the links: the real links are narrow and ride above it, and the
    threshold removes them either way."""
    img = np.empty((imaging.CAMERA_H, imaging.CAMERA_W, 3), np.uint8)
    img[:] = TABLE_RGB
    shift = 4  # sub-pixel precision of the drawing
    scale = 1 << shift
    arm_px = imaging.mm_to_px(kinematics.joint_positions(joints_deg))
    arm = np.round(arm_px * scale).astype(np.int32)
    base_r = int(round(30.0 * imaging.PX_PER_MM * scale))
    cv2.circle(img, tuple(int(v) for v in arm[0]), base_r, BASE_RGB, -1, cv2.LINE_AA, shift)
    arm_w = max(1, int(round(ARM_WIDTH_MM * imaging.PX_PER_MM)))
    cv2.polylines(img, [arm], False, ARM_RGB, arm_w, cv2.LINE_AA, shift)
    pts = np.asarray(cable_points_mm, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"cable points must have shape (n, 2), got {pts.shape}")
    if len(pts) >= 2:
        cable = np.round(imaging.mm_to_px(pts) * scale).astype(np.int32)
        cable_w = max(1, int(round(CABLE_DRAWN_MM * imaging.PX_PER_MM)))
        cv2.polylines(img, [cable], False, CABLE_RGB, cable_w, cv2.LINE_AA, shift)
    return img


def _min_jerk(tau: np.ndarray) -> np.ndarray:
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))


def joint_trajectory(start_deg, end_deg, dt_s: float, duration_s, delay_s=0.0,
                     wobble_deg=0.0) -> np.ndarray:
    """Joint angles (deg) at t = 0, dt, ..., up to the end of the slowest joint: each joint
    follows a minimum-jerk profile from `start_deg` to `end_deg` over its `duration_s` after its
    `delay_s`, plus a smooth servo deviation `wobble_deg * sin(pi s)` that vanishes at both
    ends (section IV-B: the robot moves quickly).  Shape (n_steps + 1, 3)."""
    start = np.asarray(start_deg, np.float64)
    end = np.asarray(end_deg, np.float64)
    dur = np.broadcast_to(np.asarray(duration_s, np.float64), start.shape)
    delay = np.broadcast_to(np.asarray(delay_s, np.float64), start.shape)
    wobble = np.broadcast_to(np.asarray(wobble_deg, np.float64), start.shape)
    n = max(1, int(math.ceil(float(np.max(delay + dur)) / dt_s - 1e-9)))
    t = np.arange(n + 1, dtype=np.float64)[:, None] * dt_s
    s = _min_jerk((t - delay) / dur)
    out = start + (end - start) * s + wobble * np.sin(np.pi * s)
    out[-1] = end
    return out


MIN_JERK_PEAK = 1.875  # peak speed of a minimum-jerk profile over its mean speed


def servo_duration(start_deg, end_deg, max_speed_deg_s: float) -> np.ndarray:
    """Per joint, the shortest minimum-jerk duration (s) from `start_deg` to `end_deg` whose
    peak speed stays within the servo's `max_speed_deg_s`."""
    delta = np.abs(np.asarray(end_deg, np.float64) - np.asarray(start_deg, np.float64))
    return MIN_JERK_PEAK * delta / max_speed_deg_s


def link_poses(joints_traj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Origins (n, 3, 2) and angles (n, 3) of the three links: each link's body frame sits at
    its proximal joint with x along the link."""
    pos = kinematics.joint_positions(joints_traj)[..., :3, :]
    ang = np.pi / 2 + np.cumsum(np.radians(joints_traj), axis=-1)
    return pos, ang


