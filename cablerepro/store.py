"""The one store: atomic writes, npz files with metadata, SHA-256, package versions, the
manifest of committed results, and the cache of expensive artifacts keyed by configuration.

Every file the package writes goes through `atomic_write_bytes` / `atomic_write_text` /
`atomic_write_json` / `save_npz` (a temporary file beside the target, fsync, `os.replace`,
fsync of the folder), so an interrupted write leaves either the old file or the new one,
never a torn one.

An artifact is named `<kind>-<scale>-<key><suffix>`, where the key hashes every
configuration value it depends on.  It is looked up first in the committed results
(`data/results/`, listed with SHA-256 in `data/results/manifest.json`), then in the cache;
when neither holds it, it is computed into `<name>.partial` in the cache (so an interrupted
computation resumes there) and moved into place when complete.  `cablerepro reproduce`
computes the full-scale artifacts into `data/results/` and rewrites the manifest.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import io
import json
import os
import platform
import shutil
import subprocess
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import paths
from .config import Scale

MANIFEST = "manifest.json"
_PACKAGES = ("numpy", "torch", "optuna", "pymunk", "POT", "opencv-python-headless", "scipy")


class ResultError(RuntimeError):
    """A committed or cached result that is missing, corrupt or does not match."""


def package_versions() -> dict[str, str]:
    """Versions of Python, this package and every package the stored bytes depend on."""
    import zlib
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "zlib": zlib.ZLIB_RUNTIME_VERSION}
    for name in ("cablerepro", *_PACKAGES):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "missing"
    return out


# --------------------------------------------------------------------------- atomic writes


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - a platform without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` atomically: a temporary file in the same folder, fsync,
    `os.replace`, fsync of the folder.  An interruption leaves the old file (or none) and
    no temporary file behind."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(path.parent)
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def atomic_write_json(path: str | os.PathLike, data, *, indent: int = 1,
                      sort_keys: bool = True) -> Path:
    """`data` as JSON (non-JSON values through `str`), written atomically."""
    return atomic_write_text(path, json.dumps(data, indent=indent, sort_keys=sort_keys,
                                              default=str) + "\n")


#: Fixed member times: an npz file's bytes depend on its arrays only.
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def npz_bytes(arrays: dict, meta: dict | None = None) -> bytes:
    """A compressed .npz archive (readable by `np.load`) of `arrays`, with `meta` (JSON) as the
    uint8 array "meta"; its bytes depend only on the arrays (fixed member times), so the same
    result always has the same SHA-256."""
    arrays = dict(arrays)
    if meta is not None:
        arrays["meta"] = json_array(meta)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, arr in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def save_npz(path: str | os.PathLike, arrays: dict, meta: dict | None = None) -> Path:
    """`npz_bytes(arrays, meta)` written atomically."""
    return atomic_write_bytes(path, npz_bytes(arrays, meta))


def load_npz(path: str | os.PathLike) -> tuple[dict, dict]:
    """(arrays, meta) of a file written by `save_npz`."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
        meta = json.loads(z["meta"].tobytes().decode()) if "meta" in z.files else {}
    return arrays, meta


def json_array(obj) -> np.ndarray:
    """`obj` as JSON in a uint8 array (how an npz file carries rows and metadata)."""
    return np.frombuffer(json.dumps(obj, default=str).encode(), np.uint8)


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=paths.ROOT, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def sha256(path: Path) -> str:
    """SHA-256 of a file, or of a folder's files (names and contents, in sorted order)."""
    h = hashlib.sha256()
    path = Path(path)
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    for f in files:
        if path.is_dir():
            h.update(str(f.relative_to(path)).encode())
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def size_bytes(path: Path) -> int:
    path = Path(path)
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def read_manifest(folder: Path | None = None) -> dict:
    folder = folder or paths.RESULTS
    f = folder / MANIFEST
    if not f.exists():
        return {}
    try:
        return json.loads(f.read_text())
    except json.JSONDecodeError as e:
        raise ResultError(f"{f} is not valid JSON: {e}") from e


def artifact_name(kind: str, scale: Scale, key: str, suffix: str = "") -> str:
    return f"{kind}-{scale.name}-{key}{suffix}"


def find(kind: str, scale: Scale, key: str, suffix: str = "") -> Path | None:
    """Where artifact `kind` for `scale` and `key` already is (committed, else cached), or
    None: what `artifact` would return without computing anything."""
    name = artifact_name(kind, scale, key, suffix)
    for folder in (paths.RESULTS, paths.cache_dir()):
        if (folder / name).exists():
            return folder / name
    return None


def artifact(kind: str, scale: Scale, key: str, compute: Callable[[Path], None], *,
             suffix: str = "", into: Path | None = None, config: dict | None = None) -> Path:
    """The path of artifact `kind` for `scale` and `key`, computing it if needed.

    `compute(work_path)` must create `work_path` (file or folder); it may resume from what
    an earlier, interrupted call left there.  `into` names the folder to compute into (the
    cache by default; `data/results/` for `cablerepro reproduce`).  A file artifact already
    in the cache is copied into `data/results/` rather than computed again."""
    name = artifact_name(kind, scale, key, suffix)
    committed = paths.RESULTS / name
    if committed.exists():
        entry = read_manifest().get(name)
        if entry is None:
            raise ResultError(f"{committed} is not listed in {paths.RESULTS / MANIFEST}")
        if sha256(committed) != entry["sha256"]:
            raise ResultError(f"{committed} does not match its SHA-256 in the manifest (corrupt?)")
        return committed
    folder = Path(into) if into is not None else paths.cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / name
    if final.exists():
        return final
    cached = paths.cache_dir() / name
    if folder.resolve() == paths.RESULTS.resolve() and cached.is_file():
        # computed before into the cache under the same key: committed as it is, not again
        atomic_write_bytes(final, cached.read_bytes())
        record(final, kind=kind, scale=scale, key=key, config=config)
        return final
    work = folder / (name + ".partial")
    compute(work)
    if not work.exists():
        raise ResultError(f"computing {name} produced nothing at {work}")
    os.replace(work, final)
    if folder.resolve() == paths.RESULTS.resolve():
        record(final, kind=kind, scale=scale, key=key, config=config)
    return final


def record(path: Path, *, kind: str, scale: Scale, key: str, config: dict | None = None) -> None:
    """Add a committed result to the manifest with everything needed to trust it."""
    manifest = read_manifest()
    manifest[path.name] = {
        "kind": kind, "scale": scale.name, "key": key, "seed": scale.seed,
        "config": config if config is not None else scale.to_dict(),
        "versions": package_versions(), "commit": git_commit(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "bytes": size_bytes(path), "sha256": sha256(path),
    }
    atomic_write_json(paths.RESULTS / MANIFEST, manifest)  # makes the folder if need be


def remove_stale(names_kept: set[str]) -> list[str]:
    """Drop committed results (and their manifest entries) that are no longer produced."""
    manifest = read_manifest()
    gone = [n for n in manifest if n not in names_kept]
    for n in gone:
        p = paths.RESULTS / n
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()
        del manifest[n]
    atomic_write_json(paths.RESULTS / MANIFEST, manifest)
    return gone
