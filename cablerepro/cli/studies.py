"""`cablerepro ablation` and `sweep`: the studies beside the pipeline."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from .. import models, paths, pipeline, sweep
from . import options

# --- ablation ----------------------------------------------------------------------------


def _run_ablation(args) -> int:
    from ..studies import ablation

    scale = options.get_scale(args.scale, args.seed).replace(model_arch="kin", sim_noise=args.noise)
    out = Path(args.out) if args.out else paths.RESULTS / f"model-ablation-{scale.name}.json"
    if args.unseen_floor:
        print(ablation.record_unseen_floor(out, args.section or "unseen-state", seed=scale.seed))
        return 0
    try:
        variants = ablation.variants_for(args.checkpoint, args.arch, args.mirror_average,
                                         args.mirror_points)
        data = Path(args.data) if args.data else pipeline.dataset(scale, progress=not args.quiet)
        extra = (pipeline.extra_dataset(scale, args.extra_chains, progress=not args.quiet)
                 if args.extra_chains else None)
        path = ablation.ablation(scale, data, out, variants=variants, n_train=args.n_train,
                                 kin_epochs=args.kin_epochs, section=args.section,
                                 threads=args.threads, progress=not args.quiet,
                                 seed=scale.seed, extra_data=extra)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(path)
    return 0


def add_ablation(sub) -> None:
    """Register `cablerepro ablation`."""
    p = sub.add_parser(
        "ablation", help="the Fig. 2 page's forward-model comparisons (studies.ablation)",
        description="Train (or, with --checkpoint, only measure) forward-model variants on one "
        "split and write their validation MSE, noise-floor and mean-image ratios, training and "
        "decode times and block-artefact ratios into a JSON table, resumably.  Without --arch "
        "or --checkpoint: the screen of kin variants.  The book's tables: the screen "
        "(--n-train 2500 --kin-epochs 4); --section full --checkpoint paper=... kin=... "
        "unet=... frame=... --mirror-average unet frame; --section full-recipe-batch128 "
        "--checkpoint unet=... frame=... (earlier checkpoints of an architecture, trained "
        "with another recipe); --section scaling-zero-9999 --noise zero --arch kin; --section "
        "scaling-paper-30000 --arch paper --n-train 30000 --extra-chains 4 (and 100000 with "
        "--extra-chains 16: a chain depends only on the seed and its index, so the 4 chains "
        "are the 16's first).")
    p.add_argument("--scale", default="full", choices=("quick", "full"))
    options.add_seed(p)
    p.add_argument("--noise", default="default", choices=("zero", "default", "high"),
                   help="the simulator's noise level of the dataset (default: default)")
    p.add_argument("--data", default=None, help="dataset path (default: the scale's dataset at "
                   "that noise level, collected if missing)")
    p.add_argument("--out", default=None,
                   help="the JSON file (default: data/results/model-ablation-<scale>.json)")
    p.add_argument("--section", default=None,
                   help="write the table under this name (default: the file's top level)")
    p.add_argument("--arch", nargs="+", default=None, choices=sorted(models.ARCHITECTURES),
                   help="train these architectures at their default sizes")
    p.add_argument("--checkpoint", nargs="+", default=None, metavar="ARCH[, LABEL]=PATH[,PATH...]",
                   help="measure these trained checkpoints (same split) instead of training; "
                   "several files joined by commas make one row, their ensemble (the mean "
                   "prediction); a label after the architecture names a row of an earlier "
                   "design of it")
    p.add_argument("--mirror-average", nargs="+", default=None, metavar="ARCH",
                   help="also measure these rows (of --checkpoint or --arch) mirror-averaged: "
                   "the mean of the prediction and the mirror of the mirrored pair's "
                   "(models.MirrorAveraged)")
    p.add_argument("--mirror-points", nargs="+", default=None, metavar="ARCH",
                   help="also measure these rows (of an architecture that predicts points: "
                   "state) mirror-averaged as points: the mean of the predicted chain and the "
                   "mirror of the mirrored pair's, drawn once (MirrorAveraged, combine='points')")
    p.add_argument("--n-train", type=int, default=None, help="use only the first N training pairs")
    p.add_argument("--extra-chains", type=int, default=None, metavar="N",
                   help="append N further chains collected with the next seed to the training "
                   "pairs (pipeline.extra_dataset; for --n-train beyond the dataset's own)")
    p.add_argument("--kin-epochs", type=int, default=None, help="epochs of the kin variants")
    p.add_argument("--threads", type=int, default=None, help="CPU threads for training")
    p.add_argument("--unseen-floor", action="store_true",
                   help="train nothing: measure what the cable's state that I_t does not show "
                   "costs (floors.unseen_state_floor) into --section (default unseen-state)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_ablation)


# --- sweep -------------------------------------------------------------------------------


def sweep_cells(args: Any) -> list[sweep.Cell]:
    """The grid the options of `cablerepro sweep` name."""
    scale = options.scale_of(args)
    seeds = args.train_seeds if args.train_seeds is not None else scale.model_seeds
    return sweep.grid(scale, sim_noise=args.noise, train_seeds=seeds, n_chains=args.n_chains,
                      frames_per_chain=args.frames_per_chain, n_episodes=args.n_episodes)


def _run_sweep(args: Any) -> int:
    try:
        cells = sweep_cells(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.list:
        for c in cells:
            where = c.find()
            print(f"{c.name}  {' '.join(f'{k}={v}' for k, v in c.params().items())}  "
                  f"{'done' if where else 'missing'}")
        return 0
    n_found = sum(c.find() is not None for c in cells)
    where = args.scheduler or f"a local cluster of {args.workers or os.cpu_count()} worker(s)"
    rest = f"computing the rest on {where}" if n_found < len(cells) else "nothing to compute"
    print(f"{len(cells)} cell(s), {n_found} in the store; {rest}", file=sys.stderr)

    def report(summary: dict, done: int, total: int) -> None:
        w2 = ", ".join(f"{m} {d['emd_target_robot_w2_mean']:.0f}"
                       for m, d in summary["methods"].items())
        print(f"[{done}/{total}] {summary['cell']}: val MSE {summary['val_mse']:.5f}; mean W2 "
              f"target-robot (mm^2) {w2}", file=sys.stderr)

    result = sweep.run(cells, scheduler=args.scheduler, n_workers=args.workers, out=args.out,
                       on_cell=report)
    print(result.path)
    return 0


def add_sweep(sub) -> None:
    """Register `cablerepro sweep`."""
    p = sub.add_parser("sweep", help="a grid over noise, training seed, data size and episodes, "
                       "computed by Dask (resumable)", description=sweep.__doc__.split("\n\n")[0])
    p.add_argument("--scale", default="quick", choices=("quick", "full"),
                   help="the configuration every cell starts from (default quick)")
    options.add_seed(p)
    p.add_argument("--noise", type=options.list_of(str), default=None,
                   help="simulator uncertainty levels, e.g. zero,default,high (default: the scale's)")
    p.add_argument("--train-seeds", type=options.list_of(int), default=None,
                   help="training seeds of the model, e.g. 0,1,2 (default: the scale's model_seeds)")
    p.add_argument("--n-chains", type=options.list_of(int), default=None,
                   help="collection chains (default: the scale's)")
    p.add_argument("--frames-per-chain", type=options.list_of(int), default=None,
                   help="frames per chain (default: the scale's)")
    p.add_argument("--n-episodes", type=options.list_of(int), default=None,
                   help="episodes of the robot experiment (default: the scale's)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--scheduler", default=None, help="address of a running Dask scheduler "
                   "(tcp://HOST:PORT) instead of a local cluster; its workers need this package "
                   "and the same cache folder (CABLEREPRO_CACHE)")
    p.add_argument("--out", default=None, help="the table (CSV; default: the cache's "
                   "sweep-<scale>-<hash>.csv)")
    p.add_argument("--list", action="store_true", help="list the cells and whether each is done")
    p.set_defaults(func=_run_sweep)
