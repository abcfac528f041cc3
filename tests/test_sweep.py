"""`cablerepro sweep`: a grid of cells computed by a 2-worker Dask `LocalCluster` on loopback,
each cell an artifact of the store; a worker killed mid-task changes no result, and a rerun
computes nothing."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import cloudpickle
import pandas as pd
import pytest

from cablerepro import cli, paths, sweep
from cablerepro.config import QUICK

pytestmark = pytest.mark.slow

# Deliberately tiny cells: 11 pairs of 12 frames, one epoch, 4 trials, 2 episodes.
TINY = QUICK.replace(n_chains=1, frames_per_chain=12, n_val_pairs=3, epochs=1, patience=1,
                     n_trials=4, m_samples=4, grad_steps=2, n_episodes=2)
CELLS = sweep.grid(TINY, sim_noise=("zero", "default"), train_seeds=(0, 1))

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the hook below runs on the workers


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as c:
        yield c


def _stall_after_first_episode(marker: str) -> None:
    """On a worker: the first episode written anywhere on the cluster (the marker file, made
    exclusively, decides which) is followed by a long sleep, for the test to kill the worker
    mid-cell.  A replacement worker is a fresh process, without this hook."""
    from cablerepro import experiment

    write = experiment._write_episode

    def stalled(folder, index, result):
        write(folder, index, result)
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.write(fd, f"{os.getpid()}\n{folder}".encode())
        os.close(fd)
        time.sleep(300)

    experiment._write_episode = stalled


def _results(df: pd.DataFrame) -> pd.DataFrame:
    return df[[c for c in df.columns if not c.endswith("_s")]]  # timings differ


def _tree(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


def test_the_grid_names_each_cell_by_its_configuration():
    assert len(CELLS) == 4 and len({c.name for c in CELLS}) == 4
    assert [(c.scale.sim_noise, c.train_seed) for c in CELLS] == [
        ("zero", 0), ("zero", 1), ("default", 0), ("default", 1)]
    assert len({c.dataset_name for c in CELLS}) == 2 and len({c.model_name for c in CELLS}) == 4
    more = sweep.grid(TINY, n_episodes=(1, 2))  # the same model, another cell
    assert more[0].model_name == more[1].model_name and more[0].name != more[1].name
    assert sweep.grid(TINY)[0].name == sweep.grid(TINY.replace(fig4_runs=1))[0].name
    with pytest.raises(ValueError, match="validation pairs"):
        sweep.grid(TINY, frames_per_chain=(4,))
    with pytest.raises(ValueError, match="noise"):
        sweep.grid(TINY, sim_noise=("loud",))


def test_a_killed_worker_changes_no_result_and_a_rerun_computes_nothing(client, tmp_path,
                                                                          monkeypatch):
    monkeypatch.setattr(paths, "RESULTS", tmp_path / "results")  # nothing committed
    # an uninterrupted sweep
    monkeypatch.setenv("CABLEREPRO_CACHE", str(tmp_path / "a"))
    done = []
    first = sweep.run(CELLS, client=client, out=tmp_path / "a.csv",
                      on_cell=lambda s, i, n: done.append((s["cell"], i, n)))
    assert sorted(first.computed) == sorted(c.name for c in CELLS) and first.found == []
    assert [i for _, i, _ in done] == [1, 2, 3, 4] and {n for *_, n in done} == {4}
    assert pd.read_csv(tmp_path / "a.csv").shape[0] == 4
    assert list(first.table.cell) == [c.name for c in CELLS]

    # the same sweep into another cache, one worker killed after the first episode of a cell
    cache = tmp_path / "b"
    monkeypatch.setenv("CABLEREPRO_CACHE", str(cache))
    marker = tmp_path / "stalled"
    client.run(_stall_after_first_episode, str(marker))
    pids = set(client.run(os.getpid).values())
    killed = {}

    def kill_the_stalled_worker():
        deadline = time.monotonic() + 120
        while not marker.exists() or len(marker.read_text().splitlines()) < 2:
            if time.monotonic() > deadline:
                return
            time.sleep(0.05)
        pid, folder = marker.read_text().splitlines()
        killed.update(pid=int(pid), folder=Path(folder), at=time.time_ns())
        os.kill(int(pid), signal.SIGKILL)

    killer = threading.Thread(target=kill_the_stalled_worker)
    killer.start()
    second = sweep.run(CELLS, client=client, out=tmp_path / "b.csv")
    killer.join()
    assert killed and killed["pid"] in pids
    assert killed["pid"] not in set(client.run(os.getpid).values())  # replaced by the nanny
    stalled_cell = killed["folder"].parent.name.removesuffix(".partial")
    assert killed["folder"].parent.name.endswith(".partial") and stalled_cell in second.computed
    episodes = sorted((cache / stalled_cell / sweep.EPISODES).glob("episode-*.npz"))
    assert len(episodes) == 2
    assert episodes[0].stat().st_mtime_ns < killed["at"] < episodes[1].stat().st_mtime_ns  # resumed
    pd.testing.assert_frame_equal(_results(first.table), _results(second.table))
    assert _results(pd.read_csv(tmp_path / "b.csv")).equals(_results(pd.read_csv(tmp_path / "a.csv")))

    # a rerun: every cell is found in the store, nothing is computed or written but the table
    before = _tree(cache)
    again = sweep.run(CELLS, client=None, scheduler="tcp://127.0.0.1:1", out=tmp_path / "c.csv")
    assert again.computed == [] and sorted(again.found) == sorted(c.name for c in CELLS)
    assert _tree(cache) == before
    pd.testing.assert_frame_equal(again.table, second.table)


def test_the_sweep_command_parses_its_grid(monkeypatch, tmp_path, capsys):
    args = cli.build_parser().parse_args(
        ["sweep", "--scale", "quick", "--noise", "zero,high", "--train-seeds", "0,1,2",
         "--n-chains", "2", "--frames-per-chain", "51,101", "--n-episodes", "3",
         "--scheduler", "tcp://10.0.0.1:8786", "--out", "t.csv"])
    assert (args.noise, args.train_seeds, args.frames_per_chain) == (["zero", "high"], [0, 1, 2],
                                                                    [51, 101])
    cells = cli.studies.sweep_cells(args)
    assert len(cells) == 12 and {c.scale.n_episodes for c in cells} == {3}
    assert args.scheduler == "tcp://10.0.0.1:8786" and args.workers is None
    monkeypatch.setenv("CABLEREPRO_CACHE", str(tmp_path))
    assert cli.main(["sweep", "--scale", "quick", "--noise", "zero", "--list"]) == 0
    out = capsys.readouterr().out
    assert out.count("missing") == len(QUICK.model_seeds) and "sweep-quick-" in out


def test_the_full_scale_estimate_adds_up():
    from cablerepro import bench

    one = bench.sweep_estimate(planners_share=0.5)  # 2 cores x (2.5, 1, 50 x 0.5) min
    assert (one["collect"], one["train"], one["evaluate"], one["total"]) == (5, 2, 50, 57)
    shared = bench.sweep_estimate(n_episodes=75, seeds_per_dataset=3, planners_share=0.5)
    assert shared["collect"] == pytest.approx(5 / 3) and shared["evaluate"] == 25
    assert "sweep" in bench.BENCHMARKS
