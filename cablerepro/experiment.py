"""The robot experiment of section V-D (book/specification.md, section The robot experiment).

For each episode: from a seeded reset the rig performs `episode_steps` (6) random steps; the
image after step `target_step` (3) is I_target, the joints and image after the last step are
J_t and I_t, and the whole rig state is snapshotted.  Every method plans J* from that same
(I_t, J_t, I_target) with the same model, and the rig executes it from the restored snapshot
with the same random stream, so the methods are compared on identical episodes.  Recorded
per episode and method: J* (and whether it had to be clipped), I_inferred = f(I_t, J_t, J*),
I_robot, the three EMDs and the timings.  Beyond the paper, each executed J* is also run
from the same snapshot under the other uncertainty levels of the simulator (the ablation).

Results go to one file per episode (written atomically), so an interrupted run continues at
the next episode; `load_evaluation` assembles them.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import imaging, kinematics
from .config import Scale
from .emd import emd

TABLE_METHODS = ("gradient", "bbo", "ours")
# The EMD of section V-D is computed between camera masks on a 160 x 105 grid (4 camera px a
# cell), where the rig's images are known that finely, and the model's 64 x 42 output; cells
# below EMD_FLOOR (a 10 % share of cable) carry no mass, so a model output's faint haze does not.
EMD_SHAPE = (105, 160)
EMD_FLOOR = 0.1
EMD_PAIRS = (("target", "inferred"), ("target", "robot"), ("robot", "inferred"))
ABLATION_LEVELS = ("zero", "default", "high")


@dataclass
class Episode:
    index: int
    image_target: np.ndarray  # (42, 64) float32
    joints_target: np.ndarray  # joints when I_target was taken (deg)
    image_t: np.ndarray
    joints_t: np.ndarray
    snapshot: dict | None
    target_mask: np.ndarray  # I_target as a camera mask on EMD_SHAPE, for the EMD


def episode_seed(seed: int, index: int, stream: int) -> int:
    """An independent 32-bit seed for (experiment seed, episode, stream)."""
    return int(np.random.SeedSequence([seed, index, stream]).generate_state(1)[0])


def emd_mask(obs) -> np.ndarray:
    """The camera mask of an observation (dilated, as the model's images) on EMD_SHAPE."""
    mask = obs.mask if obs.mask is not None else imaging.process(obs.rgb).dilated
    return imaging.coverage(mask, EMD_SHAPE)


def make_episode(rig, scale: Scale, index: int, seed: int | None = None) -> Episode:
    """Section V-D: six random steps from a seeded reset; I_target after step 3."""
    seed = scale.seed if seed is None else seed
    rig.reset(seed=episode_seed(seed, index, 0))
    rng = np.random.default_rng(episode_seed(seed, index, 1))
    target = joints_target = None
    obs = rig.observe()
    for step in range(1, scale.episode_steps + 1):
        obs = rig.move(kinematics.random_target(rng))
        if step == scale.target_step:
            target, joints_target, mask = obs.image.copy(), obs.joints.copy(), emd_mask(obs)
    if target is None:
        raise ValueError(f"target_step {scale.target_step} is not within {scale.episode_steps} steps")
    snap = rig.snapshot() if hasattr(rig, "snapshot") else None
    return Episode(index, target, joints_target, obs.image.copy(), obs.joints.copy(), snap, mask)


def _sim_rig(noise: str):
    from .sim import SimRig, sim_config

    return SimRig(config=sim_config(noise))


def run_episode(model, scale: Scale, index: int, methods=TABLE_METHODS,
                ablation: bool = True, rig=None) -> dict:
    """Plan with every method on one episode and execute each plan.

    On the simulator (or any `SnapshotRig`) every method's J* is executed from the restored
    snapshot of the same episode.  A rig that cannot be restored (the real arm) replays the
    episode's six random steps before each method instead: the same commands, though not
    the identical physical state, as in the paper's own experiment."""
    from .optimisers import plan
    from .rig import SnapshotRig

    rig = rig if rig is not None else _sim_rig(scale.sim_noise)
    replay = not isinstance(rig, SnapshotRig)
    ep = make_episode(rig, scale, index)
    others = {}
    if ablation and not replay:
        others = {lvl: _sim_rig(lvl) for lvl in ABLATION_LEVELS if lvl != scale.sim_noise}
    rows, images = [], {"target": ep.image_target, "start": ep.image_t, "target_mask": ep.target_mask}
    for m_i, method in enumerate(methods):
        ep_m = make_episode(rig, scale, index) if replay and m_i > 0 else ep
        p = plan(method, model, ep_m.image_t, ep_m.joints_t, ep_m.image_target, scale,
                 seed=episode_seed(scale.seed, index, 10 + m_i))
        t0 = time.perf_counter()
        if not replay:
            rig.restore(ep.snapshot)
        obs = rig.move(p.executed_deg)
        robot, robot_mask = obs.image, emd_mask(obs)
        exec_s = time.perf_counter() - t0
        imgs = {"target": ep_m.target_mask, "inferred": p.inferred, "robot": robot_mask}
        row = {
            "episode": index, "method": method,
            **{f"j{k + 1}_planned": float(p.joints_deg[k]) for k in range(3)},
            **{f"j{k + 1}": float(p.executed_deg[k]) for k in range(3)},
            "clipped": bool(p.clipped), "sigma2": p.sigma2, "plan_mse": float(p.mse),
            "plan_s": float(p.seconds), "exec_s": exec_s,
        }
        for a, b in EMD_PAIRS:
            row[f"emd_{a}_{b}"] = _safe_emd(imgs[a], imgs[b])
        if not replay:
            row[f"emd_target_robot_{scale.sim_noise}"] = row["emd_target_robot"]
        for lvl, other in others.items():
            other.restore(ep.snapshot)
            row[f"emd_target_robot_{lvl}"] = _safe_emd(ep.target_mask, emd_mask(other.move(p.executed_deg)))
        rows.append(row)
        images[f"{method}_inferred"] = p.inferred
        images[f"{method}_robot"] = robot
        images[f"{method}_robot_mask"] = robot_mask
        if replay:
            images[f"{method}_target"] = ep_m.image_target
            images[f"{method}_start"] = ep_m.image_t
    return {"rows": rows, "images": images, "joints_t": ep.joints_t, "joints_target": ep.joints_target}


def _safe_emd(a, b) -> float:
    """EMD in camera px^2 (see EMD_SHAPE); NaN when an image holds no cable above the floor
    (counted as a failure by the statistics)."""
    a = np.clip(np.asarray(a, np.float64), 0, 1)
    b = np.clip(np.asarray(b, np.float64), 0, 1)
    if not (a > EMD_FLOOR).any() or not (b > EMD_FLOOR).any():
        return float("nan")
    return float(emd(a, b, floor=EMD_FLOOR))


# ------------------------------------------------------------------ the resumable run


def _episode_file(folder: Path, index: int) -> Path:
    return folder / f"episode-{index:04d}.npz"


def _write_episode(folder: Path, index: int, result: dict) -> None:
    arrays = {f"img_{k}": np.round(np.clip(v, 0, 1) * 255).astype(np.uint8)
              for k, v in result["images"].items()}
    arrays["joints_t"] = np.asarray(result["joints_t"], np.float64)
    arrays["joints_target"] = np.asarray(result["joints_target"], np.float64)
    arrays["rows"] = np.frombuffer(json.dumps(result["rows"]).encode(), np.uint8)
    tmp = folder / f".episode-{index:04d}.tmp.npz"
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, _episode_file(folder, index))


