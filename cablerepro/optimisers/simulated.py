"""BBO and Ours with the simulator as their forward model (book/specification.md, section
Method or model): ``bbo_sim`` and ``ours_sim``.

They are the planners of `cablerepro.optimisers.planners` themselves, a `BBOPlanner` and an
`OursPlanner` built from the same scale fields (search space, sigma^2 band, selection rule,
objective: the MSE on the model grid between an outcome and I_target), with one thing
changed: f is `SimulatorModel`, for which an evaluation of f(I_t, J_t, J) is a rollout of the
simulator from the episode's restored snapshot with fresh noise (``restore(stream=False)``),
as the oracle's trials are.  So

- ``ours_sim``: per trial, the m = ``scale.m_sim`` samples J_i = mu + sigma^2 eps_i of eq. 3
  (the same reparameterisation and the same eps stream as Ours) are each rolled out, and g1
  is the mean of their MSEs;
- ``bbo_sim``: per trial, the mean MSE of ``scale.m_sim`` rollouts at mu (sigma^2 = 0).

Both spend ``scale.sim_trials`` x ``scale.m_sim`` rollouts a plan, and the only difference
between them is the paper's spread term.  A sample outside the range of motion is executed
clipped to it (the rig refuses it otherwise; the model planners feed such samples to the
model unclipped).  I_inferred of such a plan is one more rollout of J*, an outcome rather
than a prediction.

Either can score outcomes by the paper's MSE or by W2^2 (``objective="w2"``, the option of
`BBOPlanner` and `OursPlanner`): on a sharp outcome the MSE is lowest with no cable in view.

The trial budget is ``scale.sim_trials``, not ``scale.n_trials``, and m is ``scale.m_sim``,
not ``scale.m_samples``: a rollout costs 40-90 ms of CPU where a decode of 200 candidates
costs about 10 ms, so the paper's 1000 trials x 200 samples would take hours a plan.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch

from ..config import Scale
from ..kinematics import N_JOINTS, denormalise
from ..rig import Rig
from .checks import PlanInputError, check_n_trials
from .planners import BBOPlanner, OursPlanner, Plan, PlanProblem, executed, register, scale_options
from .study import digest

#: The planners that plan on the simulator, and the model planner each one is.
SIM_METHODS = {"bbo_sim": "bbo", "ours_sim": "ours"}


def noise_seed(seed: int) -> int:
    """The seed of a plan's rollouts' noise stream, from the plan's seed (apart from the
    stream the episode executes with)."""
    return int(np.random.SeedSequence([int(seed), 0x5133]).generate_state(1)[0] >> 1)


class SimulatorModel(torch.nn.Module):
    """The simulator as the forward model of one plan: ``decode(code, J_t, J)`` rolls each
    candidate J (normalised, (B, 3)) out from `snapshot` on a copy of `rig` with fresh noise
    and returns the outcomes' model-grid images (B, 1, H, W).  The copy runs its own noise
    stream, seeded by `seed` (`noise_seed`), so a plan does not depend on what the episode's
    rig did before.  `rollouts` counts what it has executed."""

    decode_broadcasts = True  # the code and J_t are those of the snapshot's state

    def __init__(self, rig: Rig, snapshot: dict, seed: int):
        super().__init__()
        if not (isinstance(rig, Rig) and rig.supports_snapshot):
            raise PlanInputError("a planner on the simulator needs a rig that restores "
                                 "snapshots (the simulator); a real rig cannot repeat an action "
                                 "from the same state")
        if snapshot is None:
            raise PlanInputError("a planner on the simulator needs the snapshot of the state to "
                                 "plan from")
        self.rig = copy.deepcopy(rig)
        self.rig.reset(seed=noise_seed(seed))
        self.snapshot = snapshot
        self.rollouts = 0

    def encode(self, image: torch.Tensor) -> torch.Tensor:
        """Nothing to encode: the state is the snapshot."""
        return torch.zeros((image.shape[0], 0), dtype=torch.float32)

    def decode(self, code: torch.Tensor, joints_t: torch.Tensor,
               joints_next: torch.Tensor) -> torch.Tensor:
        j01 = joints_next.detach().cpu().double().numpy().reshape(-1, N_JOINTS)
        # rounded to 1e-4 deg, above float32's resolution of normalised joints (1e-5 deg), so
        # an integer mu is executed as that integer, as the plan's J* is
        deg = executed(np.round(denormalise(j01), 4))
        images = []
        for j in deg:
            self.rig.restore(self.snapshot, stream=False)  # the same state, fresh noise
            images.append(self.rig.move(j, unit="deg").image)
        self.rollouts += len(deg)
        return torch.as_tensor(np.stack(images)[:, None], dtype=torch.float32)

    def forward(self, image_t, joints_t, joints_next) -> torch.Tensor:
        return self.decode(self.encode(image_t), joints_t, joints_next)


@dataclass(frozen=True, eq=False)
class SimulatedPlanner:
    """A model planner (`base`: a `BBOPlanner` or an `OursPlanner`) that plans with the
    simulator as its forward model (`SimulatorModel`, from the problem's rig and snapshot).
    The plan is the base planner's, named `name`; its meta says how many rollouts it took."""

    name: str
    base: Any

    stochastic: ClassVar[bool] = True

    def __post_init__(self):
        if self.name not in SIM_METHODS:
            raise PlanInputError(f"unknown planner on the simulator {self.name!r}; choose one of "
                                 f"{tuple(SIM_METHODS)}")
        want = {"bbo": BBOPlanner, "ours": OursPlanner}[SIM_METHODS[self.name]]
        if not isinstance(self.base, want):
            raise PlanInputError(f"{self.name} plans with a {want.__name__}, got "
                                 f"{type(self.base).__name__}")

    @property
    def rollouts_per_trial(self) -> int:
        b = self.base
        return b.repeats if isinstance(b, BBOPlanner) else b.m_samples

    def plan(self, problem: PlanProblem, *, seed: int) -> Plan:
        sim = SimulatorModel(problem.rig, problem.snapshot, seed)
        base = self.base
        if base.storage is not None and base.study_name is None:  # apart from the model's
            name = f"{self.name}-{digest(np.asarray(problem.image_target), int(seed))}"
            base = dataclasses.replace(base, study_name=name)
        p = base.plan(dataclasses.replace(problem, model=sim), seed=seed)
        p.meta.update(model="simulator", rollouts=sim.rollouts,
                      rollouts_per_trial=self.rollouts_per_trial)
        return dataclasses.replace(p, method=self.name)


def sim_options(name: str, scale: Scale) -> dict[str, Any]:
    """The options of ``bbo_sim`` / ``ours_sim`` from `scale`: those of BBO / Ours
    (`scale_options`), with the trial budget `scale.sim_trials` and `scale.m_sim` rollouts a
    trial (BBO's `repeats`, Ours' `m_samples`)."""
    if name not in SIM_METHODS:
        raise PlanInputError(f"unknown planner on the simulator {name!r}; choose one of "
                             f"{tuple(SIM_METHODS)}")
    base = SIM_METHODS[name]
    per_trial = "repeats" if base == "bbo" else "m_samples"
    return {**scale_options(base, scale), "n_trials": check_n_trials(scale.sim_trials, "sim_trials"),
            per_trial: check_n_trials(scale.m_sim, "m_sim")}


def _factory(name: str):
    def make(scale: Scale, **options) -> SimulatedPlanner:
        from .planners import build

        cls = BBOPlanner if SIM_METHODS[name] == "bbo" else OursPlanner
        return SimulatedPlanner(name, build(cls, **{**sim_options(name, scale), **options}))

    make.__doc__ = f"``{name}`` with its options from the scale (`sim_options`)."
    return make


for _name in SIM_METHODS:
    register(_name)(_factory(_name))
