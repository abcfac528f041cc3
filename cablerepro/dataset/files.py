"""The dataset's files: format constants, errors, shards, the manifest and the folder lock
(`cablerepro.dataset`)."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .. import store
from ..config import Scale
from ..imaging import GRID_SHAPE
from ..kinematics import N_JOINTS

FORMAT = "cablerepro-dataset"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
LOCK = ".lock"
SHARD_FRAMES = 50  # frames per shard: what an interruption can cost at most
RGB_FRAMES = 3  # camera frames kept at the start of every chain (Fig. 1)
SNAP_PREFIX = "snap__"
# The Scale fields that decide what is collected (the others, e.g. training, do not).
COLLECTION_FIELDS = ("n_chains", "frames_per_chain", "sim_noise")
# Manifest fields that must agree before a collection may continue in a directory.
IDENTITY_FIELDS = ("format", "format_version", "collection", "seed", "rig", "rig_options",
                   "sim_config", "shard_frames", "rgb_frames", "image_shape", "versions")
_TAG_RESET, _TAG_TARGET = 1, 2  # keep the reset and target streams apart
_SHARD_KEYS = ("images", "joints", "targets", "link", "frame", "chain", "identity",
               "rgb", "rgb_frame")


class DatasetError(ValueError):
    """A dataset that cannot be used as it is: missing, incomplete, corrupt or mismatched."""


class DatasetMismatchError(DatasetError):
    """A directory holds a collection of another configuration, seed or rig."""



# --- configuration records ----------------------------------------------------------------


def _jsonable(obj: Any) -> Any:
    """A JSON-safe copy (dataclasses and objects with `to_dict` become dicts)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        obj = dataclasses.asdict(obj)
    elif hasattr(obj, "to_dict"):
        obj = obj.to_dict()
    return json.loads(json.dumps(obj, sort_keys=True, default=str))


def _hash(obj: Any, n: int = 16) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:n]


def collection_config(scale: Scale) -> dict:
    """The Scale fields that decide what is collected."""
    return {f: getattr(scale, f) for f in COLLECTION_FIELDS}


#: Versions of everything the collected bytes depend on (one list for every artifact).


# --- files ----------------------------------------------------------------------------------


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def shard_name(chain: int, index: int) -> str:
    return f"chain{chain:03d}-shard{index:04d}.npz"


def read_shard(path: Path, sha256: str | None = None) -> dict[str, np.ndarray]:
    """Every array of a shard, after checking its hash (when given) and its archive."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DatasetError(f"shard {path} is missing") from None
    if sha256 is not None and hashlib.sha256(data).hexdigest() != sha256:
        raise DatasetError(f"shard {path} is corrupt: its SHA-256 differs from the manifest's "
                           f"(truncated or modified); delete it and run the collection again")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as e:  # zipfile.BadZipFile, ValueError, EOFError, OSError, ...
        raise DatasetError(f"shard {path} cannot be read ({type(e).__name__}: {e}); "
                           f"delete it and run the collection again") from e


def _check_shard(path: Path, z: dict[str, np.ndarray], identity: str, chain: int,
                 first: int, n: int) -> None:
    missing = [k for k in _SHARD_KEYS if k not in z]
    if missing:
        raise DatasetError(f"shard {path} lacks {missing}")
    if str(z["identity"]) != identity:
        raise DatasetError(f"shard {path} belongs to another collection (identity "
                           f"{z['identity']}, the manifest's is {identity})")
    problems = []
    if int(z["chain"]) != chain:
        problems.append(f"chain {int(z['chain'])}, expected {chain}")
    if not np.array_equal(z["frame"], np.arange(first, first + n)):
        problems.append(f"frames {z['frame'][:1]}.. ({len(z['frame'])}), expected {first}.. ({n})")
    shapes = {"images": ((n, *GRID_SHAPE), np.uint8), "joints": ((n, N_JOINTS), np.float64),
              "targets": ((n, N_JOINTS), np.float64), "link": ((n,), np.bool_)}
    for k, (shape, dtype) in shapes.items():
        if z[k].shape != shape or z[k].dtype != dtype:
            problems.append(f"{k} is {z[k].dtype}{z[k].shape}, expected {np.dtype(dtype)}{shape}")
    if not problems and z["images"].max(initial=0) > 1:
        problems.append("images hold values other than 0 and 1")
    if "states" in z:  # the cable's state, where the rig knew it (the simulator)
        st = z["states"]
        if st.ndim != 3 or st.shape[0] != n or st.shape[2] != 2 or st.dtype != np.float32:
            problems.append(f"states is {st.dtype}{st.shape}, expected float32({n}, points, 2)")
        elif not np.isfinite(st).all():
            problems.append("states hold values that are not finite")
    if problems:
        raise DatasetError(f"shard {path} does not match the manifest: " + "; ".join(problems))


def _read_manifest(path: Path) -> dict:
    manifest_path = path / MANIFEST
    try:
        manifest = json.loads(manifest_path.read_text())
    except FileNotFoundError:
        raise DatasetError(f"{manifest_path} is missing: {path} is not a dataset") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DatasetError(f"{manifest_path} is not valid JSON ({e})") from e
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise DatasetError(f"{manifest_path} is not a {FORMAT} manifest")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise DatasetError(f"{manifest_path} has format version {manifest.get('format_version')}; "
                           f"this code reads version {FORMAT_VERSION}")
    missing = [k for k in (*IDENTITY_FIELDS, "chains", "complete") if k not in manifest]
    if missing:
        raise DatasetError(f"{manifest_path} lacks {missing}")
    return manifest


def write_manifest(path: Path, manifest: dict) -> None:
    manifest["updated"] = _now()
    store.atomic_write_bytes(path / MANIFEST, (json.dumps(manifest, indent=1) + "\n").encode())


def _identity_hash(manifest: dict) -> str:
    return _hash({k: manifest[k] for k in IDENTITY_FIELDS})


def _chain_frames(manifest: dict, chain: int) -> int:
    return sum(s["n_frames"] for s in manifest["chains"][chain]["shards"])


class _DirLock:
    """An exclusive lock on a dataset directory, released when the process ends."""

    def __init__(self, path: Path):
        self.path = path / LOCK
        self.fd: int | None = None

    def __enter__(self) -> _DirLock:
        import fcntl

        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self.fd)
            raise DatasetError(f"another collection is writing to {self.path.parent}") from None
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            os.close(self.fd)