_MODEL = None


def _init_worker(model_path: str, threads: int) -> None:
    import torch

    from .model import keep_freed_memory, load_checkpoint

    global _MODEL
    torch.set_num_threads(threads)
    keep_freed_memory()  # the decoder's batches otherwise pay page faults on every call
    _MODEL, _ = load_checkpoint(model_path)
    _MODEL.eval()


def _worker(job) -> tuple[int, dict]:
    scale, index, methods = job
    return index, run_episode(_MODEL, scale, index, methods)


def evaluate(scale: Scale, model_path: str | Path, out: str | Path, *, workers: int | None = None,
             methods=TABLE_METHODS, progress: bool = True, rig=None) -> Path:
    """Run (or continue) the robot experiment into folder `out`; one file per episode.

    Simulated episodes run in `workers` processes (default: all cores); with `rig` (e.g. the
    real arm from `cablerepro.real.make_rig`) they run one after another on that rig."""
    import multiprocessing as mp

    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config = {"scale": scale.to_dict(), "model": str(Path(model_path).name), "methods": list(methods),
              "rig": "sim" if rig is None else type(rig).__name__}
    cfg_file = out / "config.json"
    if cfg_file.exists():
        old = json.loads(cfg_file.read_text())
        if old != json.loads(json.dumps(config)):
            raise ValueError(f"{out} holds an evaluation of another configuration; "
                             "use another folder or remove it")
    else:
        cfg_file.write_text(json.dumps(config, indent=1))
    todo = [i for i in range(scale.n_episodes) if not _episode_file(out, i).exists()]
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    bar = tqdm(total=scale.n_episodes, initial=scale.n_episodes - len(todo), desc="episodes",
               disable=not progress)
    jobs = [(scale, i, tuple(methods)) for i in todo]
    if rig is not None:
        _init_worker(str(model_path), max(1, os.cpu_count() or 1))
        for _, i, _m in jobs:
            _write_episode(out, i, run_episode(_MODEL, scale, i, methods, rig=rig))
            bar.update()
    elif workers == 1:
        _init_worker(str(model_path), max(1, os.cpu_count() or 1))
        for job in jobs:
            i, res = _worker(job)
            _write_episode(out, i, res)
            bar.update()
    else:
        ctx = mp.get_context("spawn")
        with ctx.Pool(workers, initializer=_init_worker, initargs=(str(model_path), 1)) as pool:
            for i, res in pool.imap_unordered(_worker, jobs):
                _write_episode(out, i, res)
                bar.update()
    bar.close()
    return out


