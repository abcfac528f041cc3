"""What the book and the benchmarks measure of a forward model: the layer table (Fig. 2),
parameters, the decode time of a planning batch on one thread, glibc's setting that keeps a
decode from paying page faults, and the block artefacts of its predictions."""

from __future__ import annotations

import time

import numpy as np
import torch
from torch import nn

from ..threads import torch_threads
from .paper import ForwardModel


def model_device(model: nn.Module) -> torch.device:
    return next(model.parameters()).device



def _macs(module: nn.Module, inp: torch.Tensor, out: torch.Tensor) -> int:
    """Multiply-adds per sample of one layer."""
    if isinstance(module, nn.Linear):  # applied to every row of a (B, ..., in) input
        return module.in_features * out[0].numel()
    if isinstance(module, nn.Conv2d):
        kh, kw = module.kernel_size
        return out.shape[2] * out.shape[3] * module.out_channels * module.in_channels * kh * kw
    if isinstance(module, nn.ConvTranspose2d):
        kh, kw = module.kernel_size
        return inp.shape[2] * inp.shape[3] * module.in_channels * module.out_channels * kh * kw
    return 0


def layer_table(model: nn.Module) -> list[dict]:
    """One row per layer of the real model (encoder, FC / FiLM, decoder): name, type, output
    shape for one sample, parameter count, and multiply-adds per sample."""
    cfg = model.config
    rows: list[dict] = []
    hooks = []
    for name, m in model.named_modules():
        if m is model or isinstance(m, nn.Sequential):
            continue

        def hook(mod, args, out, name=name):
            rows.append({
                "part": ("encoder" if name.startswith(("encoder", "enc", "merge", "skip", "feat_in"))
                         else "fc" if name.startswith(("fc", "joint", "film")) else "decoder"),
                "name": name, "type": type(mod).__name__,
                "output_shape": tuple(out.shape[1:]),
                "params": sum(p.numel() for p in mod.parameters(recurse=False)),
                "macs": _macs(mod, args[0], out),
            })
        hooks.append(m.register_forward_hook(hook))
    dev = model_device(model)
    try:
        with torch.inference_mode():
            x = torch.zeros(1, 1, cfg.grid_h, cfg.grid_w, device=dev)
            j = torch.full((1, cfg.n_joints), 0.5, device=dev)
            ref = {"reference": True} if isinstance(model, ForwardModel) else {}
            out = model.decode(model.encode(x), j, j, **ref)
    finally:
        for hk in hooks:
            hk.remove()
    rows.append({"part": "decoder", "name": "sigmoid", "type": "",
                 "output_shape": tuple(out.shape[1:]), "params": 0, "macs": 0})
    return rows


def layer_summary(model: nn.Module) -> str:
    """A text table of `layer_table` with totals, for the book's Fig. 2 page."""
    rows = layer_table(model)
    lines = [f"{'layer':<16}{'type':<18}{'output':<18}{'params':>10}{'MACs':>12}"]
    for r in rows:
        shape = "x".join(map(str, r["output_shape"]))
        lines.append(f"{r['name']:<16}{r['type']:<18}{shape:<18}{r['params']:>10,}{r['macs']:>12,}")
    for part in ("encoder", "fc", "decoder"):
        sel = [r for r in rows if r["part"] == part]
        lines.append(f"{'total ' + part:<52}{sum(r['params'] for r in sel):>10,}"
                     f"{sum(r['macs'] for r in sel):>12,}")
    lines.append(f"{'total':<52}{sum(r['params'] for r in rows):>10,}"
                 f"{sum(r['macs'] for r in rows):>12,}")
    return "\n".join(lines)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def keep_freed_memory() -> bool:
    """Ask glibc to keep freed memory instead of handing it back to the OS at once.

    The decoder's intermediates are a few MB per call; by default glibc returns them to
    the OS and every call pays ~1000 page faults (about 1.5 ms of a ~2 ms decode on this
    machine).  Planners that call `decode` in a loop should call this once.  Process-wide;
    returns False (and does nothing) where the C library is not glibc.
    """
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3
    ok = mallopt(m_mmap_threshold, 32 << 20) == 1  # blocks below 32 MB come from the heap
    ok &= mallopt(m_trim_threshold, 256 << 20) == 1  # keep up to 256 MB of freed heap
    return bool(ok)


