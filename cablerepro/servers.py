"""The local servers a researcher opens on the project: JupyterLab on the book's notebooks
(`cablerepro lab`, which `make lab` runs) and optuna-dashboard on the Optuna journal of one
plan (`cablerepro dashboard`).

Both listen on loopback unless told otherwise, open no browser unless asked (JupyterLab) or
at all (the dashboard), and fetch nothing from outside: JupyterLab's extension manager is
read-only and its news and update checks are off.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from . import paths, pipeline
from .config import Scale

LOOPBACK = "127.0.0.1"
NOTEBOOKS = paths.ROOT / "book" / "notebooks"
#: The kernel `make setup` installs into the virtual environment (`ipykernel install
#: --sys-prefix --name python3`), the one the book's notebooks name.
KERNEL = "python3"
LAB_PORT = 8888
#: JupyterLab's settings for the project (`write_lab_settings`): the book's pages are MyST
#: Markdown notebooks, so a double click opens them as notebooks (jupytext's viewer), and
#: saving writes the text file back.
LAB_SETTINGS_DIR = paths.ROOT / "_build" / "lab" / "settings"
LAB_OVERRIDES = {"@jupyterlab/docmanager-extension:plugin": {
    "defaultViewers": {"markdown": "Jupytext Notebook", "myst": "Jupytext Notebook"}}}
DASHBOARD_PORT = 8080
#: The methods whose plans are Optuna studies (`optimisers.plan` with a journal).
STUDY_METHODS = ("bbo", "ours")


def lab_command(port: int = LAB_PORT, ip: str = LOOPBACK, *, browser: bool = True,
                root: str | Path = NOTEBOOKS, python: str = sys.executable) -> list[str]:
    """The command line of JupyterLab on `root` (the book's notebooks) with the project's
    kernel as the default, on `ip`:`port` (an error if the port is taken, rather than the
    next free one)."""
    return [str(python), "-m", "jupyterlab",
            f"--ServerApp.root_dir={Path(root).resolve()}",
            f"--ServerApp.ip={ip}",
            f"--ServerApp.port={int(port)}",
            "--ServerApp.port_retries=0",
            "--ServerApp.allow_root=True",  # the project's machines run as root (README)
            f"--ServerApp.open_browser={bool(browser)}",
            f"--MappingKernelManager.default_kernel_name={KERNEL}",
            "--LabApp.extension_manager=readonly",
            f"--LabApp.app_settings_dir={LAB_SETTINGS_DIR}",
            "--LabApp.news_url=None",
            "--LabApp.check_for_updates_class=jupyterlab.handlers.announcements.NeverCheckForUpdate"]


def write_lab_settings(folder: str | Path = LAB_SETTINGS_DIR) -> Path:
    """JupyterLab's `overrides.json` of `LAB_OVERRIDES` in `folder` (its app settings)."""
    from . import store

    return store.atomic_write_json(Path(folder) / "overrides.json", LAB_OVERRIDES)


class JournalNotFound(FileNotFoundError):
    """No Optuna journal where one was looked for."""


def journal_storage(journal: str | Path) -> Any:
    """The Optuna storage of an existing journal file (never creates one)."""
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    journal = Path(journal)
    if not journal.is_file():
        raise JournalNotFound(f"no Optuna journal at {journal}")
    return JournalStorage(JournalFileBackend(str(journal)))


def study_names(journal: str | Path) -> list[str]:
    """The names of the studies in a journal file."""
    return [s.study_name for s in journal_storage(journal).get_all_studies()]


def episode_journal(scale: Scale, episode: int, method: str,
                    results: str | Path | None = None) -> Path:
    """The journal of `method`'s plan on `episode` in the evaluation folder `results`, by
    default the evaluation of `scale`: the finished one (committed or cached), else one still
    running (`.partial`).  An evaluation keeps journals only when run with them (`cablerepro
    evaluate --keep-journals`), for the episodes computed in that run."""
    from .optimisers.study import journal_file

    if method not in STUDY_METHODS:
        raise ValueError(f"only {' and '.join(STUDY_METHODS)} plan with an Optuna study, "
                         f"not {method!r}")
    if results is not None:
        folders = [Path(results)]
    else:
        done = pipeline.existing_evaluation(scale)
        folders = [done, paths.cache_dir() / (done.name + ".partial")]
    for folder in folders:
        f = journal_file(folder / "journals", int(episode), method)
        if f.is_file():
            return f
    found = [f for f in folders if f.exists()]
    again = (f"`cablerepro evaluate --scale {scale.name} --seed {scale.seed} --out FOLDER "
             f"--keep-journals` evaluates the same model with journals into FOLDER (then "
             f"--results FOLDER)")
    if not found:
        raise JournalNotFound(f"no evaluation at {folders[0]}; {again}, or `cablerepro evaluate "
                              f"--scale {scale.name} --seed {scale.seed} --keep-journals` makes "
                              f"the scale's own evaluation with them")
    raise JournalNotFound(f"{found[0]} holds no journal for episode {episode} and {method} "
                          f"(evaluated without --keep-journals?); {again}")


def run_dashboard(journal: str | Path, host: str = LOOPBACK, port: int = DASHBOARD_PORT) -> None:
    """optuna-dashboard on the journal file, until interrupted (it opens no browser)."""
    from optuna_dashboard import run_server

    run_server(journal_storage(journal), host=host, port=int(port))
