"""One rig interface for the pymunk simulator and the real arm + camera (Gymnasium-style).

Every notebook and command talks to a `Rig`; `SimRig` (cablerepro.sim) and `RealRig`
(cablerepro.real) implement it.  Joint angles are degrees; images are the model grid
produced by `cablerepro.imaging`.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Observation:
    rgb: np.ndarray  # camera frame, (CAMERA_H, CAMERA_W, 3) uint8
    image: np.ndarray  # binarised, dilated model-grid image, (GRID_H, GRID_W) float32 in {0, 1}
    joints: np.ndarray  # measured joint angles, (3,) float64, degrees
    # the dilated camera-resolution mask, when the rig's threshold differs from the default
    mask: np.ndarray | None = None


class Rig(abc.ABC):
    """reset(seed) -> observe() / move(target) -> close()."""

    @abc.abstractmethod
    def reset(self, seed: int | None = None) -> Observation:
        """Bring the rig to a start state (seeded where the rig can be) and observe it."""

    @abc.abstractmethod
    def observe(self) -> Observation:
        """Capture the current frame and joints without moving."""

    @abc.abstractmethod
    def move(self, target, *, unit: str | None = "deg") -> Observation:
        """Validate `target` (real numbers, shape (3,), finite, within [-90, 90] deg; see
        `kinematics.check_joints`), move fast to it, wait until arm and cable are at rest,
        and observe.  An invalid target raises before anything moves.  `unit` names what
        the numbers are: "deg" or "normalised" ([0, 1], `kinematics.normalise`).  The
        simulator takes degrees when it is left out; the real rig requires it."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the hardware (torque off on the real arm)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class SnapshotRig(Rig):
    """A rig whose whole state, random stream included, can be saved and restored, so that
    several methods can be executed from the identical state (book/specification.md,
    section The robot experiment)."""

    @abc.abstractmethod
    def snapshot(self) -> dict[str, np.ndarray]:
        """A copy of the whole state (bodies, random stream, step counters) as a dict of
        numpy arrays, so it can be stored in an .npz file and restored in another process."""

    @abc.abstractmethod
    def restore(self, snap) -> None:
        """Return exactly to a state from `snapshot()`."""
