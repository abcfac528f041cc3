"""Optuna's TPE sampler with its per-trial bookkeeping kept between trials: the same
samples, bit for bit, in less time.

Before every trial Optuna's `TPESampler` rebuilds, from all earlier trials, the parameter
arrays its Parzen estimators are fitted to (`_get_internal_repr`: one dictionary look-up
and one conversion per trial and parameter) and checks every trial's constraints while it
splits them into "below" and "above" (`_split_trials`).  Over a 1000-trial study that is
half a million look-ups each.  A finished trial never changes, so `CachedTPESampler`
converts each trial once and keeps the row; the split calls Optuna's own split of complete
trials.  While it samples, Optuna's log Phi (`_truncnorm._log_ndtr`, a Python call per
number) is replaced by `log_ndtr`, which computes the same numbers from the same libm
functions a whole array at a time.  Everything that
makes a number (the split, the estimators, the candidates, the acquisition function, the
random stream) is Optuna's, called in the same order on equal arrays, so the suggested
parameters are identical to `TPESampler`'s (tests/test_tpe.py checks this on single- and
multi-objective studies, integer and float parameters, and a resumed journal study).

The shortcut is taken only where it is exact: no constant liar, no constraints function,
and every earlier trial complete.  A study with pruned or infeasible trials goes through
`TPESampler`'s own code.  `cablerepro bench tpe` prints both samplers' seconds per trial.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import optuna
from optuna.distributions import BaseDistribution
from optuna.samplers import TPESampler
from optuna.samplers._tpe import _truncnorm
from optuna.samplers._tpe import sampler as _tpe
from optuna.study import Study
from optuna.trial import FrozenTrial, TrialState

_STATES = (TrialState.COMPLETE, TrialState.PRUNED)
_MISSING = object()
_SQRT2 = 2**0.5


def _each(fn, x: np.ndarray) -> np.ndarray:
    """`fn` (a function of one Python float) on every element of the 1-d float array `x`."""
    return np.fromiter(map(fn, x.tolist()), dtype=float, count=x.size)


_C = 1 / _SQRT2
_stock_log_ndtr = _truncnorm._log_ndtr
#: Arrays of at most this many elements go to Optuna's `_log_ndtr` as they are.
SMALL = 64


def log_ndtr(a: np.ndarray) -> np.ndarray:
    """log Phi(a), element for element equal to Optuna's `_truncnorm._log_ndtr`, which calls
    a Python function per element.  Its two common branches (a > 6: -Phi(-a); -20 < a <= 6:
    log Phi(a), Phi from erf or erfc by the same three cases) use the same IEEE arithmetic
    and the same libm functions (`math.erf`, `math.erfc`, `math.log`) element for element
    without a Python call each; the far left tail (a <= -20, and NaN) goes through
    Optuna's own function, and so does a small array (`SMALL` elements or fewer), where
    the branches cost more than they save."""
    if np.size(a) <= SMALL:
        return _stock_log_ndtr(a)
    shape = np.shape(a)
    a = np.asarray(a, dtype=float).ravel()
    x = a / _SQRT2
    low = x < -_C
    central = ~low & (x < _C)
    e = np.empty_like(x)
    if central.any():
        e[central] = _each(math.erf, x[central])
        tail = ~central
        e[tail] = _each(math.erfc, np.where(low, -x, x)[tail])
    else:
        e[...] = _each(math.erfc, np.where(low, -x, x))
    half = 0.5 * e  # Phi(a) = half (low), 0.5 + half (central), 1 - half (high)
    phi = np.where(low, half, np.where(central, 0.5 + half, 1.0 - half))
    mid = (a > -20) & (a <= 6)
    out = -half  # a > 6: -Phi(-a), and Phi(-a) is the low case of -a: 0.5 erfc(a / sqrt 2)
    out[mid] = _each(math.log, phi[mid])
    rest = ~mid & ~(a > 6)
    if rest.any():
        out[rest] = _each(_truncnorm._log_ndtr_single, a[rest])
    return out.reshape(shape)


@contextlib.contextmanager
def _fast_log_ndtr() -> Iterator[None]:
    """Optuna's truncated normal with `log_ndtr` in place of its `_log_ndtr`, for the
    duration of one sampling step (the values are the same; only the time differs)."""
    _truncnorm._log_ndtr = log_ndtr
    try:
        yield
    finally:
        _truncnorm._log_ndtr = _stock_log_ndtr


class CachedTPESampler(TPESampler):
    """`TPESampler` that converts each finished trial's parameters once (see the module)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._storage_seen: object | None = None
        self._rows: dict[tuple, dict[tuple[int, int], tuple | None]] = {}
        self._feasible: set[tuple[int, int]] = set()

    def _caches(self, study: Study) -> None:
        """Empty the caches when the study's storage changes (trial ids are unique only
        within one storage)."""
        if self._storage_seen is not study._storage:
            self._storage_seen, self._rows, self._feasible = study._storage, {}, set()

    def _get_internal_repr(self, trials: list[FrozenTrial],
                           search_space: dict[str, BaseDistribution], study: Study
                           ) -> dict[str, np.ndarray]:
        self._caches(study)
        rows = self._rows.setdefault(tuple((n, repr(d)) for n, d in search_space.items()), {})
        sid, kept = study._study_id, []
        for trial in trials:
            row = rows.get((sid, trial._trial_id), _MISSING)
            if row is _MISSING:
                params = self._get_params(trial, study)
                row = (tuple(d.to_internal_repr(params[name]) for name, d in search_space.items())
                       if search_space.keys() <= params.keys() else None)
                if trial.state.is_finished():
                    rows[(sid, trial._trial_id)] = row
            if row is not None:
                kept.append(row)
        return {name: np.asarray([r[i] for r in kept]) for i, name in enumerate(search_space)}

    def _all_complete_and_feasible(self, study: Study, trials: list[FrozenTrial]) -> bool:
        self._caches(study)
        sid, feasible = study._study_id, self._feasible
        for t in trials:
            if (sid, t._trial_id) in feasible:
                continue
            if t.state != TrialState.COMPLETE or _tpe._get_infeasible_trial_score(t) > 0:
                return False
            feasible.add((sid, t._trial_id))
        return True

    def _sample(self, study: Study, trial: FrozenTrial,
                search_space: dict[str, BaseDistribution]) -> dict[str, Any]:
        with _fast_log_ndtr():
            return self._sample_cached(study, trial, search_space)

    def _sample_cached(self, study: Study, trial: FrozenTrial,
                       search_space: dict[str, BaseDistribution]) -> dict[str, Any]:
        if self._constant_liar or self._constraints_func is not None:
            return super()._sample(study, trial, search_space)
        trials = study._get_trials(deepcopy=False, states=_STATES, use_cache=True)
        if not self._all_complete_and_feasible(study, trials):
            return super()._sample(study, trial, search_space)
        if self._gamma is None:
            self._gamma = (_tpe.default_gamma if len(study.directions) <= 1
                           else _tpe.default_gamma_multiobjective)
        below, above = _tpe._split_complete_trials(trials, study, self._gamma(len(trials)))
        below = sorted(below, key=lambda t: t.number)
        above = sorted(above, key=lambda t: t.number)
        mpe_below = self._build_parzen_estimator(study, search_space, below, handle_below=True)
        mpe_above = self._build_parzen_estimator(study, search_space, above, handle_below=False)
        samples = mpe_below.sample(self._rng.rng, self._n_ei_candidates)
        best = TPESampler._compare(samples,
                                   self._compute_acquisition_func(samples, mpe_below, mpe_above))
        return {name: d.to_external_repr(best[name]) for name, d in search_space.items()}