def load_evaluation(folder: str | Path, n_episodes: int | None = None):
    """(rows as a pandas DataFrame, images {name: (n_episodes, 42, 64) float32}, joints)."""
    import pandas as pd

    folder = Path(folder)
    files = sorted(folder.glob("episode-*.npz"))
    if n_episodes is not None and len(files) != n_episodes:
        raise ValueError(f"{folder} holds {len(files)} episodes, expected {n_episodes} "
                         "(incomplete run? run the same command again to continue)")
    if not files:
        raise ValueError(f"{folder} holds no episodes")
    rows, images, joints = [], {}, {"joints_t": [], "joints_target": []}
    for f in files:
        try:
            with np.load(f) as z:
                rows += json.loads(z["rows"].tobytes().decode())
                for k in z.files:
                    if k.startswith("img_"):
                        images.setdefault(k[4:], []).append(z[k].astype(np.float32) / 255.0)
                for k in joints:
                    joints[k].append(z[k])
        except Exception as e:  # noqa: BLE001 - any failure here means a damaged file
            raise ValueError(f"{f} is damaged ({e}); delete it and run again to redo that episode") from e
    return (pd.DataFrame(rows), {k: np.stack(v) for k, v in images.items()},
            {k: np.stack(v) for k, v in joints.items()})


def noise_floor_mse(noise: str = "default", n_states: int = 40, repeats: int = 8,
                    seed: int = 0) -> float:
    """The MSE no forward model can beat on the simulator at uncertainty level `noise`: for
    `n_states` random (state, command) pairs the command is executed `repeats` times from the
    same state with fresh noise, and the best prediction, the per-pixel mean of the outcomes,
    misses them by the per-pixel variance (unbiased over the repeats), averaged."""
    from .sim import SimRig, sim_config

    if n_states < 1 or repeats < 2:
        raise ValueError("noise_floor_mse needs n_states >= 1 and repeats >= 2")
    rig = SimRig(config=sim_config(noise))
    rng = np.random.default_rng(episode_seed(seed, 0, 7))
    floors = []
    for k in range(n_states):
        rig.reset(seed=episode_seed(seed, k, 8))
        for _ in range(2):
            rig.move(kinematics.random_target(rng))
        snap, command = rig.snapshot(), kinematics.random_target(rng)
        outcomes = []
        for _ in range(repeats):
            rig.restore(snap, stream=False)  # the same state, the rig's noise runs on
            outcomes.append(rig.move(command).image)
        p = np.mean(outcomes, axis=0)
        floors.append(float(np.mean(p * (1 - p))) * repeats / (repeats - 1))
    return float(np.mean(floors))
