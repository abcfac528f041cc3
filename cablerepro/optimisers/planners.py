"""The planners of J*_{t+1} (paper sections II-B, V-A, V-C; book/specification.md, section
The planners) behind one contract, and the registry that names them.

A `Planner` turns a `PlanProblem` (I_t, J_t, I_target, the model, and for the planners that
search the simulator a rig and its snapshot) into a `Plan`: ``planner.plan(problem, seed=s)``.
Its options (trial budget, sigma^2 band, random start, journal file) are fields of the planner,
built from a `Scale` by ``get_planner(name, scale, **options)``.

The four model planners share the model f(I_t, J_t, J_{t+1}) -> I_{t+1}:

1. ``gradient``: J starts uniform at random in the normalised range [0, 1]^3 (seeded); Adam
   on MSE(f(I_t, J_t, J), I_target) (section V-A).  Nothing keeps J in range.
2. ``gradient_dt``: the same with the target turned into a distance image by
   ``cv2.distanceTransform`` (Kawaharazuka et al. 2019); the loss is documented in
   `cablerepro.optimisers.gradient` (`DT_LOSS`).
3. ``bbo``: Optuna TPE over three integers in ``scale.bbo_range`` (deg), objective MSE
   (sigma^2 = 0 in eq. 4), ``scale.n_trials`` trials.
4. ``ours`` (MOBBO, eqs. 3-4): multi-objective TPE over mu (three integers in
   ``scale.bbo_range`` deg) and sigma^2 (float in ``sigma2_range``, default
   ``scale.sigma2_robot``).  Objective 1, minimised:
   g1(mu, sigma) = 1/m sum_i MSE(f(I_t, J_t, mu + sigma^2 eps_i), I_target), eps_i ~ N(0, I),
   on normalised joints.  The paper reparameterises J = mu + sigma^2 eps (so sigma^2 acts as
   a standard deviation); we keep it as written.  eq. 3 writes 1/(2m) sum of squared errors;
   we use the per-pixel mean, a constant factor that changes no ranking, so g1 at sigma^2 = 0
   equals the BBO objective.  The m samples eps_i are drawn once per plan from the seed
   (common random numbers), so g1 is a deterministic function of (mu, sigma^2) and TPE sees
   no sampling noise; the samples mu + sigma^2 eps are fed to the model unclipped (they
   are model inputs only, never executed).  Objective 2, maximised: sigma^2.  Selection:
   among the trials with sigma^2 in the band, the lowest g1 gives J* = mu, and
   I_inferred = f(I_t, J_t, mu).

The floors and the ceiling of the robot experiment, which need no model (``nothing``,
``random``, ``target_joints``, ``oracle``), are planners of the same registry
(`cablerepro.optimisers.references`).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
import optuna
import torch
from optuna.trial import FrozenTrial, TrialState

from ..config import Scale
from ..kinematics import JOINT_LIMIT_DEG, N_JOINTS, denormalise, normalise
from ..threads import torch_threads
from .checks import PlanInputError, check_n_trials, check_plan_joints, check_sigma2_range
from .gradient import DT_LOSS, LOSSES, gradient_descent, make_loss
from .model_ops import (
    PLAN_TORCH_THREADS,
    Context,
    check_objective,
    draw_eps,
    eval_mode,
    g1_batch,
    make_context,
)
from .study import (
    TPE_FIXED_DEFAULTS,
    TPE_SETTINGS,
    clock,
    complete_trials,
    digest,
    open_study,
    run_study,
)

#: The planners that use the forward model (the methods of `plan`).
METHODS = ("gradient", "gradient_dt", "bbo", "ours")


# ----------------------------------------------------------------------------- the contract


@dataclass(frozen=True, eq=False)
class PlanProblem:
    """What a planner may need.  Images: float (42, 64) in [0, 1] on the model grid; joints
    in degrees.  `model`: the forward model (None for the planners that need none);
    `rig`/`snapshot`: a rig that restores snapshots and the state to plan from (the oracle);
    `joints_target_deg`: the joints at which I_target was taken (the ``target_joints`` floor).
    Each planner checks what it uses and raises PlanInputError naming what is wrong."""

    image_t: Any
    joints_t_deg: Any
    image_target: Any
    model: torch.nn.Module | None = None
    rig: Any = None
    snapshot: dict | None = None
    joints_target_deg: Any = None


@dataclass
class Plan:
    """The result of one planner run.

    joints_deg: J* as planned (the gradient methods may leave [-90, 90]); executed_deg: what
    the rig may execute (clipped to the joint limits, [-90, 90]); clipped: whether clipping
    changed it; inferred: f(I_t, J_t, executed J*), (42, 64) float32 (None for the planners
    without a model); mse: MSE(inferred, I_target) (NaN without a model); trace: 1-D float64,
    the loss at each step (gradient methods: steps + 1 values, the last at J*) or each
    complete trial's objective in the order run (bbo: MSE; ours: g1; oracle: W2^2 in mm^2),
    empty for the floors; study: the Optuna study of the planners that search (else None);
    init_deg: the start of the gradient methods; sigma2: the selected sigma^2 (ours);
    execute: False where the plan is to leave the rig as it is (``nothing``)."""

    method: str
    joints_deg: np.ndarray
    executed_deg: np.ndarray
    clipped: bool
    inferred: np.ndarray | None
    trace: np.ndarray
    init_deg: np.ndarray | None = None
    sigma2: float | None = None
    seconds: float = 0.0
    mse: float = float("nan")
    meta: dict[str, Any] = field(default_factory=dict)
    study: optuna.Study | None = None
    execute: bool = True


@runtime_checkable
class Planner(Protocol):
    """Chooses J*_{t+1} for a `PlanProblem`.  `stochastic`: whether the seed changes the plan."""

    name: str
    stochastic: bool

    def plan(self, problem: PlanProblem, *, seed: int) -> Plan: ...


def executed(joints_deg) -> np.ndarray:
    """What a rig may execute: J* clipped to the joint limits."""
    return np.clip(joints_deg, -JOINT_LIMIT_DEG, JOINT_LIMIT_DEG)


def _finish(method: str, ctx: Context, joints_deg: np.ndarray, trace: np.ndarray, t0: float,
            meta: dict, init_deg=None, sigma2=None, study=None) -> Plan:
    joints_deg = np.asarray(joints_deg, dtype=np.float64)
    run = executed(joints_deg)
    inferred = ctx.predict_deg(run)[0]
    mse = float(np.mean((inferred - ctx.target_np) ** 2))
    meta.setdefault("optuna_version", optuna.__version__)
    meta.setdefault("torch_version", torch.__version__)
    return Plan(method=method, joints_deg=joints_deg, executed_deg=run,
                clipped=bool(np.any(run != joints_deg)), inferred=inferred,
                trace=np.asarray(trace, dtype=np.float64), init_deg=init_deg, sigma2=sigma2,
                seconds=time.perf_counter() - t0, mse=mse, meta=meta, study=study)


def build(cls, **options) -> Any:
    """A planner of dataclass `cls` from keyword options, an unknown one refused by name."""
    known = [f.name for f in fields(cls)]
    bad = sorted(set(options) - set(known))
    if bad:
        raise PlanInputError(f"{cls.__name__} has no option(s) {bad}; its options are {known}")
    return cls(**options)


def _inputs_digest(ctx: Context, *extra) -> str:
    return digest(ctx.image_t, ctx.jt.cpu().numpy(), ctx.target_np, *extra)


def _variant_attrs(ctx: Context, repeats: int = 1) -> dict:
    """What a study's name and user attributes add for the options beyond the paper's
    planners (an objective other than MSE, several outcomes a trial); nothing for the
    paper's, whose studies keep the names and attributes they had."""
    return {**({} if ctx.objective == "mse" else {"objective": ctx.objective}),
            **({} if repeats == 1 else {"repeats": repeats})}


