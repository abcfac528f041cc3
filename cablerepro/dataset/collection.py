"""The collection protocol of section IV-B: seeds, the configuration a dataset records, the
chains and their worker processes (`cablerepro.dataset`)."""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import queue
import signal
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Scale
from ..imaging import GRID_SHAPE
from ..kinematics import N_JOINTS, random_target
from ..rig import Observation, Rig, SnapshotRig
from ..rigfactory import make_rig
from ..simd import move_to_a_worker, pinned_children
from ..store import atomic_write_bytes, npz_bytes, package_versions
from .files import (
    _TAG_RESET,
    _TAG_TARGET,
    FORMAT,
    FORMAT_VERSION,
    IDENTITY_FIELDS,
    MANIFEST,
    RGB_FRAMES,
    SHARD_FRAMES,
    SNAP_PREFIX,
    DatasetError,
    DatasetMismatchError,
    _chain_frames,
    _check_shard,
    _DirLock,
    _identity_hash,
    _jsonable,
    _now,
    _read_manifest,
    collection_config,
    read_shard,
    shard_name,
    write_manifest,
)

# --- seeds ----------------------------------------------------------------------------------


def reset_seed(seed: int, chain: int) -> int:
    """The seed of chain `chain`'s `rig.reset`, derived from (seed, chain) only."""
    return int(np.random.SeedSequence([_TAG_RESET, seed, chain]).generate_state(1, np.uint32)[0])


def target_rng(seed: int, chain: int, frame: int) -> np.random.Generator:
    """The random stream of the target commanded after frame `frame` of `chain` (section IV-B),
    derived from (seed, chain, frame) only, so an interruption never changes a draw."""
    return np.random.default_rng([_TAG_TARGET, seed, chain, frame])


# --- configuration --------------------------------------------------------------------------





def _sim_config_record(rig: str, noise: str) -> dict | None:
    if rig != "sim":
        return None
    from ..simconfig import sim_config

    return _jsonable(sim_config(noise))


def _identity(scale: Scale, seed: int, rig: str, rig_options: dict, shard_frames: int,
              rgb_frames: int) -> dict:
    return {"format": FORMAT, "format_version": FORMAT_VERSION,
            "collection": _jsonable(collection_config(scale)), "seed": int(seed), "rig": rig,
            "rig_options": _jsonable(rig_options),
            "sim_config": _sim_config_record(rig, scale.sim_noise),
            "shard_frames": int(shard_frames), "rgb_frames": int(rgb_frames),
            "image_shape": list(GRID_SHAPE), "versions": package_versions()}


def _rig_spec(rig: str, options: dict, sim_noise: str) -> tuple[str, dict]:
    """The `rigfactory.make_rig` spec and options of a collection's rig, which the manifest
    records as 'sim' (at the scale's noise level), 'real' (the calibration file in
    `options`) or 'module:factory'."""
    opts = dict(options)
    if rig == "sim":
        return f"sim:{sim_noise}", opts
    if rig == "real":
        calibration = opts.pop("calibration", None)
        if calibration is None:
            raise DatasetError("the real rig needs a calibration file (--calibration FILE)")
        return f"real:{calibration}", opts
    if ":" in rig:
        return f"import:{rig}", opts
    raise DatasetError(f"unknown rig {rig!r}; choose 'sim', 'real' or 'module:factory'")


def _open_rig(rig: str, options: dict, sim_noise: str) -> Rig:
    spec, opts = _rig_spec(rig, options, sim_noise)
    return make_rig(spec, **opts)



# --- collection -----------------------------------------------------------------------------


@dataclass(frozen=True)
class _ChainTask:
    out: str
    chain: int
    seed: int
    reset_seed: int
    frames: int
    shard_frames: int
    rgb_frames: int
    rig: str
    rig_options: dict
    sim_noise: str
    identity: str
    done_shards: int  # complete shards on disk: the chain continues after them
    last_sha256: str | None  # hash of the last complete shard


