"""The arm drawn on the model grid, in torch: forward kinematics to grid cells (section
IV-A), the distance from pixels to segments, the maps of the arm at J_t and J_t+1 and its
path between them that "kin" and "unet" draw, and the end-effector's frame that "frame"
samples in.  Everything is differentiable in the joints."""

from __future__ import annotations

import torch

from ..imaging import GRID_W
from ..kinematics import BASE_MM, JOINT_LIMIT_DEG, LINK_LENGTHS_MM, WORKSPACE_MM

MM_TO_CELLS = GRID_W / WORKSPACE_MM[0]  # grid cells per mm (64 cells across 785 mm)
CABLE_CELLS = 250.0 * GRID_W / WORKSPACE_MM[0]  # the cable's length (250 mm) in grid cells
N_KIN_MAPS = 11  # channels `kinematic_maps` draws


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


def segment_dist2(px: torch.Tensor, py: torch.Tensor, ax: torch.Tensor, ay: torch.Tensor,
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
        segment_dist2(px, py, tx[:, :3], ty[:, :3], tx[:, 1:], ty[:, 1:]).amin(-1, keepdim=True),
        segment_dist2(px, py, tx[:, 3:], ty[:, 3:], tx[:, 3:], ty[:, 3:])], dim=-1))
    s = torch.linspace(0, 1, sweep_steps + 1, dtype=joints_next.dtype, device=joints_next.device)
    inner = s[1:-1].view(1, -1, 1)
    path_j = joints_t.unsqueeze(1) + inner * (joints_next - joints_t).unsqueeze(1)
    mx, my = joints_to_cells(path_j)  # (B, steps - 1, 4)
    ex = torch.cat([tx[:, 3:].expand(b, 1), mx[:, :, 3], nx[:, 3:]], dim=1)  # (B, steps + 1)
    ey = torch.cat([ty[:, 3:].expand(b, 1), my[:, :, 3], ny[:, 3:]], dim=1)
    at_n = gauss(torch.cat([
        segment_dist2(px, py, nx[:, :3], ny[:, :3], nx[:, 1:], ny[:, 1:]),
        segment_dist2(px, py, nx[:, 3:], ny[:, 3:], nx[:, 3:], ny[:, 3:]),
        segment_dist2(px, py, ex[:, :-1], ey[:, :-1], ex[:, 1:], ey[:, 1:]).amin(-1, keepdim=True),
    ], dim=-1))
    mid = ex.shape[1] // 2
    off = torch.stack([px.view(1, -1) - nx[:, 3:], py.view(1, -1) - ny[:, 3:],
                       px.view(1, -1) - ex[:, mid:mid + 1], py.view(1, -1) - ey[:, mid:mid + 1]],
                      dim=-1) / 20.0
    return torch.cat([at_n[..., :4], at_t.expand(b, -1, -1), at_n[..., 4:], off], dim=-1)


