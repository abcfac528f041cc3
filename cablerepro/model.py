"""The forward model f_theta(I_t, J_t, J_t+1) -> I_t+1 (paper section II-A, Fig. 2, eq. 1).

A CNN encoder turns the current image I_t into a code; fully connected layers join the
code with both normalised joint vectors; a transposed-CNN decoder turns the result into
the predicted image I_t+1, a 42 x 64 grid of values in [0, 1] (sigmoid).

The API is split so that a planner encodes I_t once per plan and then decodes many joint
candidates against that one code (section II-B; the MOBBO planner decodes m = 200 samples
in each of 1000 trials):

    code = model.encode(image_t)                        # (1, C)
    images = model.decode(code, joints_t, joints_next)  # code broadcasts over the batch

Decoder design, chosen for speed on a CPU.  Overlapping transposed convolutions and
small-channel convolutions at 42 x 64 are slow on a CPU core (a three-layer 4 x 4 stride-2
stack costs 15-30 ms for a batch of 200, against a budget of about 3 ms), so the decoder is:
FC layers -> a coarse 6 x 8 grid of `cell_channels` features (one per 7 x 8 px cell) ->
a 1 x 1 transposed convolution (`patch_hidden` channels) -> a transposed convolution with
kernel = stride = (7, 8) that paints each cell's 7 x 8 patch of the 42 x 64 image -> sigmoid.
Both transposed convolutions are ordinary `nn.ConvTranspose2d` layers (their weights are
what is trained and saved); the forward pass computes them as matrix products in a
channels-last layout, which is exact (`decode(..., reference=True)` runs the modules
themselves, and the tests check the two agree).  In a 20-epoch comparison on the
full-scale simulated pairs, this decoder's best validation MSE was 0.0091 against 0.0088
for a conventional 4 x 4 stride-2 transposed-CNN decoder (predicting the mean image: 0.0106),
at a tenth of the decoding time.  A planner that decodes in a loop should
call `keep_freed_memory()` once (see there).

Four architectures, named in checkpoints and chosen by `Scale.model_arch`: "paper"
(`ForwardModel`, above); "kin" (`KinematicForwardModel`): I_t's features computed once per
plan, and per candidate a light head on the arm's forward kinematics at J_t and J_t+1 drawn as
maps on the grid, modulated by FiLM from [J_t, J_t+1]; "unet" (`UNetForwardModel`), the
accuracy-first point: a FiLM U-Net over I_t and the drawn arm, all of it per candidate; and
"frame" (`FrameForwardModel`): I_t's features sampled per candidate in a window that turns
with the end-effector at J_t+1.  Only "paper" has cell structure, so block artefacts
(`block_artefact_ratio` measures them).  All share `encode` / `decode` / `forward` and
`decode_broadcasts`.  `MirrorAveraged` wraps any of them so that it obeys the rig's
left-right symmetry exactly (the mean of its prediction and its mirror's), at twice the
decode cost; `Ensemble` averages several trained models of one architecture.

Checkpoints hold the weights and, as plain JSON strings, the configuration that made them;
they are read with `torch.load(weights_only=True)`, so loading never unpickles objects.
"""

from __future__ import annotations

import dataclasses
import io
import json
import pickle
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from . import store
from .imaging import GRID_H, GRID_W
from .kinematics import (
    BASE_MM,
    JOINT_LIMIT_DEG,
    LINK_LENGTHS_MM,
    N_JOINTS,
    WORKSPACE_MM,
)

CHECKPOINT_FORMAT = "cablerepro.forward_model/1"


class ModelInputError(ValueError):
    """An image or joint vector the forward model must not be given."""


class CheckpointError(RuntimeError):
    """A forward-model checkpoint that is corrupt, unsafe or does not match."""


class CheckpointNotFoundError(CheckpointError, FileNotFoundError):
    """No checkpoint at the given path."""


@dataclass(frozen=True)
class ModelConfig:
    """The forward model's sizes (paper Fig. 2); flat named values with defaults."""

    grid_h: int = GRID_H
    grid_w: int = GRID_W
    n_joints: int = N_JOINTS
    enc_channels: tuple[int, ...] = (16, 32, 64)  # 4x4 stride-2 convolutions
    code_size: int = 128  # C: the encoder's code of I_t
    joint_embed: int = 128  # FC layer that lifts [J_t, J_t+1] before it meets the code
    hidden_size: int = 256  # the FC layer that joins the code with J_t and J_t+1
    cell_h: int = 7  # rows of the patch each coarse decoder cell paints (42 = 6 x 7)
    cell_w: int = 8  # columns of that patch (64 = 8 x 8)
    cell_channels: int = 16  # features per coarse cell
    patch_hidden: int = 32  # channels of the 1x1 transposed convolution
    init_logit: float = -4.0  # initial output bias: sigmoid(-4) = 0.018, about the cable's share

    def __post_init__(self) -> None:
        ints = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name not in ("enc_channels", "init_logit")}
        for name, v in ints.items():
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"ModelConfig.{name} must be a positive integer, got {v!r}")
        ch = tuple(self.enc_channels)
        if not ch or not all(isinstance(c, int) and c >= 1 for c in ch):
            raise ValueError(f"ModelConfig.enc_channels must be positive integers, got {ch!r}")
        object.__setattr__(self, "enc_channels", ch)
        if self.grid_h % self.cell_h or self.grid_w % self.cell_w:
            raise ValueError(f"the decoder's cells ({self.cell_h} x {self.cell_w}) must tile "
                             f"the {self.grid_h} x {self.grid_w} grid")

    @property
    def cells(self) -> tuple[int, int]:
        """The decoder's coarse grid (rows, columns): 6 x 8 for a 42 x 64 image."""
        return self.grid_h // self.cell_h, self.grid_w // self.cell_w

    def to_dict(self) -> dict:
        """Every field, tuples as lists (JSON)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict):
        """The config of class `cls` from `to_dict`'s output; an unknown field is named."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} field(s) {unknown}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})

    def key(self) -> str:
        """Short hash of every field, for cache keys."""
        import hashlib

        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:12]


def _conv_out(n: int, k: int = 4, s: int = 2, p: int = 1) -> int:
    return (n + 2 * p - k) // s + 1


