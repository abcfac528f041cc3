"""Every expensive result the book reads, computed on demand and cached by configuration.

`dataset(scale)` -> `model(scale)` -> `evaluation(scale)` and the figure studies; each is an
artifact of `cablerepro.results` keyed by exactly the configuration values it depends on.
`reproduce(scale, into=data/results)` makes all of them from nothing.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from . import paths, results
from .config import Scale

DATA_FIELDS = ("n_chains", "frames_per_chain", "sim_noise", "seed")
MODEL_FIELDS = DATA_FIELDS + ("n_val_pairs", "epochs", "batch_size", "lr", "patience")
PLAN_FIELDS = MODEL_FIELDS + ("n_trials", "m_samples", "sigma2_robot", "bbo_range", "grad_steps",
                              "grad_lr")
EVAL_FIELDS = PLAN_FIELDS + ("n_episodes", "episode_steps", "target_step")
FIG5_FIELDS = PLAN_FIELDS + ("episode_steps", "target_step", "fig5_runs", "fig5_starts", "fig5_trials")
FIG6_FIELDS = PLAN_FIELDS + ("episode_steps", "target_step", "sigma2_pareto")


def dataset(scale: Scale, into: Path | None = None) -> Path:
    """The collected dataset of section IV-B (never committed: it regenerates in minutes)."""
    from .dataset import collect

    def compute(work: Path) -> None:
        collect(scale, scale.seed, work, rig="sim")

    return results.artifact("dataset", scale, scale.key(*DATA_FIELDS), compute, into=None)


def model(scale: Scale, into: Path | None = None) -> Path:
    """The trained forward model (section III-C), as a checkpoint file."""
    from .train import train

    def compute(work: Path) -> None:
        train(scale, dataset(scale), work, seed=scale.seed)

    return results.artifact("model", scale, scale.key(*MODEL_FIELDS), compute, suffix=".pt",
                            into=into)


def evaluation_work_path(scale: Scale) -> Path:
    name = results.artifact_name("evaluation", scale, scale.key(*EVAL_FIELDS))
    return paths.cache_dir() / (name + ".partial")


def evaluation(scale: Scale, into: Path | None = None, workers: int | None = None) -> Path:
    """The robot experiment of section V-D: one file per episode (resumable)."""
    from .experiment import evaluate

    ckpt = model(scale, into=into)

    def compute(work: Path) -> None:
        evaluate(scale, ckpt, work, workers=workers)

    return results.artifact("evaluation", scale, scale.key(*EVAL_FIELDS), compute, into=into)


def load_model(scale: Scale):
    from .model import load_checkpoint

    net, meta = load_checkpoint(model(scale))
    net.eval()
    return net, meta


def _save_npz(work: Path, arrays: dict, meta: dict) -> None:
    arrays = dict(arrays)
    arrays["meta"] = np.frombuffer(json.dumps(meta, default=str).encode(), np.uint8)
    tmp = work.with_name(work.name + ".tmp.npz")
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, work)


def load_npz(path: Path) -> tuple[dict, dict]:
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
        meta = json.loads(z["meta"].tobytes().decode()) if "meta" in z.files else {}
    return arrays, meta


def fig5(scale: Scale, into: Path | None = None) -> Path:
    """Fig. 5: IK grid solutions, BBO and gradient solutions for several (I_t, J_t), one target."""
    from . import figures

    net, _ = load_model(scale)

    def compute(work: Path) -> None:
        arrays, meta = figures.fig5_compute(net, scale)
        _save_npz(work, arrays, meta)

    return results.artifact("fig5", scale, scale.key(*FIG5_FIELDS), compute, suffix=".npz",
                            into=into)


def fig6(scale: Scale, into: Path | None = None) -> Path:
    """Fig. 6: one MOBBO study with sigma^2 in [0, 0.5], its Pareto front and inferred images."""
    from . import figures

    net, _ = load_model(scale)

    def compute(work: Path) -> None:
        arrays, meta = figures.fig6_compute(net, scale)
        _save_npz(work, arrays, meta)

    return results.artifact("fig6", scale, scale.key(*FIG6_FIELDS), compute, suffix=".npz",
                            into=into)


def reproduce(scale: Scale, into: Path | None = paths.RESULTS) -> list[Path]:
    """Compute every result the book reads; with `into=data/results` also commit-ready,
    listed in the manifest, and stale committed results of this scale removed."""
    produced = [model(scale, into=into), evaluation(scale, into=into), fig5(scale, into=into),
                fig6(scale, into=into)]
    if into is not None and Path(into).resolve() == paths.RESULTS.resolve():
        keep = {p.name for p in produced}
        keep |= {n for n, e in results.read_manifest().items() if e["scale"] != scale.name}
        results.remove_stale(keep)
    return produced
