"""`cablerepro.store`: the keyed artifacts, the results manifest and the files every result is
written through."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cablerepro import paths, store
from cablerepro.config import QUICK


@pytest.fixture
def folders(tmp_path, monkeypatch):
    """A cache and a results folder of their own, neither existing yet (several levels new)."""
    cache, results = tmp_path / "c" / "a" / "che", tmp_path / "r" / "es"
    monkeypatch.setenv("CABLEREPRO_CACHE", str(cache))
    monkeypatch.setattr(paths, "RESULTS", results)
    return cache, results


def _writer(calls):
    def compute(work):
        calls.append(work)
        work.write_text(f"value {len(calls)}")
    return compute


def test_an_artifact_is_named_and_found_by_kind_scale_key_and_suffix(folders):
    cache, _ = folders
    assert store.artifact_name("fig4", QUICK, "abc", ".npz") == f"fig4-{QUICK.name}-abc.npz"
    assert store.artifact_name("fig4", QUICK, "abc") == f"fig4-{QUICK.name}-abc"
    calls = []
    a = store.artifact("thing", QUICK, "k1", _writer(calls), suffix=".txt")
    b = store.artifact("thing", QUICK, "k2", _writer(calls), suffix=".txt")
    assert a != b and a.read_text() == "value 1" and b.read_text() == "value 2"
    assert a.parent == cache and calls == [cache / (a.name + ".partial"), cache / (b.name + ".partial")]
    assert store.find("thing", QUICK, "k1", ".txt") == a
    assert store.find("thing", QUICK, "k2", ".txt") == b
    for other in (("other", "k1", ".txt"), ("thing", "k3", ".txt"), ("thing", "k1", "")):
        assert store.find(other[0], QUICK, other[1], other[2]) is None


def test_a_recorded_result_carries_what_it_needs_to_be_trusted(folders, monkeypatch):
    _, results = folders
    monkeypatch.setattr(store, "git_commit", lambda: "c0ffee")
    p = store.artifact("thing", QUICK, "k9", _writer([]), suffix=".txt", into=results,
                       config={"n": 1})
    entry = store.read_manifest()[p.name]
    assert entry["kind"] == "thing" and entry["scale"] == QUICK.name and entry["key"] == "k9"
    assert entry["seed"] == QUICK.seed and entry["config"] == {"n": 1}
    assert entry["versions"] == store.package_versions() and entry["commit"] == "c0ffee"
    assert entry["bytes"] == p.stat().st_size and entry["sha256"] == store.sha256(p)
    created = dt.datetime.fromisoformat(entry["created"])
    assert created.utcoffset() == dt.timedelta(0)
    assert abs((dt.datetime.now(dt.UTC) - created).total_seconds()) < 120


def test_a_cached_file_is_committed_as_it_is_not_computed_again(folders, monkeypatch):
    cache, results = folders
    calls = []
    cached = store.artifact("thing", QUICK, "k5", _writer(calls), suffix=".txt")
    assert cached.parent == cache and len(calls) == 1
    monkeypatch.setattr(store, "git_commit", lambda: "c0ffee")
    committed = store.artifact("thing", QUICK, "k5", _writer(calls), suffix=".txt", into=results)
    assert len(calls) == 1 and committed.parent == results
    assert committed.read_text() == cached.read_text() == "value 1"
    assert store.read_manifest()[committed.name]["sha256"] == store.sha256(committed)
    # another key is computed into the results folder, like the first
    other = store.artifact("thing", QUICK, "k6", _writer(calls), suffix=".txt", into=results)
    assert len(calls) == 2 and other.read_text() == "value 2"
    assert calls[-1] == results / (other.name + ".partial")


def test_remove_stale_drops_the_files_and_entries_not_kept(folders):
    _, results = folders
    keep = store.artifact("a", QUICK, "k", _writer([]), into=results)
    assert keep.name == f"a-{QUICK.name}-k"  # no suffix unless given

    def folder(work):
        work.mkdir()
        (work / "x.txt").write_text("x")

    drop_dir = store.artifact("b", QUICK, "k", folder, into=results)
    drop_file = store.artifact("c", QUICK, "k", _writer([]), suffix=".txt", into=results)
    gone = store.remove_stale({keep.name})
    assert sorted(gone) == sorted([drop_dir.name, drop_file.name])
    assert keep.exists() and not drop_dir.exists() and not drop_file.exists()
    assert set(store.read_manifest()) == {keep.name}


def test_a_folders_hash_and_size_cover_every_file_by_name_and_content(tmp_path):
    d = tmp_path / "d"
    (d / "sub").mkdir(parents=True)
    (d / "a.bin").write_bytes(os.urandom(3 << 20))  # several read blocks
    (d / "sub" / "b.txt").write_text("b")
    h = store.sha256(d)
    assert store.size_bytes(d) == (3 << 20) + 1
    assert store.sha256(d / "a.bin") == hashlib.sha256((d / "a.bin").read_bytes()).hexdigest()
    (d / "sub" / "b.txt").write_text("c")
    assert store.sha256(d) != h
    (d / "sub" / "b.txt").write_text("b")
    assert store.sha256(d) == h
    (d / "sub" / "b.txt").rename(d / "sub" / "e.txt")
    assert store.sha256(d) != h


def test_a_write_goes_through_a_temporary_file_beside_its_target(tmp_path, monkeypatch):
    seen = []
    real = os.replace
    monkeypatch.setattr(store.os, "replace", lambda a, b: seen.append((Path(a), Path(b))) or real(a, b))
    target = tmp_path / "new" / "file.json"
    store.atomic_write_json(target, {"b": 1, "a": Path("x")})
    (tmp, final), = seen
    assert final == target and tmp.parent == target.parent
    assert tmp.name.startswith(".file.json.") and tmp.name.endswith(".tmp")
    assert target.read_text() == '{\n "a": "x",\n "b": 1\n}\n'


def test_npz_files_keep_arrays_and_metadata_apart(tmp_path):
    arrays = {"x": np.arange(3), "rows": store.json_array([{"p": Path("a/b")}])}
    assert json.loads(arrays["rows"].tobytes().decode()) == [{"p": "a/b"}]
    store.save_npz(tmp_path / "a.npz", arrays, meta={"seed": 3})
    back, meta = store.load_npz(tmp_path / "a.npz")
    assert sorted(back) == ["rows", "x"] and meta == {"seed": 3}
    store.save_npz(tmp_path / "b.npz", arrays)
    back, meta = store.load_npz(tmp_path / "b.npz")
    assert sorted(back) == ["rows", "x"] and meta == {}


def test_package_versions_name_this_package_and_what_is_missing(monkeypatch):
    v = store.package_versions()
    assert v["cablerepro"] and v["cablerepro"] != "missing" and v["numpy"] == np.__version__
    monkeypatch.setattr(store, "_PACKAGES", ("no-such-package-cablerepro",))
    assert store.package_versions()["no-such-package-cablerepro"] == "missing"


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_the_commit_is_the_checkouts_head(tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "ROOT", tmp_path)
    assert store.git_commit() == "unknown"  # not a checkout
    git = ["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t"]
    subprocess.run([*git, "init", "-q"], check=True)
    (tmp_path / "f").write_text("f")
    subprocess.run([*git, "add", "f"], check=True)
    subprocess.run([*git, "commit", "-q", "-m", "f"], check=True)
    head = subprocess.run([*git, "rev-parse", "HEAD"], check=True, capture_output=True,
                          text=True).stdout.strip()
    assert store.git_commit() == head and len(head) == 40
