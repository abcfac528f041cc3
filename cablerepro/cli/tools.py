"""`cablerepro bench`, `lab` and `dashboard`: benchmarks and the servers."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .. import bench, servers
from . import options

# --- bench -------------------------------------------------------------------------------


def _run_bench(args) -> int:
    return int(bench.BENCHMARKS[args.name][0](args) or 0)


def add_bench(sub) -> None:
    """Register `cablerepro bench NAME`."""
    p = sub.add_parser("bench", help="run a benchmark and print its figures")
    p.add_argument("name", choices=sorted(bench.BENCHMARKS),
                   help="; ".join(f"{k}: {v[1]}" for k, v in bench.BENCHMARKS.items()))
    p.add_argument("--scale", default="full", choices=("quick", "full"))
    options.add_seed(p)
    p.add_argument("--frames", type=int, default=None, help="sim: number of frames to time")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--data", default=None, help="train/evaluate: dataset or model path")
    p.add_argument("--grid", default="tiny", choices=("tiny", "quick"),
                   help="sweep: the tests' tiny cells (default) or the quick scale's")
    p.set_defaults(func=_run_bench)


# --- lab ---------------------------------------------------------------------------------


def _run_lab(args: argparse.Namespace) -> int:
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
    p.set_defaults(func=_run_lab)


# --- dashboard ---------------------------------------------------------------------------


def _run_dashboard(args: argparse.Namespace) -> int:
    try:
        if args.journal:
            if args.episode is not None or args.results:
                print("error: --journal names the file itself; --episode/--results are for "
                      "finding it in an evaluation", file=sys.stderr)
                return 2
            journal = Path(args.journal)
        elif args.episode is not None:
            journal = servers.episode_journal(options.scale_of(args), args.episode, args.method,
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
    options.add_seed(p)
    p.add_argument("--results", default=None, help="the evaluation folder (default: the scale's "
                   "evaluation, finished or running)")
    p.add_argument("--host", default=servers.LOOPBACK,
                   help=f"address to listen on (default {servers.LOOPBACK}, this machine only)")
    p.add_argument("--port", type=int, default=servers.DASHBOARD_PORT,
                   help=f"port (default {servers.DASHBOARD_PORT})")
    p.set_defaults(func=_run_dashboard)
