"""The kinematic model ("kin"): I_t encoded once per plan, a light joint-conditioned head
per candidate on the arm's forward kinematics drawn as maps on the grid (`drawing`),
modulated by FiLM from [J_t, J_t+1].  It trains by its own recipe: Adam for 8 epochs under a
warm-up + cosine schedule peaking at 3e-3, a random half of every batch mirrored about the
base's axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..imaging import GRID_H, GRID_W
from ..kinematics import N_JOINTS
from .base import ForwardModelBase, batch_of
from .checks import Sizes, check_code_pair, check_sizes
from .drawing import N_KIN_MAPS, kinematic_maps
from .registry import Architecture, Recipe, register


@dataclass(frozen=True)
class KinConfig(Sizes):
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
        check_sizes(self, ("grid_h", "grid_w", "n_joints", "features", "joint_hidden",
                            "sweep_steps"), "enc_channels")
        if not isinstance(self.head_blocks, int) or self.head_blocks < 0:
            raise ValueError(f"KinConfig.head_blocks must be an integer >= 0, got {self.head_blocks!r}")
        if self.grid_h % 2 or self.grid_w % 2:
            raise ValueError(f"the grid ({self.grid_h} x {self.grid_w}) must have even sides")
        if not isinstance(self.draw_arm, bool):
            raise ValueError(f"KinConfig.draw_arm must be True or False, got {self.draw_arm!r}")



class KinematicForwardModel(ForwardModelBase):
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

    arch = "kin"
    chunking = "one code"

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

    def _encode(self, image_t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """I_t (B, 1, H, W) -> code: (features for the head, channels last
        (B, H/2 * W/2, C); skip logits (B, 1, H, W)); computed once per plan."""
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

    def check_code(self, code) -> None:
        cfg = self.config
        p = (cfg.grid_h // 2) * (cfg.grid_w // 2)
        check_code_pair(code, f"(features (B, {p}, {cfg.features}), skip (B, 1, {cfg.grid_h}, "
                        f"{cfg.grid_w}))",
                        lambda feat, skip: feat.dim() == 3 and feat.shape[1:] == (p, cfg.features)
                        and skip.dim() == 4 and skip.shape[1:] == (1, cfg.grid_h, cfg.grid_w)
                        and feat.shape[0] == skip.shape[0])

    def code_batch(self, code) -> int:
        return code[0].shape[0]

    def _decode(self, code, joints_t: torch.Tensor, joints_next: torch.Tensor) -> torch.Tensor:
        """The head for the candidates `joints_next` against one code or one each; a batch-1
        J_t against a batch-1 code is drawn once."""
        cfg = self.config
        feat, skip = code
        b = batch_of(feat, joints_t, joints_next)
        jn = joints_next.expand(b, -1)
        jt = joints_t if joints_t.shape[0] == 1 and feat.shape[0] == 1 else joints_t.expand(b, -1)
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


register(Architecture(
    "kin", KinematicForwardModel, KinConfig,
    "I_t's features once per plan, a FiLM head on the arm's drawn kinematics "
    "(`KinematicForwardModel`)",
    recipe=Recipe(epochs=8, lr=3e-3, schedule="cosine", mirror=True),
    keyed=("epochs", "lr", "schedule", "mirror", "batch")))
