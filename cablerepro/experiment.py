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
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import emd as emd_mod
from . import store
from .config import Scale
from .episodes import (
    EMD_FLOOR,
    REFERENCE_STREAMS,
    emd_mask,
    entries,
    episode_seed,
    execute_from,
    make_episode,
    plan_entry,
    plan_row,
    reference_row,
    sim_rig,
)
from .paper import TABLE1_METHODS
from .protocols import paper_episode, protocol_for

if TYPE_CHECKING:
    import pandas as pd

ABLATION_LEVELS = ("zero", "default", "high")


def run_episode(model, scale: Scale, index: int, methods=TABLE1_METHODS,
                ablation: bool = True, rig=None, *, model_label: str = "main",
                model_seed: int | None = None, references: bool = True,
                journals: str | Path | None = None, protocol: str | None = None) -> dict:
    """Plan with every method on one episode and execute each plan.

    `protocol` (`protocol_for`): "paired" (the simulator's default) executes every method's
    J* from the restored snapshot of the same episode; "paper" (the default, and the only
    protocol, on a rig that cannot restore its state: the real arm) gives each method its
    own six random steps (`paper_episode`).

    Rows carry `model` (`model_label`) and `model_seed` (the forward model's training seed).
    With `references`, the episode also records the floors and the ceiling of
    `cablerepro.optimisers.references` (model "none"); the oracle (and the ablation) need
    a restored state, so only the paired protocol has them.

    With `journals` (a folder), the study of each method that plans with one (BBO, Ours) is
    also saved, once planned, as the journal file `optimisers.study.journal_file(journals, index, method)` for
    inspection (`cablerepro dashboard`); planning itself is unchanged (in memory), so are the
    results."""
    from .optimisers.planners import PlanProblem, get_planner
    from .optimisers.references import REFERENCE_METHODS

    plan_entries = entries(methods, scale)
    rig = rig if rig is not None else sim_rig(scale.sim_noise)
    model_seed = scale.seed if model_seed is None else int(model_seed)
    if protocol_for(rig, protocol) == "paper":
        return paper_episode(model, scale, index, plan_entries, rig, model_label=model_label,
                             model_seed=model_seed, references=references, journals=journals)
    ep = make_episode(rig, scale, index)
    others = {}
    if ablation:
        others = {lvl: sim_rig(lvl) for lvl in ABLATION_LEVELS if lvl != scale.sim_noise}
    rows, images = [], {"target": ep.image_target, "start": ep.image_t, "target_mask": ep.target_mask}
    arrays: dict[str, np.ndarray] = {}

    def ablate(row: dict, joints) -> None:
        row[f"emd_target_robot_{scale.sim_noise}_w2"] = row["emd_target_robot_w2"]
        for lvl, other in others.items():
            other.restore(ep.snapshot)
            obs = other.move(joints)
            row[f"emd_target_robot_{lvl}_w2"] = emd_mod.emd_table(ep.target_mask, emd_mask(obs),
                                                                  EMD_FLOOR)["w2"]

    for entry in plan_entries:
        problem = PlanProblem(ep.image_t, ep.joints_t, ep.image_target, model=model, rig=rig,
                              snapshot=ep.snapshot)
        p = plan_entry(entry, problem, scale, index, journals, entry.method)
        obs, robot_mask, exec_s = execute_from(rig, p.executed_deg, ep.snapshot)
        row = plan_row(index, entry, p, model_label, model_seed, ep.target_mask, robot_mask,
                        exec_s)
        ablate(row, p.executed_deg)
        rows.append(row)
        images[f"{entry.method}_inferred"] = p.inferred
        images[f"{entry.method}_robot"] = robot_mask  # on the common grid, as the EMD saw it
    if references:
        # All reference plans come first: the oracle searches on `rig`, and the floors are
        # then executed from the restored snapshot like every method.  The references score
        # against I_target on the common EMD grid.
        problem = PlanProblem(ep.image_t, ep.joints_t, ep.target_mask, rig=rig,
                              snapshot=ep.snapshot, joints_target_deg=ep.joints_target)
        # The oracle's budget is the robot-experiment field oracle_trials.  Its registered
        # factory defaults to the same; it is read here, where the evaluation's cache key
        # (tests/test_keys.py follows direct calls, not the planner registry) can see it.
        budget = {"oracle": {"n_trials": scale.oracle_trials}}
        plans = {method: get_planner(method, scale, **budget.get(method, {})).plan(
                     problem, seed=episode_seed(scale.seed, index, REFERENCE_STREAMS[method]))
                 for method in REFERENCE_METHODS}
        arrays["oracle_costs"] = plans["oracle"].trace
        for method, p in plans.items():
            if not p.execute:  # `nothing`: I_robot is I_t itself
                robot, exec_s, robot_img = np.asarray(ep.image_t, np.float64), 0.0, ep.image_t
            else:
                obs, robot, exec_s = execute_from(rig, p.executed_deg, ep.snapshot)
                robot_img = obs.image
            row = reference_row(index, method, p, ep.target_mask, robot, exec_s)
            if p.execute:
                ablate(row, p.executed_deg)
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


