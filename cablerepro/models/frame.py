"""The gripper-frame model ("frame"): the cable at t+1 hangs from the end-effector at J_t+1,
so I_t's features are sampled per candidate in a window around it that turns with its last
link, and a FiLM head predicts there; zero beyond the cable's reach.  It trains by the recipe
of "unet": warm-up + cosine, mirrored pairs, 16 epochs peaking at 2e-3, in batches of 32.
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
from .drawing import end_effector_frame, segment_dist2, to_frame, to_world
from .registry import Architecture, Recipe, register


@dataclass(frozen=True)
class FrameConfig(Sizes):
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
        check_sizes(self, ("grid_h", "grid_w", "n_joints", "features", "global_features",
                            "window", "width", "joint_hidden", "sweep_steps"), "enc_channels")
        if not isinstance(self.head_blocks, int) or self.head_blocks < 0:
            raise ValueError(f"FrameConfig.head_blocks must be an integer >= 0, got {self.head_blocks!r}")
        if not self.radius > 0:
            raise ValueError(f"FrameConfig.radius must be > 0, got {self.radius!r}")



class FrameForwardModel(ForwardModelBase):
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

    arch = "frame"
    chunking = "one code"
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

    def _encode(self, image_t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """I_t (B, 1, H, W) -> code: (feature maps (B, C, H, W), global code (B, G));
        computed once per plan."""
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

    def check_code(self, code) -> None:
        cfg = self.config
        check_code_pair(code, f"(features (B, {cfg.features}, {cfg.grid_h}, {cfg.grid_w}), "
                        f"global (B, {cfg.global_features}))",
                        lambda feat, g: feat.dim() == 4
                        and feat.shape[1:] == (cfg.features, cfg.grid_h, cfg.grid_w)
                        and g.dim() == 2 and g.shape[1] == cfg.global_features
                        and g.shape[0] == feat.shape[0])

    def code_batch(self, code) -> int:
        return code[0].shape[0]

    def _decode(self, code, joints_t: torch.Tensor, joints_next: torch.Tensor) -> torch.Tensor:
        """One code against the candidates (the planners' call, `_decode_one`) or one code
        per candidate (training, `_decode_each`)."""
        feat, g = code
        b = batch_of(feat, joints_t, joints_next)
        jt, jn = joints_t.expand(b, -1), joints_next.expand(b, -1)
        if feat.shape[0] == 1:
            return self._decode_one(feat, g, jt, jn)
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
        worlds = [to_world(q, a, self.wu, self.wv) for q, a in ((pn, an), (pt, at), (pm, am))]
        # the end-effector's path from J_t to J_t+1 in the new frame
        steps = torch.linspace(0, 1, cfg.sweep_steps + 1, dtype=jn.dtype, device=jn.device)
        path, _ = end_effector_frame(jt.unsqueeze(1) + steps.view(1, -1, 1) * (jn - jt).unsqueeze(1))
        qu, qv = to_frame(pn, an, path)
        d2 = segment_dist2(self.wu, self.wv, qu[:, :-1], qv[:, :-1], qu[:, 1:], qv[:, 1:]).amin(-1)
        drawn = (d2 * (-0.5 / cfg.blob_sigma ** 2)).clamp_(min=-30.0).exp_()
        move_u, move_v = to_frame(pn, an, pt.unsqueeze(1))
        cos = (at * an).sum(-1, keepdim=True)
        sin = (at[:, 1] * an[:, 0] - at[:, 0] * an[:, 1]).unsqueeze(-1)
        cond = torch.cat([jt, jn, move_u / r, move_v / r, cos, sin], dim=1)
        return worlds, drawn, cond, (pn, an)

    def _to_grid(self, win: torch.Tensor, frame) -> torch.Tensor:
        """Window probabilities (B, 1, 2n, 2n) -> the grid (B, 1, H, W); zero outside."""
        cfg = self.config
        b = win.shape[0]
        cu, cv = to_frame(*frame, self.cells.expand(b, -1, -1))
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


register(Architecture(
    "frame", FrameForwardModel, FrameConfig,
    "I_t's features once per plan, sampled per candidate in a window turned with the "
    "end-effector at J_t+1, and a FiLM head there (`FrameForwardModel`)",
    recipe=Recipe(epochs=16, lr=2e-3, schedule="cosine", mirror=True, batch=32),
    keyed=("epochs", "lr", "batch")))
