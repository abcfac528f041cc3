"""A sweep: a grid of configurations around one scale, each cell an artifact of the store,
computed by Dask distributed (a `LocalCluster` on loopback, or any scheduler).

A cell is the scale with the fields of `GRID_FIELDS` replaced (the simulator's uncertainty
`sim_noise`, the data size `n_chains` x `frames_per_chain`, the number of episodes
`n_episodes`) and a training seed.  Its artifact `sweep-<scale>-<key>-s<seed>/` holds

- `episodes/`: the robot experiment of the planners (`experiment.evaluate` with
  `references=False, ablation=False`) with the model trained with that seed on that data, one
  file per episode;
- `summary.json`: the model's validation MSE (the loss of eq. 1 on the held-out pairs) and,
  per method, the EMDs of Table I (`SUMMARY_EMDS`) and the plan times.

Why the planners only, not `pipeline.evaluation`: the floors and the oracle do not depend on
the model (they change with the noise and the episodes, which the cell already names), the
oracle costs a sixth of a full evaluation, and the ablation re-runs every plan under the other
noise levels, which the sweep varies directly.  And `pipeline.evaluation` exists for the
scale's own seed only (`seed_evaluation` runs the first `seed_episodes` episodes), while a cell
evaluates every training seed on the same `n_episodes` episodes.

The dataset and the model of a cell are the pipeline's own artifacts (`pipeline.dataset`,
`pipeline.model`), shared with the book and between cells.  The graph has one task per
dataset, one per model (after its dataset) and one per cell (after its model), so no two tasks
compute the same artifact at once.  Cells already in the store are not submitted: a rerun
computes nothing, and an interrupted sweep resumes from the `.partial` folders the store
keeps (a worker that dies mid-task has its task run again elsewhere, from there).

The results gather into one table, a row per cell (`table`, written as CSV with the store's
atomic writer); columns ending in `_s` are timings, everything else is a result.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import os
import uuid
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from . import paths, pipeline, store
from .config import Scale
from .paper import TABLE1_METHODS, TABLE1_THRESHOLDS
from .simd import pinned_children

if TYPE_CHECKING:
    import pandas as pd

KIND = "sweep"
#: The Scale fields a sweep varies (besides the training seed).
GRID_FIELDS = ("sim_noise", "n_chains", "frames_per_chain", "n_episodes")
#: What a cell's result depends on (with its training seed): the planning configuration and
#: the episodes.
CELL_FIELDS = pipeline.PLAN_FIELDS + ("n_episodes", "episode_steps", "target_step")
SUMMARY = "summary.json"
EPISODES = "episodes"
#: The EMDs of Table I summarised per method (W2^2 in mm^2, between target and robot image and
#: between target and inferred image): the mean with NaN (no cable in an image) left out, the
#: share at or below each of Table I's thresholds with NaN a miss, and the number of NaN.
SUMMARY_EMDS = ("emd_target_robot_w2", "emd_target_inferred_w2")


@dataclass(frozen=True)
class Cell:
    """One configuration of the grid: a scale and the seed its model is trained with."""

    scale: Scale
    train_seed: int

    @property
    def key(self) -> str:
        return f"{pipeline.key(self.scale, CELL_FIELDS)}-s{int(self.train_seed)}"

    @property
    def name(self) -> str:
        return store.artifact_name(KIND, self.scale, self.key)

    @property
    def dataset_name(self) -> str:
        return store.artifact_name("dataset", self.scale, pipeline.key(self.scale, pipeline.DATA_FIELDS))

    @property
    def model_name(self) -> str:
        return store.artifact_name("model", self.scale, pipeline.model_key(self.scale, self.train_seed),
                                   ".pt")

    def params(self) -> dict:
        """The cell's coordinates in the grid."""
        s = self.scale
        return {**{f: getattr(s, f) for f in GRID_FIELDS}, "n_pairs": s.n_pairs,
                "train_seed": int(self.train_seed)}

    def find(self) -> Path | None:
        """The cell's artifact when it is in the store, else None."""
        return store.find(KIND, self.scale, self.key)


