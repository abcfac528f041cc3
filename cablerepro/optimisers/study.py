"""Optuna for the planners that search (bbo, ours, the oracle): the seeded TPE sampler with
every setting explicit, studies in memory or in a resumable journal file, the clock that
splits a study's time between the model and the sampler, and the Pareto front."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import torch
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend
from optuna.trial import FrozenTrial, TrialState

from .. import store
from .checks import PlanInputError
from .model_ops import PLAN_TORCH_THREADS
from .tpe import CachedTPESampler

# Every TPE argument, spelled out.  Arguments that Optuna 5 deprecates (consider_prior,
# prior_weight, consider_magic_clip, consider_endpoints, gamma, weights,
# warn_independent_sampling) warn when passed at all, so they are left unset; their fixed
# values are recorded here with the rest.  multivariate=True [choice]: the joints of a
# redundant arm are strongly coupled, so they are modelled jointly (Optuna's default is
# True for one objective and False for several; we use True for both).
TPE_SETTINGS: dict[str, Any] = {
    "n_startup_trials": 10,
    "n_ei_candidates": 24,
    "multivariate": True,
    "group": False,
    "constant_liar": False,
}
TPE_FIXED_DEFAULTS: dict[str, Any] = {
    "consider_prior": True, "prior_weight": 1.0, "consider_magic_clip": True,
    "consider_endpoints": False, "constraints_func": None,
    "gamma": "default_gamma (default_gamma_multiobjective "
    "for several objectives)", "weights": "default_weights", "warn_independent_sampling": False,
}


def make_sampler(seed: int) -> CachedTPESampler:
    """TPE with every setting explicit (TPE_SETTINGS) and seeded: Optuna's `TPESampler`
    with its per-trial bookkeeping cached (`tpe.CachedTPESampler`, the same samples)."""
    return CachedTPESampler(seed=int(seed), **TPE_SETTINGS)


def resume_seed(seed: int, n_done: int) -> int:
    """The sampler seed of a study with `n_done` complete trials.  A resumed study gets a
    fresh but reproducible sampler stream, so it does not repeat the random start-up points
    already tried; an uninterrupted run uses `seed` itself."""
    if n_done == 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed), int(n_done)]).generate_state(1)[0])


def digest(*parts) -> str:
    """A short hash of arrays (their bytes) and other values (their repr): a study's name."""
    h = hashlib.sha256()
    for p in parts:
        blob = np.ascontiguousarray(p).tobytes() if isinstance(p, np.ndarray) else repr(p).encode()
        h.update(blob)
    return h.hexdigest()[:12]


def open_study(name: str, directions: list[str], seed: int, storage: str | Path | None
               ) -> optuna.Study:
    """A new in-memory study, or a study in the journal file `storage` (created, or loaded
    when it exists; trials left RUNNING by an interruption are marked FAIL)."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    if storage is None:
        return optuna.create_study(study_name=name, directions=directions,
                                   sampler=make_sampler(seed))
    Path(storage).parent.mkdir(parents=True, exist_ok=True)
    st = JournalStorage(JournalFileBackend(str(storage)))
    study = optuna.create_study(study_name=name, storage=st, directions=directions,
                                sampler=make_sampler(seed), load_if_exists=True)
    if [d.name.lower() for d in study.directions] != directions:
        raise PlanInputError(f"study {name!r} in {storage} has other directions")
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        st.set_trial_state_values(t._trial_id, TrialState.FAIL)
    return study


class _Clock:
    """Seconds spent in the model, wall-clock and CPU of this thread (the objectives time
    themselves after the suggest_* calls, inside which Optuna's TPE does its sampling).
    With one torch thread all model work runs on this thread, so CPU time is robust to
    other load on a shared machine."""

    seconds = 0.0
    cpu_seconds = 0.0

    def add(self, t0: float, c0: float) -> None:
        self.seconds += time.perf_counter() - t0
        self.cpu_seconds += time.thread_time() - c0


clock = _Clock()


def run_study(study: optuna.Study, objective, n_trials: int, seed: int,
              attrs: dict[str, Any]) -> dict[str, Any]:
    """Run the trials still missing out of `n_trials`; time the objective (the model)."""
    done = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    if done == 0:
        for k, v in attrs.items():
            study.set_user_attr(k, v)
    else:
        old = study.user_attrs.get("inputs")
        if old is not None and old != attrs.get("inputs"):
            raise PlanInputError(f"study {study.study_name!r} was made for other inputs")
    study.sampler = make_sampler(resume_seed(seed, done))
    remaining = max(n_trials - done, 0)
    clock.seconds = clock.cpu_seconds = 0.0
    t0, c0 = time.perf_counter(), time.thread_time()
    if remaining:
        with torch.inference_mode():
            study.optimize(objective, n_trials=remaining, gc_after_trial=False,
                           show_progress_bar=False)
    total, cpu = time.perf_counter() - t0, time.thread_time() - c0
    return {"trials_before": done, "trials_run": remaining, "model_seconds": clock.seconds,
            "study_seconds": total, "sampler_seconds": total - clock.seconds,
            "model_cpu_seconds": clock.cpu_seconds, "study_cpu_seconds": cpu,
            "sampler_cpu_seconds": cpu - clock.cpu_seconds, "torch_threads": PLAN_TORCH_THREADS}


def complete_trials(study: optuna.Study) -> list[FrozenTrial]:
    """The complete trials of `study`, in the order they were run."""
    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))


def pareto_front(study: optuna.Study) -> list[FrozenTrial]:
    """The non-dominated complete trials of a multi-objective study, respecting its
    directions (for MOBBO: lowest g1, highest sigma^2), sorted by the first objective."""
    trials = complete_trials(study)
    if not trials:
        return []
    sign = np.array([1.0 if d == optuna.study.StudyDirection.MINIMIZE else -1.0
                     for d in study.directions])
    v = np.array([t.values for t in trials], dtype=np.float64) * sign  # all minimised
    le = np.all(v[:, None, :] <= v[None, :, :], axis=2)  # le[i, j]: i <= j everywhere
    lt = np.any(v[:, None, :] < v[None, :, :], axis=2)
    dominated = np.any(le & lt, axis=0)  # some i dominates j
    front = [t for t, d in zip(trials, dominated, strict=True) if not d]
    return sorted(front, key=lambda t: (t.values[0], t.number))


def journal_file(folder: str | Path, index: int, method: str) -> Path:
    """The Optuna journal of `method`'s study on episode `index` in journals folder `folder`
    (`experiment.evaluate(..., journals=True)` keeps them in `<results>/journals/`)."""
    return Path(folder) / f"episode-{index:04d}-{method}.log"


def save_journal(study, path: str | Path) -> Path:
    """A finished Optuna study (directions, user attributes, every trial) as the journal file
    `path`, written atomically: the file is complete or absent, never a study in progress."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "journal.log"
        copy = optuna.create_study(study_name=study.study_name, directions=study.directions,
                                   storage=JournalStorage(JournalFileBackend(str(log))))
        for k, v in study.user_attrs.items():
            copy.set_user_attr(k, v)
        copy.add_trials(study.get_trials(deepcopy=False))
        return store.atomic_write_bytes(path, log.read_bytes())
