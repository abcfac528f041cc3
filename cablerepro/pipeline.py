"""Every expensive result the book reads, computed on demand and cached by configuration.

`dataset(scale)` -> `model(scale)` -> `evaluation(scale)` and the figure studies; each is an
artifact of `cablerepro.store` keyed by exactly the configuration values it depends on.
`reproduce(scale, into=data/results)` makes all of them from nothing.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import paths, store
from .config import DATA_FIELDS, MODEL_FIELDS, Scale

if TYPE_CHECKING:
    import pandas as pd

PLAN_FIELDS = MODEL_FIELDS + ("n_trials", "m_samples", "sigma2_robot", "bbo_range", "grad_steps",
                              "grad_lr", "mirror_average")
EVAL_FIELDS = PLAN_FIELDS + ("n_episodes", "episode_steps", "target_step", "oracle_trials")
#: A further training seed is evaluated without the floors, the oracle and the ablation, on
#: the first `seed_episodes` episodes.
SEED_EVAL_FIELDS = PLAN_FIELDS + ("n_episodes", "episode_steps", "target_step", "seed_episodes")
FIG4_FIELDS = PLAN_FIELDS + ("episode_steps", "target_step", "fig4_runs", "fig4_starts", "fig4_trials",
                             "fig4_view_share")
FIG5_FIELDS = PLAN_FIELDS + ("episode_steps", "target_step", "sigma2_pareto")


@cache
def _sim_key() -> str:
    """Hash of the simulator's configuration at every uncertainty level: a changed simulator
    makes new data, so nothing computed with the old one is reused."""
    from .simconfig import NOISE_LEVELS, sim_config

    blob = json.dumps({lvl: sim_config(lvl).to_dict() for lvl in NOISE_LEVELS}, sort_keys=True,
                      default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:8]


def key(scale: Scale, fields: tuple[str, ...]) -> str:
    """The cache key of an artifact: the named Scale fields that matter for the scale's
    architecture (`models.key_values`) and the simulator's configuration."""
    from .models import scale_key

    return f"{scale_key(scale, fields)}-{_sim_key()}"


def dataset(scale: Scale, *, workers: int | None = None, progress: bool = True) -> Path:
    """The collected dataset of section IV-B, in the cache (never committed: it regenerates
    in minutes)."""
    from .dataset import collect

    def compute(work: Path) -> None:
        collect(scale, scale.seed, work, rig="sim", workers=workers, progress=progress)

    return store.artifact("dataset", scale, key(scale, DATA_FIELDS), compute)


def extra_dataset(scale: Scale, n_chains: int, *, workers: int | None = None,
                  progress: bool = True) -> Path:
    """More training data for the Fig. 2 page's data-scaling curve: `n_chains` chains of the
    scale's length collected with the next seed (`scale.seed + 1`), so none repeats a chain
    (or a validation pair) of the scale's own dataset; keyed and resumable as `dataset`."""
    if not isinstance(n_chains, int) or n_chains < 1:
        raise ValueError(f"n_chains must be a positive integer, got {n_chains!r}")
    return dataset(scale.replace(seed=scale.seed + 1, n_chains=n_chains), workers=workers,
                   progress=progress)


def existing_dataset(scale: Scale) -> Path:
    """Where the dataset for `scale` is (made or not), without collecting it."""
    return paths.cache_dir() / store.artifact_name("dataset", scale, key(scale, DATA_FIELDS))


def _seed_suffix(scale: Scale, train_seed: int | None) -> str:
    return "" if train_seed is None or int(train_seed) == scale.seed else f"-s{int(train_seed)}"


def model_key(scale: Scale, train_seed: int | None = None) -> str:
    """The key of the model for `scale` trained with `train_seed` (default: the scale's seed)."""
    return key(scale, MODEL_FIELDS) + _seed_suffix(scale, train_seed)


