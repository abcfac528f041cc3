"""The state-space model ("state"): the cable as a chain of points, moved by the joints and
drawn on the grid.  The cable is 250 mm of 25 links; where the simulator records their
joints (`Observation.state`, `Pairs.state_t`), the model learns them, and it still plans
from images and joints alone:

    encode (once per plan):  I_t -> a CNN's features of it
    decode (per candidate):  features, J_t -> the chain s_t (in the end-effector's frame
                             at J_t, its first point pinned there)
                             s_t, J_t, J_t+1 -> the chain s_t+1 (the move in a few equal
                             sub-steps of the joints, each one shared MLP of what the
                             table's physics depends on: the chain, the end-effector's
                             next pose and the walls near it, all seen from the
                             end-effector, and a vector the sub-steps pass on; then one
                             MLP for the slide to rest, `chain_steps`)
                             s_t+1 -> I_t+1 (`drawing.draw_cable_spread`, with a learned
                             reach, spread per point and gain)

The dynamics' inputs hold no absolute position or joint angle: a table seen from above has
no preferred place or direction, so the same move of the end-effector relative to the chain
gives the same result anywhere (except near the walls, which it is told about).  An MLP of
the joints can learn that only from data, and overfits the paper's 10,000 pairs without it.
A small step of the end-effector moves the chain more simply than a whole move does, and
every sub-step of every pair trains the same MLP: from the true chain at t, 4 sub-steps
missed the chain at t+1 by 14.9 mm where one MLP of the whole move (`dyn_steps=0`, the
earlier design, given the whole path at once) missed by 17.8 mm, both after 40 epochs on
the paper's 10,000 pairs.
The drawing spreads each point by a learned error, small at the end-effector and largest
at the free end, so that the image is the expected one where the chain is uncertain.

The chain at t depends on the code and J_t alone, so a plan (one code, one J_t) estimates
it once; per candidate only the dynamics' MLP and the drawing run.  It trains in two
stages (`train_state.fit`): the chains' points first (needs a dataset that records
them), then the drawing's own parameters on the image, with mirrored pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..imaging import GRID_H, GRID_W
from ..kinematics import N_JOINTS
from .base import ForwardModelBase
from .checks import ModelInputError, Sizes, shapes
from .drawing import (
    CABLE_CELLS,
    DRAW_REACH_CELLS,
    LOCAL_WINDOW,
    draw_cable_spread,
    end_effector_frame,
    to_frame,
    to_world,
)
from .registry import Architecture, Recipe, register

N_POINTS = 26  # the simulator's chain: the end-effector and 25 link ends (`sim`)
SCALE_CELLS = 10.0  # chain coordinates are given to the networks over this many cells
WALL_CELLS = 5.0  # walls nearer than this (cells) are given to the dynamics, by distance
SPREAD_CELLS = 0.3  # the drawing's spread of every point before it is learned
STEP_CELLS = 3.0  # a sub-step's output moves a point by this many cells per unit


@dataclass(frozen=True)
class StateConfig(Sizes):
    """Sizes of `StateForwardModel`; flat named values with defaults."""

    grid_h: int = GRID_H
    grid_w: int = GRID_W
    n_joints: int = N_JOINTS
    n_points: int = N_POINTS  # points of the chain, the first at the end-effector
    enc_channels: tuple[int, ...] = (16, 32, 64)  # a CNN of I_t: 4 x 4 stride-2 convolutions
    features: int = 256  # the code: I_t's features
    est_hidden: int = 256  # the MLP of [code, J_t] that places the chain at t
    dyn_hidden: int = 256  # the dynamics' MLPs (384 before: more accurate, too slow mirror-averaged)
    dyn_layers: int = 3  # its hidden layers
    dyn_steps: int = 4  # sub-steps of the move the dynamics take (0: one MLP of the whole move)
    latent: int = 32  # the vector the sub-steps carry besides the points
    sweep_steps: int = 8  # poses of the end-effector's path a one-MLP dynamics is given
    blur: int = 1  # side of a learned blur of the drawn chain (1: none; the spreads do its work)
    window: int = LOCAL_WINDOW  # cells per side each segment is drawn in
    canonical: bool = False  # the dynamics see every move from one side (`chain_next`)
    mirror_estimate: bool = False  # the chain at t averaged with its mirror's (`chain_t`)

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in ("grid_h", "grid_w", "n_joints", "features", "est_hidden", "dyn_hidden",
                  "dyn_layers", "latent", "sweep_steps", "blur", "window"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}.{f} must be a positive integer, got {v!r}")
        if isinstance(self.n_points, bool) or not isinstance(self.n_points, int) \
                or self.n_points < 2:
            raise ValueError(f"{name}.n_points must be an integer >= 2, got {self.n_points!r}")
        if isinstance(self.dyn_steps, bool) or not isinstance(self.dyn_steps, int) \
                or self.dyn_steps < 0:
            raise ValueError(f"{name}.dyn_steps must be an integer >= 0, got {self.dyn_steps!r}")
        for f in ("canonical", "mirror_estimate"):
            if not isinstance(getattr(self, f), bool):
                raise ValueError(f"{name}.{f} must be True or False, got {getattr(self, f)!r}")
        if self.blur % 2 == 0:
            raise ValueError(f"{name}.blur must be odd, got {self.blur!r}")
        ch = tuple(self.enc_channels)
        if not 1 <= len(ch) <= 5 or not all(isinstance(c, int) and c >= 1 for c in ch):
            raise ValueError(f"{name}.enc_channels must be one to five positive integers, "
                             f"got {ch!r}")
        object.__setattr__(self, "enc_channels", ch)

    @classmethod
    def from_dict(cls, d: dict) -> StateConfig:
        """As `Sizes.from_dict`; a configuration saved before the sub-step dynamics existed
        (no "dyn_steps") is the one-MLP design it was made with, at its sizes then; one saved
        before the mirror switches existed has them off, as it was made."""
        if "dyn_steps" not in d:
            d = {"dyn_hidden": 512, **d, "dyn_steps": 0}
        return super().from_dict({"canonical": False, "mirror_estimate": False, **d})


def _mlp(n_in: int, hidden: int, layers: int, n_out: int) -> nn.Sequential:
    mods: list[nn.Module] = []
    for i in range(layers):
        mods += [nn.Linear(n_in if i == 0 else hidden, hidden), nn.SiLU()]
    mods.append(nn.Linear(hidden, n_out))
    with torch.no_grad():
        mods[-1].weight.mul_(0.1)
        mods[-1].bias.zero_()
    return nn.Sequential(*mods)


def _walls(points: torch.Tensor, width: int) -> torch.Tensor:
    """Distances (..., 3) of points (..., 2) in grid cells to the walls at the left, right
    (`width`) and far edges of the grid, over `WALL_CELLS` and clipped at 1 (no wall near)."""
    d = torch.stack([points[..., 0], width - points[..., 0], points[..., 1]], dim=-1)
    return d.clamp(max=WALL_CELLS) / WALL_CELLS


def _near_walls(free: torch.Tensor, end: torch.Tensor, width: int) -> torch.Tensor:
    """`_walls` of the chain's free points (B, P, 2) and of the end-effector (B, 2), flat
    (B, 3 (P + 1)), each batch of one broadcast to the other's size."""
    b = max(free.shape[0], end.shape[0])
    return torch.cat([_walls(free, width).flatten(1).expand(b, -1),
                      _walls(end, width).expand(b, -1)], dim=1)