class _ShardBuffer:
    def __init__(self) -> None:
        self.images: list[np.ndarray] = []
        self.joints: list[np.ndarray] = []
        self.targets: list[np.ndarray] = []
        self.link: list[bool] = []
        self.frames: list[int] = []
        self.rgb: list[np.ndarray] = []
        self.rgb_frame: list[int] = []
        self.states: list[np.ndarray | None] = []

    def add(self, frame: int, obs: Observation, target: np.ndarray | None, rgb: bool) -> None:
        image = np.asarray(obs.image)
        if image.shape != GRID_SHAPE:
            raise DatasetError(f"the rig's image has shape {image.shape}, expected {GRID_SHAPE}")
        u8 = image.astype(np.uint8)
        if not np.array_equal(u8, image):
            raise DatasetError("the rig's image holds values other than 0 and 1")
        joints = np.asarray(obs.joints, np.float64)
        if joints.shape != (N_JOINTS,):
            raise DatasetError(f"the rig's joints have shape {joints.shape}, expected (3,)")
        self.images.append(u8)
        self.joints.append(joints)
        self.targets.append(np.full(N_JOINTS, np.nan) if target is None
                            else np.asarray(target, np.float64))
        self.link.append(target is not None)
        self.frames.append(frame)
        self.states.append(None if obs.state is None else np.asarray(obs.state, np.float32))
        if rgb:
            self.rgb.append(np.asarray(obs.rgb, np.uint8))
            self.rgb_frame.append(frame)

    def arrays(self, task: _ChainTask) -> dict[str, np.ndarray]:
        from ..imaging import CAMERA_H, CAMERA_W

        rgb = (np.stack(self.rgb) if self.rgb else np.zeros((0, CAMERA_H, CAMERA_W, 3), np.uint8))
        out = {"images": np.stack(self.images), "joints": np.stack(self.joints),
               "targets": np.stack(self.targets), "link": np.array(self.link, np.bool_),
               "frame": np.array(self.frames, np.int64), "chain": np.array(task.chain, np.int64),
               "identity": np.array(task.identity), "rgb": rgb,
               "rgb_frame": np.array(self.rgb_frame, np.int64)}
        known = [s is not None for s in self.states]
        if any(known) and not all(known):
            raise DatasetError("the rig gave the cable's state for some frames of a shard only")
        if all(known) and self.states:
            out["states"] = np.stack(self.states)  # (n, n_points, 2) float32, mm
        return out


def _snapshot_arrays(rig: SnapshotRig) -> dict[str, np.ndarray]:
    snap = rig.snapshot()
    out = {}
    for k, v in snap.items():
        a = np.array(v)
        if a.dtype == object:
            raise DatasetError(f"the rig's snapshot entry {k!r} is not a plain numpy array")
        out[k] = a
    return out


Report = Callable[..., None]