def model(scale: Scale, into: Path | None = None, train_seed: int | None = None, *,
          device: str | None = None, progress: bool = True) -> Path:
    """The trained forward model (section III-C), as a checkpoint file.  `train_seed` trains
    on the same dataset with another seed (weights, batches, augmentation); by default the
    scale's seed."""
    from .train import train

    seed = scale.seed if train_seed is None else int(train_seed)

    def compute(work: Path) -> None:
        train(scale, dataset(scale, progress=progress), work, seed=seed, device=device,
              progress=progress)

    return store.artifact("model", scale, model_key(scale, train_seed), compute, suffix=".pt",
                          into=into)


def existing_model(scale: Scale) -> Path:
    """Where the model for `scale` is (committed or cached), without training one."""
    name = store.artifact_name("model", scale, key(scale, MODEL_FIELDS), ".pt")
    committed = paths.RESULTS / name
    return committed if committed.exists() else paths.cache_dir() / name


def evaluation(scale: Scale, into: Path | None = None, workers: int | None = None, *,
               progress: bool = True, journals: bool = False) -> Path:
    """The robot experiment of section V-D with the book's forward model: every method on
    every episode, with the floors, the oracle and the ablation (one file per episode,
    resumable).  `journals` keeps the Optuna studies of the episodes computed now in
    `<evaluation>/journals/` (`optimisers.study.journal_file`); results and key are the same."""
    from .experiment import evaluate

    ckpt = model(scale, into=into, progress=progress)

    def compute(work: Path) -> None:
        evaluate(scale, ckpt, work, workers=workers, progress=progress, journals=journals)

    return store.artifact("evaluation", scale, key(scale, EVAL_FIELDS), compute, into=into)


def existing_evaluation(scale: Scale) -> Path:
    """Where the evaluation for `scale` is (committed or cached, made or not), without
    computing it."""
    name = store.artifact_name("evaluation", scale, key(scale, EVAL_FIELDS))
    committed = paths.RESULTS / name
    return committed if committed.exists() else paths.cache_dir() / name


def seed_evaluation(scale: Scale, train_seed: int, into: Path | None = None,
                    workers: int | None = None) -> Path:
    """The robot experiment with the model trained with `train_seed` (same dataset, same
    episodes, same planner seeds), on the first `scale.seed_episodes` episodes, planners only."""
    from .experiment import evaluate

    if int(train_seed) == scale.seed:
        raise ValueError("the scale's own seed is the main evaluation: use evaluation(scale)")
    ckpt = model(scale, into=into, train_seed=train_seed)

    def compute(work: Path) -> None:
        evaluate(scale, ckpt, work, workers=workers, model_seed=int(train_seed), references=False,
                 ablation=False, n_episodes=min(scale.seed_episodes, scale.n_episodes))

    return store.artifact("evaluation", scale, key(scale, SEED_EVAL_FIELDS) +
                            _seed_suffix(scale, train_seed), compute, into=into)


def arch_evaluation(scale: Scale, arch: str, into: Path | None = None,
                    workers: int | None = None, *, progress: bool = True, methods=None,
                    kind: str = "evaluation", suffix: str = "") -> Path:
    """The planners of Table I with the forward model of another architecture (`arch`, e.g.
    "kin") trained on the same data, on the same first `scale.seed_episodes` episodes with
    the same planner seeds as the main evaluation; planners only, rows labelled `arch`.  It
    tells what a more accurate model buys the planners, beside the book's model.  `methods`
    (`episodes.Entry`s) plans with others instead, into an artifact of `kind` and `suffix`,
    also with the scale's own architecture (the W2^2 runs: `studies.objective.entries`)."""
    from .experiment import evaluate
    from .models import check_points_for

    check_points_for(arch, scale.mirror_average)  # an unknown architecture is refused by name
    if arch == scale.model_arch and methods is None:
        raise ValueError(f"{arch!r} is the scale's own architecture: use evaluation(scale)")
    other = scale.replace(model_arch=arch)
    ckpt = model(other, into=into, progress=progress)

    def compute(work: Path) -> None:
        evaluate(other, ckpt, work, workers=workers, model_label=arch, references=False,
                 ablation=False, n_episodes=min(scale.seed_episodes, scale.n_episodes),
                 progress=progress, **({} if methods is None else {"methods": methods}))

    return store.artifact(kind, other, key(other, SEED_EVAL_FIELDS), compute, suffix=suffix,
                          into=into)


