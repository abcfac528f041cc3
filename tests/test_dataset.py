"""Data collection (paper section IV-B; book/specification.md, section Data collection and
split): resumable after Ctrl-C and kill -9 with a bit-identical result, clear errors for
corrupt or mismatched data, pairs and the train/validation split."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cablerepro import dataset as ds
from cablerepro import kinematics, store
from cablerepro.config import QUICK
from cablerepro.imaging import CAMERA_H, CAMERA_W, GRID_SHAPE, mm_to_px
from cablerepro.rig import Observation, Rig, SnapshotRig

ROOT = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
FAKE = "test_dataset:FakeRig"  # importable in the workers: they inherit sys.path
FAKE_REAL = "test_dataset:FakeRealRig"


# --- a cheap, deterministic rig whose next state depends on its whole history ---------------


class _FakeDynamics:
    """Five cable points that trail the end-effector, with seeded noise per move."""

    def __init__(self):
        # a pause per move, so a test can interrupt a run mid-way (not part of the data)
        self.delay_s = float(os.environ.get("FAKE_RIG_DELAY_S", "0"))
        self.reset(0)

    def reset(self, seed: int | None = None) -> Observation:
        self.seed, self.step = int(seed or 0), 0
        rng = np.random.default_rng([self.seed, 99])
        self.joints = kinematics.random_target(rng)
        self.cable = kinematics.end_effector(self.joints) + rng.normal(0, 20, (5, 2))
        return self.observe()

    def observe(self) -> Observation:
        image = np.zeros(GRID_SHAPE, np.float32)
        u, v = (mm_to_px(self.cable) / 10).astype(int).T
        ok = (u >= 0) & (u < GRID_SHAPE[1]) & (v >= 0) & (v < GRID_SHAPE[0])
        image[v[ok], u[ok]] = 1.0
        rgb = np.full((CAMERA_H, CAMERA_W, 3), 200, np.uint8)
        rgb[0, 0] = self.step % 256
        return Observation(rgb=rgb, image=image, joints=self.joints.copy())

    def _move(self, target: np.ndarray) -> Observation:  # validated by Rig.move
        if self.delay_s:
            time.sleep(self.delay_s)
        rng = np.random.default_rng([self.seed, self.step])
        self.step += 1
        self.joints = target + rng.normal(0, 0.3, 3)
        ee = kinematics.end_effector(self.joints)
        self.cable = 0.6 * self.cable + 0.4 * ee + rng.normal(0, 8, self.cable.shape)
        self.cable = np.clip(self.cable, 0, kinematics.WORKSPACE_MM)
        return self.observe()

    def close(self) -> None:
        pass


class FakeRig(_FakeDynamics, SnapshotRig):
    def snapshot(self) -> dict[str, np.ndarray]:
        return {"cable": self.cable.copy(), "joints": self.joints.copy(),
                "stream": np.array([self.seed, self.step], np.int64)}

    def restore(self, snap) -> None:
        self.cable = np.array(snap["cable"], np.float64)
        self.joints = np.array(snap["joints"], np.float64)
        self.seed, self.step = (int(x) for x in snap["stream"])


class FakeRealRig(_FakeDynamics, Rig):
    """No snapshot; `fail_after` moves (counted over all instances) raises Ctrl-C."""

    moves = 0
    fail_after: int | None = None

    def _move(self, target: np.ndarray) -> Observation:
        FakeRealRig.moves += 1
        if FakeRealRig.fail_after is not None and FakeRealRig.moves > FakeRealRig.fail_after:
            raise KeyboardInterrupt
        return super()._move(target)


SMALL = QUICK.replace(n_chains=2, frames_per_chain=45, n_val_pairs=20)


def _arrays(path: Path) -> dict[str, np.ndarray]:
    d = ds.load_dataset(path)
    return {"images": d.images, "joints": d.joints, "targets": d.targets, "chain": d.chain,
            "link": d.link, "frame": d.frame}


def _hashes(path: Path) -> dict[str, str]:
    m = json.loads((path / ds.MANIFEST).read_text())
    return {s["file"]: s["sha256"] for e in m["chains"] for s in e["shards"]}


def _assert_identical(a: Path, b: Path) -> None:
    xa, xb = _arrays(a), _arrays(b)
    for k in xa:
        np.testing.assert_array_equal(xa[k], xb[k], err_msg=k)
    ha = _hashes(a)
    assert ha == _hashes(b)
    for name in ha:  # the shard files themselves, snapshots included
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


@pytest.fixture(scope="module")
def fake_ref(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "fake"
    return ds.collect(SMALL, 5, out, rig=FAKE, workers=1, progress=False, shard_frames=10)


def _spawn_collect(out: Path, scale, seed: int, rig: str, options: dict, shard: int,
                   workers: int) -> subprocess.Popen:
    code = (
        "import signal, sys\n"
        # a job started in the background inherits SIGINT ignored; Ctrl-C in a terminal is not
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        f"sys.path.insert(0, {str(TESTS)!r})\n"
        "from cablerepro.config import Scale\n"
        "from cablerepro.dataset import collect\n"
        f"scale = Scale(**{scale.to_dict()!r})\n"
        "try:\n"
        f"    collect(scale, {seed}, {str(out)!r}, rig={rig!r}, workers={workers},\n"
        f"            progress=False, rig_options={options!r}, shard_frames={shard})\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', file=sys.stderr)\n"
        "    sys.exit(130)\n"
    )
    env = dict(os.environ, FAKE_RIG_DELAY_S="0.05")
    return subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stderr=subprocess.PIPE,
                            text=True, env=env)


def _interrupt_after(proc: subprocess.Popen, out: Path, n_shards: int, sig: int) -> None:
    """Send `sig` once `n_shards` shards are in the manifest (the run is mid-way)."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            m = json.loads((out / ds.MANIFEST).read_text())
            if sum(len(e["shards"]) for e in m["chains"]) >= n_shards:
                break
        except (FileNotFoundError, json.JSONDecodeError):
            pass
        assert proc.poll() is None, f"the run ended before the interruption: {proc.stderr.read()}"
        time.sleep(0.01)
    proc.send_signal(sig)
    proc.wait(timeout=30)


