"""Gradient descent on the joints through the forward model (section V-A): Adam on
normalised joints, with the plain MSE or the distance-transform loss of ``gradient_dt``.

The ``gradient_dt`` loss (Kawaharazuka et al. 2019; the paper does not give it):

    L_dt(P) = sum(P * D) / (sum(P) + 1e-6) / diag  +  MSE(P, I_target)

where P is the predicted image, D(x) the Euclidean distance (cells) from cell x to the
nearest target cable cell (D = 0 on the cable, ``cv2.distanceTransform``) and
diag = hypot(H - 1, W - 1) the grid diagonal.  The first term is the intensity-weighted mean
distance of the predicted cable from the target cable (a one-sided chamfer distance, in
[0, 1]): it falls linearly as the prediction moves towards the target, so its gradient does
not vanish when the two do not overlap, which is the failure of plain MSE.  Normalising by
sum(P) stops it from being lowered by merely fading the prediction.  The MSE term breaks the
ties the one-sided term leaves (a prediction lying on part of the target only) once the two
overlap.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
import torch

from ..kinematics import normalise
from .checks import PlanInputError, check_plan_joints
from .model_ops import Context, make_context

DT_LOSS = "sum(P*D)/(sum(P)+1e-6)/hypot(H-1,W-1) + MSE(P, I_target)"
#: The same loss as the book typesets it (LaTeX).
DT_LOSS_TEX = (r"\frac{\sum_c P_c D_c}{\left(\sum_c P_c + 10^{-6}\right)\sqrt{(H-1)^2 + (W-1)^2}}"
               r" + \mathrm{MSE}(P, I_{target})")
LOSSES = ("mse", "dt")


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


def make_loss(ctx: Context, loss: str) -> Callable[[torch.Tensor], torch.Tensor]:
    """The per-image loss named `loss` ("mse" or "dt") against the context's target."""
    if loss == "mse":
        return ctx.mse
    if loss == "dt":
        return dt_loss_fn(ctx)
    raise PlanInputError(f"unknown loss {loss!r}; choose one of {LOSSES}")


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
    ctx = make_context(model, image_t, joints_t_deg, image_target)
    fn = ctx.mse if loss == "mse" else dt_loss_fn(ctx)
    j = torch.tensor(normalise(check_plan_joints(joints_deg, "joints")), dtype=torch.float32,
                     device=ctx.device).reshape(1, 3).requires_grad_(True)
    (g,) = torch.autograd.grad(fn(ctx.decode(j)).sum(), j)
    return g[0].cpu().numpy().astype(np.float64)
