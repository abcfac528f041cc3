"""Training the forward model by MSE (paper section II-A, eq. 1).

    theta* = argmin_theta 1/(2n) sum_i (I^i_t+1 - f_theta(I^i_t, J^i_t, J^i_t+1))^2

The architecture is the scale's `model_arch`.  The paper's ("paper"): Adam with the batch
size, learning rate, epoch limit and patience of the scale, stopped when the validation
loss has not improved for `patience` epochs.  The kinematic model ("kin"): Adam for
`kin_epochs` under a warm-up + cosine schedule peaking at `kin_lr`, a random half of every
batch mirrored about the base's axis (`kin_mirror`).  The U-Net ("unet"): the same recipe
for `unet_epochs` peaking at `unet_lr`, always mirrored.  The validation pairs are the last
`scale.n_val_pairs` of the dataset; both keep the best validation epoch's weights.  The
checkpoint holds the train and validation loss of every epoch, the model configuration,
the scale, and a hash of the data it was trained on.

    cablerepro train --data PATH --out PATH [--scale quick|full] [--device cpu|cuda] [--seed S]
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
import torch.nn.functional as F

from . import store
from .config import MODEL_FIELDS, Scale, key_fields
from .model import (
    Ensemble,
    MirrorAveraged,
    ModelConfig,
    block_artefact_ratio,
    build_model,
    decode_repeats,
    load_checkpoint,
    model_classes,
    save_checkpoint,
    time_decoder,
)

MIN_REL_IMPROVEMENT = 1e-3  # a validation loss must beat the best by 0.1 % to count
# Measured joints may pass +-90 deg by the servo's error, so by a little [0, 1].
JOINT_TOLERANCE = 0.02  # normalised (3.6 deg)
EVAL_BATCH = 1024
SCHEDULES = ("cosine", "constant")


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


def default_config(scale: Scale, model_config=None):
    """The model configuration `fit` uses for `scale`: `model_config`, else the default
    sizes of `scale.model_arch`; a clear error for an unknown architecture or a config of
    another architecture."""
    _, cfg_cls = model_classes(scale.model_arch)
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


def _tensors(p: PairsLike, device: torch.device) -> tuple[torch.Tensor, ...]:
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


def mirror_batch(img_t: torch.Tensor, jt: torch.Tensor, jn: torch.Tensor,
                 img_n: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The pairs mirrored about the arm base's axis: images flipped left-right and every
    joint angle negated ((deg + 90) / 180 -> 1 - that).  The rig is symmetric about that
    axis (the base sits at the middle of the table's long edge), so a mirrored pair is as
    likely as the pair itself (tests/test_train.py checks it on the simulator)."""
    return img_t.flip(-1), 1 - jt, 1 - jn, img_n.flip(-1)


def _lr_factor(schedule: str, step: int, steps: int, warmup: int) -> float:
    """Learning-rate multiplier at optimiser step `step` of `steps`."""
    if schedule == "constant":
        return 1.0
    if step < warmup:
        return (step + 1) / warmup
    t = (step - warmup) / max(1, steps - warmup)
    return 0.5 * (1 + math.cos(math.pi * min(1.0, t)))


def batch_size(scale: Scale) -> int:
    """The minibatch size `scale.model_arch` trains at: its own field (`kin_batch`,
    `unet_batch`, `frame_batch`) where set, else `scale.batch_size`."""
    own = {"kin": scale.kin_batch, "unet": scale.unet_batch,
           "frame": scale.frame_batch}.get(scale.model_arch)
    batch = scale.batch_size if own is None else own
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        name = "batch_size" if own is None else f"{scale.model_arch}_batch"
        raise ValueError(f"scale.{name} must be a positive integer, got {batch!r}")
    return batch


