"""Loading a collected dataset and its training pairs (`cablerepro.dataset`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import Scale
from ..kinematics import normalise
from .files import (  # noqa: F401 - the format this module writes
    MANIFEST,
    DatasetError,
    DatasetMismatchError,
    _check_shard,
    _identity_hash,
    _jsonable,
    _read_manifest,
    collection_config,
    read_shard,
    shard_name,
)

# --- loading --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Pairs:
    """Training or validation pairs (I_t, J_t, J_t+1, I_t+1) of section IV-B, as float32.

    Joints are normalised to [0, 1] by `kinematics.normalise`; `joints_next` are the joints
    measured at t+1 (the paper's J_t+1; a measured joint may pass +-90 deg by the servo's
    error, so by a little [0, 1]) and `target_next` the target commanded to get there.
    `index` holds the (t, t+1) frame indices into the dataset; `state_t` and `state_next` the
    cable's polylines (mm) at t and t+1 where the dataset holds them (`Dataset.states`), for a
    model that learns the cable's state (it still plans from images and joints alone)."""

    image_t: np.ndarray  # (n, 42, 64) float32 in {0, 1}
    joints_t: np.ndarray  # (n, 3) float32, normalised
    joints_next: np.ndarray  # (n, 3) float32, normalised
    image_next: np.ndarray  # (n, 42, 64) float32 in {0, 1}
    target_next: np.ndarray  # (n, 3) float32, normalised
    index: np.ndarray  # (n, 2) int64
    state_t: np.ndarray | None = None  # (n, n_points, 2) float32, mm
    state_next: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.index)


@dataclass
class Dataset:
    """A loaded, validated collection: N frames in chain order (section IV-B)."""

    path: Path
    images: np.ndarray  # (N, 42, 64) uint8 0/1
    joints: np.ndarray  # (N, 3) float64, measured, deg
    targets: np.ndarray  # (N, 3) float64, commanded, deg; NaN where no move led to the frame
    chain: np.ndarray  # (N,) int64
    frame: np.ndarray  # (N,) int64, index within the chain
    link: np.ndarray  # (N,) bool, frame follows the previous one by a move
    meta: dict  # the manifest
    rgb: dict[int, np.ndarray] = field(default_factory=dict)  # frame index -> camera frame
    # (N, n_points, 2) float32, mm: the cable's polyline at every frame where the rig knew it
    # (the simulator); None for the real rig and for datasets collected before it was kept
    states: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.images)

    def pairs(self) -> np.ndarray:
        """(n, 2) frame indices (t, t+1) of consecutive frames of one chain, linked by a move."""
        t = np.flatnonzero((self.chain[1:] == self.chain[:-1]) & self.link[1:])
        return np.stack([t, t + 1], axis=1).astype(np.int64)

    def take(self, index: np.ndarray) -> Pairs:
        """The pairs with the given (t, t+1) indices, as float32 arrays."""
        index = np.asarray(index, np.int64).reshape(-1, 2)
        t, u = index[:, 0], index[:, 1]
        return Pairs(image_t=self.images[t].astype(np.float32),
                     joints_t=normalise(self.joints[t]).astype(np.float32),
                     joints_next=normalise(self.joints[u]).astype(np.float32),
                     image_next=self.images[u].astype(np.float32),
                     target_next=normalise(self.targets[u]).astype(np.float32),
                     index=index,
                     state_t=None if self.states is None else self.states[t],
                     state_next=None if self.states is None else self.states[u])

    def split(self, n_val: int, drop_boundary: bool = True) -> tuple[Pairs, Pairs]:
        """Train and validation pairs: validation = the last `n_val` pairs.  With
        `drop_boundary` the train pair ending in validation's first frame is left out, so
        no frame is shared across the split (book/specification.md, section Data collection
        and split)."""
        pairs = self.pairs()
        if not 0 < n_val < len(pairs):
            raise ValueError(f"n_val must be in (0, {len(pairs)}), got {n_val}")
        train, val = pairs[:-n_val], pairs[-n_val:]
        if drop_boundary:
            train = train[~np.isin(train[:, 1], val[:, 0])]
        return self.take(train), self.take(val)


def load_dataset(path: str | Path, scale: Scale | None = None) -> Dataset:
    """Load a complete dataset, checking its manifest, every shard's SHA-256 and contents, and
    (when `scale` is given) that it was collected with `scale`'s collection fields."""
    path = Path(path)
    if not path.is_dir():
        raise DatasetError(f"no dataset at {path}")
    manifest = _read_manifest(path)
    if scale is not None and manifest["collection"] != _jsonable(collection_config(scale)):
        raise DatasetMismatchError(
            f"{path} was collected with {manifest['collection']}, but scale {scale.name!r} "
            f"asks for {collection_config(scale)}")
    total = manifest["n_frames"]
    S = manifest["shard_frames"]
    done = sum(s["n_frames"] for e in manifest["chains"] for s in e["shards"])
    if not manifest["complete"]:
        raise DatasetError(f"{path} is incomplete ({done} of {total} frames); run the same "
                           f"collection again to finish it")
    ident = _identity_hash(manifest)
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("images", "joints", "targets",
                                                          "link", "frame", "chain")}
    rgb: dict[int, np.ndarray] = {}
    states: list[np.ndarray | None] = []
    offset = 0
    for entry in manifest["chains"]:
        c, n_chain = entry["chain"], entry["n_frames"]
        n_shards = math.ceil(n_chain / S)
        if len(entry["shards"]) != n_shards:
            raise DatasetError(f"{path / MANIFEST} lists {len(entry['shards'])} shards for "
                               f"chain {c}, expected {n_shards}")
        for i, s in enumerate(entry["shards"]):
            f = path / shard_name(c, i)
            if s["file"] != f.name:
                raise DatasetError(f"{path / MANIFEST} lists {s['file']} where {f.name} belongs")
            n = min(S, n_chain - i * S)
            if s["n_frames"] != n or s["first_frame"] != i * S:
                raise DatasetError(f"{path / MANIFEST}: shard {f.name} has the wrong frame count")
            z = read_shard(f, s["sha256"])
            _check_shard(f, z, ident, c, i * S, n)
            for k in ("images", "joints", "targets", "link", "frame"):
                parts[k].append(z[k])
            parts["chain"].append(np.full(n, c, np.int64))
            states.append(z["states"] if "states" in z else None)
            for fr, img in zip(z["rgb_frame"], z["rgb"], strict=True):
                rgb[offset + int(fr)] = img
        offset += n_chain
    arrays = {k: np.concatenate(v) for k, v in parts.items()}
    if len(arrays["images"]) != total:
        raise DatasetError(f"{path} holds {len(arrays['images'])} frames, "
                           f"the manifest says {total}")
    # the states only where every shard has them, of one size (a collection continued from
    # shards written before states were kept has none)
    whole = (states and all(s is not None for s in states)
             and len({s.shape[1] for s in states}) == 1)
    return Dataset(path=path, meta=manifest, rgb=rgb,
                   states=np.concatenate(states) if whole else None, **arrays)

