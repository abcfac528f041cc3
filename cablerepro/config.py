"""One configuration object per scale (book/specification.md, section Scales).

`quick` runs the whole pipeline in minutes and proves the code runs; `full` has the
paper's sizes and is what the book reports.  Every artifact stores the configuration
that made it (`Scale.to_dict()`), and caches are keyed by the values that make it
(`models.key_values`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Scale:
    name: str
    # --- data collection (section 2) ---
    n_chains: int  # independent collection runs, each from its own reset
    frames_per_chain: int  # frames per run; pairs = n_chains * (frames_per_chain - 1)
    n_val_pairs: int  # validation pairs, taken from the end of the dataset
    sim_noise: str = "default"  # uncertainty level of the simulator: zero | default | high
    # --- training (section 3) ---
    # the paper architecture's recipe (section III-C): Adam at `lr`, at most `epochs`,
    # stopped after `patience` epochs without improvement
    epochs: int = 40
    batch_size: int = 128  # every architecture's minibatch, unless its recipe sets its own
    lr: float = 1e-3
    patience: int = 6  # epochs without validation improvement before stopping
    # the forward-model architecture (`cablerepro.models.ARCHITECTURES`).  The book's results
    # use "paper" (mirror-averaged, `mirror_average` below), the most accurate that decodes a
    # planning batch within budget: the others predict better (Fig. 2 page) but decode it
    # many times more slowly, which puts the full robot experiment over its time budget
    # (book/specification.md, section The forward model).
    model_arch: str = "paper"
    # changes to the other architectures' registered training recipes, per architecture
    # (`cablerepro.models.recipe`): e.g. {"kin": {"epochs": 6}}
    recipes: dict = field(default_factory=dict)
    # --- planning (section 4) ---
    n_trials: int = 1000  # TPE trials for BBO and Ours
    m_samples: int = 200  # samples of eps in g1 (eq. 3)
    sigma2_robot: tuple[float, float] = (0.03, 0.05)  # sigma^2 band for the robot experiment
    sigma2_pareto: tuple[float, float] = (0.0, 0.5)  # sigma^2 range for Fig. 5
    bbo_range: tuple[int, int] = (-80, 80)  # integer joint range searched by TPE (deg)
    grad_steps: int = 300  # Adam steps for the gradient methods
    grad_lr: float = 0.02  # Adam step size on normalised joints
    # the planners (and the figures that plan) use the forward model mirror-averaged
    # (`models.MirrorAveraged`: the mean of its prediction and its left-right mirror's): the
    # same weights, a lower validation MSE, twice the decode time (Fig. 2 page).  "points"
    # averages a model that predicts points (the state model's chains) as points and draws
    # the mean once (`models.MirrorAveraged`, combine="points").  None or False plans with
    # the model as trained; either is left out of the keys (a switch of `OFF_BY_DEFAULT`).
    mirror_average: bool | str | None = None
    # --- robot experiment (section 5) ---
    n_episodes: int = 150
    episode_steps: int = 6  # random steps before planning
    target_step: int = 3  # the image after this step is I_target
    oracle_trials: int = 100  # TPE trials of the oracle that searches the simulator itself
    # --- method or model: BBO and Ours planning on the simulator itself ("bbo_sim",
    # "ours_sim"; book/specification.md, section Method or model) ---
    sim_trials: int = 50  # their TPE trials (a trial is m_sim rollouts, not one decode)
    m_sim: int = 4  # rollouts per trial: g1's samples for ours_sim, repeats at mu for bbo_sim
    sim_episodes: int = 40  # the first episodes of the robot experiment they plan on
    spread_states: int = 24  # (state, command) pairs that measure the noise in joint degrees
    # --- the paper's protocol on the simulator: each method its own six random steps
    # (`experiment.evaluate(..., protocol="paper")`; book/specification.md, Protocols) ---
    protocol_episodes: int = 40  # episodes (each method one per episode)
    model_seeds: tuple[int, ...] = (0, 1, 2)  # forward-model training seeds of the headline
    seed_episodes: int = 20  # episodes evaluated with each further training seed (the first ones)
    # --- figures ---
    fig4_runs: int = 200  # runs per method per (I_t, J_t) in Fig. 4
    fig4_starts: int = 3  # different (I_t, J_t) with the same target
    fig4_trials: int = 1000  # TPE trials per BBO run in Fig. 4
    fig4_view_share: float = 0.5  # a Fig. 4 start's I_t shows this share of I_target's cable
    seed: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return self.n_chains * self.frames_per_chain

    @property
    def n_pairs(self) -> int:
        return self.n_chains * (self.frames_per_chain - 1)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **changes) -> Scale:
        return dataclasses.replace(self, **changes)

    def with_recipe(self, arch: str, **changes) -> Scale:
        """This scale with architecture `arch`'s training recipe changed (`Scale.recipes`,
        read by `models.recipe`)."""
        return self.replace(recipes={**self.recipes, arch: {**self.recipes.get(arch, {}),
                                                            **changes}})


def values_key(values: dict) -> str:
    """Short hash of named values (JSON, keys sorted), for cache keys."""
    blob = json.dumps(values, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:12]


QUICK = Scale(
    name="quick",
    n_chains=2,
    frames_per_chain=201,
    n_val_pairs=60,
    epochs=6,
    patience=3,
    recipes={"kin": {"epochs": 6}},
    n_trials=60,
    m_samples=200,
    grad_steps=60,
    n_episodes=4,
    oracle_trials=8,
    sim_trials=8,
    m_sim=2,
    sim_episodes=2,
    spread_states=3,
    protocol_episodes=2,
    model_seeds=(0, 1),
    seed_episodes=2,
    mirror_average=True,
    fig4_runs=6,
    fig4_starts=2,
    fig4_trials=40,
).with_recipe("state", epochs=24, image_epochs=4, batch=16)  # its two stages on 340 pairs

# The paper's sizes.  12,000 pairs from two runs of 6,001 frames (one per core).  Fig. 4's
# BBO budget is not stated in the paper: 300 trials per run keeps its 4 x 200 runs to
# minutes on two cores (the robot experiment keeps the paper's 1000).
FULL = Scale(
    name="full",
    n_chains=2,
    frames_per_chain=6001,
    n_val_pairs=2000,
    fig4_starts=4,
    fig4_trials=300,
    mirror_average=True,
)

SCALES = {"quick": QUICK, "full": FULL}

# --- the fields each artifact's cache key holds (`pipeline.key`, `models.key_values`) ----------
DATA_FIELDS = ("n_chains", "frames_per_chain", "sim_noise", "seed")
#: "recipes" stands for the recipe of the scale's architecture, keyed field by field.
MODEL_FIELDS = DATA_FIELDS + ("n_val_pairs", "epochs", "batch_size", "lr", "patience", "model_arch",
                              "recipes")
#: Switches whose off state (False, like None) is left out of a key.
OFF_BY_DEFAULT = frozenset({"mirror_average"})


def get_scale(name: str, seed: int | None = None) -> Scale:
    """The configuration for `name` ('quick' or 'full'), with `seed` as its seed when given
    (the one seed every step uses: it is part of every cache key and recorded in every
    artifact); a clear error otherwise."""
    try:
        scale = SCALES[name]
    except KeyError:
        raise ValueError(f"unknown scale {name!r}; choose one of {sorted(SCALES)}") from None
    if seed is None:
        return scale
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return scale.replace(seed=seed)