def fit(train_pairs: PairsLike, val_pairs: PairsLike, scale: Scale, *,
        model_config=None, device: str | torch.device | None = None,
        progress: bool = True, seed: int = 0,
        threads: int | None = None) -> tuple[torch.nn.Module, dict]:
    """Train a fresh model of `scale.model_arch` (eq. 1) -> (model with the best weights, record).

    "paper": Adam at `scale.lr`, at most `scale.epochs`, stopped after `scale.patience`
    epochs without improvement.  "kin": Adam at `scale.kin_lr` under `scale.kin_schedule`
    for `scale.kin_epochs`, each batch with a random half mirrored when `scale.kin_mirror`;
    "unet" likewise at `scale.unet_lr` for `scale.unet_epochs`, always mirrored; "frame" at
    `scale.frame_lr` for `scale.frame_epochs`, always mirrored.  Minibatches of
    `batch_size(scale)`.  All keep the weights of the best validation epoch.
    record: history (per epoch: epoch, train_loss, val_loss, seconds), best_epoch,
    best_val_loss, stopped ('plateau' or 'max_epochs'), seconds, device, threads, seed, arch.
    Deterministic for a seed on CPU with a fixed thread count.
    """
    from tqdm import tqdm

    arch = scale.model_arch
    cfg = default_config(scale, model_config)
    if arch == "kin":
        epochs, lr, patience, mirror = scale.kin_epochs, scale.kin_lr, None, scale.kin_mirror
        schedule = scale.kin_schedule
        if schedule not in SCHEDULES:
            raise ValueError(f"scale.kin_schedule must be one of {SCHEDULES}, got {schedule!r}")
    elif arch == "unet":
        epochs, lr, patience, mirror, schedule = scale.unet_epochs, scale.unet_lr, None, True, "cosine"
    elif arch == "frame":
        epochs, lr, patience, mirror, schedule = scale.frame_epochs, scale.frame_lr, None, True, "cosine"
    else:
        epochs, lr, patience, mirror, schedule = scale.epochs, scale.lr, scale.patience, False, "constant"
    if not isinstance(epochs, int) or epochs < 1:
        raise ValueError(f"the number of epochs must be a positive integer, got {epochs!r}")
    batch = batch_size(scale)
    n_train = check_pairs(train_pairs, cfg, "train")
    check_pairs(val_pairs, cfg, "val")
    dev = resolve_device(device)
    prev_threads = torch.get_num_threads()
    torch.set_flush_denormal(True)  # denormal floats make CPU arithmetic many times slower
    if dev.type == "cpu":
        torch.set_num_threads(threads or os.cpu_count() or 1)
    try:
        torch.manual_seed(seed)
        model = build_model(arch, cfg).to(dev)
        opt = torch.optim.Adam(model.parameters(), lr=lr)
        gen = torch.Generator().manual_seed(seed)
        train_t, val_t = _tensors(train_pairs, dev), _tensors(val_pairs, dev)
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
            total = 0.0
            for i in range(0, n_train, batch):
                idx = order[i:i + batch]
                img_t, jt, jn, img_n = (t[idx] for t in train_t)
                if mirror:
                    flip = (torch.rand(len(idx), generator=gen) < 0.5).to(dev)
                    m = mirror_batch(img_t, jt, jn, img_n)
                    img_t, jt, jn, img_n = (torch.where(flip.view(-1, *([1] * (a.dim() - 1))), b, a)
                                            for a, b in zip((img_t, jt, jn, img_n), m, strict=True))
                for group in opt.param_groups:
                    group["lr"] = lr * _lr_factor(schedule, step, steps, per_epoch)
                loss = F.mse_loss(model(img_t, jt, jn, check=False), img_n)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                step += 1
                total += float(loss.detach()) * len(idx)
            train_loss = total / n_train
            val_loss = evaluate(model, val_t)
            history.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss,
                            "seconds": time.perf_counter() - t0})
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
    finally:
        torch.set_num_threads(prev_threads)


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


