"""Training the forward model by MSE (paper section II-A, eq. 1).

    theta* = argmin_theta 1/(2n) sum_i (I^i_t+1 - f_theta(I^i_t, J^i_t, J^i_t+1))^2

The architecture is the scale's `model_arch`, and it trains by its recipe
(`models.recipe`): the paper's by the scale's own (Adam at `Scale.lr`, at most
`Scale.epochs`, stopped after `Scale.patience` epochs without improvement), the others by
their registered recipes (Adam under a warm-up + cosine schedule, a random half of every
batch mirrored about the base's axis).  The validation pairs are the last
`scale.n_val_pairs` of the dataset; training keeps the best validation epoch's weights.  The
checkpoint holds the train and validation loss of every epoch, the model configuration, the
scale, and a hash of the data it was trained on.

    cablerepro train --data PATH --out PATH [--scale quick|full] [--device cpu|cuda] [--seed S]
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
import torch.nn.functional as F

from .config import Scale
from .models import ModelConfig, build_model, get, recipe, save_checkpoint, train_batch
from .models.averages import mirror_batch
from .models.registry import clipped_step, lr_factor
from .threads import torch_threads

MIN_REL_IMPROVEMENT = 1e-3  # a validation loss must beat the best by 0.1 % to count
# Measured joints may pass +-90 deg by the servo's error, so by a little [0, 1].
JOINT_TOLERANCE = 0.02  # normalised (3.6 deg)
EVAL_BATCH = 1024


class PairsLike(Protocol):
    """What training reads from `dataset.Pairs`: float32 arrays, joints normalised."""

    image_t: np.ndarray  # (n, H, W) in {0, 1}
    joints_t: np.ndarray  # (n, 3) in [0, 1]
    joints_next: np.ndarray  # (n, 3) in [0, 1]
    image_next: np.ndarray  # (n, H, W) in {0, 1}


def check_pairs(pairs: PairsLike, cfg: ModelConfig, name: str = "pairs") -> int:
    """Validate training pairs; returns their number.  Joints must be normalised."""
    try:
        arrays = {k: getattr(pairs, k) for k in ("image_t", "joints_t", "joints_next",
                                                  "image_next")}
    except AttributeError as e:
        raise ValueError(f"{name} lacks a field: {e}") from e
    n = len(arrays["image_t"])
    if n < 1:
        raise ValueError(f"{name} is empty")
    for k, a in arrays.items():
        want = (n, cfg.grid_h, cfg.grid_w) if k.startswith("image") else (n, cfg.n_joints)
        if not isinstance(a, np.ndarray) or a.shape != want:
            got = a.shape if isinstance(a, np.ndarray) else type(a).__name__
            raise ValueError(f"{name}.{k} must be an array of shape {want}, got {got}")
        if a.dtype != np.float32:
            raise ValueError(f"{name}.{k} must be float32, got {a.dtype}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}.{k} contains NaN or inf")
        tol = 0.0 if k.startswith("image") else JOINT_TOLERANCE
        if a.min() < -tol or a.max() > 1 + tol:
            what = "images" if k.startswith("image") else "normalised joints"
            raise ValueError(f"{name}.{k}: {what} must lie in [0, 1]"
                             + (f" (+-{tol:g})" if tol else "")
                             + f", got [{a.min():g}, {a.max():g}]")
    return n


def pairs_key(train: PairsLike, val: PairsLike) -> str:
    """SHA-256 (16 hex digits) of the training and validation arrays: the data key a
    checkpoint is checked against (`load_checkpoint(..., expect_data_key=...)`)."""
    return arrays_key(train, val)


def arrays_key(*parts: PairsLike) -> str:
    """SHA-256 (16 hex digits) of the arrays of these pairs, in order."""
    h = hashlib.sha256()
    for part in parts:
        for k in ("image_t", "joints_t", "joints_next", "image_next"):
            a = np.ascontiguousarray(getattr(part, k))
            h.update(f"{k}{a.shape}{a.dtype}".encode())
            h.update(a.data)
    return h.hexdigest()[:16]


def dataset_key(data_path: str | Path, scale: Scale) -> str:
    """The data key of the dataset at `data_path`, split as `train` splits it."""
    from .dataset import load_dataset

    train, val = load_dataset(data_path, scale=scale).split(scale.n_val_pairs)
    return pairs_key(train, val)


def default_config(scale: Scale, model_config=None) -> Any:
    """The model configuration `fit` uses for `scale`: `model_config`, else the default
    sizes of `scale.model_arch`; a clear error for an unknown architecture or a config of
    another architecture."""
    cfg_cls = get(scale.model_arch).config
    if model_config is None:
        return cfg_cls()
    if not isinstance(model_config, cfg_cls):
        raise ValueError(f"scale.model_arch {scale.model_arch!r} takes a {cfg_cls.__name__}, "
                         f"got {type(model_config).__name__}")
    return model_config


def resolve_device(device: str | torch.device | None) -> torch.device:
    """None or 'auto' -> cuda when available, else cpu; a clear error for missing CUDA."""
    if device is None or device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("device 'cuda' was asked for but torch sees no CUDA device")
    return dev


def tensors(p: PairsLike, device: torch.device) -> tuple[torch.Tensor, ...]:
    img_t = torch.from_numpy(np.ascontiguousarray(p.image_t)).unsqueeze(1).to(device)
    img_n = torch.from_numpy(np.ascontiguousarray(p.image_next)).unsqueeze(1).to(device)
    jt = torch.from_numpy(np.ascontiguousarray(p.joints_t)).to(device)
    jn = torch.from_numpy(np.ascontiguousarray(p.joints_next)).to(device)
    return img_t, jt, jn, img_n


def evaluate(model: torch.nn.Module, data: tuple[torch.Tensor, ...]) -> float:
    """Mean squared error per pixel (eq. 1 up to the factor 1/2) over all pairs."""
    img_t, jt, jn, img_n = data
    total = 0.0
    model.eval()
    with torch.inference_mode():
        for i in range(0, len(img_t), EVAL_BATCH):
            s = slice(i, i + EVAL_BATCH)
            pred = model(img_t[s], jt[s], jn[s], check=False)
            total += float(F.mse_loss(pred, img_n[s], reduction="sum"))
    return total / img_n.numel()


def fit(train_pairs: PairsLike, val_pairs: PairsLike, scale: Scale, *,
        model_config=None, device: str | torch.device | None = None,
        progress: bool = True, seed: int = 0,
        threads: int | None = None) -> tuple[torch.nn.Module, dict]:
    """Train a fresh model of `scale.model_arch` (eq. 1) by its recipe (`models.recipe`) ->
    (model with the best weights, record): Adam at the recipe's rate under its schedule, for
    at most its epochs (stopped after `patience` epochs without improvement where it has
    one), a random half of every batch mirrored where it says so, in minibatches of
    `models.train_batch(scale)`; the weights of the best validation epoch are kept.
    record: history (per epoch: epoch, train_loss, val_loss, seconds), best_epoch,
    best_val_loss, stopped ('plateau' or 'max_epochs'), seconds, device, threads, seed, arch,
    batch.  Deterministic for a seed on CPU with a fixed thread count.
    """
    from tqdm import tqdm

    arch = scale.model_arch
    cfg = default_config(scale, model_config)
    rec = recipe(scale)
    epochs, lr, patience, mirror, schedule = (rec.epochs, rec.lr, rec.patience, rec.mirror,
                                              rec.schedule)
    batch = train_batch(scale)
    n_train = check_pairs(train_pairs, cfg, "train")
    check_pairs(val_pairs, cfg, "val")
    dev = resolve_device(device)
    if rec.image_epochs is not None:  # a model of the cable's state: two stages
        from . import train_state

        return train_state.fit(train_pairs, val_pairs, scale, cfg=cfg, device=dev,
                               progress=progress, seed=seed, threads=threads)
    torch.set_flush_denormal(True)  # denormal floats make CPU arithmetic many times slower
    with torch_threads((threads or os.cpu_count() or 1) if dev.type == "cpu" else None):
        torch.manual_seed(seed)
        model = build_model(arch, cfg).to(dev)
        opt = torch.optim.Adam(model.parameters(), lr=lr)
        gen = torch.Generator().manual_seed(seed)
        train_t, val_t = tensors(train_pairs, dev), tensors(val_pairs, dev)
        history: list[dict] = []
        best, best_epoch, best_state, bad = float("inf"), 0, None, 0
        stopped = "max_epochs"
        per_epoch = -(-n_train // batch)
        steps, step = epochs * per_epoch, 0
        t_start = time.perf_counter()
        bar = tqdm(range(1, epochs + 1), desc=f"train {arch} ({scale.name}, {dev.type})",
                   unit="epoch", disable=not progress, file=sys.stderr)
        for epoch in bar:
            t0 = time.perf_counter()
            model.train()
            order = torch.randperm(n_train, generator=gen).to(dev)
            total, clipped = 0.0, 0
            for i in range(0, n_train, batch):
                idx = order[i:i + batch]
                img_t, jt, jn, img_n = (t[idx] for t in train_t)
                if mirror:
                    flip = (torch.rand(len(idx), generator=gen) < 0.5).to(dev)
                    m = mirror_batch(img_t, jt, jn, img_n)
                    img_t, jt, jn, img_n = (torch.where(flip.view(-1, *([1] * (a.dim() - 1))), b, a)
                                            for a, b in zip((img_t, jt, jn, img_n), m, strict=True))
                for group in opt.param_groups:
                    group["lr"] = lr * lr_factor(schedule, step, steps, per_epoch)
                loss = F.mse_loss(model(img_t, jt, jn, check=False), img_n)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                clipped += clipped_step(opt, rec.clip)
                step += 1
                total += float(loss.detach()) * len(idx)
            train_loss = total / n_train
            val_loss = evaluate(model, val_t)
            history.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss,
                            "seconds": time.perf_counter() - t0,
                            **({} if rec.clip is None else {"clipped": clipped / per_epoch})})
            if val_loss < best * (1 - MIN_REL_IMPROVEMENT):
                best, best_epoch, bad = val_loss, epoch, 0
                best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
            else:
                bad += 1
            bar.set_postfix(train=f"{train_loss:.5f}", val=f"{val_loss:.5f}",
                            best=f"{best:.5f}@{best_epoch}")
            if patience is not None and bad >= patience:
                stopped = "plateau"
                break
        bar.close()
        assert best_state is not None
        model.load_state_dict(best_state)
        model.eval()
        record = {
            "history": history, "best_epoch": best_epoch, "best_val_loss": best,
            "stopped": stopped, "seconds": time.perf_counter() - t_start,
            "device": str(dev), "threads": torch.get_num_threads(), "seed": seed,
            "n_train": n_train, "n_val": len(val_pairs.image_t), "arch": arch,
            "batch": batch,
        }
        return model, record


def train_on_pairs(train_pairs: PairsLike, val_pairs: PairsLike, scale: Scale,
                   out_path: str | Path, *, model_config=None,
                   device: str | torch.device | None = None, progress: bool = True,
                   seed: int = 0, data_info: dict | None = None) -> Path:
    """`fit` and save the checkpoint (weights, configuration, data key, history)."""
    model, record = fit(train_pairs, val_pairs, scale, model_config=model_config,
                        device=device, progress=progress, seed=seed)
    extra = {k: v for k, v in record.items() if k != "history"}
    extra["data"] = data_info or {}
    return save_checkpoint(model, out_path, scale=scale.to_dict(),
                           data_key=pairs_key(train_pairs, val_pairs),
                           history=record["history"], extra=extra)


def train(scale: Scale, data_path: str | Path, out_path: str | Path,
          device: str | torch.device | None = None, progress: bool = True, seed: int = 0,
          model_config=None) -> Path:
    """Train the forward model on the dataset at `data_path` and write the checkpoint to
    `out_path` (section II-A).  Device: cuda when available unless `device` says otherwise."""
    from .dataset import load_dataset

    data_path = Path(data_path)
    if not data_path.exists():
        raise FileNotFoundError(f"no dataset at {data_path}; make one with "
                                f"`cablerepro collect --scale {scale.name}`")
    ds = load_dataset(data_path, scale=scale)
    train_pairs, val_pairs = ds.split(scale.n_val_pairs)
    meta = getattr(ds, "meta", None) or {}
    info = {"path": str(data_path.resolve()), "seed": meta.get("seed"), "rig": meta.get("rig"),
            "collection": meta.get("collection"),
            "manifest_sha256": hashlib.sha256(json.dumps(meta, sort_keys=True, default=str)
                                              .encode()).hexdigest()[:16]}
    return train_on_pairs(train_pairs, val_pairs, scale, out_path, model_config=model_config,
                          device=device, progress=progress, seed=seed, data_info=info)
