"""The `cablerepro` command.  Each module that offers a subcommand defines
`add_cli(subparsers)`, which registers it and sets `func` to the function to run."""

from __future__ import annotations

import argparse
import importlib
import sys

COMMAND_MODULES = (
    "cablerepro.dataset",  # collect
    "cablerepro.train",  # train
    "cablerepro.experiment",  # evaluate
    "cablerepro.bench",  # bench sim | train | mobbo | evaluate
    "cablerepro.real.calibrate",  # calibrate
    "cablerepro.real.armcli",  # arm check-direction | reboot
    "cablerepro.results",  # reproduce
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cablerepro", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_cli(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted; run the same command again to continue", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