def _run_chain(task: _ChainTask, report: Report, rig: Rig | None = None) -> None:
    """Collect the rest of one chain, writing a shard every `shard_frames` frames."""
    own = rig is None
    if rig is None:
        rig = _open_rig(task.rig, task.rig_options, task.sim_noise)
    try:
        out, S = Path(task.out), task.shard_frames
        k = task.done_shards * S  # the next frame to record
        buf = _ShardBuffer()
        if k == 0:
            buf.add(0, rig.reset(task.reset_seed), None, task.rgb_frames > 0)
            report("frame")
            k = 1
        else:
            last = out / shard_name(task.chain, task.done_shards - 1)
            z = read_shard(last, task.last_sha256)
            snap = {n[len(SNAP_PREFIX):]: v for n, v in z.items() if n.startswith(SNAP_PREFIX)}
            if rig.supports_snapshot:
                if not snap:
                    raise DatasetError(f"shard {last} holds no rig snapshot to resume from")
                rig.reset(task.reset_seed)
                rig.restore(snap)
            else:  # the real rig: continue from where it physically is, no pair over the gap
                buf.add(k, rig.observe(), None, k < task.rgb_frames)
                report("frame")
                k += 1
        while True:
            if buf.frames and (k % S == 0 or k == task.frames):
                arrays = buf.arrays(task)
                snap_arrays: dict[str, np.ndarray] = {}
                if rig.supports_snapshot:
                    snap_arrays = _snapshot_arrays(rig)
                    arrays.update({SNAP_PREFIX + n: v for n, v in snap_arrays.items()})
                data = npz_bytes(arrays)
                index = buf.frames[0] // S
                atomic_write_bytes(out / shard_name(task.chain, index), data)
                report("shard", {"file": shard_name(task.chain, index),
                                 "first_frame": buf.frames[0], "n_frames": len(buf.frames),
                                 "sha256": hashlib.sha256(data).hexdigest()})
                if rig.supports_snapshot:  # the path a resumed chain takes, always
                    rig.restore({n: v.copy() for n, v in snap_arrays.items()})
                buf = _ShardBuffer()
            if k >= task.frames:
                break
            target = random_target(target_rng(task.seed, task.chain, k - 1))
            buf.add(k, rig.move(target, unit="deg"), target, k < task.rgb_frames)
            report("frame")
            k += 1
    finally:
        if own:
            rig.close()


def _die_with_parent(parent_pid: int) -> None:
    """Make a worker end when the collecting process does (also after `kill -9`)."""
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG (Linux)
    except Exception:  # pragma: no cover - other systems rely on the getppid check
        pass
    if os.getppid() != parent_pid:
        os._exit(3)