@contextlib.contextmanager
def _planning(problem: PlanProblem, objective: str = "mse"):
    """The model planners' set-up, in one place: the problem's checked `Context` (I_t encoded
    once, scoring with `objective`), then the model in eval mode on `PLAN_TORCH_THREADS`
    threads while planning."""
    ctx = make_context(problem.model, problem.image_t, problem.joints_t_deg, problem.image_target,
                       objective)
    with eval_mode(problem.model), torch_threads(PLAN_TORCH_THREADS):
        yield ctx


# ----------------------------------------------------------------------------- gradient


@dataclass(frozen=True, eq=False)
class GradientResult:
    """`runs` gradient descents from one problem (`GradientPlanner.plan_batch`): starts,
    results as planned and as executed (deg, (runs, 3)), whether clipping changed each, the
    MSE of f(I_t, J_t, executed) to I_target (runs,) and the final loss (runs,)."""

    image_t: np.ndarray
    init_deg: np.ndarray
    joints_deg: np.ndarray
    executed_deg: np.ndarray
    clipped: np.ndarray
    mse: np.ndarray
    final_loss: np.ndarray
    seconds: float


@dataclass(frozen=True, eq=False)
class GradientPlanner:
    """``gradient`` (loss "mse") and ``gradient_dt`` (loss "dt"): Adam on normalised joints,
    `steps` steps of `lr`, from `init_deg` or (None) a seeded uniform start in [0, 1]^3."""

    steps: int
    lr: float
    loss: str = "mse"
    init_deg: Any = None

    def __post_init__(self):
        if self.loss not in LOSSES:
            raise PlanInputError(f"unknown loss {self.loss!r}; choose one of {LOSSES}")
        if int(self.steps) < 0:
            raise PlanInputError(f"steps must be >= 0, got {self.steps}")
        if self.init_deg is not None:
            object.__setattr__(self, "init_deg", check_plan_joints(self.init_deg, "init_deg"))

    @property
    def name(self) -> str:
        return "gradient" if self.loss == "mse" else "gradient_dt"

    @property
    def stochastic(self) -> bool:
        return self.init_deg is None

    def plan(self, problem: PlanProblem, *, seed: int) -> Plan:
        t0 = time.perf_counter()
        with _planning(problem) as ctx:
            if self.init_deg is None:
                init01 = np.random.default_rng(int(seed)).uniform(0.0, 1.0, N_JOINTS)
            else:
                init01 = normalise(self.init_deg)
            fn = make_loss(ctx, self.loss)
            final01, hist = gradient_descent(ctx, init01[None], self.steps, self.lr, fn)
            meta = {"loss": "MSE" if self.loss == "mse" else DT_LOSS, "steps": self.steps,
                    "lr": self.lr, "optimiser": "torch.optim.Adam"}
            return _finish(self.name, ctx, denormalise(final01[0]), hist[:, 0], t0, meta,
                           init_deg=denormalise(init01))

    def plan_batch(self, problem: PlanProblem, init01) -> GradientResult:
        """Descents from each normalised start of `init01` (runs, 3) as one batch (Adam is
        elementwise, so this equals `runs` separate runs; Fig. 4); the MSEs are one batch."""
        t0 = time.perf_counter()
        with _planning(problem) as ctx:
            init01 = np.atleast_2d(np.asarray(init01, dtype=np.float64))
            final01, hist = gradient_descent(ctx, init01, self.steps, self.lr,
                                             make_loss(ctx, self.loss))
        grad = denormalise(final01)
        run = executed(grad)
        imgs = ctx.predict_deg(run)
        mse = np.mean((imgs - ctx.target_np[None]) ** 2, axis=(1, 2)).astype(np.float64)
        return GradientResult(ctx.image_t, denormalise(init01), grad, run,
                              np.any(run != grad, axis=1), mse, hist[-1],
                              time.perf_counter() - t0)


