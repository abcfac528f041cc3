"""Training a model of the cable's state (`models.state`) in two stages, by its recipe
(`models.recipe`, `Recipe.image_epochs`):

1. the points (the first ``epochs - image_epochs`` epochs): the chain at t estimated from
   I_t and J_t against the simulator's chain, and the chain at t+1 from the true chain at t
   and from the estimated one (so that the dynamics learn to work from an estimate), each by
   the mean squared distance of its points in grid cells;
2. the image (the last `image_epochs`): eq. 1's MSE of I_t+1 drawn from the estimated chain,
   the drawing's own parameters alone (its reach, each point's spread, its gain and any blur,
   `StateForwardModel.drawing_parameters`) at `DRAW_LR`: the networks keep the points'
   fit, and the drawing learns how far off the predicted chain is, point by point.

The chain at t is estimated as a correction of the training chains' mean shape in the
end-effector's frame (`StateForwardModel.set_rest_shape`).  Adam at the recipe's rate, a
warm-up + cosine schedule per stage, a random half of every batch mirrored about the base's
axis; the weights of the epoch with the best validation MSE of I_t+1 are kept.  The record is
`train.fit`'s, with each epoch's stage and its validation point errors in mm.  Planning reads
images and joints only; the chains are needed here.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

from .imaging import GRID_W
from .models import build_model, recipe, train_batch
from .models.averages import mirror_batch
from .models.drawing import MM_TO_CELLS, mm_to_cells
from .models.registry import clipped_step, lr_factor
from .threads import torch_threads

DRAW_LR = 1e-2  # the image stage's peak rate (the drawing's few parameters)
EVAL_BATCH = 512


class MissingStatesError(ValueError):
    """Pairs without the cable's recorded chain, given to a model that learns it."""


def state_tensors(p, device: torch.device) -> tuple[torch.Tensor, ...]:
    """(I_t (n,1,H,W), J_t, J_t+1, I_t+1, chain_t (n,P,2), chain_t+1) on `device`, the
    chains in grid cells; a clear error for pairs that hold no chains."""
    if getattr(p, "state_t", None) is None or getattr(p, "state_next", None) is None:
        raise MissingStatesError(
            "the 'state' architecture trains on the cable's chain recorded with every frame "
            "(Pairs.state_t / state_next); these pairs have none: collect the dataset in "
            "simulation with this version (a real rig records no chain)")

    def t(a) -> torch.Tensor:
        return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32)).to(device)

    return (t(p.image_t).unsqueeze(1), t(p.joints_t), t(p.joints_next),
            t(p.image_next).unsqueeze(1), mm_to_cells(t(p.state_t)), mm_to_cells(t(p.state_next)))


