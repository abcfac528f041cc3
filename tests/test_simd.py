"""numpy's kernels held at AVX2's in the processes that simulate collection chains."""

from __future__ import annotations

import multiprocessing as mp
import os

import pytest

from cablerepro import dataset as ds
from cablerepro import simd
from cablerepro.config import QUICK
from cablerepro.dataset import collection


def _child_report(q) -> None:
    q.put((os.environ.get(simd.ENV), simd.wide_kernels_active()))


def _spawned_report() -> tuple[str | None, bool]:
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_child_report, args=(q,))
    p.start()
    out = q.get(timeout=60)
    p.join(timeout=60)
    return out


def test_pinned_children_sets_the_targets_and_restores_the_environment(monkeypatch):
    monkeypatch.delenv(simd.ENV, raising=False)
    with simd.pinned_children():
        assert os.environ[simd.ENV].split() == list(simd.WIDE_TARGETS)
    assert simd.ENV not in os.environ
    monkeypatch.setenv(simd.ENV, "AVX512_SPR FOO")  # kept, and not named twice
    with pytest.raises(RuntimeError, match="inside"):
        with simd.pinned_children():
            assert os.environ[simd.ENV].split() == ["AVX512_SPR", "FOO", "X86_V4",
                                                    "AVX512_ICL"]
            raise RuntimeError("inside")
    assert os.environ[simd.ENV] == "AVX512_SPR FOO"


def test_a_process_spawned_inside_uses_no_wide_kernels(monkeypatch):
    monkeypatch.delenv(simd.ENV, raising=False)
    env, wide = _spawned_report()
    assert env is None and wide == simd.wide_kernels_active()  # unpinned: as this process
    with simd.pinned_children():
        env, wide = _spawned_report()
    assert env.split() == list(simd.WIDE_TARGETS) and wide is False


@pytest.mark.parametrize("wide", [True, False])
def test_a_one_worker_simulated_collection_runs_in_this_process_only_without_wide_kernels(
        tmp_path, monkeypatch, wide):
    calls = []

    def parallel(tasks, workers, on_message):
        calls.append((workers, os.environ.get(simd.ENV)))
        raise RuntimeError("parallel path taken")

    monkeypatch.delenv(simd.ENV, raising=False)
    monkeypatch.setattr(collection, "move_to_a_worker", lambda: wide)
    monkeypatch.setattr(collection, "_run_parallel", parallel)
    scale = QUICK.replace(n_chains=1, frames_per_chain=3, n_val_pairs=1)
    if wide:
        with pytest.raises(RuntimeError, match="parallel path taken"):
            ds.collect(scale, 0, tmp_path / "d", workers=1, progress=False)
        assert calls == [(1, " ".join(simd.WIDE_TARGETS))]
        assert simd.ENV not in os.environ
    else:
        ds.collect(scale, 0, tmp_path / "d", workers=1, progress=False)
        assert calls == []


def test_a_process_moves_its_simulation_to_a_worker_only_where_it_uses_wide_kernels(
        monkeypatch):
    monkeypatch.setattr(simd, "wide_kernels_active", lambda: False)
    assert simd.move_to_a_worker() is False
    monkeypatch.setattr(simd, "wide_kernels_active", lambda: True)
    assert simd.move_to_a_worker() is True

    class Daemonic:
        daemon = True

    monkeypatch.setattr(simd.mp, "current_process", lambda: Daemonic())
    with pytest.warns(UserWarning, match="may differ from a run elsewhere: start it with "
                                         "NPY_DISABLE_CPU_FEATURES="):
        assert simd.move_to_a_worker() is False
