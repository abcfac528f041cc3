"""The ways to choose J*_{t+1} (paper sections II-B, V-A, V-C; book/specification.md,
section The planners), one contract for all: ``get_planner(name, scale).plan(problem,
seed=s)`` turns a `PlanProblem` into a `Plan`.

Modules, one concept each:

- `checks`: PlanInputError and the checks of a planner's inputs;
- `model_ops`: the forward model as planners use it (`Context`, `predict`, g1 of eq. 3);
- `gradient`: Adam through the model, the MSE and distance-transform losses;
- `study`: Optuna (the seeded TPE sampler, journal storage and resume, the clock, the
  Pareto front);
- `tpe`: that sampler, Optuna's TPE with its per-trial bookkeeping cached (the same
  suggestions in less time);
- `planners`: the `Planner` protocol, `PlanProblem`, `Plan`, the model planners
  (gradient, gradient_dt, bbo, ours) and the registry (`PLANNERS`, `get_planner`,
  `register`, and `plan`, a shortcut for the model planners);
- `references`: the planners that need no model, the floors (nothing, random,
  target_joints) and the oracle that searches the simulator;
- `simulated`: BBO and Ours with the simulator as their forward model (bbo_sim, ours_sim).
"""

from ..kinematics import JOINT_LIMIT_DEG, N_JOINTS
from ..threads import torch_threads
from .checks import PlanInputError, check_image, check_n_trials, check_plan_joints, check_sigma2_range
from .gradient import DT_LOSS, distance_image, dt_loss_fn, gradient_descent, joint_gradient, make_loss
from .model_ops import (
    NO_CABLE_COST,
    OBJECTIVES,
    PLAN_TORCH_THREADS,
    Context,
    draw_eps,
    eval_mode,
    g1,
    g1_batch,
    g1_values,
    make_context,
    predict,
    reparameterise,
    samples_deg,
    target_cost,
)
from .planners import (
    METHODS,
    PLANNERS,
    BBOPlanner,
    GradientPlanner,
    GradientResult,
    OursPlanner,
    Plan,
    Planner,
    PlanProblem,
    executed,
    get_planner,
    plan,
    register,
    select_ours,
)
from .references import (
    CEILING_METHODS,
    FLOOR_METHODS,
    REFERENCE_METHODS,
    NothingPlanner,
    OraclePlanner,
    RandomPlanner,
    TargetJointsPlanner,
    best_so_far,
    oracle_search,
)
from .simulated import SIM_METHODS, SimulatedPlanner, SimulatorModel, sim_options
from .study import (
    TPE_FIXED_DEFAULTS,
    TPE_SETTINGS,
    clock,
    complete_trials,
    make_sampler,
    open_study,
    pareto_front,
    resume_seed,
    run_study,
)

__all__ = [
    "BBOPlanner", "CEILING_METHODS", "Context", "DT_LOSS", "FLOOR_METHODS", "GradientPlanner",
    "GradientResult", "JOINT_LIMIT_DEG", "METHODS", "NO_CABLE_COST", "N_JOINTS", "NothingPlanner",
    "OBJECTIVES",
    "OraclePlanner", "OursPlanner", "PLANNERS", "PLAN_TORCH_THREADS", "Plan", "PlanInputError",
    "PlanProblem", "Planner", "REFERENCE_METHODS", "RandomPlanner",
    "SIM_METHODS", "SimulatedPlanner", "SimulatorModel", "TPE_FIXED_DEFAULTS",
    "TPE_SETTINGS", "TargetJointsPlanner", "best_so_far", "check_image", "check_n_trials",
    "check_plan_joints", "check_sigma2_range", "clock", "complete_trials", "distance_image",
    "draw_eps", "dt_loss_fn", "eval_mode", "executed", "g1", "g1_batch", "g1_values",
    "get_planner", "gradient_descent", "joint_gradient", "make_context", "make_loss",
    "make_sampler", "open_study", "oracle_search", "pareto_front", "plan", "predict",
    "reparameterise", "samples_deg", "sim_options",
    "register", "resume_seed", "run_study", "select_ours", "target_cost", "torch_threads",
]
