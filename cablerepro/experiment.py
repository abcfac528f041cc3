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
from typing import TYPE_CHECKING

import numpy as np
import optuna

from . import emd as emd_mod
from . import imaging, kinematics, store
from .config import Scale
from .paper import TABLE1_METHODS, TABLE1_PAIRS
from .rig import Rig

if TYPE_CHECKING:
    import pandas as pd

# Every EMD of the evaluation is computed on ONE common grid, the model's 64 x 42 grid: the
# rig's images come to it through `imaging.to_grid` (as the training images did), the model's
# output is on it already, with cells at or below EMD_FLOOR carrying no mass.  Both costs are
# recorded, in table units: W2^2 in mm^2 (`emd_<pair>_w2`) and W1 in mm (`emd_<pair>_w1`).
EMD_FLOOR = emd_mod.FLOOR
ABLATION_LEVELS = ("zero", "default", "high")
#: The seed stream (`episode_seed`) of each reference planner; the floors other than
#: ``random`` draw nothing.
REFERENCE_STREAMS = {"nothing": 20, "random": 20, "target_joints": 20, "oracle": 30}
#: The seed stream of each planner of Table I (10, 11, 12 in the order of `TABLE1_METHODS`).
PLAN_STREAMS = {m: 10 + i for i, m in enumerate(TABLE1_METHODS)}


@dataclass(frozen=True)
class Entry:
    """One planner of an episode's rows: `method` (the rows' name), the planner, the seed
    stream of its plans (`episode_seed(seed, episode, stream)`), and the rows' model label and
    seed where they are not the run's (the planners on the simulator: "simulator", -1)."""

    method: str
    planner: object
    stream: int
    model_label: str | None = None
    model_seed: int | None = None

    def describe(self) -> dict:
        """What a results folder's config.json records of it."""
        return {"method": self.method, "planner": repr(self.planner), "stream": self.stream,
                "model": self.model_label, "model_seed": self.model_seed}


def entries(methods, scale: Scale) -> list[Entry]:
    """`methods` as `Entry`s: a name is the registry's planner with the scale's options,
    seeded from the stream of its place in the list (10, 11, ...); an `Entry` stays as it is."""
    from .optimisers.planners import get_planner

    return [m if isinstance(m, Entry) else Entry(m, get_planner(m, scale), 10 + i)
            for i, m in enumerate(methods)]


@dataclass
class Episode:
    index: int
    image_target: np.ndarray  # (42, 64) float32
    joints_target: np.ndarray  # joints when I_target was taken (deg)
    image_t: np.ndarray
    joints_t: np.ndarray
    snapshot: dict | None
    target_mask: np.ndarray  # I_target on the common EMD grid (see emd_mask)


def episode_seed(seed: int, index: int, stream: int) -> int:
    """An independent 32-bit seed for (experiment seed, episode, stream)."""
    return int(np.random.SeedSequence([seed, index, stream]).generate_state(1)[0])


def emd_mask(obs) -> np.ndarray:
    """An observation on the common EMD grid: its dilated camera mask (the rig's own, when it
    has a calibrated threshold) through `imaging.to_grid`, the function that made the model's
    training images; for the simulator this is `obs.image` exactly."""
    mask = obs.mask if obs.mask is not None else imaging.process(obs.rgb).dilated
    return imaging.to_grid(mask)


def make_episode(rig, scale: Scale, index: int, seed: int | None = None) -> Episode:
    """Section V-D: six random steps from a seeded reset; I_target after step 3."""
    seed = scale.seed if seed is None else seed
    rig.reset(seed=episode_seed(seed, index, 0))
    rng = np.random.default_rng(episode_seed(seed, index, 1))
    target = joints_target = None
    obs = rig.observe()
    for step in range(1, scale.episode_steps + 1):
        obs = rig.move(kinematics.random_target(rng), unit="deg")
        if step == scale.target_step:
            target, joints_target, mask = obs.image.copy(), obs.joints.copy(), emd_mask(obs)
    if target is None:
        raise ValueError(f"target_step {scale.target_step} is not within {scale.episode_steps} steps")
    snap = rig.snapshot() if rig.supports_snapshot else None
    return Episode(index, target, joints_target, obs.image.copy(), obs.joints.copy(), snap, mask)


def sim_rig(noise: str) -> Rig:
    """The simulator at uncertainty level `noise`."""
    from .rigfactory import make_rig

    return make_rig(f"sim:{noise}")


