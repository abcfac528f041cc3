"""The `cablerepro` command: every subcommand's parser and the function it runs.

This package and `cablerepro.bench` are the command layer: they import the domain modules,
and no domain module imports them (or argparse).  `options` holds what several commands
share; `run` the pipeline's steps, `studies` the ablation and sweep, `rig` the real rig's
set-up and `tools` the benchmarks and servers.

    cablerepro collect    the dataset of section IV-B (resumable)
    cablerepro train      the forward model of section II-A
    cablerepro evaluate   the robot experiment of section V-D
    cablerepro reproduce  every result the book reads, from nothing
    cablerepro bench      benchmarks that print figures
    cablerepro calibrate  the real rig's calibration file
    cablerepro arm        arm-only steps of the real rig (direction check, reboot)
    cablerepro check-rig  the rig contract on a rig, before a first collection
    cablerepro sweep      a grid of configurations computed by Dask, each cell in the store
    cablerepro lab        JupyterLab on the book's notebooks (what `make lab` runs)
    cablerepro dashboard  optuna-dashboard on the Optuna journal of one plan
"""

from __future__ import annotations

import argparse
import sys

from ..kinematics import JointTargetError
from ..real.camera import CameraError
from ..real.faults import DynamixelError
from ..real.rig import RigFaultError
from .rig import add_arm, add_calibrate, add_check_rig
from .run import add_collect, add_evaluate, add_reproduce, add_train
from .studies import add_ablation, add_sweep
from .tools import add_bench, add_dashboard, add_lab

COMMANDS = {"collect": add_collect, "train": add_train, "ablation": add_ablation,
            "evaluate": add_evaluate,
            "bench": add_bench, "calibrate": add_calibrate, "arm": add_arm,
            "check-rig": add_check_rig,
            "reproduce": add_reproduce, "sweep": add_sweep, "lab": add_lab,
            "dashboard": add_dashboard}


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command."""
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
    """Run one command; its exit status."""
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