# --- ablation (the book's Fig. 2 page) ----------------------------------------------------
def ablation_variants() -> list[dict]:
    """The forward-model variants compared on the Fig. 2 page: name, what changed against
    the chosen model ("kin"), the Scale changes and the model configuration."""
    from .model import KinConfig

    return [
        {"variant": "paper", "change": "the paper's architecture: CNN encoder, FC join, patch "
         "decoder; Adam at a constant rate, early stop", "scale": {"model_arch": "paper"},
         "config": None},
        {"variant": "kin", "change": "chosen: I_t's features once per plan, the arm's kinematics "
         "drawn as maps, FiLM head, mirrored pairs, cosine schedule", "scale": {}, "config": None},
        {"variant": "kin, no mirror", "change": "without the mirrored pairs",
         "scale": {"kin_mirror": False}, "config": None},
        {"variant": "kin, no arm maps", "change": "without the kinematic maps (joints by FiLM "
         "only)", "scale": {}, "config": KinConfig(draw_arm=False)},
        {"variant": "kin, constant lr", "change": "a constant learning rate of 1e-3 instead of "
         "the cosine schedule", "scale": {"kin_schedule": "constant", "kin_lr": 1e-3},
         "config": None},
        {"variant": "kin, 1 block", "change": "one FiLM block in the head instead of two",
         "scale": {}, "config": KinConfig(head_blocks=1)},
    ]


def checkpoint_batch(meta: dict) -> int | None:
    """The minibatch size a checkpoint was trained at: as its training record says, else
    from its stored scale (one written before the per-architecture batch fields existed
    trained at `batch_size`); None when it holds neither."""
    recorded = (meta.get("extra") or {}).get("batch")
    if recorded is not None:
        return recorded
    sc = meta.get("scale") or {}
    own = sc.get(f"{meta.get('arch')}_batch")
    return own if own is not None else sc.get("batch_size")


def mean_image_mse(train_pairs: PairsLike, val_pairs: PairsLike) -> float:
    """MSE of predicting the training set's mean next image for every validation pair."""
    mean = train_pairs.image_next.mean(axis=0, dtype=np.float64)
    return float(np.mean((val_pairs.image_next - mean) ** 2))


def _validation_predictions(model: torch.nn.Module, val_pairs: PairsLike) -> np.ndarray:
    img_t, jt, jn, _ = _tensors(val_pairs, torch.device("cpu"))
    model = model.to("cpu").eval()
    with torch.inference_mode():
        return torch.cat([model(img_t[i:i + EVAL_BATCH], jt[i:i + EVAL_BATCH],
                                jn[i:i + EVAL_BATCH], check=False)
                          for i in range(0, len(img_t), EVAL_BATCH)]).numpy()


