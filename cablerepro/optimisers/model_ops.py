"""The forward model as the planners use it: I_t encoded once (`Context`), batches of joint
candidates decoded from the cached code, predictions in degrees, and g1 of eq. 3 (MOBBO's
objective) with its samples eps.

Speed: the encoder runs once per plan; every objective call decodes from the cached code,
and the m samples of g1 are one batch under ``torch.inference_mode``.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from ..kinematics import N_JOINTS, denormalise, normalise
from ..models import is_forward_model
from .checks import PlanInputError, check_image, check_plan_joints

#: What the search planners score an outcome with, per image against I_target: "mse", the
#: paper's (eq. 4, and eq. 3 per sample), or "w2", the EMD the book evaluates with (W2^2 in
#: mm^2 on the common grid, `NO_CABLE_COST` for an image without cable), which the planners
#: on the simulator also use (book/specification.md, section Method or model).
OBJECTIVES = ("mse", "w2")
#: The cost of an outcome that has no cable in view (the EMD is undefined): worse than any
#: reachable EMD (the table's diagonal is 944 mm, so W2^2 < 1e6 mm^2).
NO_CABLE_COST = 1e7

# Torch intra-op threads while planning [choice]: one batch of 200 small images does not
# pay for thread hand-offs, and on a busy 2-core machine 2 threads were measured 7x slower
# than 1 (60 vs 9 ms a batch); the experiment runs episodes in parallel processes instead.
PLAN_TORCH_THREADS: int | None = 1


def _device(model: torch.nn.Module) -> torch.device:
    try:
        return next(model.parameters()).device
    except (StopIteration, AttributeError):
        return torch.device("cpu")


def target_cost(image_target, image) -> float:
    """W2^2 (mm^2) between I_target and an outcome on the common grid; NO_CABLE_COST when the
    outcome shows no cable."""
    from .. import emd as emd_mod

    v = emd_mod.emd_table(image_target, image)["w2"]
    return NO_CABLE_COST if not math.isfinite(v) else float(v)


def check_objective(objective: str) -> str:
    if objective not in OBJECTIVES:
        raise PlanInputError(f"unknown objective {objective!r}; choose one of {OBJECTIVES}")
    return objective


class Context:
    """I_t encoded once, J_t and I_target as tensors on the model's device (section II-B);
    `objective` (one of `OBJECTIVES`) is what `losses` scores a prediction with."""

    def __init__(self, model: torch.nn.Module, image_t: np.ndarray, joints_t_deg: np.ndarray,
                 image_target: np.ndarray, objective: str = "mse"):
        self.model = model
        self.objective = check_objective(objective)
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
        # the package's forward models broadcast a batch-1 code and J_t themselves (a first
        # layer then multiplies the code once, not B times) and check their inputs on every
        # call; the inputs here are checked already, so that check is skipped.
        fast = is_forward_model(model)
        self.broadcast = fast or bool(getattr(model, "decode_broadcasts", False))
        self.decode_kwargs = {"check": False} if fast else {}

    def decode(self, joints01: torch.Tensor) -> torch.Tensor:
        """f(I_t, J_t, J) for a batch of normalised joints (B, 3) -> (B, 1, H, W)."""
        if self.broadcast:
            return self.model.decode(self.code, self.jt, joints01, **self.decode_kwargs)
        b = joints01.shape[0]  # another model: plain decode(code, J_t, J), one row each
        return self.model.decode(self.code.expand(b, -1), self.jt.expand(b, -1), joints01)

    def mse(self, pred: torch.Tensor) -> torch.Tensor:
        """Per-image MSE against the target: (B,)."""
        return ((pred - self.target) ** 2).mean(dim=(1, 2, 3))

    def losses(self, pred: torch.Tensor) -> torch.Tensor:
        """Per-image `objective` against the target: (B,)."""
        if self.objective == "mse":
            return self.mse(pred)
        images = pred[:, 0].detach().cpu().numpy()
        return torch.as_tensor([target_cost(self.target_np, im) for im in images],
                               dtype=torch.float64)

    def predict_deg(self, joints_deg) -> np.ndarray:
        """f(I_t, J_t, J) for joints in degrees, (N, 3) -> (N, H, W) float32."""
        j = torch.as_tensor(normalise(np.atleast_2d(joints_deg)), dtype=torch.float32,
                            device=self.device)
        with torch.inference_mode():
            out = self.decode(j)
        return out[:, 0].float().cpu().numpy()


def make_context(model, image_t, joints_t_deg, image_target, objective: str = "mse") -> Context:
    """A `Context` from checked inputs (PlanInputError naming the bad one otherwise)."""
    if model is None:
        raise PlanInputError("this planner needs a forward model (the plan problem has none)")
    it = check_image(image_t, "image_t")
    tg = check_image(image_target, "image_target")
    jt = check_plan_joints(joints_t_deg, "joints_t")
    return Context(model, it, jt, tg, objective)


def predict(model: torch.nn.Module, image_t, joints_t_deg, joints_next_deg) -> np.ndarray:
    """f(I_t, J_t, J_{t+1}) for one (3,) or many (N, 3) joint targets in degrees."""
    it = check_image(image_t, "image_t")
    ctx = Context(model, it, check_plan_joints(joints_t_deg, "joints_t"), it)
    j = np.asarray(joints_next_deg, dtype=np.float64)
    if j.ndim not in (1, 2) or j.shape[-1] != N_JOINTS or not np.all(np.isfinite(j)):
        raise PlanInputError(f"joints_next must be finite with shape (3,) or (N, 3), got {j.shape}")
    out = ctx.predict_deg(j)
    return out[0] if j.ndim == 1 else out


@contextlib.contextmanager
def eval_mode(model: torch.nn.Module) -> Iterator[torch.nn.Module]:
    """Run with `model` in eval mode; its training flag is restored afterwards."""
    was_training = bool(getattr(model, "training", False))
    model.eval()
    try:
        yield model
    finally:
        model.train(was_training)


# ----------------------------------------------------------------------------- g1 (eq. 3)


def reparameterise(mu01, sigma2: float, eps) -> Any:
    """The m joint samples J_i = mu + sigma^2 eps_i of eq. 3 on normalised joints (the
    paper's reparameterisation; unclipped, as the planner feeds them to the model).  Takes
    and returns tensors or numpy arrays alike."""
    return mu01 + sigma2 * eps


def samples_deg(mu_deg, sigma2: float, eps) -> np.ndarray:
    """`reparameterise` for `mu_deg` in degrees: the m samples (m, 3) in degrees."""
    e = eps.detach().cpu().numpy() if isinstance(eps, torch.Tensor) else np.asarray(eps)
    return denormalise(reparameterise(normalise(np.asarray(mu_deg, np.float64)), float(sigma2),
                                      e.astype(np.float64)))


def g1_batch(ctx: Context, mu01: torch.Tensor, sigma2: float, eps: torch.Tensor) -> torch.Tensor:
    """eq. 3, the one objective of MOBBO (the ``ours`` planner and `g1` both call it): the
    mean over the m rows of eps of MSE(f(I_t, J_t, mu + sigma^2 eps_i), I_target), for
    normalised joints `mu01` (3,), as a 0-d tensor.  The m samples are one fused decode; the
    mean over every pixel of the m images equals the mean of the m per-image MSEs.  With the
    context's objective "w2", the mean of the m samples' W2^2 instead."""
    pred = ctx.decode(reparameterise(mu01, sigma2, eps))
    if ctx.objective == "mse":
        return F.mse_loss(pred, ctx.target.expand_as(pred))
    return ctx.losses(pred).mean()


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
    ctx = make_context(model, image_t, joints_t_deg, image_target)
    return g1_values(ctx, check_plan_joints(mu_deg, "mu"), sigma2, draw_eps(m, seed, ctx.device))
