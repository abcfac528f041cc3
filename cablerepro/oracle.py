"""Ceilings and floors of the robot experiment: what needs no forward model.

Every episode of the robot experiment (book/specification.md, "The robot experiment") also records

- ``nothing``: do nothing; I_robot is I_t itself;
- ``random``: a seeded random command (section IV-B's sampling) executed from the snapshot;
- ``target_joints``: the joints at which I_target was taken, executed from the snapshot (the
  cable was elsewhere then, so this is not the target state);
- ``oracle``: black-box search on the simulator itself.  TPE (the same sampler and search space
  as BBO: three integers in ``scale.bbo_range``) over J, each trial executed from the restored
  snapshot of the episode, its cost the EMD (W2^2, mm^2, on the common grid) between the
  outcome and I_target.  Trials restore the physical state only (``restore(stream=False)``), so
  each draws fresh noise: the oracle cannot tune J to one noise draw, exactly as a planner with
  a perfect model of the mean outcome could not.  Its J* is then executed like every method's,
  from the snapshot with the episode's own random stream.

Only a simulator can give the oracle: it needs to repeat an action from the same state.  Its
best-so-far curve is stored with the episode, so the book can show that the budget
(``scale.oracle_trials``) levels off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import optuna
from optuna.trial import TrialState

from . import emd as emd_mod
from . import kinematics
from .config import Scale
from .optimisers import make_sampler
from .rig import Rig, SnapshotRig

FLOOR_METHODS = ("nothing", "random", "target_joints")
CEILING_METHODS = ("oracle",)
REFERENCE_METHODS = FLOOR_METHODS + CEILING_METHODS
#: The cost of a trial whose outcome has no cable in view (the EMD is undefined): worse than
#: any reachable EMD (the table's diagonal is 944 mm, so W2^2 < 1e6 mm^2).
NO_CABLE_COST = 1e7


@dataclass
class OraclePlan:
    joints_deg: np.ndarray  # the best J found (deg)
    best_cost: float  # its cost in the search (W2^2, mm^2; one noisy execution)
    costs: np.ndarray  # every trial's cost, in order
    trials: int


def target_cost(image_target, image) -> float:
    """W2^2 (mm^2) between I_target and an outcome on the common grid; NO_CABLE_COST when the
    outcome shows no cable."""
    v = emd_mod.emd_table(image_target, image)["w2"]
    return NO_CABLE_COST if not math.isfinite(v) else float(v)


def oracle_plan(rig: SnapshotRig, snapshot: dict, image_target, scale: Scale, seed: int,
                n_trials: int | None = None) -> OraclePlan:
    """TPE over J on the simulator itself from `snapshot` (module docstring)."""
    if not (isinstance(rig, Rig) and rig.supports_snapshot):
        raise TypeError("the oracle needs a rig that restores snapshots (the simulator); a real "
                        "rig cannot repeat an action from the same state")
    n = scale.oracle_trials if n_trials is None else int(n_trials)
    if n < 1:
        raise ValueError(f"the oracle needs at least one trial, got {n}")
    lo, hi = (int(v) for v in scale.bbo_range)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=make_sampler(seed))

    def objective(trial: optuna.Trial) -> float:
        j = np.array([trial.suggest_int(f"j{i + 1}", lo, hi) for i in range(kinematics.N_JOINTS)],
                     dtype=np.float64)
        rig.restore(snapshot, stream=False)  # the same state, fresh noise
        return target_cost(image_target, rig.move(j).image)

    study.optimize(objective, n_trials=n, gc_after_trial=False, show_progress_bar=False)
    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    best = study.best_trial
    j = np.array([best.params[f"j{i + 1}"] for i in range(kinematics.N_JOINTS)], dtype=np.float64)
    return OraclePlan(j, float(best.value), np.array([t.value for t in trials], np.float64), n)


def best_so_far(costs) -> np.ndarray:
    """The running minimum of the oracle's trial costs (its levelling-off curve)."""
    c = np.asarray(costs, np.float64)
    return np.minimum.accumulate(c) if c.size else c

