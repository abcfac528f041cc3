"""`make lab` / `cablerepro lab` and `cablerepro dashboard`: each server starts on a free
loopback port, answers its API and stops, without opening a browser."""

from __future__ import annotations

import json
import os
import shlex
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
import torch

from cablerepro import cli, pages, paths, pipeline, servers
from cablerepro.config import QUICK
from cablerepro.experiment import evaluate
from cablerepro.models import ForwardModel, ModelConfig, save_checkpoint
from cablerepro.optimisers.study import journal_file

ROOT = Path(__file__).resolve().parents[1]
TINY = QUICK.replace(n_trials=4, grad_steps=2, n_episodes=1, m_samples=4)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((servers.LOOPBACK, 0))
        return s.getsockname()[1]


def _env(tmp_path: Path) -> dict:
    """The test's environment: a browser that only leaves a mark, Jupyter's config and
    runtime files in tmp_path."""
    browser = tmp_path / "browser"
    browser.write_text(f"#!/bin/sh\ntouch {tmp_path / 'browser-opened'}\n")
    browser.chmod(0o755)
    return {**os.environ, "BROWSER": str(browser), "JUPYTER_CONFIG_DIR": str(tmp_path / "jconfig"),
            "JUPYTER_RUNTIME_DIR": str(tmp_path / "jruntime"), "PYTHONPATH": str(ROOT)}


def _get(url: str, proc: subprocess.Popen, log: Path, headers: dict | None = None,
         timeout: float = 120):
    """The JSON at `url` once the server answers (the server, logging to `log`, must stay up
    meanwhile)."""
    deadline = time.monotonic() + timeout
    while True:
        if proc.poll() is not None:
            pytest.fail(f"the server exited with {proc.returncode}:\n{Path(log).read_text()[-3000:]}")
        try:
            with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}),
                                        timeout=10) as r:
                return json.loads(r.read())
        except urllib.error.HTTPError:
            raise  # the server answered
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=30)


def test_make_lab_serves_the_notebooks_with_the_project_kernel(tmp_path):
    port, token = _free_port(), "cablerepro-test-token"
    recipe = subprocess.run(["make", "-s", "-n", "lab", f"PORT={port}", "LAB_ARGS=--no-browser"],
                            cwd=ROOT, capture_output=True, text=True, check=True).stdout
    argv = shlex.split(recipe.strip().splitlines()[-1])  # the command `make lab` runs
    assert argv[:4] == [".venv/bin/python", "-m", "cablerepro", "lab"]
    argv[0] = sys.executable  # the venv's interpreter (this checkout may have no .venv itself)
    log = tmp_path / "lab.log"
    with log.open("w") as out:
        proc = subprocess.Popen(argv, cwd=ROOT, env={**_env(tmp_path), "JUPYTER_TOKEN": token},
                                stdout=out, stderr=subprocess.STDOUT)
    try:
        base, auth = f"http://{servers.LOOPBACK}:{port}", {"Authorization": f"token {token}"}
        status = _get(f"{base}/api/status", proc, log, auth)
        assert "started" in status
        specs = _get(f"{base}/api/kernelspecs", proc, log, auth)
        assert specs["default"] == servers.KERNEL
        assert specs["kernelspecs"][servers.KERNEL]["spec"]["argv"][0] == sys.executable
        listing = _get(f"{base}/api/contents", proc, log, auth)
        kinds = {c["name"]: c["type"] for c in listing["content"]}
        sources = {p.name for p in pages.notebook_sources(servers.NOTEBOOKS)}
        assert sources and set(kinds) >= sources
        # jupytext's contents manager serves the text pages as notebooks
        assert all(kinds[n] == "notebook" for n in sources), kinds
        docs = _get(f"{base}/lab/api/settings/@jupyterlab/docmanager-extension:plugin", proc,
                    log, auth)  # a double click opens a page as a notebook
        viewers = docs["schema"]["properties"]["defaultViewers"]["default"]  # the overrides
        assert viewers["markdown"] == viewers["myst"] == "Jupytext Notebook", viewers
        with pytest.raises(urllib.error.HTTPError) as e:  # the token is needed
            _get(f"{base}/api/contents", proc, log)
        assert e.value.code == 403
    finally:
        _stop(proc)
    assert not (tmp_path / "browser-opened").exists()