def ablation(scale: Scale, data_path: str | Path, out_path: str | Path, *,
             kin_epochs: int | None = None, variants: list[dict] | None = None,
             floor: float | None = None, seed: int = 0, progress: bool = False,
             n_train: int | None = None, threads: int | None = None,
             section: str | None = None, extra_data: str | Path | None = None) -> Path:
    """Train each variant on the same split and write a JSON table to `out_path`: per
    variant, what changed, validation MSE, its ratio to the simulator's noise floor
    (`experiment.noise_floor_mse`, None where the floor is 0) and to the mean image,
    training seconds, decode ms for a batch of 200 candidates on one thread (and its ratio
    to the paper architecture's in the same run, where the table has one) and the block
    artefact ratios of its validation predictions across the paper's 7 x 8 cells and across
    2 x 2 sub-pixels (`model.block_artefact_ratio`).  A variant with a "checkpoint" (a file
    from `cablerepro train` on the same split, checked by its data key) is measured, not
    trained; its row names the file and its SHA-256.  A "checkpoint" that is a list of files
    is measured as their `model.Ensemble` (its training seconds the members' sum).  A
    variant with "mirror_average" true is measured as `model.MirrorAveraged` of the trained
    or loaded model (decode time included).

    The table sits at the top of the file, or under `section` (the file's other parts are
    kept either way).  Rewritten after every variant; a rerun keeps the rows already
    measured for the same settings from the same checkpoint or training recipe (an
    interrupted run resumes; a changed recipe or checkpoint is measured again).  `n_train` keeps only the
    first that many training pairs (for a data-scaling curve); `extra_data`, a further
    collection from other seeds (`pipeline.extra_dataset`), appends all its pairs to the
    training pairs first, so a curve can pass the dataset's own size on the same
    validation pairs."""
    from .dataset import load_dataset

    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    base = load_dataset(data_path, scale=scale)
    train_pairs, val_pairs = base.split(scale.n_val_pairs)
    if extra_data is not None:
        more = load_dataset(extra_data)
        if more.meta.get("seed") == base.meta.get("seed"):
            raise ValueError(f"extra_data {extra_data} was collected with the dataset's own seed "
                             f"({base.meta.get('seed')}): its chains would repeat the dataset's, "
                             "validation pairs included")
        mine, theirs = (d.meta.get("collection", {}).get("sim_noise") for d in (base, more))
        if mine != theirs or more.meta.get("rig") != base.meta.get("rig"):
            raise ValueError(f"extra_data {extra_data} comes from rig {more.meta.get('rig')!r} "
                             f"at noise {theirs!r}, the dataset from {base.meta.get('rig')!r} at "
                             f"{mine!r}: a curve must not mix them")
        added = more.take(more.pairs())
        train_pairs = dataclasses.replace(train_pairs, **{
            f.name: np.concatenate([getattr(train_pairs, f.name), getattr(added, f.name)])
            for f in dataclasses.fields(train_pairs)})
    if n_train is not None:
        if not 1 <= n_train <= len(train_pairs.image_t):
            raise ValueError(f"n_train must be in [1, {len(train_pairs.image_t)}], got {n_train}")
        train_pairs = dataclasses.replace(train_pairs, **{
            f.name: getattr(train_pairs, f.name)[:n_train] for f in dataclasses.fields(train_pairs)})
    if kin_epochs is not None:
        scale = scale.replace(kin_epochs=kin_epochs)
    if floor is None:
        from .experiment import noise_floor_mse

        floor = noise_floor_mse(scale.sim_noise, seed=scale.seed)
    mean_mse = mean_image_mse(train_pairs, val_pairs)
    data_key = pairs_key(train_pairs, val_pairs)
    # val_key names the validation pairs alone: points of one scaling curve share it
    settings = {"scale": scale.name, "data_key": data_key, "val_key": arrays_key(val_pairs),
                "sim_noise": scale.sim_noise, "kin_epochs": scale.kin_epochs, "seed": seed,
                "n_train": len(train_pairs.image_t), "n_val": len(val_pairs.image_t)}

    def read_whole() -> dict:
        try:
            whole = json.loads(out_path.read_text()) if out_path.exists() else {}
        except ValueError:
            return {}
        return whole if isinstance(whole, dict) else {}

    whole = read_whole()
    old = whole if section is None else whole.get(section, {})
    done: dict[str, dict] = {}
    if isinstance(old, dict) and old.get("settings") == settings:
        done = {r["variant"]: r for r in old.get("rows", []) if isinstance(r, dict) and "variant" in r}

    def write(rows: list[dict]) -> None:
        # the file as it is now: another section may have been written while this one trained
        whole = read_whole()
        table = {"settings": settings, "floor_mse": floor, "mean_image_mse": mean_mse, "rows": rows}
        if section is None:
            merged = {**table, **{k: v for k, v in whole.items() if k not in table}}
        else:
            merged = {**whole, section: table}
        store.atomic_write_json(out_path, merged, sort_keys=False)

    rows = []
    last = None  # (what made it, model, record, history, source): a mirror-averaged row reuses it
    for v in variants or ablation_variants():
        # what makes the row: the checkpoint's bytes, or the training recipe (the model key
        # of the variant's scale, and its model configuration where it names one); a row
        # made otherwise is measured again, not reused
        files = ([Path(v["checkpoint"])] if isinstance(v.get("checkpoint"), (str, Path))
                 else [Path(f) for f in v.get("checkpoint") or []])
        vs = scale.replace(**v.get("scale", {}))
        if files:
            shas = [store.sha256(f) for f in files]
            made_by = {"checkpoint_sha256": shas[0] if len(shas) == 1 else shas}
        else:
            made_by = {"recipe": vs.key(*key_fields(vs, MODEL_FIELDS))}
        config = v["config"].to_dict() if v.get("config") is not None else None
        weights = (made_by, config)  # the same weights, mirror-averaged or not
        mirrored = bool(v.get("mirror_average"))
        made_by = {**made_by, "mirror_average": mirrored}
        old_row = done.get(v["variant"])
        if (old_row is not None and all(old_row.get(k, val) == val for k, val in made_by.items())
                and (config is None or old_row.get("config") == config)):
            rows.append(old_row)
            continue
        if last is not None and last[0] == weights:  # loaded or trained for the row before
            model, rec, history, source = last[1:]
        elif files:
            loaded = [load_checkpoint(f, expect_data_key=data_key, device="cpu") for f in files]
            model = loaded[0][0] if len(loaded) == 1 else Ensemble([m for m, _ in loaded])
            meta = loaded[0][1]
            history, extra = meta["history"], meta["extra"]
            seconds = [m_["extra"].get("seconds") for _, m_ in loaded]
            rec = {"seconds": None if None in seconds else sum(seconds),  # all members' training
                   "best_epoch": extra.get("best_epoch") if len(loaded) == 1 else None,
                   "threads": extra.get("threads"), "batch": checkpoint_batch(meta)}
            source = {"checkpoint": " + ".join(f.name for f in files)}
        else:
            model, rec = fit(train_pairs, val_pairs, vs, model_config=v.get("config"),
                             progress=progress, seed=seed, device="cpu", threads=threads)
            history, source = rec["history"], {}
        last = (weights, model, rec, history, source)
        if mirrored:  # the trained weights, averaged with their own mirror image at use
            model = MirrorAveraged(model)
        pred = _validation_predictions(model, val_pairs)
        # a checkpoint's (or a mirror-averaged model's) MSE from the same predictions (one
        # pass over the validation set); a trained model's from its training record
        mse = rec["best_val_loss"] if "best_val_loss" in rec and not mirrored else float(
            np.mean((pred[:, 0].astype(np.float64) - val_pairs.image_next) ** 2))
        rows.append({
            "variant": v["variant"], "change": v["change"], "arch": model.arch, **source, **made_by,
            "config": model.config.to_dict(), "val_mse": mse,
            "ratio_to_floor": mse / floor if floor > 0 else None,
            "ratio_to_mean_image": mse / mean_mse, "train_seconds": rec["seconds"],
            "epochs": len(history), "best_epoch": rec["best_epoch"], "batch": rec["batch"],
            "train_mse_last": history[-1]["train_loss"] if history else None,
            "threads": rec["threads"],
            "decode_ms_per_200": 1e3 * time_decoder(model, batch=200, repeats=(n := decode_repeats(model)),
                                                    threads=1, warmup=min(20, n)),
            "block_artefact_ratio_7x8": block_artefact_ratio(pred, (7, 8)),
            "block_artefact_ratio_2x2": block_artefact_ratio(pred, (2, 2)),
        })
        write(rows)
    paper = [r["decode_ms_per_200"] for r in rows if r["arch"] == "paper"]
    for r in rows:  # decode times are only comparable within one run on one machine
        r["decode_x_paper"] = r["decode_ms_per_200"] / paper[0] if paper else None
    write(rows)
    return out_path


