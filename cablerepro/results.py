"""Expensive results, cached and keyed by the configuration that made them.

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
import json
import os
import platform
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

from . import paths
from .config import Scale

MANIFEST = "manifest.json"
_PACKAGES = ("numpy", "torch", "optuna", "pymunk", "POT", "opencv-python-headless", "scipy")


class ResultError(RuntimeError):
    """A committed or cached result that is missing, corrupt or does not match."""


def package_versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "missing"
    return out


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


def _write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True, default=str) + "\n")
    os.replace(tmp, path)


def artifact_name(kind: str, scale: Scale, key: str, suffix: str = "") -> str:
    return f"{kind}-{scale.name}-{key}{suffix}"


def artifact(kind: str, scale: Scale, key: str, compute: Callable[[Path], None], *,
             suffix: str = "", into: Path | None = None, config: dict | None = None) -> Path:
    """The path of artifact `kind` for `scale` and `key`, computing it if needed.

    `compute(work_path)` must create `work_path` (file or folder); it may resume from what
    an earlier, interrupted call left there.  `into` names the folder to compute into (the
    cache by default; `data/results/` for `cablerepro reproduce`)."""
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
    paths.RESULTS.mkdir(parents=True, exist_ok=True)
    _write_json_atomic(paths.RESULTS / MANIFEST, manifest)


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
    _write_json_atomic(paths.RESULTS / MANIFEST, manifest)
    return gone
