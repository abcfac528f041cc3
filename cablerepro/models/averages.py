"""Forward models made from others, with no weights of their own: `MirrorAveraged` (a model
averaged with its own mirror image, so it obeys the rig's left-right symmetry exactly) and
`Ensemble` (the mean of several trained models of one architecture); `for_planning`, the
model as the planners use it.  Save the models inside them, not the wrappers."""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from .base import ForwardModelBase
from .checks import ModelInputError


def mirror_batch(img_t: torch.Tensor, jt: torch.Tensor, jn: torch.Tensor,
                 img_n: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The pairs mirrored about the arm base's axis: images flipped left-right and every
    joint angle negated ((deg + 90) / 180 -> 1 - that).  The rig is symmetric about that
    axis (the base sits at the middle of the table's long edge), so a mirrored pair is as
    likely as the pair itself (tests/test_dataset.py checks it on the simulator); training
    mirrors pairs with it, `MirrorAveraged` mirrors predictions the same way."""
    return img_t.flip(-1), 1 - jt, 1 - jn, img_n.flip(-1)


def is_forward_model(model) -> bool:
    """Whether `model` is one of the package's forward models (they take `check=False`)."""
    return isinstance(model, (ForwardModelBase, MirrorAveraged, Ensemble))


class MirrorAveraged(nn.Module):
    """f_sym(I_t, J_t, J_t+1) = 1/2 [f(I_t, J_t, J_t+1) + M f(M I_t, 1 - J_t, 1 - J_t+1)] for
    a trained forward model f, M the left-right flip of a 42 x 64 grid (joints normalised,
    so 1 - J negates every angle: `mirror_batch`).

    The rig is symmetric about the base's axis, so a mirrored pair is as likely as the pair
    itself; the best predictor (the conditional mean of I_t+1) is then mirror-equivariant,
    and f_sym is f made so: f_sym(M I, 1 - J_t, 1 - J) = M f_sym(I, J_t, J) exactly.  By the
    convexity of the squared error, over a mirror-symmetric set of pairs f_sym's MSE is at
    most the mean of f's and its mirror's, which is f's own: averaging never costs accuracy
    in expectation, and gains where f has not learned the symmetry exactly.  The price is a
    second decode per candidate (twice the decode time, less where f's architecture decodes
    both halves as one batch: `ForwardModelBase.decode_mirror_averaged`) and a second encode
    per plan; the weights are f's, untouched.

    `combine="points"` averages a model that predicts points (the state model's chains)
    as points and draws the mean once (`ForwardModelBase.decode_mirror_averaged`): as
    exactly mirror-equivariant, half the drawing, but no longer the mean of the two images,
    so the convexity bound above does not hold for it (the Fig. 2 page measures it).

    It answers to the same `encode` / `decode` / `forward`, broadcasts a batch-1 code and
    J_t as f does, and is differentiable in J_t+1 (the gradient planners work through it).
    The code is the pair (f's code of I_t, f's code of M I_t).  `arch` and `config` are f's;
    save f itself (`inner`), not the wrapper."""

    decode_broadcasts = True
    mirror_averaged = True
    COMBINES = ("images", "points")

    def __init__(self, inner: nn.Module, combine: str = "images") -> None:
        super().__init__()
        if not is_forward_model(inner) or isinstance(inner, MirrorAveraged):
            raise TypeError("MirrorAveraged wraps one of cablerepro.models' forward models or "
                            f"an Ensemble of them, got {type(inner).__name__}")
        if combine not in self.COMBINES:
            raise ValueError(f"combine must be one of {self.COMBINES}, got {combine!r}")
        if combine == "points" and not getattr(inner, "predicts_points", False):
            raise ValueError(f"combine='points' needs a model that predicts points (the state "
                             f"architecture); {type(inner).__name__} of {inner.arch!r} "
                             "predicts images: combine='images'")
        self.inner = inner
        self.combine = combine

    @property
    def arch(self) -> str:
        return self.inner.arch

    @property
    def config(self) -> Any:
        return self.inner.config

    def encode(self, image_t: torch.Tensor, *, check: bool = True) -> tuple:
        """I_t (B, 1, H, W) -> (f's code of I_t, f's code of I_t flipped left-right)."""
        return (self.inner.encode(image_t, check=check),
                self.inner.encode(image_t.flip(-1), check=False))

    def decode(self, code: tuple, joints_t: torch.Tensor, joints_next: torch.Tensor, *,
               check: bool = True) -> torch.Tensor:
        """(code pair, J_t, J_t+1) -> the mean of f's prediction and its mirror's (B, 1, H, W),
        as images or as points (`combine`)."""
        if check and not (isinstance(code, tuple) and len(code) == 2):
            got = (f"a {len(code)}-tuple" if isinstance(code, tuple) else type(code).__name__)
            raise ModelInputError("a mirror-averaged model's code is the pair (code, mirrored "
                                  f"code) from its encode(), got {got}")
        plain, mirrored = code
        if isinstance(self.inner, ForwardModelBase):  # both halves in one batch where it can
            return self.inner.decode_mirror_averaged(plain, mirrored, joints_t, joints_next,
                                                     check=check,
                                                     points=self.combine == "points")
        a = self.inner.decode(plain, joints_t, joints_next, check=check)
        b = self.inner.decode(mirrored, 1 - joints_t, 1 - joints_next, check=check)
        return 0.5 * (a + b.flip(-1))

    def forward(self, image_t: torch.Tensor, joints_t: torch.Tensor,
                joints_next: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """f_sym(I_t, J_t, J_t+1): (B,1,H,W), (B,3), (B,3) -> (B,1,H,W)."""
        return self.decode(self.encode(image_t, check=check), joints_t, joints_next, check=check)


#: The values of a scale's `mirror_average` field (`config.Scale`): None or False plans with
#: the model as trained, True with it mirror-averaged as the mean of two images, "points"
#: mirror-averaged as points (a model that predicts points only: `MirrorAveraged`'s
#: `combine`).
MIRROR_AVERAGES = (None, False, True, "points")


def mirror_label(mirror_average) -> str:
    """How a model is used for `mirror_average`, as the book's row labels say it: "as
    trained", "mirror-averaged" or "mirror-averaged as points"."""
    check_mirror_average(mirror_average)
    return {True: "mirror-averaged", "points": "mirror-averaged as points"}.get(
        mirror_average, "as trained")


def check_mirror_average(mirror_average: bool | str | None) -> bool | str | None:
    """`mirror_average` when it is one of `MIRROR_AVERAGES`, else a ValueError naming them."""
    if not any(mirror_average is v or (isinstance(v, str) and mirror_average == v)
               for v in MIRROR_AVERAGES):
        raise ValueError(f"mirror_average must be one of {MIRROR_AVERAGES} (None or False: as "
                         f"trained; True: the mean of two images; 'points': averaged as points), "
                         f"got {mirror_average!r}")
    return mirror_average


def check_points_for(arch: str, mirror_average) -> None:
    """A ValueError where `mirror_average` is "points" and the architecture `arch` (an
    unknown one is refused by name) predicts images: checked before anything is trained."""
    from .registry import get

    spec = get(arch)
    if mirror_average == "points" and not getattr(spec.model, "predicts_points", False):
        raise ValueError(f"mirror_average='points' needs a model that predicts points; "
                         f"{arch!r} predicts images (mirror_average=True averages its images)")


def for_planning(model: nn.Module, *, mirror_average: bool | str | None) -> nn.Module:
    """The forward model as a planner uses it, in eval mode: `model` itself, or
    `MirrorAveraged(model)` when `mirror_average` (a scale's `mirror_average` field), combined
    as points where it is "points" (a ValueError for a model that predicts images)."""
    check_mirror_average(mirror_average)
    if not is_forward_model(model):
        raise TypeError(f"expected one of cablerepro.models' forward models, got "
                        f"{type(model).__name__}")
    combine = "points" if mirror_average == "points" else "images"
    if isinstance(model, MirrorAveraged):
        if mirror_average and model.combine != combine:
            raise ValueError(f"the model is mirror-averaged as {model.combine} already; "
                             f"mirror_average={mirror_average!r} asks for {combine}")
    elif mirror_average:
        model = MirrorAveraged(model, combine=combine)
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
                raise TypeError("an Ensemble's members are cablerepro.models' forward models, "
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
    def config(self) -> Any:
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