def _init_worker(model_path: str, threads: int,
                 mirror_average: bool | str | None = None) -> None:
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
             n_episodes: int | None = None, journals: bool = False,
             protocol: str | None = None) -> Path:
    """Run (or continue) the robot experiment into folder `out`; one file per episode.

    Simulated episodes run in `workers` processes (default: all cores); with `rig` (e.g. the
    real arm from `cablerepro.real.open_rig`) they run one after another on that rig, and
    each episode prints its time and an estimate of the time left (`time_left`).
    `protocol` (`protocols.protocol_for`): "paired" (the simulator's default) or "paper"
    (each method its own six random steps; the real rig's).  `model_label`/`model_seed` name
    the forward model in every row; `references` adds the floors and the oracle
    (`run_episode`); `n_episodes` runs the first n episodes of the scale (the same episodes,
    e.g. for a further training seed on fewer episodes).  `journals` keeps the Optuna studies
    of the episodes run now as journal files in `out/journals/` (`optimisers.study.journal_file`, about 1 kB
    and 4 ms per trial); the results are the same with or without them, so it is no part of
    the folder's configuration.

    The folder's config.json records the scale, the model, the methods, the protocol and the
    rig (`Rig.describe`: the real rig's calibration file, its SHA-256 and its options); a run
    continues only into a folder of the same configuration.  An episode is written when it
    is complete: one stopped by a fault, Ctrl-C or a power cut leaves nothing of itself, and
    the same command continues at that episode."""
    import multiprocessing as mp

    from tqdm import tqdm

    if not Path(model_path).is_file():  # before any worker tries to load it
        raise FileNotFoundError(f"no checkpoint at {model_path}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_episodes = scale.n_episodes if n_episodes is None else int(n_episodes)
    if not 1 <= n_episodes <= scale.n_episodes:
        raise ValueError(f"n_episodes must be in [1, {scale.n_episodes}], got {n_episodes}")
    protocol = protocol_for(rig, protocol)
    if protocol == "paper":
        ablation = False  # the ablation replays a restored state (`run_episode`)
    model_seed = scale.seed if model_seed is None else int(model_seed)
    options = {"model_label": model_label, "model_seed": model_seed, "references": references,
               "ablation": ablation, "protocol": protocol}
    config = {"scale": scale.to_dict(), "model": str(Path(model_path).name),
              "methods": [m if isinstance(m, str) else m.describe() for m in methods],
              "rig": "sim" if rig is None else type(rig).__name__, "n_episodes": n_episodes,
              **options}
    if rig is not None:
        config["rig_description"] = rig.describe()
    check_config(out / "config.json", config)
    todo = [i for i in range(n_episodes) if not _episode_file(out, i).exists()]
    if journals:
        options = {**options, "journals": str(out / "journals")}
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    bar = tqdm(total=n_episodes, initial=n_episodes - len(todo), desc="episodes",
               disable=not progress)
    jobs = [(scale, i, tuple(methods), options) for i in todo]
    if rig is not None:
        _init_worker(str(model_path), max(1, os.cpu_count() or 1), scale.mirror_average)
        _run_on_rig(rig, scale, methods, options, todo, out, bar)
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


def check_config(path: Path, config: dict) -> None:
    """Write `config` as the results folder's config.json, or check that the one there is
    the same (a folder written before protocols were recorded is a paired one)."""
    if path.exists():
        old = json.loads(path.read_text())
        old.setdefault("protocol", "paired")
        new = json.loads(json.dumps(config))
        if old != new:
            changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
            verb = "differs" if len(changed) == 1 else "differ"
            raise ValueError(f"{path.parent} holds an evaluation of another configuration "
                             f"({', '.join(changed)} {verb}); use another folder or remove it")
    else:
        store.atomic_write_json(path, config, sort_keys=False)


def time_left(seconds: list[float], plan_seconds: list[float], remaining: int) -> str:
    """An estimate of the time left from the measured episodes: their mean time (moves and
    plans) times the episodes left, with the share the plans took."""
    if not seconds or remaining <= 0:
        return "done" if remaining <= 0 else "no episode measured yet"
    mean = float(np.mean(seconds))
    plans = float(np.mean(plan_seconds)) if plan_seconds else 0.0
    left = mean * remaining
    when = f"{left / 3600:.1f} h" if left >= 3600 else f"{left / 60:.0f} min"
    return (f"{mean:.0f} s an episode ({plans:.0f} s planning, {mean - plans:.0f} s moving "
            f"and observing); {remaining} episode{'s' if remaining != 1 else ''} left, "
            f"about {when}")


def _run_on_rig(rig, scale: Scale, methods, options: dict, todo: list[int], out: Path,
                bar) -> None:
    """The episodes `todo` one after another on `rig`; an episode that fails is discarded
    whole (nothing of it was written) and the error goes on, with a note saying so."""
    seconds: list[float] = []
    plans: list[float] = []
    for n_done, i in enumerate(todo):
        t0 = time.perf_counter()
        try:
            res = run_episode(_MODEL, scale, i, methods, rig=rig, **options)
        except BaseException as e:
            e.add_note(f"episode {i} was discarded whole (nothing of it was written); the "
                       f"{len(list(out.glob('episode-*.npz')))} complete episodes in {out} are "
                       "kept, and the same command continues at this episode")
            raise
        _write_episode(out, i, res)
        seconds.append(time.perf_counter() - t0)
        plans.append(sum(float(r.get("plan_s", 0.0)) for r in res["rows"]))
        bar.update()
        bar.write(f"episode {i}: {time_left(seconds, plans, len(todo) - n_done - 1)}")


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
