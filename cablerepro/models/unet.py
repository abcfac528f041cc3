"""The accuracy-first model ("unet"): a FiLM U-Net over I_t and the arm drawn at J_t and
J_t+1, all of it per candidate.  It trains by its own recipe: the warm-up + cosine schedule
and mirrored pairs of "kin", 32 epochs peaking at 1e-3 (at 3e-3 it stalls at the
all-background image), in batches of 32 (at 128 it is short of steps).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..imaging import GRID_H, GRID_W
from ..kinematics import N_JOINTS
from .base import ForwardModelBase
from .checks import ModelInputError, Sizes, check_sizes, shapes
from .drawing import N_KIN_MAPS, kinematic_maps
from .registry import Architecture, Recipe, register


@dataclass(frozen=True)
class UNetConfig(Sizes):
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
        check_sizes(self, ("grid_h", "grid_w", "n_joints", "joint_hidden", "sweep_steps"),
                     "channels")


class UNetForwardModel(ForwardModelBase):
    """f_theta(I_t, J_t, J_t+1) -> I_t+1 (eq. 1), accuracy first: a U-Net over I_t, two
    coordinate channels and the arm drawn at J_t and J_t+1 (`kinematic_maps`, at full
    resolution), every convolution modulated by a FiLM scale and shift from an MLP of
    [J_t, J_t+1]; three resolutions (42 x 64, 21 x 32, 11 x 16, a dilated convolution at the
    coarsest), skip connections, sigmoid output.  Unlike "kin", the joints reach every
    spatial layer, so the network can move I_t's cable across the grid; the price is that
    all of it runs per candidate (`encode` computes only the first layer's I_t part once).
    Joints normalised to [0, 1]."""

    arch = "unet"
    chunking = "always"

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

    def _encode(self, image_t: torch.Tensor) -> torch.Tensor:
        """I_t (B, 1, H, W) -> code (B, c1, H, W): the first layer's I_t part."""
        x = torch.cat([image_t, self.coords.expand(image_t.shape[0], -1, -1, -1)], dim=1)
        return self.in_img(x)

    def check_code(self, code) -> None:
        cfg = self.config
        want = (cfg.channels[0], cfg.grid_h, cfg.grid_w)
        if not isinstance(code, torch.Tensor) or code.dim() != 4 or tuple(code.shape[1:]) != want:
            raise ModelInputError(f"code must be a tensor (B, {want[0]}, {want[1]}, {want[2]}) "
                                  f"from encode(), got {shapes(code)}")

    def _decode(self, code: torch.Tensor, jt: torch.Tensor, jn: torch.Tensor) -> torch.Tensor:
        """The whole network for one chunk of candidates, every input of the chunk's batch."""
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


register(Architecture(
    "unet", UNetForwardModel, UNetConfig,
    "a FiLM U-Net over I_t and the drawn arm, all of it per candidate (`UNetForwardModel`)",
    recipe=Recipe(epochs=32, lr=1e-3, schedule="cosine", mirror=True, batch=32),
    keyed=("epochs", "lr", "batch")))
