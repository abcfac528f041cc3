"""Ceilings and floors of the robot experiment: the planners that need no forward model.

Every episode of the robot experiment (book/specification.md, "The robot experiment") also records

- ``nothing``: do nothing; I_robot is I_t itself (the plan says not to move: ``execute`` False);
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
trial costs (the plan's ``trace``) are stored with the episode, so the book can show that the
budget (``scale.oracle_trials``) levels off.  These plans have no inferred image (no model) and
take no planning time worth the name, except the oracle's (``seconds``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import optuna

from .. import kinematics
from ..config import Scale
from ..rig import Rig, SnapshotRig
from .checks import PlanInputError, check_image, check_plan_joints
from .model_ops import target_cost
from .planners import Plan, PlanProblem, build, executed, register
from .study import complete_trials, make_sampler

FLOOR_METHODS = ("nothing", "random", "target_joints")
CEILING_METHODS = ("oracle",)
REFERENCE_METHODS = FLOOR_METHODS + CEILING_METHODS


def _model_free(method: str, joints, *, execute: bool = True, trace=(), seconds: float = 0.0,
                meta: dict | None = None, study=None) -> Plan:
    j = np.asarray(joints, dtype=np.float64)
    run = executed(j)
    return Plan(method=method, joints_deg=j, executed_deg=run, clipped=bool(np.any(run != j)),
                inferred=None, trace=np.asarray(trace, dtype=np.float64), seconds=seconds,
                meta=meta or {}, study=study, execute=execute)


@register("nothing")
@dataclass(frozen=True)
class NothingPlanner:
    """``nothing``: stay at J_t; the outcome is I_t itself."""

    name: ClassVar[str] = "nothing"
    stochastic: ClassVar[bool] = False

    def plan(self, problem: PlanProblem, *, seed: int) -> Plan:
        return _model_free(self.name, check_plan_joints(problem.joints_t_deg, "joints_t"),
                           execute=False)


@register("random")
@dataclass(frozen=True)
class RandomPlanner:
    """``random``: `kinematics.random_target` (section IV-B) drawn from the seed."""

    name: ClassVar[str] = "random"
    stochastic: ClassVar[bool] = True

    def plan(self, problem: PlanProblem, *, seed: int) -> Plan:
        return _model_free(self.name, kinematics.random_target(np.random.default_rng(seed)))


@register("target_joints")
@dataclass(frozen=True)
class TargetJointsPlanner:
    """``target_joints``: the joints at which I_target was taken (`joints_target_deg`)."""

    name: ClassVar[str] = "target_joints"
    stochastic: ClassVar[bool] = False

    def plan(self, problem: PlanProblem, *, seed: int) -> Plan:
        if problem.joints_target_deg is None:
            raise PlanInputError("the target_joints planner needs joints_target_deg, the joints "
                                 "at which I_target was taken (the plan problem has none)")
        return _model_free(self.name, check_plan_joints(problem.joints_target_deg,
                                                        "joints_target"))


def oracle_search(rig: SnapshotRig, snapshot: dict, image_target, *, n_trials: int,
                  bbo_range: tuple[int, int], seed: int) -> optuna.Study:
    """TPE over J on the simulator itself from `snapshot` (module docstring): the study of
    `n_trials` trials, each cost `target_cost` of one execution with fresh noise."""
    if not (isinstance(rig, Rig) and rig.supports_snapshot):
        raise TypeError("the oracle needs a rig that restores snapshots (the simulator); a real "
                        "rig cannot repeat an action from the same state")
    lo, hi = (int(v) for v in bbo_range)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize", sampler=make_sampler(seed))

    def objective(trial: optuna.Trial) -> float:
        j = np.array([trial.suggest_int(f"j{i + 1}", lo, hi) for i in range(kinematics.N_JOINTS)],
                     dtype=np.float64)
        rig.restore(snapshot, stream=False)  # the same state, fresh noise
        return target_cost(image_target, rig.move(j).image)

    study.optimize(objective, n_trials=n_trials, gc_after_trial=False, show_progress_bar=False)
    return study


@dataclass(frozen=True)
class OraclePlanner:
    """``oracle``: `oracle_search` from the problem's rig and snapshot, scored against its
    I_target (the common EMD grid); J* is the best trial's J, the trace every trial's cost."""

    n_trials: int
    bbo_range: tuple[int, int]

    name: ClassVar[str] = "oracle"
    stochastic: ClassVar[bool] = True

    def __post_init__(self):
        try:
            n = int(self.n_trials)
        except (TypeError, ValueError) as e:
            raise PlanInputError(f"the oracle's n_trials must be an integer, got "
                                 f"{self.n_trials!r}") from e
        if n < 1:
            raise PlanInputError(f"the oracle needs at least one trial, got {n}")
        object.__setattr__(self, "n_trials", n)

    def plan(self, problem: PlanProblem, *, seed: int) -> Plan:
        if not (isinstance(problem.rig, Rig) and problem.rig.supports_snapshot):
            raise PlanInputError("the oracle needs a rig that restores snapshots (the simulator); "
                                 "a real rig cannot repeat an action from the same state")
        if problem.snapshot is None:
            raise PlanInputError("the oracle needs the snapshot of the state to plan from")
        check_image(problem.image_target, "image_target")  # checked; scored as given
        t0 = time.perf_counter()
        study = oracle_search(problem.rig, problem.snapshot, problem.image_target,
                              n_trials=self.n_trials, bbo_range=self.bbo_range, seed=seed)
        best = study.best_trial
        j = np.array([best.params[f"j{i + 1}"] for i in range(kinematics.N_JOINTS)],
                     dtype=np.float64)
        costs = [t.value for t in complete_trials(study)]
        return _model_free(self.name, j, trace=costs, seconds=time.perf_counter() - t0,
                           meta={"best_cost": float(best.value), "n_trials": self.n_trials},
                           study=study)


@register("oracle")
def _oracle(scale: Scale, **options) -> OraclePlanner:
    """The oracle with `scale.oracle_trials` trials unless `options` say otherwise."""
    return build(OraclePlanner, **{"n_trials": scale.oracle_trials, **options})


def best_so_far(costs) -> np.ndarray:
    """The running minimum of the oracle's trial costs (its levelling-off curve)."""
    c = np.asarray(costs, np.float64)
    return np.minimum.accumulate(c) if c.size else c
