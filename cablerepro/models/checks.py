"""What the forward models refuse, and what their configurations share: one error type, the
checks every `decode` runs on its images, joints and batch sizes, and the size checks and
JSON form of the architectures' configurations."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any

import torch


class ModelInputError(ValueError):
    """An image or joint vector the forward model must not be given."""


class Sizes:
    """The JSON form and key of an architecture's configuration (a frozen dataclass of
    sizes with defaults), shared by every architecture's config class."""

    def to_dict(self) -> dict:
        """Every field, tuples as lists (JSON)."""
        return {k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> Any:
        """The config of class `cls` from `to_dict`'s output; an unknown field is named."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} field(s) {unknown}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})

    def key(self) -> str:
        """Short hash of every field, for cache keys."""
        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:12]


def check_sizes(cfg, positive: tuple[str, ...], channels: str) -> None:
    """The checks the configurations of "kin", "unet" and "frame" share: the named fields
    positive integers, `channels` three positive integers (stored as a tuple), blob_sigma
    > 0."""
    name = type(cfg).__name__
    for f in positive:
        v = getattr(cfg, f)
        if not isinstance(v, int) or v < 1:
            raise ValueError(f"{name}.{f} must be a positive integer, got {v!r}")
    ch = tuple(getattr(cfg, channels))
    if len(ch) != 3 or not all(isinstance(c, int) and c >= 1 for c in ch):
        raise ValueError(f"{name}.{channels} must be three positive integers, got {ch!r}")
    object.__setattr__(cfg, channels, ch)
    if not cfg.blob_sigma > 0:
        raise ValueError(f"{name}.blob_sigma must be > 0, got {cfg.blob_sigma!r}")


def check_image_batch(x: torch.Tensor, cfg) -> None:
    """Images for the model: float32 tensor (B, 1, H, W), finite, values in [0, 1]."""
    want = f"(B, 1, {cfg.grid_h}, {cfg.grid_w})"
    if not isinstance(x, torch.Tensor):
        raise ModelInputError(f"image_t must be a torch.Tensor {want}, got {type(x).__name__}")
    if x.dim() != 4 or x.shape[1:] != (1, cfg.grid_h, cfg.grid_w) or x.shape[0] < 1:
        raise ModelInputError(f"image_t must have shape {want}, got {tuple(x.shape)}")
    if x.dtype != torch.float32:
        raise ModelInputError(f"image_t must be float32 with values in [0, 1], got {x.dtype}")
    lo, hi = torch.aminmax(x)
    if not (torch.isfinite(lo) and torch.isfinite(hi)):
        raise ModelInputError("image_t contains NaN or inf")
    if lo < 0 or hi > 1:
        raise ModelInputError(
            f"image_t values must lie in [0, 1], got [{float(lo):g}, {float(hi):g}] "
            "(a 0/255 mask? divide by 255)")


def check_joint_batch(j: torch.Tensor, cfg, name: str) -> None:
    """Normalised joints for the model: float32 tensor (B, 3), no NaN or inf."""
    if not isinstance(j, torch.Tensor):
        raise ModelInputError(f"{name} must be a torch.Tensor, got {type(j).__name__}")
    if j.dim() != 2 or j.shape[1] != cfg.n_joints or j.shape[0] < 1:
        raise ModelInputError(f"{name} must have shape (B, {cfg.n_joints}), got {tuple(j.shape)}")
    if j.dtype != torch.float32:
        raise ModelInputError(f"{name} must be float32 (normalised joints), got {j.dtype}")
    if not bool(torch.isfinite(j).all()):
        raise ModelInputError(f"{name} contains NaN or inf")


def common_batch(**sizes: int) -> int:
    """The batch size B of a decode whose inputs each have batch 1 (broadcast) or B, from
    each input's batch size; a clear error naming the input that has neither."""
    b = max(sizes.values())
    for name, n in sizes.items():
        if n not in (1, b):
            raise ModelInputError(f"{name} has batch size {n}; each input must have batch 1 or {b}")
    return b


def shapes(code) -> object:
    """A code's shape(s) (or type) as an error message names what it got."""
    if isinstance(code, (tuple, list)):
        return tuple(tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__
                     for t in code)
    return tuple(code.shape) if isinstance(code, torch.Tensor) else type(code).__name__


def check_code_pair(code, want: str, ok) -> None:
    """A code that is a pair of tensors for which `ok(first, second)` holds, else a
    `ModelInputError` saying it must be `want`."""
    good = (isinstance(code, (tuple, list)) and len(code) == 2
            and all(isinstance(t, torch.Tensor) for t in code) and ok(*code))
    if not good:
        raise ModelInputError(f"code must be {want} from encode(), got {shapes(code)}")
