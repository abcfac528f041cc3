"""`cablerepro bench NAME`: benchmarks that print figures (not timed tests).

Each benchmark lives beside the code it measures, as a function `benchmark(args)` that
prints its figures; this module only wires them to the command line."""

from __future__ import annotations

import importlib

BENCHMARKS = {
    "sim": ("cablerepro.sim", "simulator frames per second, and the ratio to the real rig's 1 frame/s"),
    "model": ("cablerepro.model", "forward-model decode ms per batch of 200 on one thread, per architecture"),
    "train": ("cablerepro.train", "full-scale training time to a validation-loss plateau"),
    "mobbo": ("cablerepro.optimisers", "model time vs Optuna sampler time in one 1000-trial MOBBO run"),
    "evaluate": ("cablerepro.experiment", "time of the robot experiment, all methods"),
}


def _run(args) -> int:
    module = importlib.import_module(BENCHMARKS[args.name][0])
    return int(module.benchmark(args) or 0)


def add_cli(sub) -> None:
    p = sub.add_parser("bench", help="run a benchmark and print its figures")
    p.add_argument("name", choices=sorted(BENCHMARKS),
                   help="; ".join(f"{k}: {v[1]}" for k, v in BENCHMARKS.items()))
    p.add_argument("--scale", default="full", help="quick | full (default: full)")
    p.add_argument("--frames", type=int, default=None, help="sim: number of frames to time")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--data", default=None, help="train/evaluate/model: dataset or model path")
    p.set_defaults(func=_run)
