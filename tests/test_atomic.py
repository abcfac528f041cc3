"""Every writer of a result survives a crash between writing and renaming: a process killed
there (or an `os.replace` that fails) leaves the previous file intact and readable."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch

from cablerepro import dataset, experiment, store
from cablerepro.models import ForwardModel, save_checkpoint
from cablerepro.real.calibration import Calibration

_NET = None


def _net() -> ForwardModel:
    global _NET
    if _NET is None:
        torch.manual_seed(0)
        _NET = ForwardModel()
    return _NET


def _shard(folder: Path, v: int) -> Path:
    path = folder / dataset.shard_name(0, 0)
    store.atomic_write_bytes(path, store.npz_bytes({"v": np.array(v)}))
    return path


def read_shard(path: Path) -> int:
    return int(dataset.read_shard(path)["v"])


def _manifest(folder: Path, v: int) -> Path:
    dataset.write_manifest(folder, {"v": v})
    return folder / dataset.MANIFEST


def _checkpoint(folder: Path, v: int) -> Path:
    return save_checkpoint(_net(), folder / "model.pt", extra={"v": v})


def _read_checkpoint(path: Path) -> int:
    return json.loads(torch.load(path, weights_only=True)["extra"])["v"]


def _episode(folder: Path, v: int) -> Path:
    experiment._write_episode(folder, 0, {
        "images": {"target": np.full((42, 64), 0.5)}, "joints_t": [float(v), 0.0, 0.0],
        "joints_target": [0.0, 0.0, 0.0], "rows": [{"episode": 0, "v": v}]})
    return experiment._episode_file(folder, 0)


def _read_episode(path: Path) -> int:
    with np.load(path) as z:
        return json.loads(z["rows"].tobytes())[0]["v"]


def _npz(folder: Path, v: int) -> Path:
    path = folder / "fig.npz"
    store.save_npz(path, {"x": np.arange(v)}, {"v": v})
    return path


def _json(folder: Path, v: int) -> Path:
    path = folder / "manifest.json"
    store.atomic_write_json(path, {"v": v})
    return path


def _read_json(path: Path) -> int:
    return json.loads(path.read_text())["v"]


def _calibration(folder: Path, v: int) -> Path:
    return Calibration(notes=f"version {v}").save(folder / "calibration.json")


def _read_calibration(path: Path) -> int:
    return int(Calibration.load(path).notes.split()[-1])


WRITERS: dict[str, tuple[Callable[[Path, int], Path], Callable[[Path], int]]] = {
    "dataset shard": (_shard, read_shard),
    "dataset manifest": (_manifest, _read_json),
    "model checkpoint": (_checkpoint, _read_checkpoint),
    "episode file": (_episode, _read_episode),
    "pipeline npz": (_npz, lambda p: store.load_npz(p)[1]["v"]),
    "store manifest (JSON)": (_json, _read_json),
    "camera calibration": (_calibration, _read_calibration),
}


def _crash_before_rename(write, folder: Path, v: int) -> None:
    def die(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGKILL)

    os.replace = die  # this process only (a forked child): killed just before the rename
    write(folder, v)
    os._exit(0)  # not reached when the writer renames


@pytest.mark.parametrize("name", list(WRITERS))
def test_killed_between_write_and_rename_keeps_the_old_file(name, tmp_path):
    write, read = WRITERS[name]
    path = write(tmp_path, 1)
    before = path.read_bytes()
    # fork is fast; torch's writer is run in a fresh interpreter (it can hang in a fork)
    ctx = mp.get_context("spawn" if name == "model checkpoint" else "fork")
    child = ctx.Process(target=_crash_before_rename, args=(write, tmp_path, 2))
    child.start()
    child.join(120)
    if child.exitcode is None:
        child.kill()
        child.join()
    assert child.exitcode == -signal.SIGKILL, f"{name}: the writer never renamed a temporary file"
    assert path.read_bytes() == before
    assert read(path) == 1
    write(tmp_path, 3)  # what the crash left behind does not stop the next write
    assert read(path) == 3


@pytest.mark.parametrize("name", list(WRITERS))
def test_failed_rename_keeps_the_old_file(name, tmp_path, monkeypatch):
    write, read = WRITERS[name]
    path = write(tmp_path, 1)

    def fail(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        write(tmp_path, 2)
    monkeypatch.undo()
    assert read(path) == 1
    write(tmp_path, 3)
    assert read(path) == 3


def test_npz_bytes_depend_on_the_arrays_only():
    a = store.npz_bytes({"x": np.arange(5)}, {"v": 1})
    assert a == store.npz_bytes({"x": np.arange(5)}, {"v": 1})  # no time stamps inside
    assert a != store.npz_bytes({"x": np.arange(6)}, {"v": 1})
    assert a != store.npz_bytes({"x": np.arange(5)}, {"v": 2})  # the metadata counts too


def test_a_failed_write_leaves_no_temporary_file(tmp_path, monkeypatch):
    store.atomic_write_bytes(tmp_path / "f.bin", b"old")
    monkeypatch.setattr(os, "replace", lambda *a, **k: (_ for _ in ()).throw(OSError("disk full")))
    with pytest.raises(OSError, match="disk full"):
        store.atomic_write_bytes(tmp_path / "f.bin", b"new")
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["f.bin"]
    assert (tmp_path / "f.bin").read_bytes() == b"old"


def test_only_the_store_renames_files_into_place():
    """Every writer of the package goes through `cablerepro.store`: no other module calls
    os.replace / os.rename, np.savez or torch.save on a path, or Path.write_text/write_bytes."""
    import ast

    root = Path(store.__file__).parent
    banned = {("os", "replace"), ("os", "rename"), ("np", "savez"), ("np", "savez_compressed"),
              ("torch", "save")}
    found = []
    for f in sorted(root.rglob("*.py")):
        if f.name == "store.py":
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
                continue
            fn = node.func
            if isinstance(fn.value, ast.Name) and (fn.value.id, fn.attr) in banned:
                to_buffer = fn.attr == "save" and node.args[1:2] and isinstance(
                    node.args[1], ast.Name) and node.args[1].id == "buf"
                if not to_buffer:
                    found.append(f"{f.relative_to(root)}:{node.lineno} {fn.value.id}.{fn.attr}")
            elif fn.attr in ("write_text", "write_bytes"):
                found.append(f"{f.relative_to(root)}:{node.lineno} .{fn.attr}")
    assert not found, f"writes outside cablerepro.store: {found}"