# ----------------------------------------------------------------------------- bbo


@dataclass(frozen=True, eq=False)
class BBOPlanner:
    """``bbo``: TPE over three integers in `bbo_range` (deg), objective MSE, `n_trials`
    trials; `storage`: a journal file in which a study of the same name resumes.
    `repeats`: outcomes of f per trial, the objective their mean (1 for a deterministic
    model; ``bbo_sim``, whose f is a rollout with fresh noise, averages several).
    `objective`: "mse" (the paper's) or "w2" (`model_ops.OBJECTIVES`)."""

    n_trials: int
    bbo_range: tuple[int, int]
    storage: str | Path | None = None
    study_name: str | None = None
    repeats: int = 1
    objective: str = "mse"

    name: ClassVar[str] = "bbo"
    stochastic: ClassVar[bool] = True

    def __post_init__(self):
        object.__setattr__(self, "n_trials", check_n_trials(self.n_trials))
        object.__setattr__(self, "repeats", check_n_trials(self.repeats, "repeats"))
        check_objective(self.objective)

    def plan(self, problem: PlanProblem, *, seed: int) -> Plan:
        t0 = time.perf_counter()
        with _planning(problem, self.objective) as ctx:
            return self._plan(ctx, seed, t0)

    def _plan(self, ctx: Context, seed: int, t0: float) -> Plan:
        n, storage, r = self.n_trials, self.storage, self.repeats
        lo, hi = (int(v) for v in self.bbo_range)
        dg = _inputs_digest(ctx, "bbo", seed, lo, hi, *_variant_attrs(ctx, r).items())
        study = open_study(self.study_name or f"bbo-{dg}", ["minimize"], seed, storage)

        def objective(trial: optuna.Trial) -> float:
            j = [trial.suggest_int(f"j{i + 1}", lo, hi) for i in range(N_JOINTS)]
            t, c = time.perf_counter(), time.thread_time()
            x = torch.as_tensor(normalise(j), dtype=torch.float32, device=ctx.device).reshape(1, 3)
            v = float(ctx.losses(ctx.decode(x.expand(r, N_JOINTS))).mean())
            clock.add(t, c)
            return v

        attrs = {"method": "bbo", "inputs": dg, "seed": int(seed), "bbo_range": [lo, hi],
                 "optuna_version": optuna.__version__, "tpe": TPE_SETTINGS,
                 **_variant_attrs(ctx, repeats=r)}
        info = run_study(study, objective, n, seed, attrs)
        best = study.best_trial
        j = np.array([best.params[f"j{i + 1}"] for i in range(N_JOINTS)], dtype=np.float64)
        meta = {"tpe": TPE_SETTINGS, "tpe_fixed": TPE_FIXED_DEFAULTS, "n_trials": n,
                "repeats": r, "objective": ctx.objective, "study_name": study.study_name,
                "storage": None if storage is None else str(storage),
                "best_value": best.value, **info}
        trace = [t.value for t in complete_trials(study)]
        return _finish("bbo", ctx, j, trace, t0, meta, study=study)


