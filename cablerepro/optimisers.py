"""The four ways to choose J*_{t+1} (paper sections II-B, V-A, V-C; book/specification.md,
section The planners).

All four take the same model f(I_t, J_t, J_{t+1}) -> I_{t+1}, the same I_t, J_t and I_target,
and return a `Plan`:

1. ``gradient``: J starts uniform at random in the normalised range [0, 1]^3 (seeded); Adam
   on MSE(f(I_t, J_t, J), I_target) (section V-A).  Nothing keeps J in range.
2. ``gradient_dt``: the same with the target turned into a distance image by
   ``cv2.distanceTransform`` (Kawaharazuka et al. 2019).  The loss used here is

       L_dt(P) = sum(P * D) / (sum(P) + 1e-6) / diag  +  MSE(P, I_target)

   where P is the predicted image, D(x) the Euclidean distance (cells) from cell x to the
   nearest target cable cell (D = 0 on the cable) and diag = hypot(H - 1, W - 1) the grid
   diagonal.  The first term is the intensity-weighted mean distance of the predicted cable
   from the target cable (a one-sided chamfer distance, in [0, 1]): it falls linearly as the
   prediction moves towards the target, so its gradient does not vanish when the two do not
   overlap, which is the failure of plain MSE.  Normalising by sum(P) stops it from being
   lowered by merely fading the prediction.  The MSE term breaks the ties the one-sided term
   leaves (a prediction lying on part of the target only) once the two overlap.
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

Speed: the encoder runs once per plan; every objective call decodes from the cached code,
and the m samples of g1 are one batch under ``torch.inference_mode``.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import optuna
import torch
import torch.nn.functional as F
from optuna.samplers import TPESampler
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend
from optuna.trial import FrozenTrial, TrialState

from .config import Scale
from .imaging import GRID_SHAPE
from .kinematics import JOINT_LIMIT_DEG, N_JOINTS, check_joints, denormalise, normalise

METHODS = ("gradient", "gradient_dt", "bbo", "ours")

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
# Torch intra-op threads while planning [choice]: one batch of 200 small images does not
# pay for thread hand-offs, and on a busy 2-core machine 2 threads were measured 7x slower
# than 1 (60 vs 9 ms a batch); the experiment runs episodes in parallel processes instead.
PLAN_TORCH_THREADS: int | None = 1
DT_LOSS = "sum(P*D)/(sum(P)+1e-6)/hypot(H-1,W-1) + MSE(P, I_target)"


class PlanInputError(ValueError):
    """Input a planner refuses: an image of the wrong shape or dtype, non-finite joints, ..."""


@dataclass
class Plan:
    """The result of one planner run.

    joints_deg: J* as planned (the gradient methods may leave [-90, 90]); executed_deg: what
    the rig may execute (clipped to [-90, 90]); clipped: whether clipping changed it;
    inferred: f(I_t, J_t, executed J*), (42, 64) float32; mse: MSE(inferred, I_target);
    trace: the loss history (gradient methods) or the Optuna study (bbo, ours);
    init_deg: the random start of the gradient methods; sigma2: the selected sigma^2 (ours).
    """

    method: str
    joints_deg: np.ndarray
    executed_deg: np.ndarray
    clipped: bool
    inferred: np.ndarray
    trace: list[float] | optuna.Study
    init_deg: np.ndarray | None = None
    sigma2: float | None = None
    seconds: float = 0.0
    mse: float = float("nan")
    meta: dict[str, Any] = field(default_factory=dict)


# ----------------------------------------------------------------------------- inputs


def check_image(img, name: str = "image", shape: tuple[int, int] = GRID_SHAPE) -> np.ndarray:
    """A model-grid image as float32 (H, W) in [0, 1]; (1, H, W) and (1, 1, H, W) accepted."""
    if isinstance(img, torch.Tensor):
        img = img.detach().cpu().numpy()
    a = np.asarray(img)
    if a.dtype.kind != "f":
        raise PlanInputError(
            f"{name} must be a float image in [0, 1] on the model grid, got dtype {a.dtype} "
            "(convert camera masks with cablerepro.imaging.to_grid)")
    while a.ndim > 2 and a.shape[0] == 1:
        a = a[0]
    if a.shape != tuple(shape):
        raise PlanInputError(f"{name} must have shape {tuple(shape)} (H, W), got {np.shape(img)}")
    if not np.all(np.isfinite(a)):
        raise PlanInputError(f"{name} contains NaN or infinite values")
    if a.min() < 0 or a.max() > 1:
        raise PlanInputError(f"{name} must lie in [0, 1], got [{a.min():g}, {a.max():g}]")
    return a.astype(np.float32)


def _check_joints(j, name: str) -> np.ndarray:
    try:
        return check_joints(j)
    except ValueError as e:
        raise PlanInputError(f"{name}: {e}") from e


def _check_sigma2_range(r) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in r)
    except (TypeError, ValueError) as e:
        raise PlanInputError(f"sigma2_range must be two numbers (lo, hi), got {r!r}") from e
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0 or hi < lo:
        raise PlanInputError(f"sigma2_range must satisfy 0 <= lo <= hi, got {r!r}")
    return lo, hi


def _device(model: torch.nn.Module) -> torch.device:
    try:
        return next(model.parameters()).device
    except (StopIteration, AttributeError):
        return torch.device("cpu")


# ----------------------------------------------------------------------------- model context


class Context:
    """I_t encoded once, J_t and I_target as tensors on the model's device (section II-B)."""

    def __init__(self, model: torch.nn.Module, image_t: np.ndarray, joints_t_deg: np.ndarray,
                 image_target: np.ndarray):
        self.model = model
        self.device = _device(model)
        self.image_t = image_t
        self.target_np = image_target
        it = torch.as_tensor(image_t, device=self.device).reshape(1, 1, *image_t.shape)
        with torch.no_grad():  # not inference_mode: the gradient methods reuse the code
            self.code = model.encode(it)
        self.jt = torch.as_tensor(normalise(joints_t_deg), dtype=torch.float32,
                                  device=self.device).reshape(1, N_JOINTS)
        self.target = torch.as_tensor(image_target, device=self.device).reshape(
            1, 1, *image_target.shape)
        # cablerepro.model.ForwardModel broadcasts a batch-1 code and J_t itself (its first
        # layer then multiplies the code once, not B times) and validates its inputs on
        # every call; the inputs here are already validated, so that check is skipped.
        fast = _is_forward_model(model)
        self.broadcast = fast or bool(getattr(model, "decode_broadcasts", False))
        self.decode_kwargs = {"check": False} if fast else {}

    def decode(self, joints01: torch.Tensor) -> torch.Tensor:
        """f(I_t, J_t, J) for a batch of normalised joints (B, 3) -> (B, 1, H, W)."""
        if self.broadcast:
            return self.model.decode(self.code, self.jt, joints01, **self.decode_kwargs)
        b = joints01.shape[0]
        return self.model.decode(self.code.expand(b, -1), self.jt.expand(b, -1), joints01,
                                 **self.decode_kwargs)

    def mse(self, pred: torch.Tensor) -> torch.Tensor:
        """Per-image MSE against the target: (B,)."""
        return ((pred - self.target) ** 2).mean(dim=(1, 2, 3))

    def predict_deg(self, joints_deg) -> np.ndarray:
        """f(I_t, J_t, J) for joints in degrees, (N, 3) -> (N, H, W) float32."""
        j = torch.as_tensor(normalise(np.atleast_2d(joints_deg)), dtype=torch.float32,
                            device=self.device)
        with torch.inference_mode():
            out = self.decode(j)
        return out[:, 0].float().cpu().numpy()


