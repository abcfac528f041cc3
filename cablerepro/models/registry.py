"""The architectures, each registered once by its own module: its model class, its
configuration class (the sizes, stored in every checkpoint), a line saying what it is, and
its training recipe.  `ARCHITECTURES` is the one list of them; everything that asks "which
architecture?" (building a model, loading a checkpoint, training, cache keys) asks here.

A recipe's values are the architecture's defaults; a scale may change them per architecture
(`Scale.recipes`, e.g. ``{"kin": {"epochs": 6}}``), and `recipe(scale)` gives the one that
trains.  The paper's architecture registers none: it trains with the scale's own recipe
(`Scale.epochs`, `lr`, `patience`, section III-C).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from torch import nn

#: The schedules of the learning rate: "cosine", one epoch of linear warm-up then a cosine to
#: 0; "constant".
SCHEDULES = ("cosine", "constant")
#: The scale's own recipe: the fields an architecture without one trains with.
SCALE_RECIPE_FIELDS = ("epochs", "lr", "patience")


@dataclass(frozen=True)
class Recipe:
    """How an architecture trains (eq. 1): Adam for `epochs` epochs at a peak rate `lr` under
    `schedule` (`SCHEDULES`), stopped after `patience` epochs without improvement (None:
    never; the best validation epoch's weights are kept either way), a random half of every
    batch mirrored about the base's axis when `mirror`, in minibatches of `batch` (None: the
    scale's `batch_size`).  `image_epochs` (None: one stage): a model of the cable's state
    trains in two stages, the chain's points for the first ``epochs - image_epochs`` epochs,
    then the image through its drawing for the last `image_epochs` (`train_state`).
    `clip` (None: none): the largest norm of a step's gradient, over all parameters; a larger
    one is scaled down to it before Adam's step (`clipped_step`)."""

    epochs: int
    lr: float
    schedule: str = "cosine"
    patience: int | None = None
    mirror: bool = True
    batch: int | None = None
    image_epochs: int | None = None
    clip: float | None = None

    def __post_init__(self) -> None:
        def positive(name: str, v, optional: bool = False) -> None:
            if optional and v is None:
                return
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"a recipe's {name} must be a positive integer, got {v!r}")

        positive("epochs", self.epochs)
        positive("patience", self.patience, optional=True)
        positive("batch", self.batch, optional=True)
        positive("image_epochs", self.image_epochs, optional=True)
        if self.image_epochs is not None and self.image_epochs >= self.epochs:
            raise ValueError(f"a recipe's image_epochs ({self.image_epochs}) must leave epochs "
                             f"({self.epochs}) for the points' stage")
        if isinstance(self.lr, bool) or not isinstance(self.lr, (int, float)) or not self.lr > 0:
            raise ValueError(f"a recipe's lr must be a positive number, got {self.lr!r}")
        if self.clip is not None and (isinstance(self.clip, bool)
                                      or not isinstance(self.clip, (int, float))
                                      or not math.isfinite(self.clip) or not self.clip > 0):
            raise ValueError(f"a recipe's clip must be a positive number or None, got "
                             f"{self.clip!r}")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"a recipe's schedule must be one of {SCHEDULES}, got "
                             f"{self.schedule!r}")
        if not isinstance(self.mirror, bool):
            raise ValueError(f"a recipe's mirror must be True or False, got {self.mirror!r}")


def lr_factor(schedule: str, step: int, steps: int, warmup: int) -> float:
    """The learning-rate multiplier of `schedule` at optimiser step `step` of `steps`, after
    `warmup` steps of linear warm-up ("cosine")."""
    if schedule == "constant":
        return 1.0
    if step < warmup:
        return (step + 1) / warmup
    t = (step - warmup) / max(1, steps - warmup)
    return 0.5 * (1 + math.cos(math.pi * min(1.0, t)))


def clipped_step(opt, clip: float | None) -> bool:
    """The step of optimiser `opt` after the gradient of all its parameters is scaled down to
    the norm `clip` where larger (`Recipe.clip`; None: as it is) -> whether it was."""
    over = False
    if clip is not None:
        params = [p for g in opt.param_groups for p in g["params"] if p.grad is not None]
        over = float(nn.utils.clip_grad_norm_(params, clip)) > clip
    opt.step()
    return over


RECIPE_FIELDS = tuple(f.name for f in dataclasses.fields(Recipe))


@dataclass(frozen=True)
class Architecture:
    """One architecture: `name` (as checkpoints and `Scale.model_arch` call it), its model
    and configuration classes, what it is, and its `recipe` (None: the scale's own).
    `keyed`: the recipe fields that every cache key of the architecture holds, under the
    name ``<arch>_<field>``; any other recipe field enters the key only where it differs
    from the registered value (so a field added to a recipe keeps every existing key).
    `config_keyed`: every cache key of the architecture also holds the short hash of its
    default configuration (``<arch>_config``), so a change of its default design (a size, a
    switch) makes new keys rather than finding the weights of the old one."""

    name: str
    model: type[nn.Module]
    config: type
    description: str
    recipe: Recipe | None = None
    keyed: tuple[str, ...] = field(default=())
    config_keyed: bool = False


#: name -> Architecture, in the order registered (paper, kin, unet, frame).
ARCHITECTURES: dict[str, Architecture] = {}


