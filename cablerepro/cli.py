"""The `cablerepro` command: every subcommand's parser and the function it runs.

This module and `cablerepro.bench` are the command layer: they import the domain modules,
and no domain module imports them (or argparse).

    cablerepro collect    the dataset of section IV-B (resumable)
    cablerepro train      the forward model of section II-A
    cablerepro evaluate   the robot experiment of section V-D
    cablerepro reproduce  every result the book reads, from nothing
    cablerepro bench      benchmarks that print figures
    cablerepro calibrate  the real rig's calibration file
    cablerepro arm        arm-only steps of the real rig (direction check, reboot)
    cablerepro sweep      a grid of configurations computed by Dask, each cell in the store
    cablerepro lab        JupyterLab on the book's notebooks (what `make lab` runs)
    cablerepro dashboard  optuna-dashboard on the Optuna journal of one plan
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from . import bench, dataset, experiment, paths, pipeline, servers, sweep, train
from .config import Scale, get_scale
from .kinematics import JointTargetError
from .real import armcli
from .real import calibrate as real_calibrate
from .real.calibration import CalibrationError
from .real.camera import CameraError
from .real.dynamixel import DEFAULT_BAUD, DEFAULT_PORT, DynamixelError
from .real.rig import RigFaultError


def scale_of(args: Any) -> Scale:
    """The scale `--scale` names, with `--seed` (when given) as its seed and `--arch` (when
    given) as its forward-model architecture."""
    scale = get_scale(args.scale, getattr(args, "seed", None))
    arch = getattr(args, "arch", None)
    return scale if arch is None else scale.replace(model_arch=arch)


def _add_seed(p: Any) -> None:
    p.add_argument("--seed", type=int, default=None,
                   help="the seed of every random draw (default: the scale's, 0); part of every "
                   "cache key and recorded in every artifact")


# --- collect -----------------------------------------------------------------------------


def _cli_collect(args: Any) -> int:
    try:
        scale = scale_of(args)
        options: dict = {}
        if args.rig == "real":
            if not args.calibration:
                raise dataset.DatasetError("--rig real needs --calibration FILE")
            if not args.out:
                raise dataset.DatasetError("--rig real needs --out DIR (the cache holds simulated "
                                           "datasets only)")
            options["calibration"] = str(Path(args.calibration).resolve())
        elif args.calibration:
            raise dataset.DatasetError("--calibration is only for --rig real")
        if args.out is None:  # the pipeline's dataset, which train and evaluate then find
            out = pipeline.dataset(scale, workers=args.workers, progress=not args.quiet)
        else:
            out = dataset.collect(scale, scale.seed, args.out, rig=args.rig, workers=args.workers,
                                  progress=not args.quiet, rig_options=options)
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
    _add_seed(p)
    p.add_argument("--out", default=None,
                   help="dataset directory (default: the scale's dataset in the cache, "
                   "data/cache/dataset-<scale>-<key>/, where train and evaluate look)")
    p.add_argument("--rig", choices=["sim", "real"], default="sim")
    p.add_argument("--calibration", default=None, help="calibration file of the real rig")
    p.add_argument("--workers", type=int, default=None,
                   help="processes for simulated chains (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cli_collect)


# --- train -------------------------------------------------------------------------------


def _train_cli(args) -> int:
    scale = scale_of(args)
    if args.data and not args.out:
        print("error: --data needs --out (the default checkpoint is the one trained on the "
              "scale's own dataset)", file=sys.stderr)
        return 2
    if args.commit and (args.out or scale.seed != get_scale(args.scale).seed):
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
    _add_seed(p)
    p.add_argument("--arch", default=None, choices=("kin", "paper", "unet", "frame"),
                   help="forward-model architecture (default: the scale's model_arch)")
    p.add_argument("--commit", action="store_true",
                   help="write the model into data/results/ and its manifest (copied from the "
                   "cache when already trained there)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train_cli)


# --- ablation ----------------------------------------------------------------------------


def parse_checkpoints(items: list[str]) -> list[tuple[str, list[Path]]]:
    """`ARCH=PATH[,PATH...]` items -> (row name, files): one file makes the row ARCH, several
    the row "ARCH, ensemble of N" (their `model.Ensemble`); a clear error for a bad item, an
    unknown architecture, a row named twice or a missing file."""
    from .model import ARCHS

    out: list[tuple[str, list[Path]]] = []
    for item in items:
        arch, sep, given = item.partition("=")
        given = given.split(",") if given else []
        if not sep or not arch or not given or not all(given):
            raise ValueError(f"--checkpoint takes ARCH=PATH[,PATH...], got {item!r}")
        files = [Path(f) for f in given]
        if arch not in ARCHS:
            raise ValueError(f"--checkpoint {item!r}: unknown architecture {arch!r}; "
                             f"choose one of {sorted(ARCHS)}")
        name = arch if len(files) == 1 else f"{arch}, ensemble of {len(files)}"
        if name in {n for n, _ in out}:
            raise ValueError(f"--checkpoint names the row {name!r} twice")
        for f in files:
            if not f.is_file():
                raise ValueError(f"--checkpoint {item!r}: no file at {f}")
        out.append((name, files))
    return out


def _checkpoint_rows(checkpoints: list[tuple[str, list[Path]]]) -> list[dict]:
    from .model import ARCHS

    rows = []
    for name, files in checkpoints:
        arch = name.split(",")[0]
        change = (ARCHS[arch] if len(files) == 1 else
                  f"the mean prediction of {len(files)} {arch} models trained alike (other "
                  f"seeds): {', '.join(f.name for f in files)}")
        rows.append({"variant": name, "change": change,
                     "checkpoint": str(files[0]) if len(files) == 1 else [str(f) for f in files]})
    return rows


def _mirror_rows(variants: list[dict] | None, archs: list[str]) -> list[dict] | None:
    """`variants` and, after each row of an architecture in `archs`, the same made
    mirror-averaged (`model.MirrorAveraged`); a clear error for an architecture that has no
    row."""
    if not archs:
        return variants
    have = [v["variant"] for v in variants or []]
    missing = [a for a in archs if a not in {h.split(",")[0] for h in have}]
    if missing:
        raise ValueError(f"--mirror-average {' '.join(missing)}: no such row; it averages rows "
                         f"given by --checkpoint or --arch ({', '.join(have) or 'none given'})")
    out = []
    for v in variants:
        out.append(v)
        if v["variant"].split(",")[0] in archs:
            out.append({**v, "variant": f"{v['variant']}, mirror-averaged", "mirror_average": True,
                        "change": f"{v['variant']}'s weights, each prediction averaged with the "
                        "mirror of its prediction for the mirrored pair (the rig's symmetry, "
                        "exact; twice the decode)"})
    return out


def _ablation_cli(args) -> int:
    from .model import ARCHS

    scale = get_scale(args.scale, args.seed).replace(model_arch="kin", sim_noise=args.noise)
    if args.unseen_floor:
        out = Path(args.out) if args.out else paths.RESULTS / f"model-ablation-{scale.name}.json"
        print(train.record_unseen_floor(out, args.section or "unseen-state", seed=scale.seed))
        return 0
    try:
        checkpoints = parse_checkpoints(args.checkpoint or [])
        if checkpoints and args.arch:
            raise ValueError("give --checkpoint or --arch, not both")
        variants = None  # the screen: `train.ablation_variants()`
        if checkpoints:
            variants = _checkpoint_rows(checkpoints)
        elif args.arch:
            variants = [{"variant": a, "change": ARCHS[a], "scale": {"model_arch": a}, "config": None}
                        for a in args.arch]
        variants = _mirror_rows(variants, args.mirror_average or [])
        data = Path(args.data) if args.data else pipeline.dataset(scale, progress=not args.quiet)
        extra = (pipeline.extra_dataset(scale, args.extra_chains, progress=not args.quiet)
                 if args.extra_chains else None)
        out = Path(args.out) if args.out else paths.RESULTS / f"model-ablation-{scale.name}.json"
        path = train.ablation(scale, data, out, variants=variants, n_train=args.n_train,
                              kin_epochs=args.kin_epochs, section=args.section,
                              threads=args.threads, progress=not args.quiet, seed=scale.seed,
                              extra_data=extra)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(path)
    return 0


def add_ablation(sub) -> None:
    """Register `cablerepro ablation`."""
    p = sub.add_parser(
        "ablation", help="the Fig. 2 page's forward-model comparisons (train.ablation)",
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
    _add_seed(p)
    p.add_argument("--noise", default="default", choices=("zero", "default", "high"),
                   help="the simulator's noise level of the dataset (default: default)")
    p.add_argument("--data", default=None, help="dataset path (default: the scale's dataset at "
                   "that noise level, collected if missing)")
    p.add_argument("--out", default=None,
                   help="the JSON file (default: data/results/model-ablation-<scale>.json)")
    p.add_argument("--section", default=None,
                   help="write the table under this name (default: the file's top level)")
    p.add_argument("--arch", nargs="+", default=None, choices=("kin", "paper", "unet", "frame"),
                   help="train these architectures at their default sizes")
    p.add_argument("--checkpoint", nargs="+", default=None, metavar="ARCH=PATH[,PATH...]",
                   help="measure these trained checkpoints (same split) instead of training; "
                   "several files joined by commas make one row, their ensemble (the mean "
                   "prediction)")
    p.add_argument("--mirror-average", nargs="+", default=None, metavar="ARCH",
                   help="also measure these rows (of --checkpoint or --arch) mirror-averaged: "
                   "the mean of the prediction and the mirror of the mirrored pair's "
                   "(model.MirrorAveraged)")
    p.add_argument("--n-train", type=int, default=None, help="use only the first N training pairs")
    p.add_argument("--extra-chains", type=int, default=None, metavar="N",
                   help="append N further chains collected with the next seed to the training "
                   "pairs (pipeline.extra_dataset; for --n-train beyond the dataset's own)")
    p.add_argument("--kin-epochs", type=int, default=None, help="epochs of the kin variants")
    p.add_argument("--threads", type=int, default=None, help="CPU threads for training")
    p.add_argument("--unseen-floor", action="store_true",
                   help="train nothing: measure what the cable's state that I_t does not show "
                   "costs (experiment.unseen_state_floor) into --section (default unseen-state)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_ablation_cli)


# --- evaluate ----------------------------------------------------------------------------


def _cli_evaluate(args) -> int:
    scale = scale_of(args)
    if args.rig == "real":
        if not (args.calibration and args.model and args.out):
            raise SystemExit("evaluate --rig real needs --calibration FILE, --model CHECKPOINT "
                             "(trained on data from that rig) and --out FOLDER")
        from .rigfactory import make_rig

        with make_rig(f"real:{args.calibration}") as rig:
            experiment.evaluate(scale, args.model, args.out, rig=rig, progress=not args.quiet,
                                journals=args.keep_journals)
        print(args.out)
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
                                  progress=not args.quiet, journals=args.keep_journals)
    elif args.model:
        print("error: --model needs --out (the default results are those of the scale's own "
              "model)", file=sys.stderr)
        return 2
    else:  # the pipeline's evaluation of the pipeline's model (each made if missing)
        out = pipeline.evaluation(scale, workers=args.workers, progress=not args.quiet,
                                  journals=args.keep_journals)
    print(out)
    return 0


def add_evaluate(sub) -> None:
    """Register `cablerepro evaluate`."""
    p = sub.add_parser("evaluate", help="the 150-episode robot experiment (section V-D)")
    p.add_argument("--scale", default="full", choices=("quick", "full"))
    _add_seed(p)
    p.add_argument("--model", default=None,
                   help="checkpoint (default: the scale's model, trained if missing)")
    p.add_argument("--out", default=None, help="results folder (resumable; default: the "
                   "scale's evaluation in the cache, data/cache/evaluation-<scale>-<key>/)")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--compare-arch", default=None, choices=("kin", "paper", "unet", "frame"),
                   help="the planners with the model of this architecture on the first "
                   "seed_episodes episodes (pipeline.arch_evaluation), for Table I's comparison")
    p.add_argument("--method-or-model", action="store_true",
                   help="BBO and Ours with the simulator as their forward model beside the "
                   "model at their budget, on the first sim_episodes episodes "
                   "(pipeline.method_or_model; resumable)")
    p.add_argument("--commit", action="store_true",
                   help="with --compare-arch or --method-or-model: compute into data/results/ "
                   "and list it in the manifest")
    p.add_argument("--rig", default="sim", choices=["sim", "real"])
    p.add_argument("--calibration", default=None, help="--rig real: the calibration file")
    p.add_argument("--keep-journals", action="store_true",
                   help="keep each episode's BBO and Ours study as an Optuna journal in the "
                   "results folder (journals/episode-NNNN-METHOD.log, for `cablerepro "
                   "dashboard`; about 1 kB and 4 ms per trial) for the episodes run now; the "
                   "results and the cache key are the same")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cli_evaluate)


# --- reproduce ---------------------------------------------------------------------------


def _reproduce(args) -> int:
    scale = scale_of(args)
    if args.commit and scale.seed != get_scale(args.scale).seed:
        print(f"error: the committed results are those of the default seed "
              f"{get_scale(args.scale).seed}; add --no-commit to compute seed {scale.seed} into "
              f"the cache", file=sys.stderr)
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
    _add_seed(p)
    p.add_argument("--no-commit", dest="commit", action="store_false",
                   help="compute into the cache instead of data/results/")
    p.set_defaults(func=_reproduce)


# --- bench -------------------------------------------------------------------------------


def _bench(args) -> int:
    return int(bench.BENCHMARKS[args.name][0](args) or 0)


def add_bench(sub) -> None:
    """Register `cablerepro bench NAME`."""
    p = sub.add_parser("bench", help="run a benchmark and print its figures")
    p.add_argument("name", choices=sorted(bench.BENCHMARKS),
                   help="; ".join(f"{k}: {v[1]}" for k, v in bench.BENCHMARKS.items()))
    p.add_argument("--scale", default="full", choices=("quick", "full"))
    _add_seed(p)
    p.add_argument("--frames", type=int, default=None, help="sim: number of frames to time")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--data", default=None, help="train/evaluate: dataset or model path")
    p.add_argument("--grid", default="tiny", choices=("tiny", "quick"),
                   help="sweep: the tests' tiny cells (default) or the quick scale's")
    p.set_defaults(func=_bench)


# --- calibrate ---------------------------------------------------------------------------


def _calibrate(args: argparse.Namespace) -> int:
    try:
        cal = real_calibrate.calibrate(args)
        if cal is None:
            print("no corners given: nothing written; rerun with --corners")
            return 0
        path = cal.save(args.out)
    except (CalibrationError, CameraError, DynamixelError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    d = cal.to_dict()
    print(f"{path}: corners {d['camera']['corners_px']} in a "
          f"{d['camera']['frame_size'][0]}x{d['camera']['frame_size'][1]} frame, threshold "
          f"{d['camera']['threshold']}; zero ticks {d['arm']['zero_ticks']}, "
          f"directions {d['arm']['direction']}")
    return 0


def add_calibrate(sub) -> None:
    """Register `cablerepro calibrate`."""
    p = sub.add_parser("calibrate", help="calibrate the real rig (camera corners, threshold, "
                       "joint zeros) into a JSON file", description=real_calibrate.__doc__)
    p.add_argument("--out", required=True, help="calibration file to write (JSON)")
    p.add_argument("--update", action="store_true",
                   help="start from the existing file and change only what is given")
    p.add_argument("--notes", default="", help="free text stored in the file")
    cam = p.add_argument_group("camera")
    cam.add_argument("--corners", help="workspace corners in the raw frame, pixels: "
                     "'x,y x,y x,y x,y' as top-left, top-right, bottom-right, bottom-left "
                     "(table (0,515), (785,515), (785,0), (0,0) mm)")
    cam.add_argument("--threshold", default="otsu",
                     help="grey level below which a pixel is cable, or 'otsu' (default)")
    cam.add_argument("--frame", help="use this saved raw frame (PNG) instead of the camera")
    cam.add_argument("--save-frame", help="save the raw frame here (to read the corners off it)")
    cam.add_argument("--preview", help="save the rectified frame and its mask side by side")
    cam.add_argument("--no-camera", action="store_true", help="leave the camera part as it is "
                     "(or set it from --corners/--threshold/--frame-size without a frame)")
    cam.add_argument("--frame-size", help="raw frame 'W,H' with --no-camera")
    cam.add_argument("--serial", help="RealSense serial number (default: the first one)")
    cam.add_argument("--width", type=int, default=1280)
    cam.add_argument("--height", type=int, default=720)
    cam.add_argument("--fps", type=int, default=30)
    cam.add_argument("--warmup", type=int, default=30, help="frames discarded first")
    arm = p.add_argument_group("arm")
    arm.add_argument("--port", default=None, help=f"serial port, stored in the file for "
                     f"make_rig and collect (default: keep, else {DEFAULT_PORT})")
    arm.add_argument("--baud", type=int, default=None,
                     help=f"baud rate (default: keep, else {DEFAULT_BAUD})")
    arm.add_argument("--ids", default=None, help="servo IDs, base to tip (default: keep, "
                     "else 1,2,3)")
    arm.add_argument("--zeros", help="'read' (torque off, arm held straight, read present "
                     "positions) or the zero ticks 'T1,T2,T3'; default: keep (2048 each)")
    arm.add_argument("--directions", help="+1/-1 per joint, e.g. '1,1,-1' (default: keep)")
    p.set_defaults(func=_calibrate)


# --- arm ---------------------------------------------------------------------------------


def _arm(args: argparse.Namespace) -> int:
    try:
        return args.action(args)
    except armcli.ERRORS as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


def add_arm(sub) -> None:
    """Register `cablerepro arm`."""
    p = sub.add_parser("arm", help="arm-only steps of the real rig: direction check, reboot",
                       description=armcli.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    acts = p.add_subparsers(dest="arm_command", required=True, metavar="STEP")

    def common(q):
        q.add_argument("--calibration", required=True, help="calibration file (JSON)")
        q.add_argument("--port", help="serial port (default: from the file)")
        q.add_argument("--baud", type=int, help="baud rate (default: from the file)")
        q.add_argument("--ids", help="servo IDs base to tip (default: from the file)")
        q.set_defaults(func=_arm)

    d = acts.add_parser("check-direction", help="command +DEG on a joint and report what turned")
    common(d)
    d.add_argument("--joint", type=int, help="joint 1..3 (default: each in turn)")
    d.add_argument("--deg", type=float, default=20.0, help="angle to command (default 20)")
    d.add_argument("--hold", type=float, default=2.0, help="seconds to hold before going home")
    d.set_defaults(action=armcli.check_direction)
    r = acts.add_parser("reboot", help="reboot servos to clear a latched hardware error")
    common(r)
    r.add_argument("--only", help="servo IDs to reboot, e.g. '3' (default: all)")
    r.set_defaults(action=armcli.reboot)


# --- sweep -------------------------------------------------------------------------------


def _list_of(kind):
    def parse(text: str) -> list:
        try:
            return [kind(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a comma-separated list of {kind.__name__}: "
                                             f"{text!r}") from None
    return parse


def sweep_cells(args: Any) -> list[sweep.Cell]:
    """The grid the options of `cablerepro sweep` name."""
    scale = scale_of(args)
    seeds = args.train_seeds if args.train_seeds is not None else scale.model_seeds
    return sweep.grid(scale, sim_noise=args.noise, train_seeds=seeds, n_chains=args.n_chains,
                      frames_per_chain=args.frames_per_chain, n_episodes=args.n_episodes)


def _sweep(args: Any) -> int:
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
    _add_seed(p)
    p.add_argument("--noise", type=_list_of(str), default=None,
                   help="simulator uncertainty levels, e.g. zero,default,high (default: the scale's)")
    p.add_argument("--train-seeds", type=_list_of(int), default=None,
                   help="training seeds of the model, e.g. 0,1,2 (default: the scale's model_seeds)")
    p.add_argument("--n-chains", type=_list_of(int), default=None,
                   help="collection chains (default: the scale's)")
    p.add_argument("--frames-per-chain", type=_list_of(int), default=None,
                   help="frames per chain (default: the scale's)")
    p.add_argument("--n-episodes", type=_list_of(int), default=None,
                   help="episodes of the robot experiment (default: the scale's)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--scheduler", default=None, help="address of a running Dask scheduler "
                   "(tcp://HOST:PORT) instead of a local cluster; its workers need this package "
                   "and the same cache folder (CABLEREPRO_CACHE)")
    p.add_argument("--out", default=None, help="the table (CSV; default: the cache's "
                   "sweep-<scale>-<hash>.csv)")
    p.add_argument("--list", action="store_true", help="list the cells and whether each is done")
    p.set_defaults(func=_sweep)


# --- lab ---------------------------------------------------------------------------------


def _lab(args: argparse.Namespace) -> int:
    argv = servers.lab_command(port=args.port, ip=args.ip, browser=not args.no_browser)
    servers.write_lab_settings()
    print(f"JupyterLab on {servers.NOTEBOOKS} at http://{args.ip}:{args.port}/ (kernel "
          f"{servers.KERNEL}); Ctrl-C to stop", file=sys.stderr, flush=True)
    sys.stdout.flush()
    os.execv(argv[0], argv)  # the server replaces this process: signals reach it directly
    return 0  # pragma: no cover - execv does not return


def add_lab(sub) -> None:
    """Register `cablerepro lab` (what `make lab` runs)."""
    p = sub.add_parser("lab", help="JupyterLab on the book's notebooks with the project's kernel",
                       description="JupyterLab on book/notebooks/ with the project's kernel "
                       f"({servers.KERNEL}, the virtual environment's) as the default, on "
                       "loopback unless --ip says otherwise.  `make lab` runs it.")
    p.add_argument("--port", type=int, default=servers.LAB_PORT,
                   help=f"port (default {servers.LAB_PORT}; taken: an error)")
    p.add_argument("--ip", default=servers.LOOPBACK,
                   help=f"address to listen on (default {servers.LOOPBACK}, this machine only)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.set_defaults(func=_lab)


# --- dashboard ---------------------------------------------------------------------------


def _dashboard(args: argparse.Namespace) -> int:
    try:
        if args.journal:
            if args.episode is not None or args.results:
                print("error: --journal names the file itself; --episode/--results are for "
                      "finding it in an evaluation", file=sys.stderr)
                return 2
            journal = Path(args.journal)
        elif args.episode is not None:
            journal = servers.episode_journal(scale_of(args), args.episode, args.method,
                                              results=args.results)
        else:
            print("error: name a journal (--journal FILE) or a plan of the evaluation "
                  "(--episode N [--method ours|bbo] [--scale S] [--seed S] [--results FOLDER])",
                  file=sys.stderr)
            return 2
        names = servers.study_names(journal)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"optuna-dashboard on {journal} ({len(names)} stud{'y' if len(names) == 1 else 'ies'}: "
          f"{', '.join(names)}) at http://{args.host}:{args.port}/; Ctrl-C to stop",
          file=sys.stderr, flush=True)
    try:
        servers.run_dashboard(journal, host=args.host, port=args.port)
    except KeyboardInterrupt:
        pass
    return 0


def add_dashboard(sub) -> None:
    """Register `cablerepro dashboard`."""
    p = sub.add_parser("dashboard", help="optuna-dashboard on the Optuna journal of one plan",
                       description="optuna-dashboard on a journal file, or on the journal the "
                       "evaluation kept for one episode and method (`cablerepro evaluate "
                       "--keep-journals`).  Opens no browser.")
    p.add_argument("--journal", default=None, help="an Optuna journal file")
    p.add_argument("--episode", type=int, default=None,
                   help="the episode of the evaluation whose plan to show")
    p.add_argument("--method", default="ours", choices=servers.STUDY_METHODS)
    p.add_argument("--scale", default="full", choices=("quick", "full"))
    _add_seed(p)
    p.add_argument("--results", default=None, help="the evaluation folder (default: the scale's "
                   "evaluation, finished or running)")
    p.add_argument("--host", default=servers.LOOPBACK,
                   help=f"address to listen on (default {servers.LOOPBACK}, this machine only)")
    p.add_argument("--port", type=int, default=servers.DASHBOARD_PORT,
                   help=f"port (default {servers.DASHBOARD_PORT})")
    p.set_defaults(func=_dashboard)


# --- the command -------------------------------------------------------------------------

COMMANDS = {"collect": add_collect, "train": add_train, "ablation": add_ablation,
            "evaluate": add_evaluate,
            "bench": add_bench, "calibrate": add_calibrate, "arm": add_arm,
            "reproduce": add_reproduce, "sweep": add_sweep, "lab": add_lab,
            "dashboard": add_dashboard}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cablerepro", description="Data, model, planners and "
                                     "robot experiment of the paper, and the benchmarks.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS.values():
        add(sub)
    return parser


#: The real rig's named faults: a command that meets one prints it (it says what happened
#: and what to do) instead of a traceback.
RIG_ERRORS = (DynamixelError, CameraError, RigFaultError, JointTargetError)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted; run the same command again to continue", file=sys.stderr)
        return 130
    except RIG_ERRORS as e:
        notes = "".join(f"\n  {n}" for n in getattr(e, "__notes__", []))
        print(f"error: {e}{notes}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