def record_unseen_floor(out_path: str | Path, section: str = "unseen-state", *,
                        sigmas_deg=(0.0, 0.25, 0.5, 1.0, 2.0), n_states: int = 40,
                        repeats: int = 8, seed: int = 0) -> Path:
    """Write `experiment.unseen_state_floor` into the ablation file under `section` (the
    file's other parts are kept): what the cable's state that I_t does not show costs a
    model, beside the noise floor."""
    from .experiment import unseen_state_floor

    out_path = Path(out_path)
    rows = unseen_state_floor(sigmas_deg, n_states=n_states, repeats=repeats, seed=seed)
    try:
        whole = json.loads(out_path.read_text()) if out_path.exists() else {}
    except ValueError:
        whole = {}
    whole = whole if isinstance(whole, dict) else {}
    whole[section] = {"settings": {"n_states": n_states, "repeats": repeats, "seed": seed,
                                   "noise": "zero"}, "rows": rows}
    store.atomic_write_json(out_path, whole, sort_keys=False)
    return out_path


#: The project's bars for the forward model: validation MSE at paper-scale data, and the time
#: to decode a planning batch of 200 candidates on one CPU thread (Ours, 1000 trials, in 30 s).
BARS = {"val_mse": 0.0060, "decode_ms": 25.0}


