"""The one interface every forward-model architecture keeps, f_theta(I_t, J_t, J_t+1) ->
I_t+1 (paper section II-A), split so that a planner encodes I_t once per plan and decodes
many joint candidates against that code (section II-B):

    code = model.encode(image_t)                        # (1, ...) once per plan
    images = model.decode(code, joints_t, joints_next)  # batch-1 inputs broadcast

`ForwardModelBase.encode` and `decode` run the checks every architecture shares (the image,
the code, both joint batches and their batch sizes; `check=False` skips them for inputs
already checked) and split a decode into chunks of `DECODE_CHUNK` candidates where the
architecture asks for it; an architecture implements `_encode`, `_decode` and
`check_code`.  Joints are normalised to [0, 1] (`kinematics.normalise`); values outside
are allowed (the samples mu + sigma^2 eps of eq. 3 may leave the range), NaN and inf not.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch
from torch import nn

from .checks import check_image_batch, check_joint_batch, common_batch

DECODE_CHUNK = 25  # candidates per chunk when a decode is split


class ForwardModelBase(nn.Module):
    """What the architectures share: `encode`, `decode` (checks, broadcasting, chunks) and
    `forward`.  `chunking`: None, never split a decode; "one code", split the candidates of
    one code into chunks (whose intermediates stay in the CPU's cache); "always", split
    every decode, batch-1 inputs expanded to each chunk."""

    decode_broadcasts = True  # a batch-1 code and J_t broadcast over B candidates
    predicts_points: ClassVar[bool] = False  # a mirror average may combine its points
    arch: ClassVar[str]
    chunking: ClassVar[str | None] = None
    config: Any

    # --- what an architecture implements ------------------------------------------------
    def _encode(self, image_t: torch.Tensor):
        raise NotImplementedError

    def _decode(self, code, joints_t: torch.Tensor, joints_next: torch.Tensor,
                **options) -> torch.Tensor:
        raise NotImplementedError

    def check_code(self, code) -> None:
        """Raise `ModelInputError` unless `code` is what this architecture's encode gives."""
        raise NotImplementedError

    def code_batch(self, code) -> int:
        """The batch size of a code."""
        return code.shape[0]

    # --- the shared interface -------------------------------------------------------------
    def encode(self, image_t: torch.Tensor, *, check: bool = True) -> Any:
        """I_t (B, 1, H, W) in [0, 1] -> the code `decode` takes; once per plan."""
        if check:
            check_image_batch(image_t, self.config)
        return self._encode(image_t)

    def decode(self, code, joints_t: torch.Tensor, joints_next: torch.Tensor, *,
               check: bool = True, **options) -> torch.Tensor:
        """(code, J_t, J_t+1) -> predicted I_t+1 (B, 1, H, W) in [0, 1]; each argument has
        batch 1 or B, batch-1 arguments broadcast; differentiable in J_t+1."""
        if check:
            self.check_code(code)
            check_joint_batch(joints_t, self.config, "joints_t")
            check_joint_batch(joints_next, self.config, "joints_next")
        n = self.code_batch(code)
        b = common_batch(code=n, joints_t=joints_t.shape[0], joints_next=joints_next.shape[0])
        split = self.chunking == "always" or (self.chunking == "one code" and n == 1
                                              and b > DECODE_CHUNK)
        if not split:
            return self._decode(code, joints_t, joints_next, **options)
        parts = []
        for i in range(0, b, DECODE_CHUNK):
            s = slice(i, min(b, i + DECODE_CHUNK))
            k = s.stop - s.start
            if self.chunking == "always":
                c, jt, jn = (t.expand(k, *t.shape[1:]) if t.shape[0] == 1 else t[s]
                             for t in (code, joints_t, joints_next))
            else:  # one code against many candidates: the code and a batch-1 J_t stay as they are
                c, jt, jn = code, joints_t if joints_t.shape[0] == 1 else joints_t[s], \
                    joints_next.expand(b, -1)[s]
            parts.append(self._decode(c, jt, jn, **options))
        return parts[0] if len(parts) == 1 else torch.cat(parts)

    def decode_mirror_averaged(self, code, mirrored_code, joints_t: torch.Tensor,
                               joints_next: torch.Tensor, *, check: bool = True,
                               points: bool = False) -> torch.Tensor:
        """(code of I_t, code of I_t flipped left-right, J_t, J_t+1) -> the mean of the
        prediction and the mirror of the mirrored pair's, 1/2 [f(I_t, J_t, J_t+1) + M f(M I_t,
        1 - J_t, 1 - J_t+1)] (`models.MirrorAveraged`), broadcast and differentiable as
        `decode`.  Two decodes, unless the architecture's `_decode_mirror_pair` does both
        halves as one batch (the same numbers, in less time).  `points`: the two predictions
        averaged as points and drawn once (`_decode_mirror_points`), for an architecture that
        `predicts_points`; a clear error for one that does not."""
        if check:
            for c in (code, mirrored_code):
                self.check_code(c)
            check_joint_batch(joints_t, self.config, "joints_t")
            check_joint_batch(joints_next, self.config, "joints_next")
            common_batch(code=self.code_batch(code), mirrored_code=self.code_batch(mirrored_code),
                         joints_t=joints_t.shape[0], joints_next=joints_next.shape[0])
        if points:
            return self._decode_mirror_points(code, mirrored_code, joints_t, joints_next)
        both = self._decode_mirror_pair(code, mirrored_code, joints_t, joints_next)
        if both is not None:
            return both
        plain = self.decode(code, joints_t, joints_next, check=False)
        mirrored = self.decode(mirrored_code, 1 - joints_t, 1 - joints_next, check=False)
        return 0.5 * (plain + mirrored.flip(-1))

    def _decode_mirror_pair(self, code, mirrored_code, joints_t: torch.Tensor,
                            joints_next: torch.Tensor) -> torch.Tensor | None:
        """`decode_mirror_averaged` in one batch of both halves; None where an architecture
        does not (the default: two decodes)."""
        return None

    def _decode_mirror_points(self, code, mirrored_code, joints_t: torch.Tensor,
                              joints_next: torch.Tensor) -> torch.Tensor:
        """`decode_mirror_averaged` with `points`: what an architecture that
        `predicts_points` implements; the others refuse it by name."""
        raise ValueError(f"the {self.arch!r} architecture predicts images, not points: its "
                         "mirror average combines images (points=False)")

    def forward(self, image_t: torch.Tensor, joints_t: torch.Tensor,
                joints_next: torch.Tensor, *, check: bool = True) -> torch.Tensor:
        """f_theta(I_t, J_t, J_t+1) (eq. 1): (B,1,H,W), (B,3), (B,3) -> (B,1,H,W)."""
        return self.decode(self.encode(image_t, check=check), joints_t, joints_next, check=check)


def batch_of(*tensors: torch.Tensor) -> int:
    """The broadcast batch size of tensors of batch 1 or B."""
    return max(t.shape[0] for t in tensors)
