"""What several commands share: the scale, seed and rig options and how they are read."""

from __future__ import annotations

import argparse
from typing import Any

from ..config import Scale, get_scale
from ..rigfactory import check_spec


def scale_of(args: Any) -> Scale:
    """The scale `--scale` names, with `--seed` (when given) as its seed and `--arch` (when
    given) as its forward-model architecture."""
    scale = get_scale(args.scale, getattr(args, "seed", None))
    arch = getattr(args, "arch", None)
    return scale if arch is None else scale.replace(model_arch=arch)


def add_seed(p: Any) -> None:
    """Add `--seed`."""
    p.add_argument("--seed", type=int, default=None,
                   help="the seed of every random draw (default: the scale's, 0); part of every "
                   "cache key and recorded in every artifact")


def add_rig(p: Any) -> None:
    """Add `--rig SPEC`."""
    p.add_argument("--rig", default=None, metavar="SPEC",
                   help="the rig (`rigfactory.make_rig`): sim:<level> (default: the simulator "
                   "at the scale's noise level), real:<rig.json> (the arm and camera, from its "
                   "calibration file) or import:<module>:<callable>")


def rig_of(args: Any, scale: Scale) -> tuple[Scale, str | None]:
    """The rig `--rig` names: (the scale, at the spec's noise level for the simulator; None
    for the simulator, else the spec).  A spec of no known form is a ValueError naming the
    forms."""
    spec = getattr(args, "rig", None)
    if spec is None:
        return scale, None
    kind, level = check_spec(spec)
    if kind == "sim":
        return scale.replace(sim_noise=level), None
    return scale, spec


# --- collect -----------------------------------------------------------------------------


def list_of(kind: type) -> Any:
    """An argparse type: a comma-separated list of `kind`."""
    def parse(text: str) -> list:
        try:
            return [kind(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a comma-separated list of {kind.__name__}: "
                                             f"{text!r}") from None
    return parse