def compare_samplers(n_trials: int, seed: int, settings: dict[str, Any],
                     bbo_range: tuple[int, int], sigma2_range: tuple[float, float]
                     ) -> dict[str, tuple[float, float, bool]]:
    """Optuna's `TPESampler` and `CachedTPESampler` with `settings` (the planners':
    `study.TPE_SETTINGS`) and `seed`, on the planners' search spaces with a cheap
    objective: BBO (three integer joints in `bbo_range`, one objective) and Ours (the
    joints and sigma^2 in `sigma2_range`, two).
    {study: (CPU seconds with Optuna's, with the cached one, whether every trial is equal)}."""
    lo, hi = bbo_range
    goal = np.array([-30.0, 40.0, 10.0])

    def bbo(trial):
        j = np.array([trial.suggest_int(f"j{i + 1}", lo, hi) for i in range(3)], dtype=float)
        return float(np.sum((j - goal) ** 2) * 1e-4 + 0.1 * np.sin(j[0] / 7.0))

    def ours(trial):
        v = bbo(trial)
        s2 = trial.suggest_float("sigma2", *sigma2_range)
        return v + 0.05 * s2, s2

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out = {}
    for name, objective, directions in (("BBO", bbo, ["minimize"]),
                                        ("Ours", ours, ["minimize", "maximize"])):
        seconds, trials = [], []
        for sampler in (TPESampler, CachedTPESampler):
            study = optuna.create_study(directions=directions,
                                        sampler=sampler(seed=int(seed), **settings))
            c0 = time.thread_time()
            study.optimize(objective, n_trials=n_trials)
            seconds.append(time.thread_time() - c0)
            trials.append([(t.params, t.values) for t in study.trials])
        out[name] = (seconds[0], seconds[1], trials[0] == trials[1])
    return out
