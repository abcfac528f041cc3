"""`cablerepro collect`, `train`, `evaluate` and `reproduce`: the pipeline's steps."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from .. import dataset, experiment, models, paths, pipeline, train
from ..rigfactory import check_spec
from . import options

# --- collect -----------------------------------------------------------------------------


def _run_collect(args: Any) -> int:
    try:
        scale, spec = options.rig_of(args, options.scale_of(args))
        if args.out is None and spec is not None:
            raise dataset.DatasetError(f"--rig {spec} needs --out DIR (the cache holds simulated "
                                       "datasets only)")
        if args.out is None:  # the pipeline's dataset, which train and evaluate then find
            out = pipeline.dataset(scale, workers=args.workers, progress=not args.quiet)
        elif spec is None:
            out = dataset.collect(scale, scale.seed, args.out, rig="sim", workers=args.workers,
                                  progress=not args.quiet)
        else:
            kind, rest = check_spec(spec)
            rig, rig_options = (("real", {"calibration": str(Path(rest).resolve())})
                                if kind == "real" else (rest, {}))
            out = dataset.collect(scale, scale.seed, args.out, rig=rig, workers=args.workers,
                                  progress=not args.quiet, rig_options=rig_options)
    except (dataset.DatasetError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(out)
    return 0


def add_collect(sub: Any) -> None:
    """Register `cablerepro collect`."""
    p = sub.add_parser("collect", help="collect the dataset of section IV-B (resumable)",
                       description=dataset.__doc__.split("\n\n")[0])
    p.add_argument("--scale", required=True, choices=["quick", "full"])
    options.add_seed(p)
    p.add_argument("--out", default=None,
                   help="dataset directory (default: the scale's dataset in the cache, "
                   "data/cache/dataset-<scale>-<key>/, where train and evaluate look)")
    options.add_rig(p)
    p.add_argument("--workers", type=int, default=None,
                   help="processes for simulated chains (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_collect)


# --- train -------------------------------------------------------------------------------


def _run_train(args) -> int:
    scale = options.scale_of(args)
    if args.data and not args.out:
        print("error: --data needs --out (the default checkpoint is the one trained on the "
              "scale's own dataset)", file=sys.stderr)
        return 2
    if args.commit and (args.out or scale.seed != options.get_scale(args.scale).seed):
        print("error: --commit writes the pipeline's model of the default seed into "
              "data/results/; it takes no --out and no --seed", file=sys.stderr)
        return 2
    try:
        if args.out:
            data = Path(args.data) if args.data else pipeline.dataset(scale, progress=not args.quiet)
            path = train.train(scale, data, Path(args.out), device=args.device,
                               progress=not args.quiet, seed=scale.seed)
        else:  # the pipeline's model, trained on the pipeline's dataset (collected if missing)
            if pipeline.existing_model(scale).exists():
                print(f"already trained for this configuration: {pipeline.existing_model(scale)}",
                      file=sys.stderr)
            path = pipeline.model(scale, into=paths.RESULTS if args.commit else None,
                                  device=args.device, progress=not args.quiet)
    except FileNotFoundError as e:
        print(e, file=sys.stderr)
        return 1
    print(path)
    return 0


def add_train(sub) -> None:
    """Register `cablerepro train`."""
    p = sub.add_parser("train", help="train the forward model on a dataset (section II-A)")
    p.add_argument("--data", default=None,
                   help="dataset path (default: the scale's dataset, collected if missing)")
    p.add_argument("--out", default=None,
                   help="checkpoint path (default: the scale's model, "
                   "data/cache/model-<scale>-<key>.pt, where evaluate looks)")
    p.add_argument("--scale", default="full", choices=("quick", "full"))
    p.add_argument("--device", default=None, choices=("cpu", "cuda"),
                   help="default: cuda when available, else cpu")
    options.add_seed(p)
    p.add_argument("--arch", default=None, choices=sorted(models.ARCHITECTURES),
                   help="forward-model architecture (default: the scale's model_arch)")
    p.add_argument("--commit", action="store_true",
                   help="write the model into data/results/ and its manifest (copied from the "
                   "cache when already trained there)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_train)


# --- evaluate ----------------------------------------------------------------------------


#: `evaluate --mirror-average`: the value of `Scale.mirror_average` each choice stands for.
MIRROR_CHOICES = {"images": True, "points": "points", "off": None}


def _run_evaluate(args) -> int:
    try:
        scale, spec = options.rig_of(args, options.scale_of(args))
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if spec is not None:
        if not (args.model and args.out):
            raise SystemExit(f"evaluate --rig {spec} needs --model CHECKPOINT (trained on data "
                             "from that rig) and --out FOLDER")
        from ..rigfactory import make_rig

        with make_rig(spec) as rig:
            experiment.evaluate(scale, args.model, args.out, rig=rig, progress=not args.quiet,
                                journals=args.keep_journals, protocol=args.protocol)
        print(args.out)
        return 0
    if args.planner != "bbo" and not args.objective:
        raise SystemExit("evaluate --planner goes with --objective")
    if args.mirror_average is not None and not (args.compare_arch or args.objective):
        raise SystemExit("evaluate --mirror-average goes with --compare-arch or --objective: "
                         "the book's own runs plan as the scale says (Scale.mirror_average)")
    if args.mirror_average is not None:
        scale = scale.replace(mirror_average=MIRROR_CHOICES[args.mirror_average])
    if args.objective:
        if args.out or args.model or args.method_or_model or args.protocol:
            raise SystemExit("evaluate --objective takes neither --out, --model, "
                             "--method-or-model nor --protocol: it plans with the pipeline's "
                             "model (of --compare-arch's architecture where given)")
        try:
            from ..studies import objective

            arch = args.compare_arch or scale.model_arch
            out = pipeline.arch_evaluation(
                scale, arch, into=paths.RESULTS if args.commit else None, workers=args.workers,
                progress=not args.quiet, methods=objective.entries(scale, args.planner),
                kind=objective.KIND, suffix=objective.suffix(args.planner))
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(out)
        return 0
    if args.method_or_model:
        if args.out or args.model or args.compare_arch:
            raise SystemExit("evaluate --method-or-model takes neither --out, --model nor "
                             "--compare-arch: it plans with the pipeline's model and the "
                             "simulator on the scale's first sim_episodes episodes")
        out = pipeline.method_or_model(scale, into=paths.RESULTS if args.commit else None,
                                       workers=args.workers, progress=not args.quiet)
        print(out)
        return 0
    if args.compare_arch:
        if args.out or args.model:
            raise SystemExit("evaluate --compare-arch takes neither --out nor --model: it "
                             "evaluates the pipeline's model of that architecture")
        try:
            out = pipeline.arch_evaluation(scale, args.compare_arch,
                                           into=paths.RESULTS if args.commit else None,
                                           workers=args.workers, progress=not args.quiet)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(out)
        return 0
    if args.out:
        model_path = args.model or pipeline.model(scale, progress=not args.quiet)
        out = experiment.evaluate(scale, model_path, args.out, workers=args.workers,
                                  progress=not args.quiet, journals=args.keep_journals,
                                  protocol=args.protocol)
    elif args.model:
        print("error: --model needs --out (the default results are those of the scale's own "
              "model)", file=sys.stderr)
        return 2
    elif args.protocol == "paper":  # the pipeline's run of the paper's protocol
        out = pipeline.paper_protocol(scale, into=paths.RESULTS if args.commit else None,
                                      workers=args.workers, progress=not args.quiet)
    else:  # the pipeline's evaluation of the pipeline's model (each made if missing)
        out = pipeline.evaluation(scale, workers=args.workers, progress=not args.quiet,
                                  journals=args.keep_journals)
    print(out)
    return 0


def add_evaluate(sub) -> None:
    """Register `cablerepro evaluate`."""
    p = sub.add_parser("evaluate", help="the 150-episode robot experiment (section V-D)")
    p.add_argument("--scale", default="full", choices=("quick", "full"))
    options.add_seed(p)
    p.add_argument("--model", default=None,
                   help="checkpoint (default: the scale's model, trained if missing)")
    p.add_argument("--out", default=None, help="results folder (resumable; default: the "
                   "scale's evaluation in the cache, data/cache/evaluation-<scale>-<key>/)")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--compare-arch", default=None, choices=sorted(models.ARCHITECTURES),
                   help="the planners with the model of this architecture on the first "
                   "seed_episodes episodes (pipeline.arch_evaluation), for Table I's comparison")
    p.add_argument("--mirror-average", default=None, choices=sorted(MIRROR_CHOICES),
                   help="with --compare-arch or --objective: how the planners use the model (images: the "
                   "mean of its prediction and its mirror's; points: averaged as points, for "
                   "a model that predicts them; off: as trained; default: as the scale says)")
    p.add_argument("--objective", default=None, choices=("w2",),
                   help="BBO (or Ours: --planner) alone, with W2^2 (the EMD the book "
                   "evaluates with) as its objective instead of the pixel MSE, planning with "
                   "the pipeline's model "
                   "(of --compare-arch's architecture where given) on the first "
                   "seed_episodes episodes (studies.objective.entries)")
    p.add_argument("--planner", default="bbo", choices=("bbo", "ours"),
                   help="with --objective: the planner that scores with it (default: bbo; "
                   "ours takes m EMDs a trial)")
    p.add_argument("--method-or-model", action="store_true",
                   help="BBO and Ours with the simulator as their forward model beside the "
                   "model at their budget, on the first sim_episodes episodes "
                   "(pipeline.method_or_model; resumable)")
    p.add_argument("--protocol", default=None, choices=("paired", "paper"),
                   help="paired: every method executed from the episode's restored state (the "
                   "simulator's default); paper: each method its own six random steps, the "
                   "methods taking turns, as the paper ran it (the real rig's default and "
                   "only protocol).  Alone, --protocol paper runs the pipeline's study of it "
                   "on the simulator (the first protocol_episodes episodes)")
    p.add_argument("--commit", action="store_true",
                   help="with --compare-arch, --objective, --method-or-model or --protocol paper: compute "
                   "into data/results/ and list it in the manifest")
    options.add_rig(p)
    p.add_argument("--keep-journals", action="store_true",
                   help="keep each episode's BBO and Ours study as an Optuna journal in the "
                   "results folder (journals/episode-NNNN-METHOD.log, for `cablerepro "
                   "dashboard`; about 1 kB and 4 ms per trial) for the episodes run now; the "
                   "results and the cache key are the same")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_evaluate)


# --- reproduce ---------------------------------------------------------------------------


def _run_reproduce(args) -> int:
    scale = options.scale_of(args)
    if args.rig is not None:
        from ..rigrun import RigRun

        run = RigRun(args.rig)
        print(f"the rig run {run.name} in {run.folder}: collect, train, the robot experiment "
              "(the paper's protocol), then Figs. 3-5; each step continues where it stopped")
        for p in run.reproduce(scale, progress=not args.quiet):
            print(p)
        return 0
    if args.commit and scale.seed != options.get_scale(args.scale).seed:
        print(f"error: the committed results are those of the default seed "
              f"{options.get_scale(args.scale).seed}; add --no-commit to compute seed "
              f"{scale.seed} into the cache", file=sys.stderr)
        return 2
    timings: dict[str, float] = {}
    produced = pipeline.reproduce(scale, into=paths.RESULTS if args.commit else None,
                                  timings=timings)
    for p in produced:
        print(f"{p}  ({timings[p.name] / 60:.1f} min)")
    print(f"total: {sum(timings.values()) / 60:.1f} min")
    return 0


def add_reproduce(sub) -> None:
    """Register `cablerepro reproduce`."""
    p = sub.add_parser("reproduce", help="compute every result the book reads, from nothing")
    p.add_argument("--scale", default="full", choices=("quick", "full"))
    options.add_seed(p)
    p.add_argument("--no-commit", dest="commit", action="store_false",
                   help="compute into the cache instead of data/results/")
    p.add_argument("--rig", default=None, metavar="SPEC",
                   help="run the study on this rig instead ('real:rig.json'): its dataset, "
                        "model and robot experiment into data/rigs/<name>/, which "
                        "`make book RIG=SPEC` builds the book from")
    p.add_argument("--quiet", action="store_true", help="no progress bars (with --rig)")
    p.set_defaults(func=_run_reproduce)