# ----------------------------------------------------------------------------- ours


@dataclass(frozen=True, eq=False)
class OursPlanner:
    """``ours`` (MOBBO, eqs. 3-4): TPE over mu (three integers in `bbo_range` deg) and sigma^2
    (in `sigma2_range`), objectives g1 (m = `m_samples`, minimised) and sigma^2 (maximised);
    J* = the mu of the lowest g1 with sigma^2 in the band (`select_ours`).  `objective`:
    what g1 averages over the samples, "mse" (eq. 3) or "w2" (`model_ops.OBJECTIVES`)."""

    n_trials: int
    bbo_range: tuple[int, int]
    m_samples: int
    sigma2_range: tuple[float, float]
    storage: str | Path | None = None
    study_name: str | None = None
    objective: str = "mse"

    name: ClassVar[str] = "ours"
    stochastic: ClassVar[bool] = True

    def __post_init__(self):
        object.__setattr__(self, "n_trials", check_n_trials(self.n_trials))
        object.__setattr__(self, "sigma2_range", check_sigma2_range(self.sigma2_range))
        object.__setattr__(self, "m_samples", int(self.m_samples))
        check_objective(self.objective)

    def plan(self, problem: PlanProblem, *, seed: int) -> Plan:
        t0 = time.perf_counter()
        with _planning(problem, self.objective) as ctx:
            return self._plan(ctx, seed, t0)

    def _plan(self, ctx: Context, seed: int, t0: float) -> Plan:
        n, band, storage = self.n_trials, self.sigma2_range, self.storage
        lo, hi = (int(v) for v in self.bbo_range)
        s_lo, s_hi = band
        m = self.m_samples
        eps = draw_eps(m, seed, ctx.device)
        dg = _inputs_digest(ctx, "ours", seed, lo, hi, s_lo, s_hi, m, *_variant_attrs(ctx).items())
        study = open_study(self.study_name or f"ours-{dg}", ["minimize", "maximize"], seed,
                           storage)
        deg2n = 1.0 / (2 * JOINT_LIMIT_DEG)

        def objective(trial: optuna.Trial) -> tuple[float, float]:
            mu = [trial.suggest_int(f"mu{i + 1}", lo, hi) for i in range(N_JOINTS)]
            s2 = trial.suggest_float("sigma2", s_lo, s_hi)
            t, c = time.perf_counter(), time.thread_time()
            mu01 = torch.tensor([(v + JOINT_LIMIT_DEG) * deg2n for v in mu], dtype=torch.float32,
                                device=ctx.device)
            v = float(g1_batch(ctx, mu01, s2, eps))  # eq. 3, one fused pass
            clock.add(t, c)
            return v, s2

        attrs = {"method": "ours", "inputs": dg, "seed": int(seed), "bbo_range": [lo, hi],
                 "sigma2_range": [s_lo, s_hi], "m_samples": m, **_variant_attrs(ctx),
                 "optuna_version": optuna.__version__, "tpe": TPE_SETTINGS}
        info = run_study(study, objective, n, seed, attrs)
        best = select_ours(study, band)
        mu = np.array([best.params[f"mu{i + 1}"] for i in range(N_JOINTS)], dtype=np.float64)
        meta = {"tpe": TPE_SETTINGS, "tpe_fixed": TPE_FIXED_DEFAULTS, "n_trials": n,
                "m_samples": m, "sigma2_range": [s_lo, s_hi], "objective": ctx.objective,
                "g1": best.values[0],
                "study_name": study.study_name,
                "storage": None if storage is None else str(storage),
                "reparameterisation": "J = mu + sigma^2 * eps (as written in the paper)", **info}
        trace = [t.values[0] for t in complete_trials(study)]
        return _finish("ours", ctx, mu, trace, t0, meta, sigma2=float(best.params["sigma2"]),
                       study=study)