def time_decoder(model: nn.Module, batch: int = 200, repeats: int = 200,
                 threads: int | None = 1, warmup: int = 20) -> float:
    """Median seconds of one `decode` of `batch` candidates J_t+1 against one code and one
    J_t (batch 1, broadcast, inputs unchecked: the MOBBO planner's inner loop, eq. 3), on
    CPU in inference mode, after `warmup` untimed decodes.  Calls `keep_freed_memory()`, as
    a planner should."""
    keep_freed_memory()
    with torch_threads(threads):
        cfg = model.config
        dev = model_device(model)
        g = torch.Generator().manual_seed(0)
        img = (torch.rand(1, 1, cfg.grid_h, cfg.grid_w, generator=g) > 0.97).float().to(dev)
        with torch.inference_mode():
            code = model.encode(img)
            jt = torch.full((1, cfg.n_joints), 0.5, device=dev)
            jn = torch.rand(batch, cfg.n_joints, generator=g).to(dev)
            for _ in range(warmup):
                model.decode(code, jt, jn, check=False)
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                model.decode(code, jt, jn, check=False)
                if dev.type == "cuda":
                    torch.cuda.synchronize()
                times.append(time.perf_counter() - t0)
        return float(np.median(times))


def decode_repeats(model: nn.Module, budget_s: float = 10.0, most: int = 50) -> int:
    """How many timed decodes of 200 candidates fit in about `budget_s` (3 to `most`): a
    slow model is timed fewer times than a fast one."""
    t = time_decoder(model, batch=200, repeats=1, threads=1, warmup=1)
    return int(min(most, max(3, budget_s / max(t, 1e-6))))



def block_artefact_ratio(images, cell: tuple[int, int]) -> float:
    """How much more an image changes across the boundaries of a fixed grid of
    `cell` = (rows, columns) cells than between neighbouring pixels inside the cells:
    the mean absolute jump between neighbours that straddle a boundary over the mean jump
    between neighbours inside one cell, rows and columns together.  About 1 for images
    without block structure; well above 1 where each cell is painted on its own (the
    paper architecture's 7 x 8 patches).  images: (N, H, W) or (N, 1, H, W)."""
    a = np.asarray(images, dtype=np.float64)
    if a.ndim == 4 and a.shape[1] == 1:
        a = a[:, 0]
    if a.ndim != 3:
        raise ValueError(f"images must have shape (N, H, W) or (N, 1, H, W), got {a.shape}")
    ch, cw = cell
    if not (1 <= ch < a.shape[1] and 1 <= cw < a.shape[2]) or (ch == 1 and cw == 1):
        raise ValueError(f"cell {cell} does not make boundaries in a {a.shape[1:]} image")
    dx = np.abs(np.diff(a, axis=2))  # between columns c and c + 1
    dy = np.abs(np.diff(a, axis=1))
    bx = (np.arange(a.shape[2] - 1) + 1) % cw == 0
    by = (np.arange(a.shape[1] - 1) + 1) % ch == 0
    across = [dx[:, :, bx].ravel(), dy[:, by, :].ravel()]
    inside = [dx[:, :, ~bx].ravel(), dy[:, ~by, :].ravel()]
    across_mean = np.concatenate([x for x in across if x.size]).mean()
    inside_mean = np.concatenate([x for x in inside if x.size]).mean()
    if inside_mean == 0:
        return float("inf") if across_mean > 0 else 1.0
    return float(across_mean / inside_mean)


