"""The planners' TPE sampler (cablerepro.optimisers.tpe) suggests exactly what Optuna's
TPESampler suggests, with the same settings and seed: its caches and its log Phi change
the time, never a number."""

import math
import warnings

import numpy as np
import optuna
import pytest
from optuna.samplers import TPESampler
from optuna.samplers._tpe import _truncnorm
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend

from cablerepro import optimisers
from cablerepro.optimisers import tpe
from cablerepro.optimisers.study import TPE_SETTINGS

optuna.logging.set_verbosity(optuna.logging.WARNING)


def _bits(a):
    a = np.asarray(a, dtype=float)
    return np.where(np.isnan(a), np.nan, a).view(np.int64)


def test_log_ndtr_equals_optunas_bit_for_bit():
    rng = np.random.default_rng(5)
    c = 1 / 2**0.5 * 2**0.5  # the edge between Phi's cases, in a
    edges = np.array([-np.inf, np.inf, np.nan, -20.0, np.nextafter(-20.0, -30), 6.0,
                      np.nextafter(6.0, 7), 0.0, -0.0, c, -c, np.nextafter(c, 0),
                      np.nextafter(-c, 0), 1e-300, -1e-300, 40.0, -40.0])
    for a in (rng.uniform(-45, 15, 200_000), rng.normal(0, 1, 100_000),
              rng.uniform(-1.5, 1.5, (40, 1000)), rng.uniform(-3, 9, 30), edges,
              np.repeat(edges, 10), np.zeros(0)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            stock = _truncnorm._log_ndtr(a) if a.size else np.zeros(0)
            ours = tpe.log_ndtr(a)
        assert ours.shape == stock.shape and ours.dtype == np.float64
        np.testing.assert_array_equal(_bits(ours), _bits(stock))


def test_log_ndtr_is_optunas_only_while_sampling():
    assert _truncnorm._log_ndtr is tpe._stock_log_ndtr
    seen = []

    def objective(trial):
        seen.append(_truncnorm._log_ndtr is tpe._stock_log_ndtr)
        return trial.suggest_float("x", -1, 1) ** 2

    optuna.create_study(sampler=optimisers.make_sampler(0)).optimize(objective, n_trials=15)
    assert all(seen) and _truncnorm._log_ndtr is tpe._stock_log_ndtr


def _objective(multi: bool, prune_every: int = 0):
    def objective(trial):
        j = [trial.suggest_int(f"j{i + 1}", -90, 90) for i in range(3)]
        s2 = trial.suggest_float("sigma2", 0.01, 1.0)
        lr = trial.suggest_float("lr", 1e-4, 1.0, log=True)
        if prune_every and trial.number % prune_every == prune_every - 1:
            raise optuna.TrialPruned()
        v = (sum((a - b) ** 2 for a, b in zip(j, (-30, 40, 10), strict=True)) * 1e-4
             + 0.3 * math.sin(j[0] / 5 + 7 * s2) + 0.01 * abs(math.log10(lr)))
        return (v, s2) if multi else v
    return objective


def _trials(study):
    return [(t.state, t.params, t.values) for t in study.trials]


@pytest.mark.parametrize("multi", [False, True], ids=["one objective", "two objectives"])
@pytest.mark.parametrize("prune_every", [0, 7], ids=["complete", "with pruned trials"])
def test_same_trials_as_optunas_sampler(multi, prune_every):
    directions = ["minimize", "maximize"] if multi else ["minimize"]
    runs = []
    for sampler in (TPESampler(seed=3, **TPE_SETTINGS), optimisers.make_sampler(3)):
        study = optuna.create_study(directions=directions, sampler=sampler)
        study.optimize(_objective(multi, prune_every), n_trials=120)
        runs.append(_trials(study))
    assert runs[0] == runs[1]
    assert isinstance(optimisers.make_sampler(3), tpe.CachedTPESampler)


def test_same_trials_in_a_resumed_journal_study(tmp_path):
    """Two studies in one journal file (trial ids shared between them), each resumed by a
    new sampler, as `run_study` does."""
    runs = []
    for name, make in (("stock", lambda s: TPESampler(seed=s, **TPE_SETTINGS)),
                       ("cached", optimisers.make_sampler)):
        storage = JournalStorage(JournalFileBackend(str(tmp_path / f"{name}.log")))
        for part in (0, 1):
            for study_name in ("a", "b"):
                study = optuna.create_study(study_name=study_name, storage=storage,
                                            directions=["minimize", "maximize"],
                                            sampler=make(10 * part + len(study_name)),
                                            load_if_exists=True)
                study.optimize(_objective(True), n_trials=25)
        runs.append([_trials(optuna.load_study(study_name=n, storage=storage))
                     for n in ("a", "b")])
    assert runs[0] == runs[1]


def test_one_sampler_on_two_studies_keeps_them_apart():
    """In-memory studies in different storages reuse trial ids: the cache must not mix them."""
    shared = optimisers.make_sampler(4)
    stock = TPESampler(seed=4, **TPE_SETTINGS)
    got, want = [], []
    for sampler, out in ((shared, got), (stock, want)):
        for goal in (-50, 50):
            study = optuna.create_study(sampler=sampler)
            study.optimize(lambda t, g=goal: (t.suggest_int("x", -90, 90) - g) ** 2, n_trials=40)
            out.append(_trials(study))
    assert got == want


def test_the_benchmark_compares_equal_studies():
    out = tpe.compare_samplers(40, 1, TPE_SETTINGS, (-80, 80), (0.03, 0.05))
    assert set(out) == {"BBO", "Ours"}
    for stock, cached, same in out.values():
        assert same and stock > 0 and cached > 0