def _emd_columns(images: dict, prefix: str = "emd") -> dict:
    """The three pairs of section V-D, both costs: {"emd_target_robot_w2": ..., ...}."""
    out = {}
    for a, b in TABLE1_PAIRS:
        if images.get(a) is None or images.get(b) is None:
            vals = {c: float("nan") for c in emd_mod.COSTS}
        else:
            vals = emd_mod.emd_table(images[a], images[b], EMD_FLOOR)
        for c in emd_mod.COSTS:
            out[f"{prefix}_{a}_{b}_{c}"] = vals[c]
    return out


def journal_file(folder: str | Path, index: int, method: str) -> Path:
    """The Optuna journal of `method`'s study on episode `index` in journals folder `folder`
    (`evaluate(..., journals=True)` keeps them in `<results>/journals/`)."""
    return Path(folder) / f"episode-{index:04d}-{method}.log"


def save_journal(study, path: str | Path) -> Path:
    """A finished Optuna study (directions, user attributes, every trial) as the journal file
    `path`, written atomically: the file is complete or absent, never a study in progress."""
    import tempfile

    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "journal.log"
        copy = optuna.create_study(study_name=study.study_name, directions=study.directions,
                                   storage=JournalStorage(JournalFileBackend(str(log))))
        for k, v in study.user_attrs.items():
            copy.set_user_attr(k, v)
        copy.add_trials(study.get_trials(deepcopy=False))
        return store.atomic_write_bytes(path, log.read_bytes())