def mirrored(batch: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
    """The pairs mirrored about the base's axis (`models.averages.mirror_batch`), chains included."""
    *pairs, st, sn = batch

    def flip(c: torch.Tensor) -> torch.Tensor:
        return torch.stack([GRID_W - c[..., 0], c[..., 1]], dim=-1)

    return (*mirror_batch(*pairs), flip(st), flip(sn))


def losses(model, batch, stage: str) -> torch.Tensor:
    """The training loss of one batch in `stage` ("points" or "image")."""
    img_t, jt, jn, img_n, st, sn = batch
    if stage == "points":
        est = model.chain_t(model.encode(img_t, check=False), jt)
        return (F.mse_loss(est, st) + F.mse_loss(model.chain_next(st, jt, jn), sn)
                + F.mse_loss(model.chain_next(est.detach(), jt, jn), sn))
    with torch.no_grad():  # the image stage learns the drawing alone
        nxt = model.chain_next(model.chain_t(model.encode(img_t, check=False), jt), jt, jn)
    return F.mse_loss(model.draw(nxt), img_n)


def validate(model, data: tuple[torch.Tensor, ...]) -> dict:
    """Validation MSE of I_t+1 per pixel, and the mean point errors (mm) of the estimated
    chain at t and of the chain at t+1 predicted from it."""
    model.eval()
    sq = err_t = err_n = 0.0
    n = len(data[0])
    with torch.inference_mode():
        for i in range(0, n, EVAL_BATCH):
            img_t, jt, jn, img_n, st, sn = (d[i:i + EVAL_BATCH] for d in data)
            est = model.chain_t(model.encode(img_t, check=False), jt)
            nxt = model.chain_next(est, jt, jn)
            sq += float(F.mse_loss(model.draw(nxt), img_n, reduction="sum"))
            err_t += float((est - st).norm(dim=-1).mean(-1).sum())
            err_n += float((nxt - sn).norm(dim=-1).mean(-1).sum())
    return {"val_loss": sq / data[3].numel(), "val_point_mm_t": err_t / n / MM_TO_CELLS,
            "val_point_mm_next": err_n / n / MM_TO_CELLS}


def fit(train_pairs, val_pairs, scale, *, cfg, device: torch.device, progress: bool = True,
        seed: int = 0, threads: int | None = None) -> tuple[torch.nn.Module, dict]:
    """Train a fresh model of `scale.model_arch` (a model of the cable's state) in its
    recipe's two stages -> (model with the best weights, record) as `train.fit` gives."""
    from tqdm import tqdm

    arch = scale.model_arch
    rec = recipe(scale)
    stages = ["points"] * (rec.epochs - rec.image_epochs) + ["image"] * rec.image_epochs
    batch = train_batch(scale)
    torch.set_flush_denormal(True)
    with torch_threads((threads or os.cpu_count() or 1) if device.type == "cpu" else None):
        torch.manual_seed(seed)
        model = build_model(arch, cfg).to(device)
        train_t, val_t = state_tensors(train_pairs, device), state_tensors(val_pairs, device)
        n_train = len(train_t[0])
        chains, joints = train_t[4], train_t[1]
        if rec.mirror:  # the shape the mirrored pairs have on average too
            _, mj, _, _, mc, _ = mirrored(train_t)
            chains, joints = torch.cat([chains, mc]), torch.cat([joints, mj])
        model.set_rest_shape(chains, joints)
        gen = torch.Generator().manual_seed(seed)
        per_epoch = -(-n_train // batch)
        history: list[dict] = []
        best, best_epoch, best_state = float("inf"), 0, None
        t_start = time.perf_counter()
        bar = tqdm(range(1, rec.epochs + 1), desc=f"train {arch} ({scale.name}, {device.type})",
                   unit="epoch", disable=not progress, file=sys.stderr)
        opt, stage_of_opt = None, None
        for epoch in bar:
            stage = stages[epoch - 1]
            if stage != stage_of_opt:  # a fresh optimiser and schedule per stage
                params, peak = ((model.parameters(), rec.lr) if stage == "points"
                                else (model.drawing_parameters(), DRAW_LR))
                opt, stage_of_opt, step = torch.optim.Adam(params, lr=peak), stage, 0
                steps = stages.count(stage) * per_epoch
            t0 = time.perf_counter()
            model.train()
            order = torch.randperm(n_train, generator=gen).to(device)
            total, clipped = 0.0, 0
            for i in range(0, n_train, batch):
                idx = order[i:i + batch]
                b = tuple(t[idx] for t in train_t)
                if rec.mirror:
                    flip = (torch.rand(len(idx), generator=gen) < 0.5).to(device)
                    b = tuple(torch.where(flip.view(-1, *([1] * (x.dim() - 1))), m, x)
                              for x, m in zip(b, mirrored(b), strict=True))
                for group in opt.param_groups:
                    group["lr"] = peak * lr_factor(rec.schedule, step, steps, per_epoch)
                loss = losses(model, b, stage)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                clipped += clipped_step(opt, rec.clip)
                step += 1
                total += float(loss.detach()) * len(idx)
            v = validate(model, val_t)
            history.append({"epoch": epoch, "stage": stage, "train_loss": total / n_train, **v,
                            "seconds": time.perf_counter() - t0,
                            **({} if rec.clip is None else {"clipped": clipped / per_epoch})})
            if v["val_loss"] < best:
                best, best_epoch = v["val_loss"], epoch
                best_state = {k: x.detach().clone() for k, x in model.state_dict().items()}
            bar.set_postfix(stage=stage, val=f"{v['val_loss']:.5f}",
                            mm=f"{v['val_point_mm_next']:.1f}", best=f"{best:.5f}@{best_epoch}")
        bar.close()
        model.load_state_dict(best_state)
        model.eval()
        return model, {
            "history": history, "best_epoch": best_epoch, "best_val_loss": best,
            "stopped": "max_epochs", "seconds": time.perf_counter() - t_start,
            "device": str(device), "threads": torch.get_num_threads(), "seed": seed,
            "n_train": n_train, "n_val": len(val_t[0]), "arch": arch, "batch": batch,
        }