def existing_arch_evaluations(scale: Scale, arch: str, kind: str = "evaluation",
                              suffix: str = "") -> list[Path]:
    """Every `arch_evaluation` of `arch` already made (committed, else cached; or of another
    `kind` and `suffix` with the same key), one per way its planners used the model: the
    scale's own `mirror_average` first, then averaged as points, then as trained; [] where
    none was run (the book shows a comparison only where it was run)."""
    found = []
    for mirror in dict.fromkeys((scale.mirror_average or None, "points", None)):
        other = scale.replace(model_arch=arch, mirror_average=mirror)
        path = store.find(kind, other, key(other, SEED_EVAL_FIELDS), suffix)
        if path is not None:
            found.append(path)
    return found


def as_trained_evaluations(scale: Scale) -> list[Path]:
    """Where a scale that plans with its model mirror-averaged has the evaluations planned
    with the same model as trained (main run, then each further seed's; committed, else
    cached): Table I's comparison of the two.  Only those already made, never computed; []
    for a scale that does not mirror-average, or where the main run is missing."""
    if not scale.mirror_average:
        return []
    plain = scale.replace(mirror_average=None)
    found = [store.find("evaluation", plain, key(plain, EVAL_FIELDS))]
    found += [store.find("evaluation", plain, key(plain, SEED_EVAL_FIELDS) +
                         _seed_suffix(plain, s)) for s in further_seeds(plain)]
    if found[0] is None:
        return []
    return [f for f in found if f is not None]


#: BBO and Ours planned on the simulator beside the learned model (`method_or_model.run`):
#: what the robot experiment's planners read (its episodes, its model, its planners' settings)
#: and the planners on the simulator's budget.
METHOD_FIELDS = EVAL_FIELDS + ("sim_trials", "m_sim", "sim_episodes", "spread_states")


def method_or_model(scale: Scale, into: Path | None = None, workers: int | None = None, *,
                    progress: bool = True) -> Path:
    """BBO and Ours with the simulator as their forward model, and with the book's model at
    the same budget, on the first `scale.sim_episodes` episodes of the robot experiment (one
    file per episode, resumable; `studies.method_or_model`)."""
    from .studies.method_or_model import run

    ckpt = model(scale, into=into, progress=progress)

    def compute(work: Path) -> None:
        run(scale, ckpt, work, workers=workers, progress=progress)

    return store.artifact("methodmodel", scale, key(scale, METHOD_FIELDS), compute, into=into)


#: The robot experiment under the paper's protocol on the simulator: what the main
#: evaluation reads, and how many episodes.
PROTOCOL_FIELDS = EVAL_FIELDS + ("protocol_episodes",)


def paper_protocol(scale: Scale, into: Path | None = None, workers: int | None = None, *,
                   progress: bool = True) -> Path:
    """The robot experiment as the paper ran it on hardware, here on the simulator: each
    method (the planners and the floors a rig can give) its own six random steps on each of
    the first `scale.protocol_episodes` episodes, the methods taking turns; no oracle and
    no ablation, as on a rig (`protocols.paper_episode`).  One file per episode, resumable."""
    from .experiment import evaluate

    ckpt = model(scale, into=into, progress=progress)

    def compute(work: Path) -> None:
        evaluate(scale, ckpt, work, workers=workers, progress=progress, protocol="paper",
                 n_episodes=min(scale.protocol_episodes, scale.n_episodes))

    return store.artifact("protocol", scale, key(scale, PROTOCOL_FIELDS), compute, into=into)


def evaluations(scale: Scale, into: Path | None = None, workers: int | None = None) -> list[Path]:
    """Every evaluation folder of the headline: the main one, then one per further seed of
    `scale.model_seeds`."""
    return [step() for step in evaluation_steps(scale, into, workers)]