def architecture_choice(rows: list[dict], bars: dict | None = None) -> dict:
    """Which of the measured architectures (`ablation` rows: variant, val_mse,
    decode_ms_per_200) meet the bars, and which the book should use: the most accurate one
    within the decode budget.  Returns most_accurate, in_budget, accurate (within the MSE
    bar), met_both, best_in_budget (None when none is fast enough) and a sentence."""
    bars = {**BARS, **(bars or {})}
    if not rows:
        raise ValueError("architecture_choice needs at least one measured architecture")
    by = {r["variant"]: r for r in rows}
    most_accurate = min(by, key=lambda v: by[v]["val_mse"])
    in_budget = [v for v, r in by.items() if r["decode_ms_per_200"] <= bars["decode_ms"]]
    accurate = [v for v, r in by.items() if r["val_mse"] <= bars["val_mse"]]
    met_both = [v for v in in_budget if v in accurate]
    best_in_budget = min(in_budget, key=lambda v: by[v]["val_mse"]) if in_budget else None
    def named(variants: list[str]) -> str:  # row names hold commas: quote each
        q = [f'"{v}"' for v in variants]
        return q[0] if len(q) == 1 else f"{', '.join(q[:-1])} and {q[-1]}"

    one = {True: ("meets", "reaches", "decodes"), False: ("meet", "reach", "decode")}
    if met_both:
        sentence = f"**{named(met_both)} {one[len(met_both) == 1][0]} both bars**"
    elif accurate:
        _, reach, decode = one[len(accurate) == 1]
        sentence = (f"**no architecture meets both bars**: {named(accurate)} {reach} the "
                    f"accuracy bar but {decode} too slowly to plan with")
    else:
        best = by[most_accurate]
        sentence = (f"**no architecture reaches the accuracy bar**, let alone both: the most "
                    f"accurate, \"{most_accurate}\", is {best['val_mse'] / bars['val_mse']:.2f} times "
                    f"the bar and {best['decode_ms_per_200'] / bars['decode_ms']:.0f} times the "
                    "decode budget")
    return {"most_accurate": most_accurate, "in_budget": in_budget, "accurate": accurate,
            "met_both": met_both, "best_in_budget": best_in_budget, "sentence": sentence}


def pairs_to_reach(n_train, val_mse, target: float = BARS["val_mse"]) -> dict:
    """Where a data-scaling curve heads: from its last two points (training pairs, validation
    MSE), the local power law MSE ∝ n^slope and the pairs that would reach `target` if that
    rate held.  Returns slope, the percent gain of the last step, the step's factor in pairs,
    and pairs (the last n when it is already at or below `target`; inf when the last step
    bought nothing, so more data alone would not get there at that rate)."""
    n = np.asarray(n_train, dtype=np.float64)
    mse = np.asarray(val_mse, dtype=np.float64)
    if n.ndim != 1 or n.shape != mse.shape or len(n) < 2:
        raise ValueError("pairs_to_reach needs at least two (n_train, val_mse) points of equal "
                         f"length, got shapes {n.shape} and {mse.shape}")
    if not (np.all(np.isfinite(n)) and np.all(n > 0) and np.all(np.isfinite(mse))
            and np.all(mse > 0)) or not target > 0:
        raise ValueError("pairs_to_reach takes positive finite pair counts, MSEs and target")
    order = np.argsort(n)
    n, mse = n[order], mse[order]
    if n[-2] == n[-1]:
        raise ValueError(f"the last two points have the same number of pairs ({n[-1]:.0f})")
    slope = float(np.log(mse[-1] / mse[-2]) / np.log(n[-1] / n[-2]))
    if mse[-1] <= target:
        pairs = float(n[-1])
    elif slope >= 0:
        pairs = float("inf")
    else:
        pairs = float(n[-1] * (target / mse[-1]) ** (1.0 / slope))
    return {"slope": slope, "gain_last_pct": float(100 * (1 - mse[-1] / mse[-2])),
            "step_factor": float(n[-1] / n[-2]), "pairs": pairs}