def joint_features(joints01: torch.Tensor) -> torch.Tensor:
    """sin and cos of each joint angle (..., 3) -> (..., 6)."""
    rad = torch.deg2rad(joints01 * 180.0 - 90.0)
    return torch.cat([torch.sin(rad), torch.cos(rad)], dim=-1)


class StateForwardModel(ForwardModelBase):
    """f_theta(I_t, J_t, J_t+1) -> I_t+1 (eq. 1) through the cable's state (module text).

    `chain_t(code, J_t)` and `chain_next(chain_t, J_t, J_t+1)` give the chains in grid
    cells (B, n_points, 2) (column, row), `draw(chain)` the image; training supervises the
    first two with the simulator's chains where it has them.  Joints normalised to [0, 1].
    """

    arch = "state"
    chunking = None
    predicts_points = True  # its mirror average may be combined as points

    def __init__(self, config: StateConfig | None = None) -> None:
        super().__init__()
        cfg = config or StateConfig()
        self.config = cfg
        layers, c_in = [], 3
        for c in cfg.enc_channels:  # each halves the grid (5 x 8 cells after three)
            layers += [nn.Conv2d(c_in, c, 4, 2, 1), nn.SiLU()]
            c_in = c
        self.cnn = nn.Sequential(*layers)
        with torch.no_grad():
            h, w = self.cnn(torch.zeros(1, 3, cfg.grid_h, cfg.grid_w)).shape[-2:]
        self.feat = nn.Linear(c_in * h * w, cfg.features)
        n = cfg.n_points - 1  # the free points (the first is the end-effector)
        self.est = _mlp(cfg.features + 2 * cfg.n_joints + 4, cfg.est_hidden, 2, 2 * n)
        if cfg.dyn_steps:  # one MLP per sub-step, shared by all of them, and one of the rest
            step_in = 2 * n + 4 + 2 + 3 * (n + 1) + cfg.latent
            self.step = _mlp(step_in, cfg.dyn_hidden, cfg.dyn_layers, 2 * n + cfg.latent)
            self.settle = _mlp(2 * n + cfg.latent + 3 * n + 1, cfg.dyn_hidden, 2, 2 * n)
        else:
            dyn_in = 2 * n + 4 * (cfg.sweep_steps + 1) + 1 + 3 * (n + 1)
            self.dyn = _mlp(dyn_in, cfg.dyn_hidden, cfg.dyn_layers, 2 * n)
        # the chain's usual shape in the end-effector's frame, which the estimate corrects:
        # straight out of it until `set_rest_shape` gives the training chains' mean
        seg = CABLE_CELLS / (cfg.n_points - 1)
        u = torch.arange(1, cfg.n_points, dtype=torch.float32) * seg
        self.register_buffer("rest", torch.stack([u, torch.zeros_like(u)], -1))
        self.reach = nn.Parameter(torch.tensor(float(DRAW_REACH_CELLS)))
        self.log_spread = nn.Parameter(torch.full((cfg.n_points,), SPREAD_CELLS).log())
        self.gain = nn.Parameter(torch.tensor(1.0))
        if cfg.blur > 1:
            k = torch.zeros(1, 1, cfg.blur, cfg.blur)
            k[0, 0, cfg.blur // 2, cfg.blur // 2] = 1.0
            self.blur = nn.Parameter(k)  # starts as no blur
        else:
            self.register_parameter("blur", None)
        coords = torch.stack(torch.meshgrid(
            torch.linspace(-1, 1, cfg.grid_h), torch.linspace(-1, 1, cfg.grid_w), indexing="ij"))
        self.register_buffer("coords", coords.unsqueeze(0), persistent=False)

    @torch.no_grad()
    def set_rest_shape(self, chains: torch.Tensor, joints: torch.Tensor) -> None:
        """The mean shape of `chains` (N, n_points, 2) in the end-effector's frame at
        `joints` (N, 3) becomes the shape the estimate of the chain at t corrects."""
        n = self.config.n_points
        if chains.dim() != 3 or chains.shape[1:] != (n, 2) or joints.shape != (len(chains), 3):
            raise ValueError(f"set_rest_shape needs chains (N, {n}, 2) and joints (N, 3), got "
                             f"{tuple(chains.shape)} and {tuple(joints.shape)}")
        pos, axis = end_effector_frame(joints)
        u, v = to_frame(pos, axis, chains[:, 1:])
        self.rest.copy_(torch.stack([u.mean(0), v.mean(0)], -1))

    # --- the three parts --------------------------------------------------------------------
    def _encode(self, image_t: torch.Tensor) -> torch.Tensor:
        b = image_t.shape[0]
        if self.config.mirror_estimate:  # the features of I_t and of its mirror image, side by side
            image_t = torch.cat([image_t, image_t.flip(-1)])
        x = self.cnn(torch.cat([image_t, self.coords.expand(len(image_t), -1, -1, -1)], dim=1))
        code = F.silu(self.feat(x.flatten(1)))
        return torch.cat([code[:b], code[b:]], dim=1) if self.config.mirror_estimate else code

    def mirror_chain(self, chain: torch.Tensor) -> torch.Tensor:
        """Chains (..., 2) in grid cells mirrored about the base's axis, as images flip
        left-right and joints J become 1 - J (`models.averages.mirror_batch`)."""
        return torch.stack([self.config.grid_w - chain[..., 0], chain[..., 1]], dim=-1)

    def check_code(self, code) -> None:
        f = self.config.features * (2 if self.config.mirror_estimate else 1)
        if not (isinstance(code, torch.Tensor) and code.dim() == 2 and code.shape[1] == f
                and code.shape[0] >= 1):
            raise ModelInputError(f"code must be (B, {f}) from encode(), got {shapes(code)}")

    def chain_t(self, code: torch.Tensor, joints_t: torch.Tensor) -> torch.Tensor:
        """The chain at t (B, n_points, 2) in grid cells from I_t's code and J_t; where the
        configuration says `mirror_estimate`, the mean of the estimate and the mirror of the
        mirrored image's (once per plan, so it costs a candidate nothing)."""
        if self.config.mirror_estimate:
            plain, mirrored = code.chunk(2, dim=1)
            return 0.5 * (self._chain_t(plain, joints_t)
                          + self.mirror_chain(self._chain_t(mirrored, 1 - joints_t)))
        return self._chain_t(code, joints_t)

    def _chain_t(self, code: torch.Tensor, joints_t: torch.Tensor) -> torch.Tensor:
        pos, axis = end_effector_frame(joints_t)
        b = max(code.shape[0], joints_t.shape[0])
        x = torch.cat([code.expand(b, -1), joint_features(joints_t).expand(b, -1),
                       (pos / SCALE_CELLS).expand(b, -1), axis.expand(b, -1)], dim=1)
        uv = self.rest + SCALE_CELLS * self.est(x).view(b, -1, 2)
        return self._world(pos.expand(b, -1), axis.expand(b, -1), uv)

    def chain_next(self, chain_t: torch.Tensor, joints_t: torch.Tensor,
                   joints_next: torch.Tensor) -> torch.Tensor:
        """The chain at t+1 (B, n_points, 2) from the chain at t and the command: by
        `dyn_steps` sub-steps (`chain_steps`), or where that is 0 by one MLP of the inputs of
        `dynamics_inputs`, whose output corrects (in the frame at J_t+1) the chain carried
        rigidly with the end-effector.

        Where the configuration says `canonical`, a move whose end-effector ends to the
        right of its link at J_t (seen from the end-effector, looking out along the link) is
        mirrored first (chain, J_t and J_t+1: `mirror_chain`, 1 - J), moved, and its result
        mirrored back: the dynamics learn and predict the moves to one side only, and their
        prediction is exactly mirror-symmetric, at no cost per candidate."""
        if not self.config.canonical:
            return self._chain_next(chain_t, joints_t, joints_next)
        b = max(chain_t.shape[0], joints_t.shape[0], joints_next.shape[0])
        chain_t, joints_t = chain_t.expand(b, -1, -1), joints_t.expand(b, -1)
        joints_next = joints_next.expand(b, -1)
        p_t, a_t = end_effector_frame(joints_t)
        _, side = to_frame(p_t, a_t, end_effector_frame(joints_next)[0].unsqueeze(1))
        flip = side < 0  # (B, 1); the mirror turns the side's sign
        chain_t = torch.where(flip.unsqueeze(-1), self.mirror_chain(chain_t), chain_t)
        joints_t = torch.where(flip, 1 - joints_t, joints_t)
        joints_next = torch.where(flip, 1 - joints_next, joints_next)
        out = self._chain_next(chain_t, joints_t, joints_next)
        return torch.where(flip.unsqueeze(-1), self.mirror_chain(out), out)

    def _chain_next(self, chain_t: torch.Tensor, joints_t: torch.Tensor,
                    joints_next: torch.Tensor) -> torch.Tensor:
        if self.config.dyn_steps:
            return self.chain_steps(chain_t, joints_t, joints_next)
        x, carried = self.dynamics_inputs(chain_t, joints_t, joints_next)
        b = x.shape[0]
        p_n, a_n = end_effector_frame(joints_next)
        uv = carried + SCALE_CELLS * self.dyn(x).view(b, -1, 2)
        return self._world(p_n.expand(b, -1), a_n.expand(b, -1), uv)

    def dynamics_inputs(self, chain_t: torch.Tensor, joints_t: torch.Tensor,
                        joints_next: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """What the dynamics see, all in the end-effector's frame at J_t: the chain's free
        points, the end-effector's path to J_t+1 (`sweep_steps` poses, the joints
        interpolated as the servos move them together: position and heading), the largest
        joint move (which sets the move's duration), and each point's and the end-effector's
        distance to the three walls within `WALL_CELLS`.  -> (inputs (B, n_in), the free
        points (B, n_points - 1, 2) in that frame)."""
        cfg = self.config
        p_t, a_t = end_effector_frame(joints_t)
        free = chain_t[:, 1:]
        u, v = to_frame(p_t.expand(chain_t.shape[0], -1), a_t.expand(chain_t.shape[0], -1),
                        free)  # per plan: the chain where the gripper held it
        near = _near_walls(free, p_t, cfg.grid_w)
        b = max(chain_t.shape[0], joints_t.shape[0], joints_next.shape[0])
        s = torch.linspace(0, 1, cfg.sweep_steps + 2, dtype=joints_t.dtype,
                           device=joints_t.device)[1:].view(1, -1, 1)
        path_j = joints_t.unsqueeze(1) + s * (joints_next - joints_t).unsqueeze(1)
        path, heading = end_effector_frame(path_j)  # (B, steps + 1, 2) each
        p_b, a_b = p_t.expand(b, -1), a_t.expand(b, -1)
        pu, pv = to_frame(p_b, a_b, path)
        hu, hv = to_frame(torch.zeros_like(p_b), a_b, heading)
        largest = (joints_next - joints_t).abs().amax(-1, keepdim=True).expand(b, -1)
        carried = torch.stack([u, v], -1)
        x = torch.cat([(carried.flatten(1) / SCALE_CELLS).expand(b, -1),
                       torch.cat([pu, pv], 1) / SCALE_CELLS, hu, hv, 2.0 * largest,
                       near.expand(b, -1)], dim=1)
        return x, carried.expand(b, -1, -1)

    def chain_steps(self, chain_t: torch.Tensor, joints_t: torch.Tensor,
                    joints_next: torch.Tensor) -> torch.Tensor:
        """The move in `dyn_steps` equal sub-steps of the joints (as the servos move them
        together), one shared MLP per sub-step and a last one for the slide to rest.

        A sub-step sees, from the end-effector where it starts: the chain's free points, where
        the end-effector goes (position and heading), the move's largest joint change (its
        speed), which sub-step it is, each point's and the end-effector's distance to the
        walls, and a vector the sub-steps pass on (room for what the points do not say, such
        as how the chain is moving).  It moves each point by its output, and the chain's first
        point with the end-effector.  The last MLP sees the chain from the end-effector at
        J_t+1, that vector and the walls, and corrects the points for the slide after the
        motion (the module text says why sub-steps)."""
        cfg = self.config
        k_steps, n = cfg.dyn_steps, cfg.n_points - 1
        b = max(chain_t.shape[0], joints_t.shape[0], joints_next.shape[0])
        s = torch.linspace(0, 1, k_steps + 1, dtype=joints_t.dtype,
                           device=joints_t.device).view(1, -1, 1)
        pos, axis = end_effector_frame(joints_t.unsqueeze(1)
                                       + s * (joints_next - joints_t).unsqueeze(1))
        pos, axis = pos.expand(b, -1, -1), axis.expand(b, -1, -1)
        speed = 2.0 * (joints_next - joints_t).abs().amax(-1, keepdim=True).expand(b, -1)
        free, memory = chain_t[:, 1:].expand(b, -1, -1), chain_t.new_zeros(b, cfg.latent)
        for k in range(1, k_steps + 1):
            p0, a0, p1 = pos[:, k - 1], axis[:, k - 1], pos[:, k]
            u, v = to_frame(p0, a0, free)
            pu, pv = to_frame(p0, a0, p1.unsqueeze(1))
            hu, hv = to_frame(torch.zeros_like(p0), a0, axis[:, k].unsqueeze(1))
            x = torch.cat([torch.cat([u, v], 1) / SCALE_CELLS, pu, pv, hu, hv, speed,
                           torch.full_like(speed, k / k_steps), _near_walls(free, p1, cfg.grid_w),
                           memory], dim=1)
            out = self.step(x)
            du, dv = out[:, :2 * n].view(b, n, 2).unbind(-1)
            free = to_world(p0, a0, u + STEP_CELLS * du, v + STEP_CELLS * dv)
            memory = memory + out[:, 2 * n:]
        p1, a1 = pos[:, -1], axis[:, -1]
        u, v = to_frame(p1, a1, free)
        x = torch.cat([torch.cat([u, v], 1) / SCALE_CELLS, memory,
                       _walls(free, cfg.grid_w).flatten(1), speed], dim=1)
        du, dv = self.settle(x).view(b, n, 2).unbind(-1)
        return self._world(p1, a1, torch.stack([u + SCALE_CELLS * du, v + SCALE_CELLS * dv], -1))

    @staticmethod
    def _world(pos: torch.Tensor, axis: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
        pts = to_world(pos, axis, uv[..., 0], uv[..., 1])
        return torch.cat([pos.unsqueeze(1), pts], dim=1)

    def draw(self, chain: torch.Tensor, spread: torch.Tensor | None = None) -> torch.Tensor:
        """Chains (B, n_points, 2) -> images (B, 1, H, W) in [0, 1]: each point spread by
        its learned error (`drawing.draw_cable_spread`; `spread` (B, n_points) in cells
        instead where given), then the learned blur where the configuration has one."""
        cfg = self.config
        img = draw_cable_spread(chain, (cfg.grid_h, cfg.grid_w),
                                self.log_spread.exp() if spread is None else spread,
                                reach=self.reach, gain=self.gain, window=cfg.window)
        img = img.unsqueeze(1)
        if cfg.blur > 1:
            img = F.conv2d(img, self.blur, padding=cfg.blur // 2)
        return img.clamp(0.0, 1.0)

    def drawing_parameters(self) -> list[nn.Parameter]:
        """The drawing's own parameters: what the image stage of training learns."""
        return [self.reach, self.log_spread, self.gain] + ([self.blur] if self.blur is not None
                                                           else [])

    def _decode(self, code, joints_t: torch.Tensor, joints_next: torch.Tensor) -> torch.Tensor:
        return self.draw(self.chain_next(self.chain_t(code, joints_t), joints_t, joints_next))

    def _pair_next(self, code, mirrored_code, joints_t: torch.Tensor,
                   joints_next: torch.Tensor) -> torch.Tensor:
        """The chains at t+1 of both halves of a mirror average as one batch (2B, n_points,
        2): the pair's B, then the mirrored pair's B (not mirrored back); the chains at t
        once per plan each, every small operation of the dynamics once instead of twice."""
        b = max(code.shape[0], mirrored_code.shape[0], joints_t.shape[0], joints_next.shape[0])
        plain = self.chain_t(code, joints_t).expand(b, -1, -1)
        mirrored = self.chain_t(mirrored_code, 1 - joints_t).expand(b, -1, -1)
        jt, jn = joints_t.expand(b, -1), joints_next.expand(b, -1)
        return self.chain_next(torch.cat([plain, mirrored]), torch.cat([jt, 1 - jt]),
                               torch.cat([jn, 1 - jn]))

    def _decode_mirror_pair(self, code, mirrored_code, joints_t: torch.Tensor,
                            joints_next: torch.Tensor) -> torch.Tensor:
        """Both halves of a mirror-averaged decode as one batch of 2B (`_pair_next`), all
        2B drawn, then the mean of the first B images and the mirror of the last B; the same
        numbers as two decodes, in less time."""
        images = self.draw(self._pair_next(code, mirrored_code, joints_t, joints_next))
        b = images.shape[0] // 2
        return 0.5 * (images[:b] + images[b:].flip(-1))

    def _decode_mirror_points(self, code, mirrored_code, joints_t: torch.Tensor,
                              joints_next: torch.Tensor) -> torch.Tensor:
        """The mirror average combined as points and drawn once: the pair's chain at t+1 and
        the mirrored pair's, mirrored back, are two guesses at each point; each is drawn as a
        normal error of the learned spread s about its point, so their even mixture has the
        variance s^2 + d^2 / 4 about the midpoint (d the two guesses' distance, along the
        line joining them; the drawing's spread is one value per point, so it takes it in
        every direction).  The chain of midpoints is drawn with the spread
        sqrt(s^2 + d^2 / 4): B chains drawn instead of 2B.  Mirror-equivariant exactly, as
        the mean of images is; not the same image (a mixture drawn as one band)."""
        both = self._pair_next(code, mirrored_code, joints_t, joints_next)
        b = both.shape[0] // 2
        plain, back = both[:b], self.mirror_chain(both[b:])
        spread = (self.log_spread.exp() ** 2 + ((plain - back) ** 2).sum(-1) / 4).sqrt()
        return self.draw(0.5 * (plain + back), spread)


register(Architecture(
    "state", StateForwardModel, StateConfig,
    "the cable as a chain of points: estimated from I_t and J_t, moved by an MLP of the "
    "command, drawn on the grid (`StateForwardModel`)",
    # clip: the points' gradient (loss in cells squared, batch 64) had a median norm of 40-50
    # and a 99th percentile near 100 after the first epochs on the paper's data; 100 caps the
    # rare large steps only (unclipped, the same recipe diverged once on 45,999 pairs).
    recipe=Recipe(epochs=64, lr=2e-3, schedule="cosine", mirror=True, batch=64, image_epochs=4,
                  clip=100.0),
    keyed=("epochs", "lr", "schedule", "mirror", "batch", "image_epochs", "clip"),
    config_keyed=True))