def _is_forward_model(model) -> bool:
    try:
        from .model import is_forward_model
    except ImportError:
        return False
    return is_forward_model(model)


def distance_image(image_target: np.ndarray, threshold: float = 0.5) -> np.ndarray:
    """cv2.distanceTransform of the target: distance (cells) to the nearest cable cell."""
    cable = image_target > threshold
    if not cable.any():
        raise PlanInputError("the target image has no cable cells: no distance image")
    free = np.where(cable, 0, 255).astype(np.uint8)
    return cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float32)


def dt_loss_fn(ctx: Context) -> Callable[[torch.Tensor], torch.Tensor]:
    """The gradient_dt loss (module docstring): normalised chamfer term + MSE, per image."""
    h, w = ctx.target_np.shape
    d = torch.as_tensor(distance_image(ctx.target_np) / math.hypot(h - 1, w - 1),
                        device=ctx.device).reshape(1, 1, h, w)

    def loss(pred: torch.Tensor) -> torch.Tensor:
        chamfer = (pred * d).sum(dim=(1, 2, 3)) / (pred.sum(dim=(1, 2, 3)) + 1e-6)
        return chamfer + ctx.mse(pred)

    return loss


# ----------------------------------------------------------------------------- gradient


def gradient_descent(ctx: Context, init01: np.ndarray, steps: int, lr: float,
                     loss_fn: Callable[[torch.Tensor], torch.Tensor] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Adam on normalised joints from `init01` (B, 3); B independent runs in one batch
    (Adam is elementwise, so this equals B separate runs).  Returns the final joints (B, 3)
    and the loss history (steps + 1, B), the last row at the final joints."""
    loss_fn = loss_fn or ctx.mse
    j = torch.tensor(np.atleast_2d(init01), dtype=torch.float32, device=ctx.device,
                     requires_grad=True)
    opt = torch.optim.Adam([j], lr=lr)
    hist = []
    for _ in range(steps):
        per = loss_fn(ctx.decode(j))
        (g,) = torch.autograd.grad(per.sum(), j)  # the model's parameters get no .grad
        hist.append(per.detach().cpu().numpy())
        j.grad = g
        opt.step()
    with torch.no_grad():
        hist.append(loss_fn(ctx.decode(j)).cpu().numpy())
    return j.detach().cpu().numpy().astype(np.float64), np.stack(hist)


def joint_gradient(model: torch.nn.Module, image_t, joints_t_deg, image_target, joints_deg,
                   loss: str = "mse") -> np.ndarray:
    """d loss / d J (normalised joints) at `joints_deg`, for loss "mse" or "dt"."""
    ctx = _context(model, image_t, joints_t_deg, image_target)
    fn = ctx.mse if loss == "mse" else dt_loss_fn(ctx)
    j = torch.tensor(normalise(_check_joints(joints_deg, "joints")), dtype=torch.float32,
                     device=ctx.device).reshape(1, 3).requires_grad_(True)
    (g,) = torch.autograd.grad(fn(ctx.decode(j)).sum(), j)
    return g[0].cpu().numpy().astype(np.float64)


# ----------------------------------------------------------------------------- optuna


def make_sampler(seed: int) -> TPESampler:
    """TPE with every setting explicit (TPE_SETTINGS) and seeded."""
    return TPESampler(seed=int(seed), **TPE_SETTINGS)


def _resume_seed(seed: int, n_done: int) -> int:
    # A resumed study gets a fresh but reproducible sampler stream, so it does not repeat
    # the random start-up points already tried; an uninterrupted run uses `seed` itself.
    if n_done == 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed), int(n_done)]).generate_state(1)[0])


def _digest(*parts) -> str:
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


def _run_study(study: optuna.Study, objective, n_trials: int, seed: int,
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
    study.sampler = make_sampler(_resume_seed(seed, done))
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


@contextlib.contextmanager
def torch_threads(n: int | None):
    """Run with `n` intra-op torch threads (None: leave the setting alone)."""
    prev = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(prev)


def pareto_front(study: optuna.Study) -> list[FrozenTrial]:
    """The non-dominated complete trials of a multi-objective study, respecting its
    directions (for MOBBO: lowest g1, highest sigma^2), sorted by the first objective."""
    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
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


# ----------------------------------------------------------------------------- objectives


def g1_batch(ctx: Context, mu01: torch.Tensor, sigma2: float, eps: torch.Tensor) -> torch.Tensor:
    """eq. 3, the one objective of MOBBO (``plan("ours")`` and `g1` both call it): the mean
    over the m rows of eps of MSE(f(I_t, J_t, mu + sigma^2 eps_i), I_target), for normalised
    joints `mu01` (3,), as a 0-d tensor.  The m samples are one fused decode; the mean over
    every pixel of the m images equals the mean of the m per-image MSEs."""
    pred = ctx.decode(mu01 + sigma2 * eps)
    return F.mse_loss(pred, ctx.target.expand_as(pred))


def g1_values(ctx: Context, mu_deg, sigma2: float, eps: torch.Tensor) -> float:
    """eq. 3 for `mu_deg` in degrees: `g1_batch` on its normalised joints."""
    mu = torch.as_tensor(normalise(mu_deg), dtype=torch.float32, device=ctx.device)
    with torch.inference_mode():
        return float(g1_batch(ctx, mu, float(sigma2), eps))


def draw_eps(m: int, seed: int, device: torch.device | str = "cpu") -> torch.Tensor:
    """The m standard-normal samples eps_i (m, 3) of a plan, from its seed."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x6531]))
    return torch.as_tensor(rng.standard_normal((int(m), N_JOINTS)), dtype=torch.float32,
                           device=device)


def g1(model: torch.nn.Module, image_t, joints_t_deg, image_target, mu_deg, sigma2: float,
       m: int = 200, seed: int = 0) -> float:
    """g1(mu, sigma) of eq. 3 for one (mu, sigma^2), with the eps of `seed`."""
    ctx = _context(model, image_t, joints_t_deg, image_target)
    return g1_values(ctx, _check_joints(mu_deg, "mu"), sigma2, draw_eps(m, seed, ctx.device))


# ----------------------------------------------------------------------------- plan


def _context(model, image_t, joints_t_deg, image_target) -> Context:
    it = check_image(image_t, "image_t")
    tg = check_image(image_target, "image_target")
    jt = _check_joints(joints_t_deg, "joints_t")
    return Context(model, it, jt, tg)


def predict(model: torch.nn.Module, image_t, joints_t_deg, joints_next_deg) -> np.ndarray:
    """f(I_t, J_t, J_{t+1}) for one (3,) or many (N, 3) joint targets in degrees."""
    it = check_image(image_t, "image_t")
    ctx = Context(model, it, _check_joints(joints_t_deg, "joints_t"), it)
    j = np.asarray(joints_next_deg, dtype=np.float64)
    if j.ndim not in (1, 2) or j.shape[-1] != N_JOINTS or not np.all(np.isfinite(j)):
        raise PlanInputError(f"joints_next must be finite with shape (3,) or (N, 3), got {j.shape}")
    out = ctx.predict_deg(j)
    return out[0] if j.ndim == 1 else out


def _finish(method: str, ctx: Context, joints_deg: np.ndarray, trace, t0: float,
            meta: dict, init_deg=None, sigma2=None) -> Plan:
    joints_deg = np.asarray(joints_deg, dtype=np.float64)
    executed = np.clip(joints_deg, -JOINT_LIMIT_DEG, JOINT_LIMIT_DEG)
    inferred = ctx.predict_deg(executed)[0]
    mse = float(np.mean((inferred - ctx.target_np) ** 2))
    meta.setdefault("optuna_version", optuna.__version__)
    meta.setdefault("torch_version", torch.__version__)
    return Plan(method=method, joints_deg=joints_deg, executed_deg=executed,
                clipped=bool(np.any(executed != joints_deg)), inferred=inferred, trace=trace,
                init_deg=init_deg, sigma2=sigma2, seconds=time.perf_counter() - t0, mse=mse,
                meta=meta)


def plan(method: str, model: torch.nn.Module, image_t, joints_t_deg, image_target,
         scale: Scale, seed: int, *, storage: str | Path | None = None,
         sigma2_range: tuple[float, float] | None = None, n_trials: int | None = None,
         init_deg=None, study_name: str | None = None) -> Plan:
    """Choose J*_{t+1} with `method` (one of METHODS) so that f(I_t, J_t, J*) ~ I_target.

    Images: float (42, 64) in [0, 1]; joints in degrees.  `seed` fixes the random start
    (gradient methods), the sampler and the eps of g1.  `storage`: a journal file for the
    Optuna study (bbo, ours): an existing study of the same name resumes and runs only the
    missing trials.  `n_trials` overrides `scale.n_trials`; `sigma2_range` overrides
    `scale.sigma2_robot` (ours); `init_deg` overrides the random start (gradient methods).
    """
    if method not in METHODS:
        raise PlanInputError(f"unknown method {method!r}; choose one of {METHODS}")
    t0 = time.perf_counter()
    ctx = _context(model, image_t, joints_t_deg, image_target)
    was_training = bool(getattr(model, "training", False))
    model.eval()
    try:
        with torch_threads(PLAN_TORCH_THREADS):
            if method in ("gradient", "gradient_dt"):
                return _plan_gradient(method, ctx, scale, seed, init_deg, t0)
            n = scale.n_trials if n_trials is None else int(n_trials)
            if n < 1:
                raise PlanInputError(f"n_trials must be >= 1, got {n}")
            if method == "bbo":
                return _plan_bbo(ctx, scale, seed, n, storage, study_name, t0)
            band = scale.sigma2_robot if sigma2_range is None else sigma2_range
            return _plan_ours(ctx, scale, seed, n, _check_sigma2_range(band), storage,
                              study_name, t0)
    finally:
        model.train(was_training)


def _plan_gradient(method, ctx, scale, seed, init_deg, t0) -> Plan:
    if init_deg is None:
        init01 = np.random.default_rng(int(seed)).uniform(0.0, 1.0, N_JOINTS)
    else:
        init01 = normalise(_check_joints(init_deg, "init_deg"))
    loss_fn = ctx.mse if method == "gradient" else dt_loss_fn(ctx)
    final01, hist = gradient_descent(ctx, init01[None], scale.grad_steps, scale.grad_lr, loss_fn)
    meta = {"loss": "MSE" if method == "gradient" else DT_LOSS, "steps": scale.grad_steps,
            "lr": scale.grad_lr, "optimiser": "torch.optim.Adam"}
    return _finish(method, ctx, denormalise(final01[0]), hist[:, 0].tolist(), t0, meta,
                   init_deg=denormalise(init01))


def _inputs_digest(ctx: Context, *extra) -> str:
    return _digest(ctx.image_t, ctx.jt.cpu().numpy(), ctx.target_np, *extra)


def _plan_bbo(ctx, scale, seed, n, storage, study_name, t0) -> Plan:
    lo, hi = (int(v) for v in scale.bbo_range)
    digest = _inputs_digest(ctx, "bbo", seed, lo, hi)
    study = open_study(study_name or f"bbo-{digest}", ["minimize"], seed, storage)

    def objective(trial: optuna.Trial) -> float:
        j = [trial.suggest_int(f"j{i + 1}", lo, hi) for i in range(N_JOINTS)]
        t, c = time.perf_counter(), time.thread_time()
        x = torch.as_tensor(normalise(j), dtype=torch.float32, device=ctx.device).reshape(1, 3)
        v = float(ctx.mse(ctx.decode(x))[0])
        clock.add(t, c)
        return v

    attrs = {"method": "bbo", "inputs": digest, "seed": int(seed), "bbo_range": [lo, hi],
             "optuna_version": optuna.__version__, "tpe": TPE_SETTINGS}
    info = _run_study(study, objective, n, seed, attrs)
    best = study.best_trial
    j = np.array([best.params[f"j{i + 1}"] for i in range(N_JOINTS)], dtype=np.float64)
    meta = {"tpe": TPE_SETTINGS, "tpe_fixed": TPE_FIXED_DEFAULTS, "n_trials": n,
            "study_name": study.study_name, "storage": None if storage is None else str(storage),
            "best_value": best.value, **info}
    return _finish("bbo", ctx, j, study, t0, meta)


def _plan_ours(ctx, scale, seed, n, band, storage, study_name, t0) -> Plan:
    lo, hi = (int(v) for v in scale.bbo_range)
    s_lo, s_hi = band
    m = int(scale.m_samples)
    eps = draw_eps(m, seed, ctx.device)
    digest = _inputs_digest(ctx, "ours", seed, lo, hi, s_lo, s_hi, m)
    study = open_study(study_name or f"ours-{digest}", ["minimize", "maximize"], seed, storage)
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

    attrs = {"method": "ours", "inputs": digest, "seed": int(seed), "bbo_range": [lo, hi],
             "sigma2_range": [s_lo, s_hi], "m_samples": m, "optuna_version": optuna.__version__,
             "tpe": TPE_SETTINGS}
    info = _run_study(study, objective, n, seed, attrs)
    best = select_ours(study, band)
    mu = np.array([best.params[f"mu{i + 1}"] for i in range(N_JOINTS)], dtype=np.float64)
    meta = {"tpe": TPE_SETTINGS, "tpe_fixed": TPE_FIXED_DEFAULTS, "n_trials": n,
            "m_samples": m, "sigma2_range": [s_lo, s_hi], "g1": best.values[0],
            "study_name": study.study_name, "storage": None if storage is None else str(storage),
            "reparameterisation": "J = mu + sigma^2 * eps (as written in the paper)", **info}
    return _finish("ours", ctx, mu, study, t0, meta, sigma2=float(best.params["sigma2"]))


def select_ours(study: optuna.Study, band: tuple[float, float]) -> FrozenTrial:
    """Section V-C: among complete trials with sigma^2 in `band`, the one with lowest g1."""
    s_lo, s_hi = band
    trials = [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
              if s_lo <= t.params["sigma2"] <= s_hi]
    if not trials:
        raise RuntimeError(f"no complete trial with sigma^2 in [{s_lo}, {s_hi}]")
    return min(trials, key=lambda t: (t.values[0], t.number))