def _incomplete(out: Path) -> int:
    m = json.loads((out / ds.MANIFEST).read_text())
    assert not m["complete"], "the interruption came too late to test anything"
    with pytest.raises(ds.DatasetError, match="incomplete"):
        ds.load_dataset(out)
    return sum(s["n_frames"] for e in m["chains"] for s in e["shards"])


# --- resume ----------------------------------------------------------------------------------


def test_kill_9_then_resume_with_the_simulator_is_bit_identical(tmp_path):
    scale = QUICK.replace(n_chains=2, frames_per_chain=60, n_val_pairs=10, sim_noise="default")
    ref = ds.collect(scale, 3, tmp_path / "ref", workers=1, progress=False, shard_frames=10)
    out = tmp_path / "killed"
    proc = _spawn_collect(out, scale, 3, "sim", {}, 10, workers=2)
    _interrupt_after(proc, out, 2, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    kept = _incomplete(out)
    assert 0 < kept < scale.n_frames
    ds.collect(scale, 3, out, workers=2, progress=False)  # the same command again
    _assert_identical(ref, out)
    d = ds.load_dataset(out, scale)
    assert d.meta["sim_config"]["friction_jitter"] > 0 and d.meta["versions"]["pymunk"]
    assert len(d.rgb) == 2 * ds.RGB_FRAMES and d.rgb[0].shape == (CAMERA_H, CAMERA_W, 3)


def test_ctrl_c_then_resume_is_bit_identical(tmp_path, fake_ref):
    out = tmp_path / "interrupted"
    proc = _spawn_collect(out, SMALL, 5, FAKE, {}, 10, workers=2)
    _interrupt_after(proc, out, 2, signal.SIGINT)
    assert proc.returncode == 130, proc.stderr.read()
    _incomplete(out)
    assert not list(out.glob("*.tmp-*"))
    ds.collect(SMALL, 5, out, rig=FAKE, workers=2, progress=False)
    _assert_identical(fake_ref, out)


def test_resume_adopts_a_shard_written_just_before_the_interruption(tmp_path, fake_ref):
    out = tmp_path / "copy"
    shutil.copytree(fake_ref, out)
    m = json.loads((out / ds.MANIFEST).read_text())
    m["complete"] = False
    for e in m["chains"]:  # as if killed between a shard's write and the manifest's, and later
        e["shards"] = e["shards"][:2]
    for f in sorted(out.glob("chain001-shard000[3-9].npz")):
        f.unlink()
    (out / ds.MANIFEST).write_text(json.dumps(m))
    ds.collect(SMALL, 5, out, rig=FAKE, workers=1, progress=False)
    _assert_identical(fake_ref, out)


def test_resuming_without_the_snapshot_would_differ(tmp_path, fake_ref, monkeypatch):
    """The resume test above can fail: a chain that does not restore its snapshot diverges."""
    out = tmp_path / "copy"
    shutil.copytree(fake_ref, out)
    m = json.loads((out / ds.MANIFEST).read_text())
    m["complete"] = False
    m["chains"][0]["shards"] = m["chains"][0]["shards"][:2]
    (out / ds.MANIFEST).write_text(json.dumps(m))
    for f in out.glob("chain000-shard000[2-9].npz"):
        f.unlink()
    monkeypatch.setattr(FakeRig, "restore", lambda self, snap: None)
    ds.collect(SMALL, 5, out, rig=FAKE, workers=1, progress=False)
    assert not np.array_equal(ds.load_dataset(out).images, ds.load_dataset(fake_ref).images)


def test_real_rig_resumes_from_its_physical_state_without_a_pair_over_the_gap(tmp_path):
    out = tmp_path / "real"
    FakeRealRig.moves, FakeRealRig.fail_after = 0, 27
    try:
        with pytest.raises(KeyboardInterrupt):
            ds.collect(SMALL, 1, out, rig=FAKE_REAL, workers=1, progress=False, shard_frames=10)
        kept = _incomplete(out)
        assert kept == 20  # frames 0..19 of chain 0; frames 20..27 were lost
        FakeRealRig.fail_after = None
        ds.collect(SMALL, 1, out, rig=FAKE_REAL, workers=1, progress=False)
    finally:
        FakeRealRig.fail_after = None
    d = ds.load_dataset(out, SMALL)
    gaps = np.flatnonzero(~d.link)
    assert gaps.tolist() == [0, 20, SMALL.frames_per_chain]  # two chain starts, one resume
    assert np.isnan(d.targets[gaps]).all() and not np.isnan(np.delete(d.targets, gaps, 0)).any()
    p = d.pairs()
    assert len(p) == SMALL.n_pairs - 1 and not np.isin(20, p[:, 1])


def test_finished_dataset_is_left_alone_and_says_so(fake_ref, capsys):
    before = {f.name: f.stat().st_mtime_ns for f in fake_ref.iterdir()}
    ds.collect(SMALL, 5, fake_ref, rig=FAKE, workers=1, progress=True)
    assert "nothing to do" in capsys.readouterr().err
    assert {f.name: f.stat().st_mtime_ns for f in fake_ref.iterdir()} == before


# --- errors ----------------------------------------------------------------------------------


@pytest.mark.parametrize("damage", ["flip", "truncate", "delete"])
def test_corrupt_shard_is_named(tmp_path, fake_ref, damage):
    out = tmp_path / "copy"
    shutil.copytree(fake_ref, out)
    f = out / ds.shard_name(1, 2)
    data = bytearray(f.read_bytes())
    if damage == "flip":
        data[len(data) // 2] ^= 0xFF
        f.write_bytes(bytes(data))
    elif damage == "truncate":
        f.write_bytes(bytes(data[: len(data) // 3]))
    else:
        f.unlink()
    with pytest.raises(ds.DatasetError, match=f.name):
        ds.load_dataset(out)
    with pytest.raises(ds.DatasetError, match=f.name):  # nor does collect skip over it
        ds.collect(SMALL, 5, out, rig=FAKE, workers=1, progress=False)


def test_resume_checks_the_shard_it_continues_from(tmp_path, fake_ref):
    """A chain continues from its last complete shard only if that shard is the one the
    manifest hashed: a valid archive with other contents is refused, not built upon."""
    out = tmp_path / "copy"
    shutil.copytree(fake_ref, out)
    m = json.loads((out / ds.MANIFEST).read_text())
    m["complete"] = False
    for e in m["chains"]:
        e["shards"] = e["shards"][:2]
    (out / ds.MANIFEST).write_text(json.dumps(m))
    for f in out.glob("chain*-shard*.npz"):
        if int(f.stem[-4:]) >= 2:
            f.unlink()
    last = out / ds.shard_name(0, 1)
    with np.load(last) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["joints"] = arrays["joints"] + 1.0  # another state, still a readable shard
    np.savez(last, **arrays)
    with pytest.raises(ds.DatasetError, match=f"shard .*{last.name} is corrupt"):
        ds.collect(SMALL, 5, out, rig=FAKE, workers=1, progress=False)


def test_the_smallest_collection_and_its_bounds(tmp_path):
    """One chain of one frame, one frame per shard and no camera frame are a collection;
    one fewer of any is refused by name; the folder may be several levels new."""
    one = SMALL.replace(n_chains=1, frames_per_chain=1)
    out = ds.collect(one, 5, tmp_path / "a" / "b" / "c", rig=FAKE, workers=1, progress=False,
                     shard_frames=1, rgb_frames=0)
    manifest = json.loads((out / ds.MANIFEST).read_text())
    assert manifest["complete"] and manifest["created"] <= manifest["completed"]
    assert ds.load_dataset(out).images.shape == (1, *GRID_SHAPE)
    for bad in ({"n_chains": 0}, {"frames_per_chain": 0}):
        with pytest.raises(ValueError, match="^a collection needs n_chains >= 1 and "
                                             "frames_per_chain >= 1$"):
            ds.collect(one.replace(**bad), 5, tmp_path / "x", rig=FAKE, progress=False)
    for bad in ({"shard_frames": 0}, {"rgb_frames": -1}):
        with pytest.raises(ValueError, match="^shard_frames must be >= 1 and rgb_frames >= 0$"):
            ds.collect(one, 5, tmp_path / "x", rig=FAKE, progress=False, **bad)


def test_a_folder_another_collection_holds_is_refused(tmp_path):
    from cablerepro.dataset.files import _DirLock

    out = tmp_path / "busy"
    out.mkdir()
    with _DirLock(out), pytest.raises(ds.DatasetError, match="another collection is writing to"):
        ds.collect(SMALL.replace(n_chains=1, frames_per_chain=2), 5, out, rig=FAKE, workers=1,
                   progress=False)


def test_identity_hashes_do_not_depend_on_key_order(tmp_path):
    from cablerepro.dataset.files import _hash

    assert _hash({"a": 1, "b": {"x": 2, "y": 3}}) == _hash({"b": {"y": 3, "x": 2}, "a": 1})
    (tmp_path / ds.MANIFEST).write_text("[1, 2]")
    with pytest.raises(ds.DatasetError, match="is not a cablerepro-dataset manifest$"):
        ds.load_dataset(tmp_path)


def test_a_manifest_that_names_another_shard_is_refused(tmp_path, fake_ref):
    out = tmp_path / "copy"
    shutil.copytree(fake_ref, out)
    m = json.loads((out / ds.MANIFEST).read_text())
    m["chains"][0]["shards"][1]["file"] = ds.shard_name(0, 2)
    (out / ds.MANIFEST).write_text(json.dumps(m))
    with pytest.raises(ds.DatasetError, match=f"lists {ds.shard_name(0, 2)} where "
                                              f"{ds.shard_name(0, 1)} belongs$"):
        ds.load_dataset(out)


def test_mismatched_configuration_is_refused(tmp_path, fake_ref):
    out = tmp_path / "copy"
    shutil.copytree(fake_ref, out)
    with pytest.raises(ds.DatasetMismatchError, match="seed"):
        ds.collect(SMALL, 6, out, rig=FAKE, workers=1, progress=False)
    with pytest.raises(ds.DatasetMismatchError, match="frames_per_chain"):
        ds.collect(SMALL.replace(frames_per_chain=46), 5, out, rig=FAKE, workers=1,
                   progress=False)
    with pytest.raises(ds.DatasetMismatchError, match="frames_per_chain"):
        ds.load_dataset(out, SMALL.replace(frames_per_chain=46))
    ds.load_dataset(out, SMALL.replace(epochs=1))  # training fields do not matter
    m = json.loads((out / ds.MANIFEST).read_text())
    m["seed"] = 4  # a manifest that no longer describes its shards
    (out / ds.MANIFEST).write_text(json.dumps(m))
    with pytest.raises(ds.DatasetError, match="another collection"):
        ds.load_dataset(out)
    (out / ds.MANIFEST).write_text("{not json")
    with pytest.raises(ds.DatasetError, match="manifest.json"):
        ds.load_dataset(out)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ds.DatasetError, match="not empty"):
        ds.collect(SMALL, 5, foreign, rig=FAKE, workers=1, progress=False)


# --- contents --------------------------------------------------------------------------------


def test_targets_depend_only_on_seed_chain_and_frame(fake_ref):
    d = ds.load_dataset(fake_ref)
    for i in (1, 17, len(d) - 1):
        c, k = int(d.chain[i]), int(d.frame[i])
        expected = kinematics.random_target(ds.target_rng(5, c, k - 1))
        np.testing.assert_array_equal(d.targets[i], expected)
    assert d.meta["chains"][1]["reset_seed"] == ds.reset_seed(5, 1) != ds.reset_seed(5, 0)
    assert d.images.dtype == np.uint8 and set(np.unique(d.images)) <= {0, 1}
    assert d.images.shape == (SMALL.n_frames, *GRID_SHAPE) and d.images.any()


def test_pairs_and_split(fake_ref):
    d = ds.load_dataset(fake_ref, SMALL)
    p = d.pairs()
    assert len(p) == SMALL.n_pairs
    assert (d.chain[p[:, 0]] == d.chain[p[:, 1]]).all() and (p[:, 1] == p[:, 0] + 1).all()
    train, val = d.split(SMALL.n_val_pairs)
    assert len(val) == SMALL.n_val_pairs
    np.testing.assert_array_equal(val.index, p[-SMALL.n_val_pairs:])
    # the boundary lies inside chain 1: one train pair would share a frame with validation
    assert len(train) == SMALL.n_pairs - SMALL.n_val_pairs - 1
    assert not set(train.index.ravel()) & set(val.index.ravel())
    for part in (train, val):
        assert part.image_t.dtype == part.joints_t.dtype == np.float32
        assert part.image_t.shape == (len(part), *GRID_SHAPE) == part.image_next.shape
        assert part.joints_t.shape == part.joints_next.shape == (len(part), 3)
        # measured joints may pass the commanded +-90 deg by the servo error, a little
        assert -0.02 <= part.joints_t.min() and part.joints_next.max() <= 1.02
        assert 0 <= np.nanmin(part.target_next) and np.nanmax(part.target_next) <= 1
    i = 7
    t, u = train.index[i]
    np.testing.assert_allclose(train.joints_t[i], (d.joints[t] + 90) / 180, rtol=1e-6)
    np.testing.assert_allclose(train.joints_next[i], (d.joints[u] + 90) / 180, rtol=1e-6)
    np.testing.assert_allclose(train.target_next[i], (d.targets[u] + 90) / 180, rtol=1e-6)
    np.testing.assert_array_equal(train.image_next[i], d.images[u])
    assert len(d.split(5, drop_boundary=False)[0]) == SMALL.n_pairs - 5
    with pytest.raises(ValueError):
        d.split(SMALL.n_pairs)



def test_package_versions_only_matter_while_unfinished(tmp_path, fake_ref, monkeypatch):
    out = tmp_path / "copy"
    shutil.copytree(fake_ref, out)
    versions = dict(store.package_versions(), numpy="0.0")
    from cablerepro.dataset import collection

    monkeypatch.setattr(collection, "package_versions", lambda: versions)  # what it records
    ds.collect(SMALL, 5, out, rig=FAKE, workers=1, progress=False)  # complete: nothing to do
    m = json.loads((out / ds.MANIFEST).read_text())
    m["complete"] = False
    (out / ds.MANIFEST).write_text(json.dumps(m))
    with pytest.raises(ds.DatasetMismatchError, match="numpy"):
        ds.collect(SMALL, 5, out, rig=FAKE, workers=1, progress=False)