def grid(base: Scale, *, sim_noise: Iterable[str] | None = None,
         train_seeds: Iterable[int] | None = None, n_chains: Iterable[int] | None = None,
         frames_per_chain: Iterable[int] | None = None,
         n_episodes: Iterable[int] | None = None) -> list[Cell]:
    """Every combination of the given values (an axis not given keeps `base`'s value; the
    training seeds default to `base.seed`), in order, without repeats."""
    from .simconfig import NOISE_LEVELS

    axes = {"sim_noise": sim_noise, "n_chains": n_chains, "frames_per_chain": frames_per_chain,
            "n_episodes": n_episodes}
    axes = {k: tuple(dict.fromkeys(v)) if v is not None else (getattr(base, k),)
            for k, v in axes.items()}
    seeds = tuple(dict.fromkeys(int(s) for s in train_seeds)) if train_seeds is not None \
        else (base.seed,)
    if not seeds or not all(axes.values()):
        raise ValueError("every axis of the grid needs at least one value")
    for noise in axes["sim_noise"]:
        if noise not in NOISE_LEVELS:
            raise ValueError(f"unknown noise level {noise!r}; choose from {NOISE_LEVELS}")
    for name in ("n_chains", "frames_per_chain", "n_episodes"):
        if any(not isinstance(v, int) or v < 1 for v in axes[name]):
            raise ValueError(f"{name} must be positive integers, got {axes[name]}")
    if any(s < 0 for s in seeds):
        raise ValueError(f"training seeds must be non-negative, got {seeds}")
    cells = []
    for values in itertools.product(*axes.values()):
        scale = base.replace(**dict(zip(axes, values, strict=True)))
        if scale.n_pairs <= scale.n_val_pairs:
            raise ValueError(f"{scale.n_chains} chain(s) of {scale.frames_per_chain} frames give "
                             f"{scale.n_pairs} pairs, not more than the {scale.n_val_pairs} "
                             "validation pairs")
        cells += [Cell(scale, s) for s in seeds]
    return list({c.name: c for c in cells}.values())


# --------------------------------------------------------------------------- the tasks
# Run on the workers.  Each names the cache folder of the process that made the graph, so a
# cluster of other machines writes to the same (shared) folder.


def _use_cache(cache: str | None) -> None:
    if cache:
        os.environ["CABLEREPRO_CACHE"] = cache


def dataset_task(scale: Scale, cache: str | None = None) -> str:
    """The cell's dataset (`pipeline.dataset`), collected in this process."""
    _use_cache(cache)
    return str(pipeline.dataset(scale, workers=1, progress=False))


def model_task(scale: Scale, train_seed: int, cache: str | None = None, _dataset=None) -> str:
    """The cell's model (`pipeline.model` with `train_seed`); `_dataset` orders it after its
    dataset's task."""
    _use_cache(cache)
    return str(pipeline.model(scale, train_seed=int(train_seed), progress=False))


def summarise(cell: Cell, model_path: str | Path, episodes: str | Path) -> dict:
    """The summary of a cell's evaluation folder and model."""
    import numpy as np

    from .experiment import load_evaluation
    from .models import load_checkpoint

    df, _, _ = load_evaluation(episodes, cell.scale.n_episodes)
    _, meta = load_checkpoint(model_path)
    extra = meta.get("extra", {})
    methods = {}
    for m in TABLE1_METHODS:
        rows = df[df.method == m]
        d = {}
        for col in SUMMARY_EMDS:
            x = rows[col].to_numpy(np.float64)
            d[f"{col}_mean"] = float(np.nanmean(x)) if np.isfinite(x).any() else float("nan")
            for t in TABLE1_THRESHOLDS:  # as Table I: the share (%) at or below, NaN a miss
                d[f"{col}_le{t:g}"] = float(np.mean(np.nan_to_num(x, nan=np.inf) <= t) * 100.0)
            d[f"{col}_nan"] = int(np.sum(~np.isfinite(x)))  # no cable in an image
        d["plan_mse_mean"] = float(np.mean(rows["plan_mse"]))
        d["clipped_share"] = float(np.mean(rows["clipped"]))
        d["plan_s"] = float(np.mean(rows["plan_s"]))
        methods[m] = d
    return {"cell": cell.name, **cell.params(), "model": Path(model_path).name,
            "val_mse": float(extra["best_val_loss"]), "n_train": int(extra["n_train"]),
            "n_val": int(extra["n_val"]), "best_epoch": int(extra["best_epoch"]),
            "train_s": float(extra["seconds"]), "methods": methods}


def cell_task(cell: Cell, cache: str | None = None, model_path: str | None = None) -> dict:
    """The cell's artifact (computed, or resumed from its `.partial` folder), as its summary."""
    from .experiment import evaluate

    _use_cache(cache)
    model_path = model_path or str(pipeline.model(cell.scale, train_seed=cell.train_seed,
                                                  progress=False))

    def compute(work: Path) -> None:
        evaluate(cell.scale, model_path, work / EPISODES, workers=1, progress=False,
                 model_seed=int(cell.train_seed), references=False, ablation=False)
        store.atomic_write_json(work / SUMMARY, summarise(cell, model_path, work / EPISODES))

    path = store.artifact(KIND, cell.scale, cell.key, compute)
    return read_summary(path)