def end_effector_frame(joints01: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The end-effector's position (..., 2) (column, row in grid cells) and the unit vector
    (..., 2) of the last link, pointing out of the end-effector; differentiable."""
    x, y = joints_to_cells(joints01)
    pos = torch.stack([x[..., 3], y[..., 3]], dim=-1)
    axis = torch.stack([x[..., 3] - x[..., 2], y[..., 3] - y[..., 2]], dim=-1)
    return pos, axis / axis.norm(dim=-1, keepdim=True)


def to_world(pos: torch.Tensor, axis: torch.Tensor, u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Points (u along the link, v across it), (P,) shared or (B, P) per example, of a frame
    (pos, axis) (B, 2) -> world (B, P, 2)."""
    normal = torch.stack([-axis[:, 1], axis[:, 0]], dim=-1)
    return (pos.unsqueeze(1) + u.unsqueeze(-1) * axis.unsqueeze(1)
            + v.unsqueeze(-1) * normal.unsqueeze(1))


def to_frame(pos: torch.Tensor, axis: torch.Tensor, pts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """World points (B, P, 2) -> their (u, v) (B, P) in the frame (pos, axis) (B, 2)."""
    d = pts - pos.unsqueeze(1)
    u = d[..., 0] * axis[:, None, 0] + d[..., 1] * axis[:, None, 1]
    v = -d[..., 0] * axis[:, None, 1] + d[..., 1] * axis[:, None, 0]
    return u, v


def mm_to_cells(points_mm: torch.Tensor) -> torch.Tensor:
    """Table points (..., 2) in mm (x right, y away from the camera's bottom edge) -> grid
    coordinates (..., 2) (column, row) in cells, as `joints_to_cells` places the arm."""
    return torch.stack([points_mm[..., 0] * MM_TO_CELLS,
                        (WORKSPACE_MM[1] - points_mm[..., 1]) * MM_TO_CELLS], dim=-1)


#: The soft drawing's defaults (`draw_cable`), fitted by grid search to the simulator's grid
#: images of 300 known states (MSE 0.00053 per cell, a fifth of the simulator's noise floor):
#: a cell is lit where the cable's centre line passes within 0.75 of a cell of its centre
#: (the dilated 5 mm cable then covers a tenth of it, `imaging.GRID_COVERAGE`).
DRAW_REACH_CELLS = 0.75
DRAW_SOFTNESS_CELLS = 0.04


def draw_cable(points: torch.Tensor, grid_shape: tuple[int, int], *,
               reach: float | torch.Tensor = DRAW_REACH_CELLS,
               softness: float | torch.Tensor = DRAW_SOFTNESS_CELLS) -> torch.Tensor:
    """The cable drawn on the model grid: polylines (B, P, 2) in grid cells (column, row) ->
    images (B, H, W) in [0, 1], each cell sigmoid((reach - d) / softness) of the distance d
    from its centre to the nearest segment.  Differentiable in the points, the reach and
    the softness (a model may learn them)."""
    if points.ndim != 3 or points.shape[-1] != 2 or points.shape[1] < 2:
        raise ValueError(f"points must have shape (B, P >= 2, 2), got {tuple(points.shape)}")
    h, w = grid_shape
    ys, xs = torch.meshgrid(torch.arange(h, dtype=points.dtype, device=points.device) + 0.5,
                            torch.arange(w, dtype=points.dtype, device=points.device) + 0.5,
                            indexing="ij")
    a, b = points[:, :-1], points[:, 1:]
    d2 = segment_dist2(xs.reshape(-1), ys.reshape(-1), a[..., 0], a[..., 1], b[..., 0], b[..., 1])
    d = d2.amin(-1).clamp_min(1e-12).sqrt()  # (B, H*W)
    return torch.sigmoid((reach - d) / softness).view(-1, h, w)


#: Cells per side of the window around each segment's midpoint that `draw_cable_local`
#: draws: a segment of the chain (10 mm, 0.82 cell) and the drawing's reach fit in it.
LOCAL_WINDOW = 5


def _local_distances(points: torch.Tensor, grid_shape: tuple[int, int], window: int):
    """For each segment of chains (B, P, 2), the `window` x `window` cells around its
    midpoint: their distance d (B, S, win, win) to the segment, the position t in [0, 1] of
    the nearest point along it, and each cell's flat index (B, S * win * win) in the grid
    padded by `window` cells on every side (`_brightest` cuts the grid out of it).

    A window that would reach past the padding lies wholly off the grid; it is moved to the
    padding's edge, where it still lies off the grid, so every index is valid and no cell
    needs a test.  Rows and columns are kept apart until the distances (a window is the
    outer sum of its row and column offsets), so the full-size arrays are few."""
    if points.ndim != 3 or points.shape[-1] != 2 or points.shape[1] < 2:
        raise ValueError(f"points must have shape (B, P >= 2, 2), got {tuple(points.shape)}")
    if not isinstance(window, int) or window < 1:
        raise ValueError(f"window must be a positive integer, got {window!r}")
    h, w = grid_shape
    b, pad, c = points.shape[0], window, (window - 1) // 2
    a, e = points[:, :-1], points[:, 1:]  # (B, S, 2)
    mid = torch.floor(0.5 * (a + e)).detach()  # the cell of each midpoint
    col0 = mid[..., 0].clamp(c - pad, w + pad - window + c) - c  # the window's first column
    row0 = mid[..., 1].clamp(c - pad, h + pad - window + c) - c
    k = torch.arange(window, dtype=points.dtype, device=points.device) + 0.5  # cell centres
    ax, ay = a[..., 0, None, None], a[..., 1, None, None]
    dx, dy = e[..., 0, None, None] - ax, e[..., 1, None, None] - ay
    qx = (col0[..., None, None] - ax) + k.view(1, 1, 1, -1)  # (B, S, 1, win)
    qy = (row0[..., None, None] - ay) + k.view(1, 1, -1, 1)  # (B, S, win, 1)
    t = ((qx * dx + qy * dy) / (dx * dx + dy * dy).clamp_min(1e-6)).clamp(0, 1)
    ex, ey = torch.addcmul(qx, t, -dx), torch.addcmul(qy, t, -dy)
    d = torch.addcmul(ex * ex, ey, ey).clamp_min(1e-12).sqrt()
    kk = torch.arange(window, device=points.device)
    wp = w + 2 * pad
    cells = (kk.view(-1, 1) * wp + kk.view(1, -1)).view(1, 1, -1)  # a window's offsets
    first = ((row0 + pad) * wp + (col0 + pad)).long()  # (B, S): each window's first cell
    return d, t, (first.unsqueeze(-1) + cells).view(b, -1)


def _brightest(points: torch.Tensor, grid_shape: tuple[int, int], index: torch.Tensor,
               value: torch.Tensor, window: int) -> torch.Tensor:
    """Each cell's brightest segment: values (B, S, win, win) at `index` of the grid padded
    by `window` cells (`_local_distances`) -> images (B, H, W), a view of the padded one."""
    h, w = grid_shape
    b, pad = points.shape[0], window
    image = points.new_zeros(b, (h + 2 * pad) * (w + 2 * pad))
    image.scatter_reduce_(1, index, value.reshape(b, -1), "amax")  # in place: no copy of it
    return image.view(b, h + 2 * pad, w + 2 * pad)[:, pad:pad + h, pad:pad + w]


def draw_cable_local(points: torch.Tensor, grid_shape: tuple[int, int], *,
                     reach: float | torch.Tensor = DRAW_REACH_CELLS,
                     softness: float | torch.Tensor = DRAW_SOFTNESS_CELLS,
                     window: int = LOCAL_WINDOW) -> torch.Tensor:
    """`draw_cable` for chains of short segments, at a fraction of its cost: each segment is
    drawn only in the `window` x `window` cells around its midpoint and the image keeps the
    brightest segment per cell (the same value, since the sigmoid falls with the distance).
    Equal to `draw_cable` wherever every segment is shorter than ``window - 2 * (reach + 8 *
    softness)`` cells (the cell beyond lies where the sigmoid is below 3e-4).
    Differentiable in the points, the reach and the softness."""
    d, _, index = _local_distances(points, grid_shape, window)
    return _brightest(points, grid_shape, index, torch.sigmoid((reach - d) / softness), window)


def draw_cable_spread(points: torch.Tensor, grid_shape: tuple[int, int], spread: torch.Tensor,
                      *, reach: float | torch.Tensor = DRAW_REACH_CELLS,
                      gain: float | torch.Tensor = 1.0, window: int = LOCAL_WINDOW) -> torch.Tensor:
    """The cable drawn where its points are uncertain: each cell the chance that a band of
    half-width `reach` around the centre line covers it when the line lies off by a normal
    error of standard deviation `spread` (cells, (P,) per point or (B, P); interpolated
    along each segment), ``gain * (Phi((reach - d) / s) - Phi((-reach - d) / s))`` of the
    distance d to the nearest segment; the brightest segment per cell, in the `window`
    cells around each midpoint as `draw_cable_local`.  A small spread gives a sharp band
    (`draw_cable_local` with a small softness); a large one the blurred image that an error
    of that size calls for.  Differentiable in the points, the spread, the reach and the
    gain."""
    d, t, index = _local_distances(points, grid_shape, window)
    s = spread if spread.dim() == 2 else spread.unsqueeze(0)
    if s.shape[-1] != points.shape[1]:
        raise ValueError(f"spread must hold one value per point ({points.shape[1]}), "
                         f"got shape {tuple(spread.shape)}")
    # Phi(x) = (1 + erf(x / sqrt 2)) / 2: the spread is scaled by sqrt 2 per point (small)
    # and interpolated along each segment, so each cell takes two erfs and few passes.
    s = s * _SQRT2
    s0 = s[:, :-1, None, None]
    inv = torch.addcmul(s0, s[:, 1:, None, None] - s0, t).clamp_min(1e-3 * _SQRT2).reciprocal()
    value = torch.erf((reach - d) * inv) - torch.erf((-reach - d) * inv)
    return _brightest(points, grid_shape, index, (0.5 * gain) * value, window)


_SQRT2 = 2.0 ** 0.5
