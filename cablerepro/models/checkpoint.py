"""Checkpoints: the weights and, as plain JSON strings, the configuration that made them;
read with `torch.load(weights_only=True)`, so loading never unpickles objects."""

from __future__ import annotations

import io
import json
import pickle
from pathlib import Path

import torch
from torch import nn

from .. import store
from .averages import Ensemble, MirrorAveraged
from .registry import get

CHECKPOINT_FORMAT = "cablerepro.forward_model/1"


class CheckpointError(RuntimeError):
    """A forward-model checkpoint that is corrupt, unsafe or does not match."""


class CheckpointNotFoundError(CheckpointError, FileNotFoundError):
    """No checkpoint at the given path."""




def save_checkpoint(model: nn.Module, path: str | Path, *, scale: dict | None = None,
                    data_key: str | None = None, history: list | None = None,
                    extra: dict | None = None) -> Path:
    """Write weights and the configuration that made them, atomically (temp + rename).
    Everything but the tensors is a JSON string, so `torch.load(weights_only=True)` reads it."""
    if isinstance(model, (MirrorAveraged, Ensemble)):
        raise ValueError(f"a {type(model).__name__} holds no weights of its own: save its inner "
                         "model or members and wrap them again after loading")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {
        "format": CHECKPOINT_FORMAT,
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "arch": model.arch,
        "model_config": json.dumps(model.config.to_dict(), sort_keys=True),
        "scale": json.dumps(scale, sort_keys=True, default=str),
        "data_key": data_key or "",
        "history": json.dumps(history or []),
        "extra": json.dumps(extra or {}, sort_keys=True, default=str),
        "torch_version": str(torch.__version__),
    }
    buf = io.BytesIO()
    torch.save(blob, buf)
    return store.atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: str | Path, expect_model_config=None,
                    expect_data_key: str | None = None,
                    device: str | torch.device | None = None) -> tuple[nn.Module, dict]:
    """Read a checkpoint written by `save_checkpoint` -> (model in eval mode, meta).

    meta holds arch (a registered architecture), model_config (its config), scale (dict),
    data_key, history (list of per-epoch dicts), extra and torch_version.  Raises
    `CheckpointNotFoundError` for a missing file and `CheckpointError`, naming the problem,
    for a corrupt or unsafe file or one whose model configuration or data key differs from
    the expected one.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointNotFoundError(
            f"no forward-model checkpoint at {path}; train one with "
            f"`cablerepro train --data DATASET --out {path}`")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        raise CheckpointError(
            f"{path} holds objects that are not plain tensors or values; refusing to unpickle "
            f"them (weights_only=True): {str(e).splitlines()[0]}") from e
    except Exception as e:  # noqa: BLE001 - torch raises many kinds for a damaged file
        raise CheckpointError(f"{path} is corrupt or not a checkpoint: "
                              f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
                              ) from e
    if not isinstance(blob, dict) or blob.get("format") != CHECKPOINT_FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise CheckpointError(f"{path} is not a forward-model checkpoint "
                              f"(format {got!r}, expected {CHECKPOINT_FORMAT!r})")
    try:
        arch = blob.get("arch", "paper")  # a checkpoint without the field holds the paper's
        cls, cfg_cls = get(arch).model, get(arch).config
        cfg = cfg_cls.from_dict(json.loads(blob["model_config"]))
        meta = {
            "arch": arch,
            "model_config": cfg,
            "scale": json.loads(blob["scale"]),
            "data_key": blob["data_key"] or None,
            "history": json.loads(blob["history"]),
            "extra": json.loads(blob["extra"]),
            "torch_version": blob["torch_version"],
        }
        state = blob["state_dict"]
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"{path} has a damaged header: {type(e).__name__}: {e}") from e
    if expect_model_config is not None and type(cfg) is not type(expect_model_config):
        raise CheckpointError(f"{path} holds a {arch!r} model ({type(cfg).__name__}), not the "
                              f"expected {type(expect_model_config).__name__}")
    if expect_model_config is not None and cfg != expect_model_config:
        a, b = cfg.to_dict(), expect_model_config.to_dict()
        diff = [f"{k}: checkpoint {a[k]!r} != expected {b[k]!r}" for k in a if a[k] != b[k]]
        raise CheckpointError(f"{path} was made with another model configuration ("
                              + "; ".join(diff) + ")")
    if expect_data_key is not None and meta["data_key"] != expect_data_key:
        raise CheckpointError(f"{path} was trained on other data: data key "
                              f"{meta['data_key']!r} != expected {expect_data_key!r}")
    model = cls(cfg)
    try:
        model.load_state_dict(state, strict=True)
    except (RuntimeError, TypeError) as e:
        raise CheckpointError(f"{path}: weights do not fit its model configuration: {e}") from e
    if device is not None:
        model.to(device)
    model.eval()
    return model, meta