def select_ours(study: optuna.Study, band: tuple[float, float]) -> FrozenTrial:
    """Section V-C: among complete trials with sigma^2 in `band`, the one with lowest g1."""
    s_lo, s_hi = band
    trials = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
              if s_lo <= t.params["sigma2"] <= s_hi]
    if not trials:
        raise RuntimeError(f"no complete trial with sigma^2 in [{s_lo}, {s_hi}]")
    return min(trials, key=lambda t: (t.values[0], t.number))


# ----------------------------------------------------------------------------- the registry

#: name -> factory(scale, **options) -> Planner; filled by `register`.
PLANNERS: dict[str, Callable[..., Planner]] = {}


def register(name: str) -> Callable:
    """Register a planner under `name`: a factory ``(scale, **options) -> Planner``, or a
    planner dataclass, built from its options alone (`build`)."""

    def add(factory):
        if name in PLANNERS:
            raise ValueError(f"a planner named {name!r} is registered already")
        if isinstance(factory, type):
            PLANNERS[name] = lambda scale, **options: build(factory, **options)
        else:
            PLANNERS[name] = factory
        return factory

    return add


def scale_options(name: str, scale: Scale) -> dict[str, Any]:
    """The options planner `name` takes from the planning fields of `scale` by default (the
    model planners; the oracle takes its trial budget, a field of the robot experiment,
    itself, and the floors take none)."""
    search = {"n_trials": scale.n_trials, "bbo_range": scale.bbo_range}
    descent = {"steps": scale.grad_steps, "lr": scale.grad_lr}
    return {"gradient": descent, "gradient_dt": {**descent, "loss": "dt"}, "bbo": search,
            "ours": {**search, "m_samples": scale.m_samples, "sigma2_range": scale.sigma2_robot},
            "oracle": {"bbo_range": scale.bbo_range}}.get(name, {})


def get_planner(name: str, scale: Scale, **options) -> Planner:
    """The planner `name` with its options from `scale` (`scale_options`), overridden by
    `options` (an option that is None keeps the scale's value).  An unknown name is a
    PlanInputError (a ValueError) that lists the registered ones."""
    factory = PLANNERS.get(name) if isinstance(name, str) else None
    if factory is None:
        raise PlanInputError(f"unknown method {name!r}; choose one of {tuple(PLANNERS)}")
    given = {k: v for k, v in options.items() if v is not None}
    if name == "gradient_dt" and "loss" in given:
        raise PlanInputError("the gradient_dt planner's loss is fixed (dt)")
    return factory(scale, **{**scale_options(name, scale), **given})


register("gradient")(GradientPlanner)
register("gradient_dt")(GradientPlanner)
register("bbo")(BBOPlanner)
register("ours")(OursPlanner)

_PLAN_OPTIONS = {"gradient": ("init_deg",), "gradient_dt": ("init_deg",),
                 "bbo": ("n_trials", "storage", "study_name"),
                 "ours": ("n_trials", "storage", "study_name", "sigma2_range")}


def plan(method: str, model: torch.nn.Module, image_t, joints_t_deg, image_target,
         scale: Scale, seed: int, *, storage: str | Path | None = None,
         sigma2_range: tuple[float, float] | None = None, n_trials: int | None = None,
         init_deg=None, study_name: str | None = None) -> Plan:
    """Choose J*_{t+1} with the model planner `method` (one of METHODS) so that
    f(I_t, J_t, J*) ~ I_target: ``get_planner(method, scale, ...).plan(problem, seed=seed)``.

    Images: float (42, 64) in [0, 1]; joints in degrees.  `seed` fixes the random start
    (gradient methods), the sampler and the eps of g1.  `storage`: a journal file for the
    Optuna study (bbo, ours): an existing study of the same name resumes and runs only the
    missing trials.  `n_trials` overrides `scale.n_trials`; `sigma2_range` overrides
    `scale.sigma2_robot` (ours); `init_deg` overrides the random start (gradient methods);
    an option the method does not use is ignored.
    """
    if method not in METHODS:
        raise PlanInputError(f"unknown method {method!r}; choose one of {METHODS}")
    given = {"storage": storage, "sigma2_range": sigma2_range, "n_trials": n_trials,
             "init_deg": init_deg, "study_name": study_name}
    options = {k: given[k] for k in _PLAN_OPTIONS[method] if given[k] is not None}
    planner = get_planner(method, scale, **options)
    problem = PlanProblem(image_t, joints_t_deg, image_target, model=model)
    return planner.plan(problem, seed=seed)