def evaluation_steps(scale: Scale, into: Path | None = None, workers: int | None = None) -> list:
    """`evaluations(scale)` as one callable per folder, in order (for timing each)."""
    return [lambda: evaluation(scale, into=into, workers=workers)] + [
        lambda s=s: seed_evaluation(scale, s, into=into, workers=workers)
        for s in further_seeds(scale)]


def further_seeds(scale: Scale) -> list[int]:
    """The training seeds of `scale.model_seeds` other than the scale's own seed."""
    return [int(s) for s in scale.model_seeds if int(s) != scale.seed]


def evaluation_frame(scale: Scale, into: Path | None = None) -> tuple[pd.DataFrame, dict, dict]:
    """All rows of `evaluations(scale)` as one DataFrame (columns `model`, `model_seed`
    tell the runs apart), with the main run's images and arrays: (df, images, arrays)."""
    import pandas as pd

    from .experiment import load_evaluation

    folders = evaluations(scale, into=into)
    df, images, arrays = load_evaluation(folders[0])
    frames = [df] + [load_evaluation(f)[0] for f in folders[1:]]
    return pd.concat(frames, ignore_index=True), images, arrays


def existing_evaluations(scale: Scale) -> list[Path] | None:
    """The folders `evaluation_frame` reads where they already are (committed or cached), or
    None when one is not made yet; nothing is computed."""
    keys = [key(scale, EVAL_FIELDS)] + [key(scale, SEED_EVAL_FIELDS) + _seed_suffix(scale, s)
                                        for s in further_seeds(scale)]
    found = [store.find("evaluation", scale, k) for k in keys]
    return None if any(f is None for f in found) else found


def load_model(scale: Scale) -> tuple[Any, dict]:
    """(the forward model the planners of `scale` use, checkpoint meta): the scale's trained
    model, mirror-averaged when `scale.mirror_average` (`models.for_planning`)."""
    from .models import for_planning, load_checkpoint

    net, meta = load_checkpoint(model(scale))
    return for_planning(net, mirror_average=scale.mirror_average), meta


FIG3_FIELDS = PLAN_FIELDS + ("episode_steps", "target_step")
FIG_EPISODE_OFFSET = 100_000  # figure episodes are drawn apart from the robot experiment's


def _figure_episode(scale: Scale, index: int):
    from .episodes import make_episode
    from .rigfactory import make_rig

    return make_episode(make_rig(f"sim:{scale.sim_noise}"), scale, FIG_EPISODE_OFFSET + index)


def fig3_arrays(net, scale: Scale, n_cases: int, cases: list | None = None) -> tuple[dict, dict]:
    """Fig. 3 for `n_cases` episodes, stacked: target, image_t and, per method, the images,
    MSEs and loss histories of `figure_data.fig3_rows`.  `cases` gives the (I_t, J_t,
    I_target) of each instead of the simulator's figure episodes (a rig run's episodes)."""
    from . import figure_data

    if cases is None:
        eps = [_figure_episode(scale, k) for k in range(n_cases)]
        cases = [(e.image_t, e.joints_t, e.image_target) for e in eps]
        meta = {"episodes": [FIG_EPISODE_OFFSET + k for k in range(n_cases)]}
    else:
        cases = list(cases)[:n_cases]
        meta = {"episodes": list(range(len(cases)))}
    rows = figure_data.fig3_rows(net, cases, scale, seed=scale.seed)
    out = {"target": np.stack([r["target"] for r in rows]),
           "image_t": np.stack([r["image_t"] for r in rows]),
           "joints_t": np.stack([r["joints_t"] for r in rows])}
    for m in ("gradient", "gradient_dt"):
        for k in ("init_image", "init_mse", "image", "mse", "loss_history", "init_deg", "joints_deg",
                  "clipped"):
            out[f"{m}_{k}"] = np.stack([np.asarray(r[m][k]) for r in rows])
    for k in ("image", "mse", "best_value_history", "joints_deg"):
        out[f"bbo_{k}"] = np.stack([np.asarray(r["bbo"][k]) for r in rows])
    return out, meta


