"""One rig interface for the pymunk simulator and the real arm + camera (Gymnasium-style).

Every notebook and command talks to a `Rig`; `SimRig` (cablerepro.sim) and `RealRig`
(cablerepro.real) implement it, `cablerepro.rigfactory.make_rig` builds either from a spec
string, and `cablerepro.rigcheck.check_rig` checks that a rig (a lab's own too) keeps this
contract.  Joint angles are degrees; images are the model grid produced by
`cablerepro.imaging`.

`Rig.move` validates every target itself, the same way for every rig, before the rig's own
`_move` runs: a target that is not three finite real numbers inside the rig's range of
motion never reaches a subclass, let alone a servo.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .kinematics import JOINT_LIMIT_DEG, JointTargetError, check_joints

__all__ = ["JointTargetError", "Observation", "Rig", "SnapshotRig"]


@dataclass(frozen=True)
class Observation:
    rgb: np.ndarray  # camera frame, (CAMERA_H, CAMERA_W, 3) uint8
    image: np.ndarray  # binarised, dilated model-grid image, (GRID_H, GRID_W) float32 in {0, 1}
    joints: np.ndarray  # measured joint angles, (3,) float64, degrees
    # the dilated camera-resolution mask, (CAMERA_H, CAMERA_W) uint8 in {0, 255}, when the
    # rig's threshold differs from the default
    mask: np.ndarray | None = None
    # the cable's state where the rig knows it (the simulator): the polyline through the
    # chain, (n_points, 2) float32 in mm, its first point at the end-effector; None on the
    # real rig, which sees the cable only through the camera
    state: np.ndarray | None = None


class Rig(abc.ABC):
    """reset(seed) -> observe() / move(target) -> close().

    A subclass implements `reset`, `observe`, `close` and the hook `_move`, which receives a
    target already validated by `move`.  Its range of motion is `joint_limit_deg` (each
    joint within [-limit, limit] deg) and, where `check_workspace` is true, the end-effector
    must also lie inside the workspace (`kinematics.in_workspace`)."""

    #: each joint's range of motion, [-joint_limit_deg, joint_limit_deg] deg
    joint_limit_deg: float = JOINT_LIMIT_DEG
    #: whether a target must also keep the end-effector inside the workspace rectangle
    check_workspace: bool = False
    #: the unit `move` assumes when none is named; None: the caller must name it
    default_unit: str | None = "deg"
    #: whether the rig can save and restore its whole state (`SnapshotRig`)
    supports_snapshot: ClassVar[bool] = False

    #: what a results folder records of the rig (`describe`); `open_rig` fills it for the
    #: real rig with its calibration file, that file's SHA-256 and its options
    description: dict | None = None

    def describe(self) -> dict:
        """The rig as a results folder's config.json records it: its class and, where set,
        `description` (for the real rig: calibration file, its hash, the options)."""
        return {"class": type(self).__name__, **(self.description or {})}

    @abc.abstractmethod
    def reset(self, seed: int | None = None) -> Observation:
        """Bring the rig to a start state (seeded where the rig can be) and observe it."""

    @abc.abstractmethod
    def observe(self) -> Observation:
        """Capture the current frame and joints without moving."""

    def validate_target(self, target, unit: str | None = None) -> np.ndarray:
        """The target in degrees, float64 of shape (3,), or `JointTargetError` naming what is
        wrong: not real numbers, the wrong shape, not finite, a joint outside
        [-joint_limit_deg, joint_limit_deg] (the message names the joint and the limit), or,
        with `check_workspace`, the end-effector outside the workspace.  `unit` is "deg" or
        "normalised" ([0, 1], `kinematics.normalise`); left out, `default_unit`."""
        unit = self.default_unit if unit is None else unit
        if unit is None:
            raise JointTargetError(f"say which unit the target is in: move(target, unit='deg') "
                                   f"for degrees or unit='normalised' for [0, 1] joints "
                                   f"({type(self).__name__} does not guess)")
        return check_joints(target, limit=self.joint_limit_deg, workspace=self.check_workspace,
                            unit=unit)

    def move(self, target, *, unit: str | None = None, **options) -> Observation:
        """Validate `target` (`validate_target`), move fast to it, wait until arm and cable are
        at rest, and observe.  An invalid target raises `JointTargetError` before the rig's
        `_move` runs, so nothing moves and the rig's state is unchanged.  `unit` names what
        the numbers are: "deg" or "normalised" ([0, 1], `kinematics.normalise`); the
        simulator takes degrees when it is left out, the real rig requires it.  `options`
        go to the rig's `_move` (the simulator's `duration_s`)."""
        target_deg = self.validate_target(target, unit)
        return self._move(target_deg, **options)

    @abc.abstractmethod
    def _move(self, target_deg: np.ndarray, **options) -> Observation:
        """Move to `target_deg` (validated: float64 (3,), degrees, within the range of
        motion), wait until arm and cable are at rest, and observe."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the hardware (torque off on the real arm).  Safe to call more than once."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class SnapshotRig(Rig):
    """A rig whose whole state, random stream included, can be saved and restored, so that
    several methods can be executed from the identical state (book/specification.md,
    section The robot experiment)."""

    supports_snapshot: ClassVar[bool] = True

    @abc.abstractmethod
    def snapshot(self) -> dict[str, np.ndarray]:
        """A copy of the whole state (bodies, random stream, step counters) as a dict of
        numpy arrays, so it can be stored in an .npz file and restored in another process."""

    @abc.abstractmethod
    def restore(self, snap) -> None:
        """Return exactly to a state from `snapshot()`."""
