"""The paper's architecture ("paper", section II-A, Fig. 2): a CNN encoder turns I_t into a
code; fully connected layers join the code with both normalised joint vectors; a decoder
turns the result into the predicted I_t+1, a 42 x 64 grid of values in [0, 1] (sigmoid).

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
at a tenth of the decoding time.  The cells make block artefacts
(`profile.block_artefact_ratio` measures them).

It trains with the scale's own recipe (section III-C): Adam at `Scale.lr`, at most
`Scale.epochs`, stopped after `Scale.patience` epochs without improvement, no mirrored
pairs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..imaging import GRID_H, GRID_W
from ..kinematics import N_JOINTS
from .base import ForwardModelBase, batch_of
from .checks import ModelInputError, Sizes, shapes
from .registry import Architecture, register


@dataclass(frozen=True)
class ModelConfig(Sizes):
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


def conv_out(n: int, k: int = 4, s: int = 2, p: int = 1) -> int:
    return (n + 2 * p - k) // s + 1



class ForwardModel(ForwardModelBase):
    """f_theta(I_t, J_t, J_t+1) -> I_t+1 (section II-A, Fig. 2); joints normalised to [0, 1].
    `decode(..., reference=True)` runs the transposed convolutions as modules."""

    arch = "paper"

    def __init__(self, config: ModelConfig | None = None) -> None:
        super().__init__()
        cfg = config or ModelConfig()
        self.config = cfg
        layers: list[nn.Module] = []
        c_in, h, w = 1, cfg.grid_h, cfg.grid_w
        for c in cfg.enc_channels:
            layers += [nn.Conv2d(c_in, c, 4, 2, 1), nn.ReLU()]
            c_in, h, w = c, conv_out(h), conv_out(w)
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

    def _encode(self, image_t: torch.Tensor) -> torch.Tensor:
        """I_t (B, 1, H, W) -> code (B, C)."""
        return self.encoder(image_t)

    def check_code(self, code) -> None:
        cfg = self.config
        if not isinstance(code, torch.Tensor) or code.dim() != 2 or code.shape[1] != cfg.code_size:
            raise ModelInputError(f"code must be a tensor (B, {cfg.code_size}), got {shapes(code)}")

    def _decode(self, code: torch.Tensor, joints_t: torch.Tensor, joints_next: torch.Tensor,
                *, reference: bool = False) -> torch.Tensor:
        """The FC join and the patch decoder; `reference=True` runs the transposed-convolution
        modules instead of the fast path."""
        b = batch_of(code, joints_t, joints_next)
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


register(Architecture("paper", ForwardModel, ModelConfig,
                      "the paper's CNN encoder, FC join and patch decoder (`ForwardModel`)"))