def noise_floor(scale: Scale) -> tuple[float, int]:
    """The simulator's noise floor under any forward model's MSE (`floors.noise_floor_mse`,
    8 repeats) at the scale's noise level and seed, over 40 states at full scale and 6 at
    quick -> (floor, states); measured once and kept in the cache, for every page that
    quotes it."""
    from .studies.floors import noise_floor_mse

    n_states = 40 if scale.name == "full" else 6

    def compute(work: Path) -> None:
        store.atomic_write_json(work, {"floor_mse": noise_floor_mse(
            scale.sim_noise, n_states=n_states, repeats=8, seed=scale.seed)})

    path = store.artifact("noise-floor", scale, key(scale, ("sim_noise", "seed")) + f"-{n_states}",
                          compute, suffix=".json")
    return float(json.loads(path.read_text())["floor_mse"]), n_states


def fig3_n_cases(scale: Scale) -> int:
    """How many episodes Fig. 3 shows by default: 6 at full scale, 2 at quick."""
    return 6 if scale.name == "full" else 2


def fig3(scale: Scale, into: Path | None = None, n_cases: int | None = None) -> Path:
    """Fig. 3: gradient vs gradient + distance transform vs BBO on a few episodes."""
    n_cases = n_cases or fig3_n_cases(scale)

    def compute(work: Path) -> None:
        net, _ = load_model(scale)
        arrays, meta = fig3_arrays(net, scale, n_cases)
        store.save_npz(work, arrays, {"scale": scale.to_dict(), **meta})

    return store.artifact("fig3", scale, key(scale, FIG3_FIELDS) + f"-{n_cases}", compute,
                            suffix=".npz", into=into)


def _fig4_one_start(job) -> dict:
    import torch

    from . import figure_data

    scale, si, run = job
    torch.set_num_threads(1)
    if run is None:
        net, _ = load_model(scale)
        target, target_joints, starts = figure_data.fig4_starts(scale, FIG_EPISODE_OFFSET + 50)
    else:
        net, _ = run.load_model(scale)
        target, target_joints, starts = run.fig4_starts(scale)
    d = figure_data.fig4_data(net, target, target_joints, [starts[si]], scale, seed=scale.seed + 1000 * si)
    return {"start": d["starts"][0], "ik": d["ik"], "target": d["target"],
            "target_joints": d["target_joints"], "delta_mm": d["delta_mm"]}


def fig4_arrays(scale: Scale, workers: int | None = None, run=None) -> tuple[dict, dict]:
    """Fig. 4's arrays, one start per worker; `run` (a `rigrun.RigRun`) takes the target and
    the starts from that rig run (`RigRun.fig4_starts`) and plans with its model."""
    import multiprocessing as mp

    jobs = [(scale, s, run) for s in range(scale.fig4_starts)]
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    if workers == 1:
        parts = [_fig4_one_start(j) for j in jobs]
    else:
        with mp.get_context("spawn").Pool(workers) as pool:
            parts = pool.map(_fig4_one_start, jobs)
    st = [p["start"] for p in parts]
    out = {"ik": parts[0]["ik"], "target": parts[0]["target"],
           "target_joints": parts[0]["target_joints"]}
    for k in ("image_t", "joints_t", "gradient_init", "gradient", "gradient_executed",
              "gradient_clipped", "gradient_mse", "bbo", "bbo_mse", "seconds_gradient", "seconds_bbo"):
        out[k] = np.stack([np.asarray(x[k]) for x in st])
    return out, {"delta_mm": parts[0]["delta_mm"], "runs": scale.fig4_runs,
                 "bbo_trials": scale.fig4_trials}