def run_episode(model, scale: Scale, index: int, methods=TABLE1_METHODS,
                ablation: bool = True, rig=None, *, model_label: str = "main",
                model_seed: int | None = None, references: bool = True,
                journals: str | Path | None = None) -> dict:
    """Plan with every method on one episode and execute each plan.

    On the simulator (or any `SnapshotRig`) every method's J* is executed from the restored
    snapshot of the same episode.  A rig that cannot be restored (the real arm) replays the
    episode's six random steps before each method instead: the same commands, though not
    the identical physical state, as in the paper's own experiment.

    Rows carry `model` (`model_label`) and `model_seed` (the forward model's training seed).
    With `references`, the episode also records the floors and the ceiling of
    `cablerepro.optimisers.references` (model "none"); the oracle needs a simulator and is skipped on a
    rig that cannot restore its state.

    With `journals` (a folder), the study of each method that plans with one (BBO, Ours) is
    also saved, once planned, as the journal file `journal_file(journals, index, method)` for
    inspection (`cablerepro dashboard`); planning itself is unchanged (in memory), so are the
    results."""
    from .optimisers.planners import PlanProblem, get_planner
    from .optimisers.references import REFERENCE_METHODS

    plan_entries = entries(methods, scale)
    rig = rig if rig is not None else sim_rig(scale.sim_noise)
    replay = not rig.supports_snapshot
    model_seed = scale.seed if model_seed is None else int(model_seed)
    ep = make_episode(rig, scale, index)
    others = {}
    if ablation and not replay:
        others = {lvl: sim_rig(lvl) for lvl in ABLATION_LEVELS if lvl != scale.sim_noise}
    rows, images = [], {"target": ep.image_target, "start": ep.image_t, "target_mask": ep.target_mask}
    arrays: dict[str, np.ndarray] = {}

    def execute(joints) -> tuple:
        """Execute from the episode's state (restored; a replaying rig is there already)."""
        t0 = time.perf_counter()
        if not replay:
            rig.restore(ep.snapshot)
        obs = rig.move(joints, unit="deg")
        return obs, emd_mask(obs), time.perf_counter() - t0

    def ablate(row: dict, joints) -> None:
        if not replay:
            row[f"emd_target_robot_{scale.sim_noise}_w2"] = row["emd_target_robot_w2"]
        for lvl, other in others.items():
            other.restore(ep.snapshot)
            obs = other.move(joints)
            row[f"emd_target_robot_{lvl}_w2"] = emd_mod.emd_table(ep.target_mask, emd_mask(obs),
                                                                  EMD_FLOOR)["w2"]

    for m_i, entry in enumerate(plan_entries):
        method = entry.method
        ep_m = make_episode(rig, scale, index) if replay and m_i > 0 else ep
        problem = PlanProblem(ep_m.image_t, ep_m.joints_t, ep_m.image_target, model=model,
                              rig=None if replay else rig, snapshot=ep.snapshot)
        p = entry.planner.plan(problem, seed=episode_seed(scale.seed, index, entry.stream))
        if journals is not None and p.study is not None:
            save_journal(p.study, journal_file(journals, index, method))
        obs, robot_mask, exec_s = execute(p.executed_deg)
        imgs = {"target": ep_m.target_mask, "inferred": p.inferred, "robot": robot_mask}
        row = {
            "episode": index, "method": method,
            "model": model_label if entry.model_label is None else entry.model_label,
            "model_seed": model_seed if entry.model_seed is None else entry.model_seed,
            **{f"j{k + 1}_planned": float(p.joints_deg[k]) for k in range(3)},
            **{f"j{k + 1}": float(p.executed_deg[k]) for k in range(3)},
            "clipped": bool(p.clipped), "sigma2": p.sigma2, "plan_mse": float(p.mse),
            "plan_s": float(p.seconds), "exec_s": exec_s, **_emd_columns(imgs),
        }
        ablate(row, p.executed_deg)
        rows.append(row)
        images[f"{method}_inferred"] = p.inferred
        images[f"{method}_robot"] = robot_mask  # on the common grid, as the EMD saw it
        if replay:
            images[f"{method}_target"] = ep_m.image_target
            images[f"{method}_start"] = ep_m.image_t
    if references:
        # All reference plans come first: the oracle searches on `rig`, and the floors are
        # then executed from the restored snapshot like every method.  The references score
        # against I_target on the common EMD grid; the oracle needs a rig that restores.
        problem = PlanProblem(ep.image_t, ep.joints_t, ep.target_mask,
                              rig=None if replay else rig, snapshot=ep.snapshot,
                              joints_target_deg=ep.joints_target)
        # The oracle's budget is the robot-experiment field oracle_trials.  Its registered
        # factory defaults to the same; it is read here, where the evaluation's cache key
        # (tests/test_keys.py follows direct calls, not the planner registry) can see it.
        budget = {"oracle": {"n_trials": scale.oracle_trials}}
        plans = {method: get_planner(method, scale, **budget.get(method, {})).plan(
                     problem, seed=episode_seed(scale.seed, index, REFERENCE_STREAMS[method]))
                 for method in REFERENCE_METHODS if not (replay and method == "oracle")}
        if "oracle" in plans:
            arrays["oracle_costs"] = plans["oracle"].trace
        for method, p in plans.items():
            joints = p.executed_deg
            if not p.execute:  # `nothing`: I_robot is I_t itself
                robot, exec_s, robot_img = np.asarray(ep.image_t, np.float64), 0.0, ep.image_t
            else:
                if replay:
                    make_episode(rig, scale, index)
                obs, robot, exec_s = execute(joints)
                robot_img = obs.image
            row = {"episode": index, "method": method, "model": "none", "model_seed": -1,
                   **{f"j{k + 1}": float(joints[k]) for k in range(3)},
                   "clipped": bool(p.clipped), "plan_s": float(p.seconds),
                   "exec_s": exec_s,
                   **_emd_columns({"target": ep.target_mask, "inferred": None, "robot": robot})}
            if p.execute:
                ablate(row, joints)
            rows.append(row)
            images[f"{method}_robot"] = robot_img
    return {"rows": rows, "images": images, "joints_t": ep.joints_t,
            "joints_target": ep.joints_target, "arrays": arrays}


# ------------------------------------------------------------------ the resumable run


def _episode_file(folder: Path, index: int) -> Path:
    return folder / f"episode-{index:04d}.npz"


def _write_episode(folder: Path, index: int, result: dict) -> None:
    arrays = {f"img_{k}": np.round(np.clip(v, 0, 1) * 255).astype(np.uint8)
              for k, v in result["images"].items()}
    arrays["joints_t"] = np.asarray(result["joints_t"], np.float64)
    arrays["joints_target"] = np.asarray(result["joints_target"], np.float64)
    for k, v in result.get("arrays", {}).items():
        arrays[f"arr_{k}"] = np.asarray(v, np.float64)
    arrays["rows"] = store.json_array(result["rows"])
    store.save_npz(_episode_file(folder, index), arrays)


_MODEL = None


def _init_worker(model_path: str, threads: int, mirror_average: bool | None = None) -> None:
    import torch

    from .models import for_planning, keep_freed_memory, load_checkpoint

    global _MODEL
    torch.set_num_threads(threads)
    keep_freed_memory()  # the decoder's batches otherwise pay page faults on every call
    net, _ = load_checkpoint(model_path)
    _MODEL = for_planning(net, mirror_average=mirror_average)


