"""Kinematics of the planar 3-DoF arm (paper section IV-A; book/specification.md, section The rig).

Coordinates are millimetres on the table: the workspace is the rectangle
[0, 785] x [0, 515]; the arm's base sits at the middle of the long edge y = 0 and, with
all joints at 0 deg, the arm points straight into the workspace (+y).  Joint angles are
in degrees, each relative to the previous link, positive counter-clockwise.
"""

from __future__ import annotations

import numpy as np

LINK_LENGTHS_MM = (80.0, 70.0, 70.0)  # 220 mm in all, as in the paper
WORKSPACE_MM = (785.0, 515.0)  # width (x) and depth (y) of the table area the camera sees
BASE_MM = (WORKSPACE_MM[0] / 2.0, 0.0)
JOINT_LIMIT_DEG = 90.0  # each joint's range of motion is [-90, 90] deg
N_JOINTS = 3


class JointTargetError(ValueError):
    """A joint target that must never reach the arm: wrong shape, not finite, out of range."""


def check_joints(joints_deg, *, limit: float = JOINT_LIMIT_DEG, workspace: bool = False) -> np.ndarray:
    """Validate a joint target and return it as a float64 array of shape (3,).

    Raises `JointTargetError` naming the problem when the target has the wrong shape, is
    NaN or infinite, lies outside [-limit, limit] deg, or (with `workspace=True`) puts the
    end-effector outside the workspace.  Never clips.
    """
    try:
        j = np.asarray(joints_deg, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise JointTargetError(f"joint target {joints_deg!r} is not numeric") from e
    if j.shape != (N_JOINTS,):
        raise JointTargetError(f"joint target must have shape ({N_JOINTS},), got {j.shape}")
    if not np.all(np.isfinite(j)):
        raise JointTargetError(f"joint target {j.tolist()} is not finite")
    bad = np.abs(j) > limit
    if np.any(bad):
        idx = [int(i) + 1 for i in np.flatnonzero(bad)]
        raise JointTargetError(
            f"joint target {j.tolist()} deg is outside the range of motion "
            f"[-{limit:g}, {limit:g}] deg at joint(s) {idx}"
        )
    if workspace and not in_workspace(j):
        x, y = end_effector(j)
        raise JointTargetError(
            f"joint target {j.tolist()} deg puts the end-effector at ({x:.1f}, {y:.1f}) mm, "
            f"outside the {WORKSPACE_MM[0]:g} x {WORKSPACE_MM[1]:g} mm workspace"
        )
    return j


def joint_positions(joints_deg) -> np.ndarray:
    """Positions (mm) of base, joint 2, joint 3 and end-effector: shape (..., 4, 2)."""
    j = np.radians(np.asarray(joints_deg, dtype=np.float64))
    heading = np.pi / 2 + np.cumsum(j, axis=-1)  # 0 deg points along +y
    steps = np.stack([np.cos(heading), np.sin(heading)], axis=-1) * np.asarray(LINK_LENGTHS_MM)[:, None]
    pts = np.cumsum(steps, axis=-2) + np.asarray(BASE_MM)
    base = np.broadcast_to(np.asarray(BASE_MM), pts[..., :1, :].shape)
    return np.concatenate([base, pts], axis=-2)


def end_effector(joints_deg) -> np.ndarray:
    """Forward kinematics: end-effector position (mm), shape (..., 2)."""
    return joint_positions(joints_deg)[..., -1, :]


def in_workspace(joints_deg, margin_mm: float = 0.0) -> np.ndarray | bool:
    """Whether the end-effector lies inside the workspace rectangle (shrunk by `margin_mm`)."""
    p = end_effector(joints_deg)
    w, h = WORKSPACE_MM
    ok = (
        (p[..., 0] >= margin_mm) & (p[..., 0] <= w - margin_mm)
        & (p[..., 1] >= margin_mm) & (p[..., 1] <= h - margin_mm)
    )
    return bool(ok) if ok.ndim == 0 else ok


def normalise(joints_deg) -> np.ndarray:
    """Degrees in [-90, 90] to [0, 1], as the model sees them: (deg + 90) / 180."""
    return (np.asarray(joints_deg, dtype=np.float64) + JOINT_LIMIT_DEG) / (2 * JOINT_LIMIT_DEG)


def denormalise(joints01) -> np.ndarray:
    """Inverse of `normalise`."""
    return np.asarray(joints01, dtype=np.float64) * (2 * JOINT_LIMIT_DEG) - JOINT_LIMIT_DEG


def random_target(rng: np.random.Generator, limit: float = JOINT_LIMIT_DEG) -> np.ndarray:
    """Section IV-B: each joint uniform in [-limit, limit] deg, re-drawn until the
    end-effector is inside the workspace."""
    while True:
        j = rng.uniform(-limit, limit, size=N_JOINTS)
        if in_workspace(j):
            return j


def approximate_ik(point_mm, delta_mm: float = 5.0, step_deg: float = 2.0,
                   limit: float = JOINT_LIMIT_DEG) -> np.ndarray:
    """Grid-search IK (paper section V-B): every joint triple on a `step_deg` grid in
    [-limit, limit] whose end-effector lies within +-`delta_mm` (per axis) of `point_mm`.
    Returns an array of shape (n, 3) in degrees."""
    p = np.asarray(point_mm, dtype=np.float64)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ValueError(f"point must be a finite (x, y) in mm, got {point_mm!r}")
    if delta_mm <= 0 or step_deg <= 0:
        raise ValueError("delta_mm and step_deg must be positive")
    axis = np.arange(-limit, limit + 1e-9, step_deg)
    j1, j2 = np.meshgrid(axis, axis, indexing="ij")
    out = []
    for a3 in axis:  # one slice at a time keeps memory small
        grid = np.stack([j1, j2, np.full_like(j1, a3)], axis=-1).reshape(-1, 3)
        d = np.abs(end_effector(grid) - p)
        out.append(grid[(d[:, 0] <= delta_mm) & (d[:, 1] <= delta_mm)])
    return np.concatenate(out, axis=0)