def _worker_main(task: _ChainTask, q: Any, parent_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops us
    _die_with_parent(parent_pid)

    def report(kind: str, *payload: Any) -> None:
        if os.getppid() != parent_pid:
            os._exit(3)
        q.put((kind, task.chain, *payload))

    try:
        _run_chain(task, report)
    except BaseException:
        q.put(("error", task.chain, traceback.format_exc()))
        q.close()
        q.join_thread()
        sys.exit(1)
    q.put(("done", task.chain))
    q.close()
    q.join_thread()


def _run_parallel(tasks: list[_ChainTask], workers: int, on_message: Report) -> None:
    ctx = mp.get_context("spawn")  # no fork of a process holding OpenCV's thread pool
    q = ctx.Queue()
    pending = list(tasks)
    running: dict[int, Any] = {}
    try:
        while pending or running:
            while pending and len(running) < workers:
                task = pending.pop(0)
                p = ctx.Process(target=_worker_main, args=(task, q, os.getpid()), daemon=True,
                                name=f"collect-chain{task.chain}")
                p.start()
                running[task.chain] = p
            try:
                msg = q.get(timeout=0.5)
            except queue.Empty:
                for chain, p in list(running.items()):
                    if not p.is_alive():
                        p.join()
                        running.pop(chain)
                        if p.exitcode != 0:
                            raise DatasetError(f"the worker of chain {chain} died "
                                               f"(exit code {p.exitcode})") from None
                continue
            kind, chain, *payload = msg
            if kind == "error":
                raise DatasetError(f"collecting chain {chain} failed:\n{payload[0]}")
            if kind == "done":
                running.pop(chain).join()
            else:
                on_message(kind, chain, *payload)
    finally:
        for p in running.values():
            if p.is_alive():
                p.terminate()
        for p in running.values():
            p.join(timeout=5)


def _new_manifest(identity: dict, scale: Scale) -> dict:
    m = dict(identity)
    m.update({"scale": _jsonable(scale.to_dict()), "n_frames": scale.n_frames,
              "complete": False, "created": _now(), "updated": None, "completed": None,
              "chains": [{"chain": c, "reset_seed": reset_seed(identity["seed"], c),
                          "n_frames": scale.frames_per_chain, "shards": []}
                         for c in range(scale.n_chains)]})
    return m


def _mismatch(path: Path, manifest: dict, identity: dict) -> None:
    # a finished collection stays usable under other package versions; an unfinished one
    # would mix bytes made by two of them
    fields = [k for k in IDENTITY_FIELDS if k != "versions" or not manifest.get("complete")]
    diffs = [f"{k}: the directory has {json.dumps(manifest.get(k))}, "
             f"asked for {json.dumps(identity[k])}"
             for k in fields if manifest.get(k) != identity[k]]
    if diffs:
        raise DatasetMismatchError(
            f"{path} holds another collection; never mixing them.  Differences:\n  "
            + "\n  ".join(diffs) + "\nchoose another --out (or delete that directory)")


def _verify_and_adopt(path: Path, manifest: dict) -> bool:
    """Check every listed shard (hash and contents) and take in complete shards written after
    the manifest's last update (an interruption between the two writes).  True if it adopted."""
    ident = _identity_hash(manifest)
    S = manifest["shard_frames"]
    adopted = False
    for entry in manifest["chains"]:
        c, total = entry["chain"], entry["n_frames"]
        for i, s in enumerate(entry["shards"]):
            n = min(S, total - i * S)
            if s["file"] != shard_name(c, i) or s["first_frame"] != i * S or s["n_frames"] != n:
                raise DatasetError(f"{path / MANIFEST} lists shard {s['file']} out of order")
            _check_shard(path / s["file"], read_shard(path / s["file"], s["sha256"]),
                         ident, c, i * S, n)
        i = len(entry["shards"])
        while i * S < total and (path / shard_name(c, i)).exists():
            f = path / shard_name(c, i)
            data = f.read_bytes()
            n = min(S, total - i * S)
            _check_shard(f, read_shard(f), ident, c, i * S, n)
            entry["shards"].append({"file": f.name, "first_frame": i * S, "n_frames": n,
                                    "sha256": hashlib.sha256(data).hexdigest()})
            adopted = True
            i += 1
    return adopted


def collect(scale: Scale, seed: int, out: str | Path, rig: str = "sim",
            workers: int | None = None, progress: bool = True,
            rig_options: dict | None = None, *, shard_frames: int | None = None,
            rgb_frames: int | None = None) -> Path:
    """Collect (or continue collecting) the dataset of section IV-B into `out`.

    `scale.n_chains` chains of `scale.frames_per_chain` frames; chain c starts from
    `rig.reset(reset_seed(seed, c))` and the target after frame k is
    `random_target(target_rng(seed, c, k))`.  Simulated chains run in up to `workers`
    processes (default: all cores) that keep numpy to AVX2's kernels, so that a CPU with
    AVX-512 collects the same dataset (`simd.move_to_a_worker`); the real rig runs its chains
    one after another in this process.  `rig` is 'sim', 'real' (`rig_options` holds
    'calibration' and the options of `cablerepro.real.open_rig`) or 'module:factory' for
    another `Rig`.  `shard_frames` (default `SHARD_FRAMES`) and `rgb_frames` (default
    `RGB_FRAMES`) default to the existing directory's when continuing.  Returns the path."""
    if not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    if scale.n_chains < 1 or scale.frames_per_chain < 1:
        raise ValueError("a collection needs n_chains >= 1 and frames_per_chain >= 1")
    if (shard_frames is not None and shard_frames < 1) or (rgb_frames is not None
                                                             and rgb_frames < 0):
        raise ValueError("shard_frames must be >= 1 and rgb_frames >= 0")
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    rig_options = dict(rig_options or {})
    if out is None:
        raise ValueError("collect needs the output directory `out` (the scale's own dataset "
                         "is `pipeline.dataset(scale)`)")
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise DatasetError(f"{path} exists and is not a directory")
    if shard_frames is None or rgb_frames is None:  # keep the directory's storage layout
        try:
            previous = json.loads((path / MANIFEST).read_text())
        except (OSError, ValueError):
            previous = {}
        if not isinstance(previous, dict):
            previous = {}
        if shard_frames is None:
            shard_frames = int(previous.get("shard_frames", SHARD_FRAMES))
        if rgb_frames is None:
            rgb_frames = int(previous.get("rgb_frames", RGB_FRAMES))
    identity = _identity(scale, seed, rig, rig_options, shard_frames, rgb_frames)
    path.mkdir(parents=True, exist_ok=True)

    def say(msg: str) -> None:
        print(msg, file=sys.stderr)

    with _DirLock(path):
        for tmp in path.glob(".*.tmp-*"):  # left by an interrupted write
            tmp.unlink()
        if (path / MANIFEST).exists():
            manifest = _read_manifest(path)
            _mismatch(path, manifest, identity)
            if _verify_and_adopt(path, manifest):
                write_manifest(path, manifest)
        else:
            foreign = [p.name for p in path.iterdir() if not p.name.startswith(".")]
            if foreign:
                raise DatasetError(f"{path} is not empty ({', '.join(sorted(foreign)[:5])}) "
                                   f"and has no {MANIFEST}; choose an empty or new directory")
            manifest = _new_manifest(identity, scale)
            write_manifest(path, manifest)
        done = sum(_chain_frames(manifest, c) for c in range(scale.n_chains))
        if manifest["complete"] and done == scale.n_frames:
            say(f"{path}: complete ({done} frames), nothing to do")
            return path
        if done:
            say(f"{path}: continuing after {done} of {scale.n_frames} frames")
        ident = _identity_hash(manifest)
        tasks = []
        for entry in manifest["chains"]:
            c, shards = entry["chain"], entry["shards"]
            if _chain_frames(manifest, c) < scale.frames_per_chain:
                tasks.append(_ChainTask(
                    out=str(path), chain=c, seed=seed, reset_seed=entry["reset_seed"],
                    frames=scale.frames_per_chain, shard_frames=shard_frames,
                    rgb_frames=rgb_frames, rig=rig, rig_options=rig_options,
                    sim_noise=scale.sim_noise, identity=ident, done_shards=len(shards),
                    last_sha256=shards[-1]["sha256"] if shards else None))
        from tqdm import tqdm

        bar = tqdm(total=scale.n_frames, initial=done, unit="frame", disable=not progress,
                   desc=f"collect {scale.name}", dynamic_ncols=True)

        def on_message(kind: str, chain: int, *payload: Any) -> None:
            if kind == "frame":
                bar.update(1)
            elif kind == "shard":
                record = payload[0]
                shards = manifest["chains"][chain]["shards"]
                expected = shard_name(chain, len(shards))
                if record["file"] != expected:
                    raise DatasetError(f"chain {chain} wrote {record['file']}, expected {expected}")
                shards.append(record)
                write_manifest(path, manifest)

        try:
            n_workers = min(workers or os.cpu_count() or 1, len(tasks))
            if not tasks:  # every shard was there; only the final record was missing
                pass
            elif rig == "real" or n_workers <= 1 and not (rig == "sim" and move_to_a_worker()):
                shared = _open_rig(rig, rig_options, scale.sim_noise) if rig == "real" else None
                try:
                    for task in tasks:
                        _run_chain(task, lambda kind, *p, c=task.chain: on_message(kind, c, *p),
                                   shared)
                finally:
                    if shared is not None:
                        shared.close()
            else:  # simulated chains in processes that keep numpy to AVX2's kernels
                with pinned_children():
                    _run_parallel(tasks, n_workers, on_message)
        finally:
            bar.close()
        if _verify_and_adopt(path, manifest):  # a worker's last record may not have arrived
            write_manifest(path, manifest)
        short = [c for c in range(scale.n_chains)
                 if _chain_frames(manifest, c) != scale.frames_per_chain]
        if short:
            raise DatasetError(f"{path}: chain(s) {short} are incomplete after collection")
        manifest["complete"] = True
        manifest["completed"] = _now()
        write_manifest(path, manifest)
    say(f"{path}: complete ({scale.n_frames} frames)")
    return path