def _worker(job) -> tuple[int, dict]:
    scale, index, methods, options = job
    return index, run_episode(_MODEL, scale, index, methods, **options)


def evaluate(scale: Scale, model_path: str | Path, out: str | Path, *, workers: int | None = None,
             methods=TABLE1_METHODS, progress: bool = True, rig=None, model_label: str = "main",
             model_seed: int | None = None, references: bool = True, ablation: bool = True,
             n_episodes: int | None = None, journals: bool = False) -> Path:
    """Run (or continue) the robot experiment into folder `out`; one file per episode.

    Simulated episodes run in `workers` processes (default: all cores); with `rig` (e.g. the
    real arm from `cablerepro.real.open_rig`) they run one after another on that rig.
    `model_label`/`model_seed` name the forward model in every row; `references` adds the
    floors and the oracle (`run_episode`); `n_episodes` runs the first n episodes of the scale
    (the same episodes, e.g. for a further training seed on fewer episodes).  `journals` keeps
    the Optuna studies of the episodes run now as journal files in `out/journals/`
    (`journal_file`, about 1 kB and 4 ms per trial); the results are the same with or without
    them, so it is no part of the folder's configuration."""
    import multiprocessing as mp

    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_episodes = scale.n_episodes if n_episodes is None else int(n_episodes)
    if not 1 <= n_episodes <= scale.n_episodes:
        raise ValueError(f"n_episodes must be in [1, {scale.n_episodes}], got {n_episodes}")
    model_seed = scale.seed if model_seed is None else int(model_seed)
    options = {"model_label": model_label, "model_seed": model_seed, "references": references,
               "ablation": ablation}
    config = {"scale": scale.to_dict(), "model": str(Path(model_path).name),
              "methods": [m if isinstance(m, str) else m.describe() for m in methods],
              "rig": "sim" if rig is None else type(rig).__name__, "n_episodes": n_episodes,
              **options}
    cfg_file = out / "config.json"
    if cfg_file.exists():
        old = json.loads(cfg_file.read_text())
        if old != json.loads(json.dumps(config)):
            raise ValueError(f"{out} holds an evaluation of another configuration; "
                             "use another folder or remove it")
    else:
        store.atomic_write_json(cfg_file, config, sort_keys=False)
    todo = [i for i in range(n_episodes) if not _episode_file(out, i).exists()]
    if journals:
        options = {**options, "journals": str(out / "journals")}
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    bar = tqdm(total=n_episodes, initial=n_episodes - len(todo), desc="episodes",
               disable=not progress)
    jobs = [(scale, i, tuple(methods), options) for i in todo]
    if rig is not None:
        _init_worker(str(model_path), max(1, os.cpu_count() or 1), scale.mirror_average)
        for _, i, _m, _o in jobs:
            _write_episode(out, i, run_episode(_MODEL, scale, i, methods, rig=rig, **options))
            bar.update()
    elif workers == 1:
        _init_worker(str(model_path), max(1, os.cpu_count() or 1), scale.mirror_average)
        for job in jobs:
            i, res = _worker(job)
            _write_episode(out, i, res)
            bar.update()
    else:
        ctx = mp.get_context("spawn")
        with ctx.Pool(workers, initializer=_init_worker,
                      initargs=(str(model_path), 1, scale.mirror_average)) as pool:
            for i, res in pool.imap_unordered(_worker, jobs):
                _write_episode(out, i, res)
                bar.update()
    bar.close()
    return out


def load_evaluation(folder: str | Path, n_episodes: int | None = None) -> tuple[pd.DataFrame, dict, dict]:
    """(rows as a pandas DataFrame, images {name: (n_episodes, 42, 64) float32}, arrays): the
    arrays are joints_t and joints_target (n_episodes, 3) and, when the episodes hold the
    oracle, oracle_costs (n_episodes, trials): every trial's cost, in order."""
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
                for k in ("joints_t", "joints_target"):
                    joints[k].append(z[k])
                for k in z.files:
                    if k.startswith("arr_"):
                        joints.setdefault(k[4:], []).append(z[k])
        except Exception as e:  # noqa: BLE001 - any failure here means a damaged file
            raise ValueError(f"{f} is damaged ({e}); delete it and run again to redo that episode") from e
    return (pd.DataFrame(rows), {k: np.stack(v) for k, v in images.items()},
            {k: np.stack(v) for k, v in joints.items()})