def fig4(scale: Scale, into: Path | None = None) -> Path:
    """Fig. 4: IK grid solutions, BBO and gradient solutions for several (I_t, J_t), one target."""

    def compute(work: Path) -> None:
        arrays, meta = fig4_arrays(scale)
        store.save_npz(work, arrays, {"scale": scale.to_dict(), **meta})

    return store.artifact("fig4", scale, key(scale, FIG4_FIELDS), compute, suffix=".npz",
                            into=into)


def fig5_arrays(net, scale: Scale, case: tuple) -> tuple[dict, dict]:
    """Fig. 5's arrays and meta for one (I_t, J_t, I_target)."""
    from . import figure_data

    image_t, joints_t, target = case
    d = figure_data.fig5_data(net, image_t, joints_t, target, scale, seed=scale.seed)
    study = d.pop("plan").study
    arrays = {k: np.asarray(v) for k, v in d.items()}
    arrays.update(image_t=image_t, joints_t=joints_t, target=target)
    return arrays, {"scale": scale.to_dict(), "optuna": study.user_attrs,
                    "n_trials": len(study.trials)}


def fig5(scale: Scale, into: Path | None = None) -> Path:
    """Fig. 5: one MOBBO study with sigma^2 in [0, 0.5], its Pareto front and inferred images."""

    def compute(work: Path) -> None:
        net, _ = load_model(scale)
        ep = _figure_episode(scale, 99)
        store.save_npz(work, *fig5_arrays(net, scale, (ep.image_t, ep.joints_t, ep.image_target)))

    return store.artifact("fig5", scale, key(scale, FIG5_FIELDS), compute, suffix=".npz",
                            into=into)


def reproduce(scale: Scale, into: Path | None = paths.RESULTS,
              timings: dict[str, float] | None = None) -> list[Path]:
    """Compute every result the book reads; with `into=data/results` also commit-ready,
    listed in the manifest, and stale committed results of this scale removed.

    `timings`, when given, receives each result's file name and the wall-clock seconds its
    step took, in the order made (the first model's include collecting its dataset; a result
    that is already there takes about none)."""
    steps = [lambda: model(scale, into=into)]
    steps += [lambda s=s: model(scale, into=into, train_seed=s) for s in further_seeds(scale)]
    steps += evaluation_steps(scale, into=into)
    steps += [lambda: method_or_model(scale, into=into), lambda: paper_protocol(scale, into=into)]
    steps += [lambda: fig3(scale, into=into), lambda: fig4(scale, into=into),
              lambda: fig5(scale, into=into)]
    produced = []
    for step in steps:
        t0 = time.perf_counter()
        produced.append(step())
        if timings is not None:
            timings[produced[-1].name] = time.perf_counter() - t0
    if into is not None and Path(into).resolve() == paths.RESULTS.resolve():
        store.remove_stale(kept_results(store.read_manifest(), {p.name for p in produced}, scale))
    return produced


def kept_results(manifest: dict, produced: set[str], scale: Scale) -> set[str]:
    """The committed results a `reproduce` of `scale` keeps: what it produced, everything of
    another scale, and the models and evaluations of another architecture (the comparison
    models of the Fig. 2 page, trained with `cablerepro train --arch`, and their Table I runs,
    `cablerepro evaluate --compare-arch`, which `reproduce` does not make), and the
    evaluations that planned with the model as trained where the scale mirror-averages it
    (or the other way round, or averaged otherwise): Table I's comparison of the two; and
    the runs with the W2^2 objective (`studies.objective.entries`, `cablerepro evaluate
    --objective w2`), which `reproduce` does not make either."""
    def comparison(entry: dict) -> bool:
        config = entry.get("config") or {}
        arch = config.get("model_arch", "paper")
        planned = config.get("mirror_average") or None  # None, True or "points"
        return (entry.get("kind") in ("model", "evaluation") and arch != scale.model_arch
                or entry.get("kind") == "evaluation" and planned != (scale.mirror_average or None)
                or entry.get("kind") == "objective")  # studies.objective.KIND

    return set(produced) | {n for n, e in manifest.items()
                            if e.get("scale") != scale.name or comparison(e)}