def test_lab_command_line_listens_on_loopback_and_fetches_nothing():
    argv = servers.lab_command(8890, browser=False)
    assert argv[:3] == [sys.executable, "-m", "jupyterlab"]
    assert {"--ServerApp.ip=127.0.0.1", "--ServerApp.port=8890", "--ServerApp.port_retries=0",
            "--ServerApp.open_browser=False", "--LabApp.extension_manager=readonly",
            "--LabApp.news_url=None"} <= set(argv)
    assert f"--ServerApp.root_dir={servers.NOTEBOOKS}" in argv
    args = cli.build_parser().parse_args(["lab"])
    assert (args.ip, args.port, args.no_browser) == ("127.0.0.1", 8888, False)


@pytest.fixture(scope="module")
def evaluation_with_journals(tmp_path_factory):
    """A one-episode quick-scale evaluation that kept its journals."""
    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp("eval")
    ckpt = folder / "model.pt"
    save_checkpoint(ForwardModel(ModelConfig()), ckpt, scale=TINY.to_dict())
    evaluate(TINY, ckpt, folder / "results", workers=1, progress=False, references=False,
             ablation=False, journals=True)
    return folder / "results"


def test_dashboard_serves_the_journal_of_a_plan(evaluation_with_journals, tmp_path):
    journal = journal_file(evaluation_with_journals / "journals", 0, "ours")
    (name,) = servers.study_names(journal)
    port = _free_port()
    argv = [sys.executable, "-m", "cablerepro", "dashboard", "--scale", "quick", "--episode", "0",
            "--method", "ours", "--results", str(evaluation_with_journals), "--port", str(port)]
    log = tmp_path / "dashboard.log"
    with log.open("w") as out:
        proc = subprocess.Popen(argv, cwd=tmp_path, env=_env(tmp_path), stdout=out,
                                stderr=subprocess.STDOUT)
    try:
        studies = _get(f"http://{servers.LOOPBACK}:{port}/api/studies", proc, log)
        studies = studies["study_summaries"]
    finally:
        _stop(proc)
    assert [s["study_name"] for s in studies] == [name] and name.startswith("ours-")
    assert len(studies[0]["directions"]) == 2
    assert not (tmp_path / "browser-opened").exists()


def test_dashboard_finds_the_evaluations_journal(evaluation_with_journals, tmp_path, monkeypatch,
                                                 capsys):
    import shutil

    monkeypatch.setenv("CABLEREPRO_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(paths, "RESULTS", tmp_path / "results")
    done = pipeline.existing_evaluation(TINY)
    assert done.parent == tmp_path / "cache"
    with pytest.raises(servers.JournalNotFound, match="no evaluation"):
        servers.episode_journal(TINY, 0, "ours")
    running = done.with_name(done.name + ".partial")  # an evaluation still running
    shutil.copytree(evaluation_with_journals, running)
    assert servers.episode_journal(TINY, 0, "bbo") == journal_file(running / "journals", 0, "bbo")
    running.rename(done)
    assert servers.episode_journal(TINY, 0, "ours") == journal_file(done / "journals", 0, "ours")
    with pytest.raises(servers.JournalNotFound, match="--keep-journals"):
        servers.episode_journal(TINY, 1, "ours")
    with pytest.raises(ValueError, match="bbo and ours"):
        servers.episode_journal(TINY, 0, "gradient")
    assert cli.main(["dashboard", "--journal", str(tmp_path / "none.log")]) == 1
    assert "no Optuna journal" in capsys.readouterr().err
    assert cli.main(["dashboard"]) == 2
    assert not (tmp_path / "none.log").exists()  # looking never creates a journal