def register(arch: Architecture) -> Architecture:
    """Add an architecture (once: a name registered twice is refused)."""
    if arch.name in ARCHITECTURES:
        raise ValueError(f"an architecture named {arch.name!r} is registered already")
    bad = sorted(set(arch.keyed) - set(RECIPE_FIELDS))
    if bad or (arch.recipe is None and arch.keyed):
        raise ValueError(f"{arch.name}: keyed fields {list(arch.keyed)} are not fields of its "
                         "recipe")
    ARCHITECTURES[arch.name] = arch
    return arch


def get(name: str) -> Architecture:
    """The architecture `name`; a clear error naming the registered ones otherwise."""
    try:
        return ARCHITECTURES[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown forward-model architecture {name!r}; choose one of "
                         f"{sorted(ARCHITECTURES)}") from None


def build_model(arch: str = "kin", config=None) -> nn.Module:
    """A freshly initialised model of the named architecture (its default sizes unless
    `config`, which must be that architecture's config class, says otherwise)."""
    a = get(arch)
    if config is not None and not isinstance(config, a.config):
        raise ValueError(f"architecture {arch!r} takes a {a.config.__name__}, got "
                         f"{type(config).__name__}")
    return a.model(config or a.config())


def recipe(scale) -> Recipe:
    """The recipe `scale.model_arch` trains with: its registered recipe with the scale's
    changes (`scale.recipes[arch]`), or, for an architecture without one, the scale's own
    epochs, learning rate and patience (constant rate, no mirrored pairs)."""
    a = get(scale.model_arch)
    changes = _changes(scale, a.name)
    if a.recipe is None:
        if changes:
            raise ValueError(f"the {a.name!r} architecture trains with the scale's own "
                             f"{', '.join(SCALE_RECIPE_FIELDS)}: set those, not "
                             f"recipes[{a.name!r}]")
        return Recipe(epochs=scale.epochs, lr=scale.lr, schedule="constant",
                      patience=scale.patience, mirror=False)
    unknown = sorted(set(changes) - set(RECIPE_FIELDS))
    if unknown:
        raise ValueError(f"recipes[{a.name!r}] has no field(s) {unknown}; a recipe has "
                         f"{list(RECIPE_FIELDS)}")
    return dataclasses.replace(a.recipe, **changes)


def train_batch(scale) -> int:
    """The minibatch size `scale.model_arch` trains at: its recipe's, else the scale's
    `batch_size`."""
    own = recipe(scale).batch
    batch = scale.batch_size if own is None else own
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ValueError(f"scale.batch_size must be a positive integer, got {batch!r}")
    return batch


def _changes(scale, arch: str) -> Mapping[str, Any]:
    recipes = scale.recipes or {}
    if not isinstance(recipes, Mapping):
        raise ValueError(f"scale.recipes must map architecture names to changes, got "
                         f"{recipes!r}")
    changes = recipes.get(arch) or {}
    if not isinstance(changes, Mapping):
        raise ValueError(f"scale.recipes[{arch!r}] must map recipe fields to values, got "
                         f"{changes!r}")
    return changes


def unused_fields(scale) -> frozenset[str]:
    """The training fields of `scale` that its architecture does not read: the scale's own
    recipe where it has a registered one, else the recipes of the others."""
    return (frozenset(SCALE_RECIPE_FIELDS) if get(scale.model_arch).recipe is not None
            else frozenset({"recipes"}))


def recipe_key_values(scale) -> dict[str, Any]:
    """The recipe of `scale.model_arch` as a cache key holds it: ``<arch>_<field>`` for the
    architecture's keyed fields and for any other field that differs from the registered
    value, an unset (None) field left out, and its default configuration's short hash as
    ``<arch>_config`` where its registration says `config_keyed`; nothing for an
    architecture without a recipe (the scale's own fields are keyed as they are)."""
    a = get(scale.model_arch)
    if a.recipe is None:
        return {}
    r = recipe(scale)
    out = {f"{a.name}_config": a.config().key()} if a.config_keyed else {}
    for name in RECIPE_FIELDS:
        v = getattr(r, name)
        if v is not None and (name in a.keyed or v != getattr(a.recipe, name)):
            out[f"{a.name}_{name}"] = v
    return out


def key_values(scale, fields: tuple[str, ...]) -> dict[str, Any]:
    """The values of `fields` that make a cache key for `scale`: each Scale field as it is,
    less the training fields its architecture does not read (`unused_fields`), an optional
    field left unset (None) and a switch of `config.OFF_BY_DEFAULT` left off (False), so
    that adding one keeps every existing key; "recipes" stands for the architecture's recipe
    (`recipe_key_values`)."""
    from ..config import OFF_BY_DEFAULT

    unused, d = unused_fields(scale), scale.to_dict()
    out: dict[str, Any] = {}
    for f in fields:
        if f in unused or f == "recipes" or d[f] is None or (f in OFF_BY_DEFAULT
                                                              and d[f] is False):
            continue
        out[f] = d[f]
    if "recipes" in fields:
        out.update(recipe_key_values(scale))
    return out


def scale_key(scale, fields: tuple[str, ...]) -> str:
    """Short hash of `key_values(scale, fields)`."""
    from ..config import values_key

    return values_key(key_values(scale, fields))