def read_summary(path: str | Path) -> dict:
    return json.loads((Path(path) / SUMMARY).read_text())


# --------------------------------------------------------------------------- the run


@dataclass
class SweepResult:
    table: object  # pandas.DataFrame, one row per cell in grid order
    path: Path | None  # where the table was written
    computed: list[str] = field(default_factory=list)  # cells computed by this run
    found: list[str] = field(default_factory=list)  # cells that were in the store already


def table(summaries: list[dict]) -> pd.DataFrame:
    """One row per summary: the grid's coordinates, the model's figures and, per method,
    `<method>_<figure>`."""
    import pandas as pd

    lead = ("cell", *GRID_FIELDS, "n_pairs", "train_seed", "model", "val_mse", "n_train", "n_val",
            "best_epoch", "train_s")
    rows = []
    for s in summaries:
        row = {k: s[k] for k in lead if k in s}
        row.update({k: v for k, v in s.items() if k not in row and k != "methods"})
        for m in (*TABLE1_METHODS, *sorted(set(s["methods"]) - set(TABLE1_METHODS))):
            row.update({f"{m}_{k}": v for k, v in s["methods"].get(m, {}).items()})
        rows.append(row)
    return pd.DataFrame(rows)


def default_table_path(cells: list[Cell]) -> Path:
    """`<cache>/sweep-<scale>-<hash of the cells>.csv`."""
    h = hashlib.sha256("\n".join(c.name for c in cells).encode()).hexdigest()[:12]
    return paths.cache_dir() / f"{KIND}-{cells[0].scale.name}-{h}.csv"


@contextlib.contextmanager
def connect(client=None, scheduler: str | None = None, n_workers: int | None = None,
            threads_per_worker: int = 1) -> Iterator:
    """A Dask client: `client` itself, one connected to `scheduler`, or one of a new
    `LocalCluster` of `n_workers` processes (default: one per core) on loopback."""
    if client is not None:
        yield client
        return
    from distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler) as c:
            yield c
        return
    # its workers (also one restarted after a crash) keep numpy to AVX2's kernels, as the
    # collection's own workers do (`cablerepro.simd`): they are daemonic and start none
    with pinned_children(), LocalCluster(
            n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=threads_per_worker,
            processes=True, host="127.0.0.1", dashboard_address=None) as cluster, \
            Client(cluster) as c:
        yield c


def submit(client, cells: list[Cell], cache: str | None = None) -> dict:
    """Submit the graph of `cells` (datasets, models, cells): {cell name: future}."""
    run = uuid.uuid4().hex[:8]  # keys of this run only: a shared scheduler never mixes runs
    datasets, models, futures = {}, {}, {}
    for c in cells:
        if c.dataset_name not in datasets:
            datasets[c.dataset_name] = client.submit(dataset_task, c.scale, cache,
                                                     key=f"{c.dataset_name}-{run}")
        if c.model_name not in models:
            models[c.model_name] = client.submit(model_task, c.scale, c.train_seed, cache,
                                                 datasets[c.dataset_name],
                                                 key=f"{c.model_name}-{run}")
        futures[c.name] = client.submit(cell_task, c, cache, models[c.model_name],
                                        key=f"{c.name}-{run}")
    return futures


def run(cells: list[Cell], *, client=None, scheduler: str | None = None,
        n_workers: int | None = None, out: str | Path | None = None, write: bool = True,
        on_cell: Callable[[dict, int, int], None] | None = None) -> SweepResult:
    """Compute the cells not yet in the store (on `client`, on `scheduler`, or on a new
    `LocalCluster` of `n_workers`), then gather every cell's summary into one table, written
    to `out` (default: `default_table_path(cells)`) unless `write` is false.  `on_cell(summary,
    done, total)` is called as each computed cell completes.  No cluster is started when
    every cell is in the store."""
    from distributed import as_completed

    if not cells:
        raise ValueError("the grid has no cells")
    cache = str(paths.cache_dir())
    todo = [c for c in cells if c.find() is None]
    found = [c.name for c in cells if c.find() is not None]
    if todo:
        with connect(client, scheduler, n_workers) as cl:
            futures = submit(cl, todo, cache)
            for done, fut in enumerate(as_completed(list(futures.values())), 1):
                summary = fut.result()
                if on_cell is not None:
                    on_cell(summary, done, len(todo))
    frame = table([read_summary(c.find()) for c in cells])
    path = None
    if write:
        path = Path(out) if out is not None else default_table_path(cells)
        store.atomic_write_text(path, frame.to_csv(index=False))
    return SweepResult(frame, path, computed=[c.name for c in todo], found=found)