class ForwardModel(nn.Module):
    """f_theta(I_t, J_t, J_t+1) -> I_t+1 (section II-A, Fig. 2); joints normalised to [0, 1]."""

    decode_broadcasts = True  # `decode` accepts a batch-1 code and J_t with B candidates
    arch = "paper"

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        cfg = config or ModelConfig()
        self.config = cfg
        layers: list[nn.Module] = []
        c_in, h, w = 1, cfg.grid_h, cfg.grid_w
        for c in cfg.enc_channels:
            layers += [nn.Conv2d(c_in, c, 4, 2, 1), nn.ReLU()]
            c_in, h, w = c, _conv_out(h), _conv_out(w)
        if h < 1 or w < 1:
            raise ValueError(f"too many encoder layers for a {cfg.grid_h} x {cfg.grid_w} grid")
        self.encoder = nn.Sequential(*layers, nn.Flatten(), nn.Linear(c_in * h * w, cfg.code_size))
        ch, cw = cfg.cells
        # The joints are lifted by one FC layer (six inputs against a 128-wide code would
        # otherwise start out nearly ignored); fc1 joins [code, joint features] as one linear
        # layer kept as its two halves (W_code code + W_joints e + b), so that one code
        # broadcasts over many candidates, followed by a LayerNorm (training is markedly
        # faster with it).  fc2's outputs are laid out (cell row, cell column, channel),
        # i.e. channels-last on the coarse grid.
        self.joint_embed = nn.Linear(2 * cfg.n_joints, cfg.joint_embed)
        self.fc1_code = nn.Linear(cfg.code_size, cfg.hidden_size)
        self.fc1_joints = nn.Linear(cfg.joint_embed, cfg.hidden_size, bias=False)
        self.fc1_norm = nn.LayerNorm(cfg.hidden_size)
        self.fc2 = nn.Linear(cfg.hidden_size, ch * cw * cfg.cell_channels)
        self.up1 = nn.ConvTranspose2d(cfg.cell_channels, cfg.patch_hidden, 1, 1)
        cell = (cfg.cell_h, cfg.cell_w)
        self.up2 = nn.ConvTranspose2d(cfg.patch_hidden, 1, cell, cell)
        # Start by predicting a nearly empty image: the cable covers about 1 % of the grid,
        # and starting at sigmoid(0) = 0.5 everywhere costs the first epochs (and kills
        # ReLUs) just pushing the background down.
        with torch.no_grad():
            self.up2.bias.fill_(cfg.init_logit)

    # --- encoder ---------------------------------------------------------------------
    def encode(self, image_t: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """I_t (B, 1, H, W) in [0, 1] -> code (B, C)."""
        if check:
            check_image_batch(image_t, self.config)
        return self.encoder(image_t)

    # --- decoder ---------------------------------------------------------------------
    def decode(self, code: torch.Tensor, joints_t: torch.Tensor, joints_next: torch.Tensor,
               *, check: bool = True, reference: bool = False) -> torch.Tensor:
        """(code, J_t, J_t+1) -> predicted I_t+1 (B, 1, H, W) in [0, 1].

        Each argument may have batch size 1 or B; batch-1 arguments broadcast (a planner
        passes one code and one J_t with B candidates for J_t+1).  Joints are normalised
        (`kinematics.normalise`); values outside [0, 1] are allowed here because sampled
        joints (mu + sigma^2 eps, eq. 3) may leave the range, but NaN and inf are not.
        `reference=True` runs the transposed-convolution modules instead of the fast path.
        """
        cfg = self.config
        if check:
            check_code(code, cfg)
            check_joint_batch(joints_t, cfg, "joints_t")
            check_joint_batch(joints_next, cfg, "joints_next")
        b = common_batch(code=code, joints_t=joints_t, joints_next=joints_next)
        joints = torch.cat([joints_t.expand(b, -1), joints_next.expand(b, -1)], dim=1)
        e = F.relu(self.joint_embed(joints), inplace=True)
        h = self.fc1_joints(e).add_(self.fc1_code(code))  # a batch-1 code broadcasts
        h = F.relu(self.fc1_norm(h), inplace=True)
        h = F.relu(self.fc2(h), inplace=True)
        if reference:
            return self._paint_reference(h, b)
        return self._paint_fast(h, b)

    def _paint_fast(self, h: torch.Tensor, b: int) -> torch.Tensor:
        """up1 and up2 as matrix products on the channels-last coarse grid (exact)."""
        cfg = self.config
        ch, cw = cfg.cells
        kh, kw = cfg.cell_h, cfg.cell_w
        n = b * ch * cw  # one row per coarse cell
        # ConvTranspose2d weight (in, out, kh, kw): with kernel = stride, each input pixel's
        # output block is x @ weight.reshape(in, out * kh * kw).
        w_up1 = self.up1.weight.view(cfg.cell_channels, cfg.patch_hidden)
        h = torch.addmm(self.up1.bias, h.view(n, cfg.cell_channels), w_up1).relu_()
        w_up2 = self.up2.weight.view(cfg.patch_hidden, kh * kw)
        p = torch.addmm(self.up2.bias.expand(kh * kw), h, w_up2).sigmoid_()
        # (b, cell row, cell col, patch row, patch col) -> (b, 1, image row, image col)
        return p.view(b, ch, cw, kh, kw).permute(0, 1, 3, 2, 4).reshape(b, 1, cfg.grid_h,
                                                                         cfg.grid_w)

    def _paint_reference(self, h: torch.Tensor, b: int) -> torch.Tensor:
        cfg = self.config
        ch, cw = cfg.cells
        x = h.view(b, ch, cw, cfg.cell_channels).permute(0, 3, 1, 2)
        return torch.sigmoid(self.up2(F.relu(self.up1(x))))

    def forward(self, image_t: torch.Tensor, joints_t: torch.Tensor,
                joints_next: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """f_theta(I_t, J_t, J_t+1) (eq. 1): (B,1,H,W), (B,3), (B,3) -> (B,1,H,W)."""
        return self.decode(self.encode(image_t, check=check), joints_t, joints_next, check=check)


# =========================================================================================
# The kinematic model: I_t encoded once per plan, a light joint-conditioned head per candidate
# =========================================================================================
MM_TO_CELLS = GRID_W / WORKSPACE_MM[0]  # grid cells per mm (64 cells across 785 mm)


def _check_sizes(cfg, positive: tuple[str, ...], channels: str) -> None:
    """The checks `KinConfig`, `UNetConfig` and `FrameConfig` share: the named fields positive integers,
    `channels` three positive integers (stored as a tuple), blob_sigma > 0."""
    name = type(cfg).__name__
    for f in positive:
        v = getattr(cfg, f)
        if not isinstance(v, int) or v < 1:
            raise ValueError(f"{name}.{f} must be a positive integer, got {v!r}")
    ch = tuple(getattr(cfg, channels))
    if len(ch) != 3 or not all(isinstance(c, int) and c >= 1 for c in ch):
        raise ValueError(f"{name}.{channels} must be three positive integers, got {ch!r}")
    object.__setattr__(cfg, channels, ch)
    if not cfg.blob_sigma > 0:
        raise ValueError(f"{name}.blob_sigma must be > 0, got {cfg.blob_sigma!r}")


@dataclass(frozen=True)
class KinConfig:
    """Sizes of `KinematicForwardModel`; flat named values with defaults."""

    grid_h: int = GRID_H
    grid_w: int = GRID_W
    n_joints: int = N_JOINTS
    enc_channels: tuple[int, ...] = (8, 24, 32)  # full, half and quarter resolution
    features: int = 32  # C: channels of I_t's features at half resolution (the code)
    head_blocks: int = 2  # joint-conditioned residual blocks per candidate
    joint_hidden: int = 64  # MLP of [J_t, J_t+1] that gives every block's FiLM
    sweep_steps: int = 4  # poses between J_t and J_t+1 whose end-effector path is drawn
    blob_sigma: float = 1.5  # width (grid cells) of the drawn joints, links and path
    draw_arm: bool = True  # False: no kinematic maps (the joints reach the head by FiLM only)
    init_logit: float = -4.0  # initial output bias, about the cable's share of the grid

    def __post_init__(self) -> None:
        _check_sizes(self, ("grid_h", "grid_w", "n_joints", "features", "joint_hidden",
                            "sweep_steps"), "enc_channels")
        if not isinstance(self.head_blocks, int) or self.head_blocks < 0:
            raise ValueError(f"KinConfig.head_blocks must be an integer >= 0, got {self.head_blocks!r}")
        if self.grid_h % 2 or self.grid_w % 2:
            raise ValueError(f"the grid ({self.grid_h} x {self.grid_w}) must have even sides")
        if not isinstance(self.draw_arm, bool):
            raise ValueError(f"KinConfig.draw_arm must be True or False, got {self.draw_arm!r}")

    to_dict = ModelConfig.to_dict
    key = ModelConfig.key
    from_dict = classmethod(ModelConfig.from_dict.__func__)


N_KIN_MAPS = 11  # channels `kinematic_maps` draws
DECODE_CHUNK = 25  # candidates per chunk when one code is decoded against many


def joints_to_cells(joints01: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Forward kinematics in torch (section IV-A): normalised joints (..., 3) -> columns and
    rows (..., 4) on the model grid of base, joint 2, joint 3 and end-effector; differentiable."""
    rad = torch.deg2rad(joints01 * (2 * JOINT_LIMIT_DEG) - JOINT_LIMIT_DEG)
    heading = torch.pi / 2 + torch.cumsum(rad, dim=-1)
    links = torch.as_tensor(LINK_LENGTHS_MM, dtype=joints01.dtype, device=joints01.device)
    zero = torch.zeros_like(heading[..., :1])
    x = torch.cat([zero, torch.cumsum(torch.cos(heading) * links, dim=-1)], dim=-1) + BASE_MM[0]
    y = torch.cat([zero, torch.cumsum(torch.sin(heading) * links, dim=-1)], dim=-1) + BASE_MM[1]
    return x * MM_TO_CELLS, (WORKSPACE_MM[1] - y) * MM_TO_CELLS


def _segment_dist2(px: torch.Tensor, py: torch.Tensor, ax: torch.Tensor, ay: torch.Tensor,
                   bx: torch.Tensor, by: torch.Tensor) -> torch.Tensor:
    """Squared distance from pixels (P,) to segments a-b (B, S) -> (B, P, S)."""
    ax, ay, bx, by = (t.unsqueeze(1) for t in (ax, ay, bx, by))  # (B, 1, S)
    dx, dy = bx - ax, by - ay
    qx, qy = px.view(1, -1, 1) - ax, py.view(1, -1, 1) - ay  # (B, P, S)
    t = ((qx * dx + qy * dy) / (dx * dx + dy * dy).clamp_min(1e-6)).clamp_(0, 1)
    return (qx - t * dx).square() + (qy - t * dy).square()


def kinematic_maps(joints_t: torch.Tensor, joints_next: torch.Tensor, px: torch.Tensor,
                   py: torch.Tensor, sigma: float, sweep_steps: int) -> torch.Tensor:
    """The arm drawn on a grid, channels last: (B, P, 11) for pixel centres (px, py) (P,)
    in grid cells.  J_t may have batch 1 (drawn once) against B candidates J_t+1.

    Channels: the three links at J_t+1, its end-effector, the links (as one) and the
    end-effector at J_t, the end-effector's path from J_t to J_t+1 (joints interpolated in
    `sweep_steps` steps, as the servos move them together) as Gaussians of width `sigma`;
    and the offsets (column, row) of every pixel from the end-effector at J_t+1 and from the
    path's midpoint, over the cable's length (about 20 cells).  Differentiable in both joint
    vectors."""
    b = joints_next.shape[0]
    inv = -0.5 / (sigma * sigma)

    def gauss(d2: torch.Tensor) -> torch.Tensor:
        return d2.mul_(inv).clamp_(min=-30.0).exp_()  # clamped: no denormals

    nx, ny = joints_to_cells(joints_next)  # (B, 4)
    tx, ty = joints_to_cells(joints_t)  # (1 or B, 4)
    at_t = gauss(torch.cat([
        _segment_dist2(px, py, tx[:, :3], ty[:, :3], tx[:, 1:], ty[:, 1:]).amin(-1, keepdim=True),
        _segment_dist2(px, py, tx[:, 3:], ty[:, 3:], tx[:, 3:], ty[:, 3:])], dim=-1))
    s = torch.linspace(0, 1, sweep_steps + 1, dtype=joints_next.dtype, device=joints_next.device)
    inner = s[1:-1].view(1, -1, 1)
    path_j = joints_t.unsqueeze(1) + inner * (joints_next - joints_t).unsqueeze(1)
    mx, my = joints_to_cells(path_j)  # (B, steps - 1, 4)
    ex = torch.cat([tx[:, 3:].expand(b, 1), mx[:, :, 3], nx[:, 3:]], dim=1)  # (B, steps + 1)
    ey = torch.cat([ty[:, 3:].expand(b, 1), my[:, :, 3], ny[:, 3:]], dim=1)
    at_n = gauss(torch.cat([
        _segment_dist2(px, py, nx[:, :3], ny[:, :3], nx[:, 1:], ny[:, 1:]),
        _segment_dist2(px, py, nx[:, 3:], ny[:, 3:], nx[:, 3:], ny[:, 3:]),
        _segment_dist2(px, py, ex[:, :-1], ey[:, :-1], ex[:, 1:], ey[:, 1:]).amin(-1, keepdim=True),
    ], dim=-1))
    mid = ex.shape[1] // 2
    off = torch.stack([px.view(1, -1) - nx[:, 3:], py.view(1, -1) - ny[:, 3:],
                       px.view(1, -1) - ex[:, mid:mid + 1], py.view(1, -1) - ey[:, mid:mid + 1]],
                      dim=-1) / 20.0
    return torch.cat([at_n[..., :4], at_t.expand(b, -1, -1), at_n[..., 4:], off], dim=-1)


class KinematicForwardModel(nn.Module):
    """f_theta(I_t, J_t, J_t+1) -> I_t+1 (eq. 1) with the arm's kinematics as a prior.

    `encode` (once per plan): a small CNN of I_t and two coordinate channels at full, half
    and quarter resolution (a dilated convolution widens the quarter-resolution view),
    merged at half resolution into C feature maps, plus a full-resolution skip map of I_t.
    `decode` (per candidate, per half-resolution pixel): the arm at J_t and J_t+1 and the
    end-effector's path between them drawn as maps (`kinematic_maps`, the forward
    kinematics of section IV-A), added to I_t's features; `head_blocks` residual layers,
    each modulated by a FiLM scale and shift from an MLP of [J_t, J_t+1]; a linear layer to
    2 x 2 sub-pixels; the skip map added at full resolution and a 3 x 3 convolution that
    blends neighbouring sub-pixels -> sigmoid.  The per-candidate work is matrix products on
    a channels-last layout, so one thread decodes m = 200 candidates in milliseconds.
    Joints normalised to [0, 1].
    """

    decode_broadcasts = True
    arch = "kin"

    def __init__(self, config: KinConfig | None = None) -> None:
        super().__init__()
        cfg = config or KinConfig()
        self.config = cfg
        c1, c2, c3 = cfg.enc_channels
        c = cfg.features
        hh, hw = cfg.grid_h // 2, cfg.grid_w // 2
        self.enc1 = nn.Conv2d(3, c1, 3, 1, 1)
        self.enc2 = nn.Conv2d(c1, c2, 4, 2, 1)
        self.enc3 = nn.Conv2d(c2, c3, 4, 2, 1)
        self.enc4 = nn.Conv2d(c3, c3, 3, 1, 2, dilation=2)
        self.merge = nn.Conv2d(c2 + c3, c, 1)
        self.skip = nn.Conv2d(c1, 1, 3, 1, 1)
        self.feat_in = nn.Linear(c, c, bias=False)
        self.kin_in = nn.Linear(N_KIN_MAPS, c)
        n_film = cfg.head_blocks + 1
        self.film = nn.Sequential(nn.Linear(2 * cfg.n_joints, cfg.joint_hidden), nn.ReLU(),
                                  nn.Linear(cfg.joint_hidden, 2 * c * n_film))
        self.blocks = nn.ModuleList([nn.Linear(c, c) for _ in range(cfg.head_blocks)])
        self.out = nn.Linear(c, 4)  # 2 x 2 sub-pixels per half-resolution pixel
        self.blend = nn.Conv2d(1, 1, 3, 1, 1, bias=False)
        with torch.no_grad():
            self.film[-1].weight.mul_(0.1)
            self.film[-1].bias.zero_()
            self.out.bias.fill_(cfg.init_logit)
            self.skip.weight.zero_()
            self.skip.bias.zero_()
            self.blend.weight.zero_()
            self.blend.weight[0, 0, 1, 1] = 1.0  # starts as the identity
        ys, xs = torch.meshgrid(torch.arange(cfg.grid_h, dtype=torch.float32),
                                torch.arange(cfg.grid_w, dtype=torch.float32), indexing="ij")
        coords = torch.stack([xs / (cfg.grid_w - 1), ys / (cfg.grid_h - 1)]) * 2 - 1
        self.register_buffer("coords", coords.unsqueeze(0), persistent=False)
        # centres of the half-resolution pixels in grid cells (column, row): 2 x 2 cells each
        cy, cx = torch.meshgrid(torch.arange(hh, dtype=torch.float32) * 2 + 1,
                                torch.arange(hw, dtype=torch.float32) * 2 + 1, indexing="ij")
        self.register_buffer("px", cx.reshape(-1), persistent=False)
        self.register_buffer("py", cy.reshape(-1), persistent=False)

    # --- encoder ---------------------------------------------------------------------
    def encode(self, image_t: torch.Tensor, *, check: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """I_t (B, 1, H, W) in [0, 1] -> code: (features for the head, channels last
        (B, H/2 * W/2, C); skip logits (B, 1, H, W)); computed once per plan."""
        if check:
            check_image_batch(image_t, self.config)
        b = image_t.shape[0]
        x = torch.cat([image_t, self.coords.expand(b, -1, -1, -1)], dim=1)
        e1 = F.relu(self.enc1(x))
        e2 = F.relu(self.enc2(e1))
        e3 = F.relu(self.enc3(e2))
        e3 = F.relu(self.enc4(e3)) + e3
        up = F.interpolate(e3, size=e2.shape[-2:], mode="bilinear", align_corners=False)
        feat = F.relu(self.merge(torch.cat([e2, up], dim=1)))
        feat = self.feat_in(feat.flatten(2).transpose(1, 2))
        return feat, self.skip(e1)

    # --- decoder ---------------------------------------------------------------------
    def decode(self, code, joints_t: torch.Tensor, joints_next: torch.Tensor, *,
               check: bool = True) -> torch.Tensor:
        """(code, J_t, J_t+1) -> predicted I_t+1 (B, 1, H, W) in [0, 1]; batch-1 arguments
        broadcast over the B candidates; differentiable in J_t+1."""
        cfg = self.config
        if check:
            check_kin_code(code, cfg)
            check_joint_batch(joints_t, cfg, "joints_t")
            check_joint_batch(joints_next, cfg, "joints_next")
        feat, skip = code
        b = common_batch(code=feat, joints_t=joints_t, joints_next=joints_next)
        jn = joints_next.expand(b, -1)
        jt = joints_t if joints_t.shape[0] == 1 and feat.shape[0] == 1 else joints_t.expand(b, -1)
        if feat.shape[0] == 1 and b > DECODE_CHUNK:
            # many candidates against one code: in chunks whose intermediates stay in the
            # CPU's cache (the same arithmetic; about twice as fast on one core)
            if jt.shape[0] > 1:
                return torch.cat([self._decode(feat, skip, jt[i:i + DECODE_CHUNK],
                                               jn[i:i + DECODE_CHUNK])
                                  for i in range(0, b, DECODE_CHUNK)])
            return torch.cat([self._decode(feat, skip, jt, jn[i:i + DECODE_CHUNK])
                              for i in range(0, b, DECODE_CHUNK)])
        return self._decode(feat, skip, jt, jn)

    def _decode(self, feat: torch.Tensor, skip: torch.Tensor, jt: torch.Tensor,
                jn: torch.Tensor) -> torch.Tensor:
        cfg = self.config
        b = jn.shape[0]
        c = cfg.features
        hh, hw = cfg.grid_h // 2, cfg.grid_w // 2
        film = self.film(torch.cat([jt.expand(b, -1), jn], dim=1)).view(b, -1, 2, 1, c)
        if cfg.draw_arm:
            maps = kinematic_maps(jt, jn, self.px, self.py, cfg.blob_sigma, cfg.sweep_steps)
            h = self.kin_in(maps).add_(feat)  # (B, P, C); a batch-1 code broadcasts
        else:
            h = (feat + self.kin_in.bias).expand(b, -1, -1)
        h = torch.addcmul(film[:, 0, 1], h, film[:, 0, 0] + 1).relu_()
        for i, lin in enumerate(self.blocks):
            r = lin(h).relu_()
            h = h + torch.addcmul(film[:, i + 1, 1], r, film[:, i + 1, 0] + 1)
        sub = self.out(h)  # (B, P, 4): the 2 x 2 sub-pixels of each pixel
        logits = sub.view(b, hh, hw, 2, 2).permute(0, 1, 3, 2, 4).reshape(b, 1, cfg.grid_h, cfg.grid_w)
        return torch.sigmoid(self.blend(logits + skip))

    def forward(self, image_t: torch.Tensor, joints_t: torch.Tensor,
                joints_next: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """f_theta(I_t, J_t, J_t+1) (eq. 1): (B,1,H,W), (B,3), (B,3) -> (B,1,H,W)."""
        return self.decode(self.encode(image_t, check=check), joints_t, joints_next, check=check)


# =========================================================================================
# The accuracy-first model: the whole network runs per candidate
# =========================================================================================
@dataclass(frozen=True)
class UNetConfig:
    """Sizes of `UNetForwardModel`; flat named values with defaults."""

    grid_h: int = GRID_H
    grid_w: int = GRID_W
    n_joints: int = N_JOINTS
    channels: tuple[int, ...] = (16, 32, 64)  # full, half and quarter resolution
    joint_hidden: int = 64  # MLP of [J_t, J_t+1] that gives every layer's FiLM
    sweep_steps: int = 4  # as `KinConfig`: the drawn end-effector path
    blob_sigma: float = 1.5
    init_logit: float = -4.0

    def __post_init__(self) -> None:
        _check_sizes(self, ("grid_h", "grid_w", "n_joints", "joint_hidden", "sweep_steps"),
                     "channels")

    to_dict = ModelConfig.to_dict
    key = ModelConfig.key
    from_dict = classmethod(ModelConfig.from_dict.__func__)


class UNetForwardModel(nn.Module):
    """f_theta(I_t, J_t, J_t+1) -> I_t+1 (eq. 1), accuracy first: a U-Net over I_t, two
    coordinate channels and the arm drawn at J_t and J_t+1 (`kinematic_maps`, at full
    resolution), every convolution modulated by a FiLM scale and shift from an MLP of
    [J_t, J_t+1]; three resolutions (42 x 64, 21 x 32, 11 x 16, a dilated convolution at the
    coarsest), skip connections, sigmoid output.  Unlike "kin", the joints reach every
    spatial layer, so the network can move I_t's cable across the grid; the price is that
    all of it runs per candidate (`encode` computes only the first layer's I_t part once).
    Joints normalised to [0, 1]."""

    decode_broadcasts = True
    arch = "unet"

    def __init__(self, config: UNetConfig | None = None) -> None:
        super().__init__()
        cfg = config or UNetConfig()
        self.config = cfg
        c1, c2, c3 = cfg.channels
        self.in_img = nn.Conv2d(3, c1, 3, 1, 1)  # I_t and coordinates: once per plan
        self.in_maps = nn.Conv2d(N_KIN_MAPS, c1, 3, 1, 1, bias=False)  # the drawn arm
        self.convs = nn.ModuleList([
            nn.Conv2d(c1, c1, 3, 1, 1),
            nn.Conv2d(c1, c2, 4, 2, 1), nn.Conv2d(c2, c2, 3, 1, 1),
            nn.Conv2d(c2, c3, 3, 2, 1), nn.Conv2d(c3, c3, 3, 1, 2, dilation=2),
            nn.Conv2d(c2 + c3, c2, 3, 1, 1), nn.Conv2d(c1 + c2, c1, 3, 1, 1)])
        self.widths = (c1, c1, c2, c2, c3, c3, c2, c1)  # FiLM'd: the input layer and convs
        self.film = nn.Sequential(nn.Linear(2 * cfg.n_joints, cfg.joint_hidden), nn.ReLU(),
                                  nn.Linear(cfg.joint_hidden, 2 * sum(self.widths)))
        self.out = nn.Conv2d(c1, 1, 1)
        with torch.no_grad():
            self.film[-1].bias.zero_()
            self.out.bias.fill_(cfg.init_logit)
        ys, xs = torch.meshgrid(torch.arange(cfg.grid_h, dtype=torch.float32),
                                torch.arange(cfg.grid_w, dtype=torch.float32), indexing="ij")
        coords = torch.stack([xs / (cfg.grid_w - 1), ys / (cfg.grid_h - 1)]) * 2 - 1
        self.register_buffer("coords", coords.unsqueeze(0), persistent=False)
        self.register_buffer("px", (xs + 0.5).reshape(-1), persistent=False)  # cell centres
        self.register_buffer("py", (ys + 0.5).reshape(-1), persistent=False)

    def encode(self, image_t: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """I_t (B, 1, H, W) in [0, 1] -> code (B, c1, H, W): the first layer's I_t part."""
        if check:
            check_image_batch(image_t, self.config)
        x = torch.cat([image_t, self.coords.expand(image_t.shape[0], -1, -1, -1)], dim=1)
        return self.in_img(x)

    def decode(self, code: torch.Tensor, joints_t: torch.Tensor, joints_next: torch.Tensor, *,
               check: bool = True) -> torch.Tensor:
        """(code, J_t, J_t+1) -> predicted I_t+1 (B, 1, H, W) in [0, 1]; batch-1 arguments
        broadcast over the B candidates (decoded in chunks of `DECODE_CHUNK`);
        differentiable in J_t+1."""
        cfg = self.config
        if check:
            check_unet_code(code, cfg)
            check_joint_batch(joints_t, cfg, "joints_t")
            check_joint_batch(joints_next, cfg, "joints_next")
        b = common_batch(code=code, joints_t=joints_t, joints_next=joints_next)
        parts = []
        for i in range(0, b, DECODE_CHUNK):
            s = slice(i, min(b, i + DECODE_CHUNK))
            n = s.stop - s.start
            parts.append(self._decode(*(t.expand(n, *t.shape[1:]) if t.shape[0] == 1 else t[s]
                                        for t in (code, joints_t, joints_next))))
        return parts[0] if len(parts) == 1 else torch.cat(parts)

    def _decode(self, code: torch.Tensor, jt: torch.Tensor, jn: torch.Tensor) -> torch.Tensor:
        cfg = self.config
        b = code.shape[0]
        film = self.film(torch.cat([jt, jn], dim=1)).split([2 * w for w in self.widths], dim=1)

        def mod(x: torch.Tensor, k: int) -> torch.Tensor:
            scale, shift = film[k].view(b, 2, -1, 1, 1).unbind(1)
            return torch.addcmul(shift, x, scale + 1).relu_()

        maps = kinematic_maps(jt, jn, self.px, self.py, cfg.blob_sigma, cfg.sweep_steps)
        maps = maps.view(b, cfg.grid_h, cfg.grid_w, N_KIN_MAPS).permute(0, 3, 1, 2)
        c = self.convs
        d1 = mod(c[0](mod(code + self.in_maps(maps), 0)), 1)
        d2 = mod(c[2](mod(c[1](d1), 2)), 3)
        d3 = mod(c[3](d2), 4)
        d3 = mod(c[4](d3), 5) + d3
        up = F.interpolate(d3, size=d2.shape[-2:], mode="bilinear", align_corners=False)
        u2 = mod(c[5](torch.cat([d2, up], dim=1)), 6)
        up = F.interpolate(u2, size=d1.shape[-2:], mode="bilinear", align_corners=False)
        u1 = mod(c[6](torch.cat([d1, up], dim=1)), 7)
        return torch.sigmoid(self.out(u1))

    def forward(self, image_t: torch.Tensor, joints_t: torch.Tensor,
                joints_next: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """f_theta(I_t, J_t, J_t+1) (eq. 1): (B,1,H,W), (B,3), (B,3) -> (B,1,H,W)."""
        return self.decode(self.encode(image_t, check=check), joints_t, joints_next, check=check)


# =========================================================================================
# The gripper-frame model: the cable at t+1 hangs from the end-effector at J_t+1
# =========================================================================================
CABLE_CELLS = 250.0 * GRID_W / WORKSPACE_MM[0]  # the cable's length (250 mm) in grid cells


@dataclass(frozen=True)
class FrameConfig:
    """Sizes of `FrameForwardModel`; flat named values with defaults."""

    grid_h: int = GRID_H
    grid_w: int = GRID_W
    n_joints: int = N_JOINTS
    enc_channels: tuple[int, ...] = (16, 32, 32)  # full, half and quarter resolution
    features: int = 16  # C: channels of I_t's full-resolution feature map (sampled per candidate)
    global_features: int = 16  # a pooled code of I_t that joins the joints in the FiLM MLP
    window: int = 21  # head pixels per side of the window around the end-effector
    radius: float = 21.0  # the window's half side in grid cells: the cable (20.4 cells) fits
    width: int = 32  # channels of the per-candidate head
    head_blocks: int = 1  # residual FiLM blocks of the head
    joint_hidden: int = 64  # hidden units of the FiLM MLP
    sweep_steps: int = 4  # poses between J_t and J_t+1 whose end-effector path is drawn
    blob_sigma: float = 1.5  # width (cells) of the drawn path
    init_logit: float = -4.0

    def __post_init__(self) -> None:
        _check_sizes(self, ("grid_h", "grid_w", "n_joints", "features", "global_features",
                            "window", "width", "joint_hidden", "sweep_steps"), "enc_channels")
        if not isinstance(self.head_blocks, int) or self.head_blocks < 0:
            raise ValueError(f"FrameConfig.head_blocks must be an integer >= 0, got {self.head_blocks!r}")
        if not self.radius > 0:
            raise ValueError(f"FrameConfig.radius must be > 0, got {self.radius!r}")

    to_dict = ModelConfig.to_dict
    key = ModelConfig.key
    from_dict = classmethod(ModelConfig.from_dict.__func__)


def end_effector_frame(joints01: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The end-effector's position (..., 2) (column, row in grid cells) and the unit vector
    (..., 2) of the last link, pointing out of the end-effector; differentiable."""
    x, y = joints_to_cells(joints01)
    pos = torch.stack([x[..., 3], y[..., 3]], dim=-1)
    axis = torch.stack([x[..., 3] - x[..., 2], y[..., 3] - y[..., 2]], dim=-1)
    return pos, axis / axis.norm(dim=-1, keepdim=True)


def _to_world(pos: torch.Tensor, axis: torch.Tensor, u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Points (u along the link, v across it) of a frame (pos, axis) (B, 2) -> world (B, P, 2)."""
    normal = torch.stack([-axis[:, 1], axis[:, 0]], dim=-1)
    return (pos.unsqueeze(1) + u.view(1, -1, 1) * axis.unsqueeze(1)
            + v.view(1, -1, 1) * normal.unsqueeze(1))


def _to_frame(pos: torch.Tensor, axis: torch.Tensor, pts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """World points (B, P, 2) -> their (u, v) (B, P) in the frame (pos, axis) (B, 2)."""
    d = pts - pos.unsqueeze(1)
    u = d[..., 0] * axis[:, None, 0] + d[..., 1] * axis[:, None, 1]
    v = -d[..., 0] * axis[:, None, 1] + d[..., 1] * axis[:, None, 0]
    return u, v


class FrameForwardModel(nn.Module):
    """f_theta(I_t, J_t, J_t+1) -> I_t+1 (eq. 1), predicted in the end-effector's frame.

    The cable at t+1 is clamped to the end-effector at J_t+1 and is 20.4 grid cells long, so
    every cable cell of I_t+1 lies within that distance of it.  The model predicts only
    there: a square window of side 2 x `radius` centred on the end-effector at J_t+1 and
    turned with its last link.

    `encode` (once per plan): a CNN of I_t and two coordinate channels at full, half and
    quarter resolution (a dilated convolution at the coarsest), merged into C feature maps
    at full resolution, and a pooled global code of I_t.
    `decode` (per candidate): I_t's feature maps are sampled (bilinearly) on the window's
    `window` x `window` points three times: where the window lies at t+1 (the cable that
    stays), where it lay in the end-effector's frame at J_t (the cable carried along with the
    gripper) and at the joints' midpoint; with the end-effector's path between J_t and J_t+1
    drawn in the window, a learned bias per window point (the cable's usual shape in the
    gripper's frame) and a FiLM scale and shift per block from an MLP of [J_t, J_t+1, the
    end-effector's move in the new frame, I_t's global code], a per-point head gives 2 x 2
    sub-pixels per point -> sigmoid -> mapped back onto the grid (bilinearly; zero outside
    the window).  Only the window's few hundred points run per candidate, so one thread
    decodes m = 200 candidates in tens of milliseconds.  Differentiable in J_t+1 (through the
    sampling positions as well).  Joints normalised to [0, 1].
    """

    decode_broadcasts = True
    arch = "frame"
    N_SAMPLED = 3  # the window sampled at J_t+1, at J_t and at the midpoint

    def __init__(self, config: FrameConfig | None = None) -> None:
        super().__init__()
        cfg = config or FrameConfig()
        self.config = cfg
        c1, c2, c3 = cfg.enc_channels
        c, w, n = cfg.features, cfg.width, cfg.window
        self.enc1 = nn.Conv2d(3, c1, 3, 1, 1)
        self.enc2 = nn.Conv2d(c1, c2, 4, 2, 1)
        self.enc3 = nn.Conv2d(c2, c3, 4, 2, 1)
        self.enc4 = nn.Conv2d(c3, c3, 3, 1, 2, dilation=2)
        self.merge = nn.Conv2d(c1 + c2 + c3, c, 1)
        self.glob = nn.Linear(2 * c3, cfg.global_features)
        self.inp = nn.Linear(self.N_SAMPLED * c + 1, w)
        self.pos = nn.Parameter(torch.zeros(n * n, w))
        n_film = cfg.head_blocks + 1
        self.film = nn.Sequential(
            nn.Linear(2 * cfg.n_joints + 4 + cfg.global_features, cfg.joint_hidden), nn.ReLU(),
            nn.Linear(cfg.joint_hidden, 2 * w * n_film))
        self.blocks = nn.ModuleList([nn.Linear(w, w) for _ in range(cfg.head_blocks)])
        self.out = nn.Linear(w, 4)  # 2 x 2 sub-pixels per window point
        with torch.no_grad():
            self.film[-1].weight.mul_(0.1)
            self.film[-1].bias.zero_()
            self.out.bias.fill_(cfg.init_logit)
        ys, xs = torch.meshgrid(torch.arange(cfg.grid_h, dtype=torch.float32),
                                torch.arange(cfg.grid_w, dtype=torch.float32), indexing="ij")
        coords = torch.stack([xs / (cfg.grid_w - 1), ys / (cfg.grid_h - 1)]) * 2 - 1
        self.register_buffer("coords", coords.unsqueeze(0), persistent=False)
        self.register_buffer("cells", torch.stack([xs + 0.5, ys + 0.5], -1).view(1, -1, 2),
                             persistent=False)  # cell centres (column, row)
        step = 2 * cfg.radius / n
        centres = -cfg.radius + (torch.arange(n, dtype=torch.float32) + 0.5) * step
        wv, wu = torch.meshgrid(centres, centres, indexing="ij")  # rows: v, columns: u
        self.register_buffer("wu", wu.reshape(-1), persistent=False)
        self.register_buffer("wv", wv.reshape(-1), persistent=False)
        self.register_buffer("grid_scale", torch.tensor([2.0 / cfg.grid_w, 2.0 / cfg.grid_h]),
                             persistent=False)

    def encode(self, image_t: torch.Tensor, *, check: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """I_t (B, 1, H, W) in [0, 1] -> code: (feature maps (B, C, H, W), global code
        (B, G)); computed once per plan."""
        if check:
            check_image_batch(image_t, self.config)
        b = image_t.shape[0]
        x = torch.cat([image_t, self.coords.expand(b, -1, -1, -1)], dim=1)
        e1 = F.relu(self.enc1(x))
        e2 = F.relu(self.enc2(e1))
        e3 = F.relu(self.enc3(e2))
        e3 = F.relu(self.enc4(e3)) + e3
        size = e1.shape[-2:]
        feat = self.merge(torch.cat([
            e1, F.interpolate(e2, size=size, mode="bilinear", align_corners=False),
            F.interpolate(e3, size=size, mode="bilinear", align_corners=False)], dim=1))
        g = self.glob(torch.cat([e3.mean(dim=(2, 3)), e3.amax(dim=(2, 3))], dim=1))
        return feat, g

    def decode(self, code, joints_t: torch.Tensor, joints_next: torch.Tensor, *,
               check: bool = True) -> torch.Tensor:
        """(code, J_t, J_t+1) -> predicted I_t+1 (B, 1, H, W) in [0, 1]; batch-1 arguments
        broadcast over the B candidates; differentiable in J_t+1."""
        cfg = self.config
        if check:
            check_frame_code(code, cfg)
            check_joint_batch(joints_t, cfg, "joints_t")
            check_joint_batch(joints_next, cfg, "joints_next")
        feat, g = code
        b = common_batch(code=feat, joints_t=joints_t, joints_next=joints_next)
        jt, jn = joints_t.expand(b, -1), joints_next.expand(b, -1)
        if feat.shape[0] == 1:  # one I_t, many candidates: the planners' call, in chunks
            parts = [self._decode_one(feat, g, jt[i:i + DECODE_CHUNK], jn[i:i + DECODE_CHUNK])
                     for i in range(0, b, DECODE_CHUNK)]
            return parts[0] if len(parts) == 1 else torch.cat(parts)
        return self._decode_each(feat, g, jt, jn)

    def _frames(self, jt: torch.Tensor, jn: torch.Tensor):
        """Per candidate: the window's points in the world at J_t+1, J_t and the midpoint
        (3 x (B, P, 2)); the drawn path in the window (B, P); the FiLM conditioning (B, .),
        and the new frame (position, axis)."""
        cfg = self.config
        r = cfg.radius
        pn, an = end_effector_frame(jn)
        pt, at = end_effector_frame(jt)
        pm, am = end_effector_frame(0.5 * (jt + jn))
        worlds = [_to_world(q, a, self.wu, self.wv) for q, a in ((pn, an), (pt, at), (pm, am))]
        # the end-effector's path from J_t to J_t+1 in the new frame
        steps = torch.linspace(0, 1, cfg.sweep_steps + 1, dtype=jn.dtype, device=jn.device)
        path, _ = end_effector_frame(jt.unsqueeze(1) + steps.view(1, -1, 1) * (jn - jt).unsqueeze(1))
        qu, qv = _to_frame(pn, an, path)
        d2 = _segment_dist2(self.wu, self.wv, qu[:, :-1], qv[:, :-1], qu[:, 1:], qv[:, 1:]).amin(-1)
        drawn = (d2 * (-0.5 / cfg.blob_sigma ** 2)).clamp_(min=-30.0).exp_()
        move_u, move_v = _to_frame(pn, an, pt.unsqueeze(1))
        cos = (at * an).sum(-1, keepdim=True)
        sin = (at[:, 1] * an[:, 0] - at[:, 0] * an[:, 1]).unsqueeze(-1)
        cond = torch.cat([jt, jn, move_u / r, move_v / r, cos, sin], dim=1)
        return worlds, drawn, cond, (pn, an)

    def _to_grid(self, win: torch.Tensor, frame) -> torch.Tensor:
        """Window probabilities (B, 1, 2n, 2n) -> the grid (B, 1, H, W); zero outside."""
        cfg = self.config
        b = win.shape[0]
        cu, cv = _to_frame(*frame, self.cells.expand(b, -1, -1))
        back = torch.stack([cu, cv], dim=-1).view(b, cfg.grid_h, cfg.grid_w, 2) / cfg.radius
        return F.grid_sample(win, back, align_corners=False, padding_mode="zeros")

    def _decode_each(self, feat, g, jt, jn) -> torch.Tensor:
        """One code per candidate (training): channels last, batched."""
        cfg = self.config
        b, n = jn.shape[0], cfg.window
        worlds, drawn, cond, frame = self._frames(jt, jn)
        p = n * n
        grid = torch.stack(worlds, dim=1) * self.grid_scale - 1  # (B, 3, P, 2)
        s = F.grid_sample(feat, grid.view(b, 1, self.N_SAMPLED * p, 2), align_corners=False)
        s = s[:, :, 0].view(b, -1, self.N_SAMPLED, p).permute(0, 3, 2, 1).reshape(b, p, -1)
        film = self.film(torch.cat([cond, g], dim=1)).view(b, -1, 2, 1, cfg.width)
        h = torch.addcmul(film[:, 0, 1], self.inp(torch.cat([s, drawn.unsqueeze(-1)], dim=-1)) + self.pos,
                          film[:, 0, 0] + 1).relu_()
        for i, lin in enumerate(self.blocks):
            h = h + torch.addcmul(film[:, i + 1, 1], lin(h).relu_(), film[:, i + 1, 0] + 1)
        sub = self.out(h)  # (B, P, 4): rows v, columns u, each 2 x 2 sub-pixels
        win = torch.sigmoid(sub.view(b, n, n, 2, 2).permute(0, 1, 3, 2, 4).reshape(b, 1, 2 * n, 2 * n))
        return self._to_grid(win, frame)

    def _decode_one(self, feat, g, jt, jn) -> torch.Tensor:
        """One code (batch 1) against B candidates: the same arithmetic as `_decode_each`
        with channels first, (channels, candidates, points), so every layer is one matrix
        product over all candidates' points and nothing is transposed."""
        cfg = self.config
        b, n, c, w = jn.shape[0], cfg.window, cfg.features, cfg.width
        p = n * n
        worlds, drawn, cond, frame = self._frames(jt, jn)
        wt = self.inp.weight  # (w, 3C + 1)
        h = torch.addmm(self.inp.bias.view(-1, 1), wt[:, -1:], drawn.reshape(1, -1))
        for k, world in enumerate(worlds):
            s = F.grid_sample(feat, (world * self.grid_scale - 1).unsqueeze(0), align_corners=False)
            h = torch.addmm(h, wt[:, k * c:(k + 1) * c], s.view(c, b * p))
        h = h.view(w, b, p).add_(self.pos.t().unsqueeze(1))
        film = self.film(torch.cat([cond, g.expand(b, -1)], dim=1))
        film = film.view(b, -1, 2, w).permute(1, 2, 3, 0).contiguous()
        h = torch.addcmul(film[0, 1].unsqueeze(-1), h, film[0, 0].unsqueeze(-1) + 1).relu_()
        for i, lin in enumerate(self.blocks):
            r = torch.addmm(lin.bias.view(-1, 1), lin.weight, h.view(w, -1)).relu_().view(w, b, p)
            h = h + torch.addcmul(film[i + 1, 1].unsqueeze(-1), r, film[i + 1, 0].unsqueeze(-1) + 1)
        sub = torch.addmm(self.out.bias.view(-1, 1), self.out.weight, h.view(w, -1))  # (4, B P)
        win = torch.sigmoid(sub.view(2, 2, b, n, n).permute(2, 3, 0, 4, 1).reshape(b, 1, 2 * n, 2 * n))
        return self._to_grid(win, frame)

    def forward(self, image_t: torch.Tensor, joints_t: torch.Tensor,
                joints_next: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """f_theta(I_t, J_t, J_t+1) (eq. 1): (B,1,H,W), (B,3), (B,3) -> (B,1,H,W)."""
        return self.decode(self.encode(image_t, check=check), joints_t, joints_next, check=check)


# =========================================================================================
# Any of them averaged with its own mirror image: the rig's symmetry, made exact
# =========================================================================================
class MirrorAveraged(nn.Module):
    """f_sym(I_t, J_t, J_t+1) = 1/2 [f(I_t, J_t, J_t+1) + M f(M I_t, 1 - J_t, 1 - J_t+1)] for
    a trained forward model f, M the left-right flip of a 42 x 64 grid (joints normalised,
    so 1 - J negates every angle: `train.mirror_batch`).

    The rig is symmetric about the base's axis, so a mirrored pair is as likely as the pair
    itself; the best predictor (the conditional mean of I_t+1) is then mirror-equivariant,
    and f_sym is f made so: f_sym(M I, 1 - J_t, 1 - J) = M f_sym(I, J_t, J) exactly.  By the
    convexity of the squared error, over a mirror-symmetric set of pairs f_sym's MSE is at
    most the mean of f's and its mirror's, which is f's own: averaging never costs accuracy
    in expectation, and gains where f has not learned the symmetry exactly.  The price is a
    second decode per candidate (twice the decode time) and a second encode per plan; the
    weights are f's, untouched.

    It answers to the same `encode` / `decode` / `forward`, broadcasts a batch-1 code and
    J_t as f does, and is differentiable in J_t+1 (the gradient planners work through it).
    The code is the pair (f's code of I_t, f's code of M I_t).  `arch` and `config` are f's;
    save f itself (`inner`), not the wrapper."""

    decode_broadcasts = True
    mirror_averaged = True

    def __init__(self, inner: nn.Module) -> None:
        super().__init__()
        if not is_forward_model(inner) or isinstance(inner, MirrorAveraged):
            raise TypeError("MirrorAveraged wraps one of cablerepro.model's forward models or "
                            f"an Ensemble of them, got {type(inner).__name__}")
        self.inner = inner

    @property
    def arch(self) -> str:
        return self.inner.arch

    @property
    def config(self):
        return self.inner.config

    def encode(self, image_t: torch.Tensor, *, check: bool = True) -> tuple:
        """I_t (B, 1, H, W) -> (f's code of I_t, f's code of I_t flipped left-right)."""
        return (self.inner.encode(image_t, check=check),
                self.inner.encode(image_t.flip(-1), check=False))

    def decode(self, code: tuple, joints_t: torch.Tensor, joints_next: torch.Tensor, *,
               check: bool = True) -> torch.Tensor:
        """(code pair, J_t, J_t+1) -> the mean of f's prediction and its mirror's (B, 1, H, W)."""
        if check and not (isinstance(code, tuple) and len(code) == 2):
            got = (f"a {len(code)}-tuple" if isinstance(code, tuple) else type(code).__name__)
            raise ModelInputError("a mirror-averaged model's code is the pair (code, mirrored "
                                  f"code) from its encode(), got {got}")
        plain, mirrored = code
        a = self.inner.decode(plain, joints_t, joints_next, check=check)
        b = self.inner.decode(mirrored, 1 - joints_t, 1 - joints_next, check=check)
        return 0.5 * (a + b.flip(-1))

    def forward(self, image_t: torch.Tensor, joints_t: torch.Tensor,
                joints_next: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """f_sym(I_t, J_t, J_t+1): (B,1,H,W), (B,3), (B,3) -> (B,1,H,W)."""
        return self.decode(self.encode(image_t, check=check), joints_t, joints_next, check=check)


def for_planning(model: nn.Module, *, mirror_average: bool | None) -> nn.Module:
    """The forward model as a planner uses it, in eval mode: `model` itself, or
    `MirrorAveraged(model)` when `mirror_average` (a scale's `mirror_average` field)."""
    if mirror_average not in (None, False, True):
        raise ValueError(f"mirror_average must be True, False or None, got {mirror_average!r}")
    if not is_forward_model(model):
        raise TypeError(f"expected one of cablerepro.model's forward models, got "
                        f"{type(model).__name__}")
    if mirror_average and not isinstance(model, MirrorAveraged):
        model = MirrorAveraged(model)
    return model.eval()


class Ensemble(nn.Module):
    """The mean prediction of several trained models of one architecture (say, the same
    recipe trained with other seeds): f_ens = (f_1 + ... + f_n) / n.  By the convexity of the
    squared error its MSE is at most the members' mean MSE, and below it wherever they
    disagree.  Its decode costs the members' together.  The code is the tuple of the
    members' codes; `arch` and `config` are the first member's (all must share the
    architecture and the grid).  Wrap it in `MirrorAveraged` to average over the mirror too;
    save its members, not the ensemble."""

    decode_broadcasts = True

    def __init__(self, members) -> None:
        super().__init__()
        members = list(members)
        if len(members) < 2:
            raise ValueError(f"an Ensemble needs at least two models, got {len(members)}")
        for m in members:
            if not is_forward_model(m) or isinstance(m, (MirrorAveraged, Ensemble)):
                raise TypeError("an Ensemble's members are cablerepro.model's forward models, "
                                f"got {type(m).__name__}")
        archs = sorted({m.arch for m in members})
        grids = {(m.config.grid_h, m.config.grid_w) for m in members}
        if len(archs) > 1 or len(grids) > 1:
            raise ValueError(f"an Ensemble's members must share one architecture and grid, got "
                             f"architectures {archs} and grids {sorted(grids)}")
        self.members = nn.ModuleList(members)

    @property
    def arch(self) -> str:
        return self.members[0].arch

    @property
    def config(self):
        return self.members[0].config

    def encode(self, image_t: torch.Tensor, *, check: bool = True) -> tuple:
        """I_t (B, 1, H, W) -> the tuple of the members' codes."""
        return tuple(m.encode(image_t, check=check and i == 0)
                     for i, m in enumerate(self.members))

    def decode(self, code: tuple, joints_t: torch.Tensor, joints_next: torch.Tensor, *,
               check: bool = True) -> torch.Tensor:
        """(the members' codes, J_t, J_t+1) -> their mean prediction (B, 1, H, W)."""
        n = len(self.members)
        if check and not (isinstance(code, tuple) and len(code) == n):
            got = (f"a {len(code)}-tuple" if isinstance(code, tuple) else type(code).__name__)
            raise ModelInputError(f"an Ensemble of {n}'s code is the tuple of its members' "
                                  f"{n} codes from its encode(), got {got}")
        out = self.members[0].decode(code[0], joints_t, joints_next, check=check)
        for m, c in zip(self.members[1:], code[1:], strict=True):
            out = out + m.decode(c, joints_t, joints_next, check=check)
        return out / n

    def forward(self, image_t: torch.Tensor, joints_t: torch.Tensor,
                joints_next: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """f_ens(I_t, J_t, J_t+1): (B,1,H,W), (B,3), (B,3) -> (B,1,H,W)."""
        return self.decode(self.encode(image_t, check=check), joints_t, joints_next, check=check)


def check_frame_code(code, cfg: FrameConfig) -> None:
    """A code from `FrameForwardModel.encode`: (feature maps (B, C, H, W), global (B, G))."""
    want = (f"(features (B, {cfg.features}, {cfg.grid_h}, {cfg.grid_w}), "
            f"global (B, {cfg.global_features}))")
    ok = (isinstance(code, (tuple, list)) and len(code) == 2
          and all(isinstance(t, torch.Tensor) for t in code))
    if ok:
        feat, g = code
        ok = (feat.dim() == 4 and feat.shape[1:] == (cfg.features, cfg.grid_h, cfg.grid_w)
              and g.dim() == 2 and g.shape[1] == cfg.global_features and g.shape[0] == feat.shape[0])
    if not ok:
        got = (tuple(tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__ for t in code)
               if isinstance(code, (tuple, list)) else
               tuple(code.shape) if isinstance(code, torch.Tensor) else type(code).__name__)
        raise ModelInputError(f"code must be {want} from encode(), got {got}")


def check_unet_code(code, cfg: UNetConfig) -> None:
    """A code from `UNetForwardModel.encode`: a tensor (B, c1, H, W)."""
    want = (cfg.channels[0], cfg.grid_h, cfg.grid_w)
    if not isinstance(code, torch.Tensor) or code.dim() != 4 or tuple(code.shape[1:]) != want:
        got = tuple(code.shape) if isinstance(code, torch.Tensor) else type(code).__name__
        raise ModelInputError(f"code must be a tensor (B, {want[0]}, {want[1]}, {want[2]}) "
                              f"from encode(), got {got}")


def check_kin_code(code, cfg: KinConfig) -> None:
    """A code from `KinematicForwardModel.encode`: (features (B, H/2 * W/2, C), skip (B, 1, H, W))."""
    p = (cfg.grid_h // 2) * (cfg.grid_w // 2)
    want = f"(features (B, {p}, {cfg.features}), skip (B, 1, {cfg.grid_h}, {cfg.grid_w}))"
    ok = (isinstance(code, (tuple, list)) and len(code) == 2
          and all(isinstance(t, torch.Tensor) for t in code))
    if ok:
        feat, skip = code
        ok = (feat.dim() == 3 and feat.shape[1:] == (p, cfg.features)
              and skip.dim() == 4 and skip.shape[1:] == (1, cfg.grid_h, cfg.grid_w)
              and feat.shape[0] == skip.shape[0])
    if not ok:
        got = (tuple(tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__ for t in code)
               if isinstance(code, (tuple, list)) else
               tuple(code.shape) if isinstance(code, torch.Tensor) else type(code).__name__)
        raise ModelInputError(f"code must be {want} from encode(), got {got}")


# --- input validation ----------------------------------------------------------------
def check_image_batch(x: torch.Tensor, cfg: ModelConfig) -> None:
    """Images for the model: float32 tensor (B, 1, H, W), finite, values in [0, 1]."""
    want = f"(B, 1, {cfg.grid_h}, {cfg.grid_w})"
    if not isinstance(x, torch.Tensor):
        raise ModelInputError(f"image_t must be a torch.Tensor {want}, got {type(x).__name__}")
    if x.dim() != 4 or x.shape[1:] != (1, cfg.grid_h, cfg.grid_w) or x.shape[0] < 1:
        raise ModelInputError(f"image_t must have shape {want}, got {tuple(x.shape)}")
    if x.dtype != torch.float32:
        raise ModelInputError(f"image_t must be float32 with values in [0, 1], got {x.dtype}")
    lo, hi = torch.aminmax(x)
    if not (torch.isfinite(lo) and torch.isfinite(hi)):
        raise ModelInputError("image_t contains NaN or inf")
    if lo < 0 or hi > 1:
        raise ModelInputError(
            f"image_t values must lie in [0, 1], got [{float(lo):g}, {float(hi):g}] "
            "(a 0/255 mask? divide by 255)")


def check_code(code: torch.Tensor, cfg: ModelConfig) -> None:
    if not isinstance(code, torch.Tensor) or code.dim() != 2 or code.shape[1] != cfg.code_size:
        shape = tuple(code.shape) if isinstance(code, torch.Tensor) else type(code).__name__
        raise ModelInputError(f"code must be a tensor (B, {cfg.code_size}), got {shape}")


def check_joint_batch(j: torch.Tensor, cfg: ModelConfig, name: str) -> None:
    """Normalised joints for the model: float32 tensor (B, 3), no NaN or inf."""
    if not isinstance(j, torch.Tensor):
        raise ModelInputError(f"{name} must be a torch.Tensor, got {type(j).__name__}")
    if j.dim() != 2 or j.shape[1] != cfg.n_joints or j.shape[0] < 1:
        raise ModelInputError(f"{name} must have shape (B, {cfg.n_joints}), got {tuple(j.shape)}")
    if j.dtype != torch.float32:
        raise ModelInputError(f"{name} must be float32 (normalised joints), got {j.dtype}")
    if not bool(torch.isfinite(j).all()):
        raise ModelInputError(f"{name} contains NaN or inf")


def common_batch(**inputs: torch.Tensor) -> int:
    """The batch size B of a decode whose inputs each have batch 1 (broadcast) or B; a
    clear error naming the input that has neither."""
    b = max(t.shape[0] for t in inputs.values())
    for name, t in inputs.items():
        if t.shape[0] not in (1, b):
            raise ModelInputError(
                f"{name} has batch size {t.shape[0]}; each input must have batch 1 or {b}")
    return b


def model_device(model: nn.Module) -> torch.device:
    return next(model.parameters()).device



# --- description (book, Fig. 2) ------------------------------------------------------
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
    prev = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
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
    finally:
        torch.set_num_threads(prev)


def decode_repeats(model: nn.Module, budget_s: float = 10.0, most: int = 50) -> int:
    """How many timed decodes of 200 candidates fit in about `budget_s` (3 to `most`): a
    slow model is timed fewer times than a fast one."""
    t = time_decoder(model, batch=200, repeats=1, threads=1, warmup=1)
    return int(min(most, max(3, budget_s / max(t, 1e-6))))


# --- architectures -------------------------------------------------------------------
ARCHS = {"paper": "the paper's CNN encoder, FC join and patch decoder (`ForwardModel`)",
         "kin": "I_t's features once per plan, a FiLM head on the arm's drawn kinematics "
                "(`KinematicForwardModel`)",
         "unet": "a FiLM U-Net over I_t and the drawn arm, all of it per candidate "
                 "(`UNetForwardModel`)",
         "frame": "I_t's features once per plan, sampled per candidate in a window turned with "
                  "the end-effector at J_t+1, and a FiLM head there (`FrameForwardModel`)"}


def model_classes(arch: str) -> tuple[type[nn.Module], type]:
    """(model class, config class) of an architecture name (a key of `ARCHS`)."""
    if arch == "paper":
        return ForwardModel, ModelConfig
    if arch == "kin":
        return KinematicForwardModel, KinConfig
    if arch == "unet":
        return UNetForwardModel, UNetConfig
    if arch == "frame":
        return FrameForwardModel, FrameConfig
    raise ValueError(f"unknown forward-model architecture {arch!r}; choose one of {sorted(ARCHS)}")


def build_model(arch: str = "kin", config=None) -> nn.Module:
    """A freshly initialised model of the named architecture (its default sizes unless
    `config`, which must be that architecture's config class, says otherwise)."""
    cls, cfg_cls = model_classes(arch)
    if config is not None and not isinstance(config, cfg_cls):
        raise ValueError(f"architecture {arch!r} takes a {cfg_cls.__name__}, got "
                         f"{type(config).__name__}")
    return cls(config or cfg_cls())


def is_forward_model(model) -> bool:
    """Whether `model` is one of this module's forward models (they take `check=False`)."""
    return isinstance(model, (ForwardModel, KinematicForwardModel, UNetForwardModel,
                              FrameForwardModel, MirrorAveraged, Ensemble))


# --- checkpoints -----------------------------------------------------------------------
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


def load_checkpoint(path: str | Path, expect_model_config: ModelConfig | None = None,
                    expect_data_key: str | None = None,
                    device: str | torch.device | None = None) -> tuple[nn.Module, dict]:
    """Read a checkpoint written by `save_checkpoint` -> (model in eval mode, meta).

    meta holds arch (a key of `ARCHS`), model_config (its config), scale (dict), data_key, history (list of
    per-epoch dicts), extra and torch_version.  Raises `CheckpointNotFoundError` for a
    missing file and `CheckpointError`, naming the problem, for a corrupt or unsafe file
    or one whose model configuration or data key differs from the expected one.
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
        arch = blob.get("arch", "paper")  # checkpoints from before the choice are the paper's
        cls, cfg_cls = model_classes(arch)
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


# --- block artefacts -------------------------------------------------------------------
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


# --- benchmark -------------------------------------------------------------------------
