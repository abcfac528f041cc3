"""The building blocks of an episode of the robot experiment (section V-D): the seeded draw
of its six random steps (`make_episode`, `draw_streams`), the execution of a plan
(`execute_from`, `executable`), the planners of a run (`Entry`, `entries`, `plan_entry`) and
one method's row with its EMDs (`plan_row`, `reference_row`).  `cablerepro.experiment` runs
the paired protocol from them, `cablerepro.protocols` the paper's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from . import emd as emd_mod
from . import imaging, kinematics
from .config import Scale
from .paper import TABLE1_METHODS, TABLE1_PAIRS
from .rig import Rig

if TYPE_CHECKING:
    from .optimisers.planners import Plan

# Every EMD of the evaluation is computed on ONE common grid, the model's 64 x 42 grid: the
# rig's images come to it through `imaging.to_grid` (as the training images did), the model's
# output is on it already, with cells at or below EMD_FLOOR carrying no mass.  Both costs are
# recorded, in table units: W2^2 in mm^2 (`emd_<pair>_w2`) and W1 in mm (`emd_<pair>_w1`).
EMD_FLOOR = emd_mod.FLOOR
#: The seed stream (`episode_seed`) of each reference planner; the floors other than
#: ``random`` draw nothing.
REFERENCE_STREAMS = {"nothing": 20, "random": 20, "target_joints": 20, "oracle": 30}
#: The seed stream of each planner of Table I (10, 11, 12 in the order of `TABLE1_METHODS`).
PLAN_STREAMS = {m: 10 + i for i, m in enumerate(TABLE1_METHODS)}


@dataclass(frozen=True)
class Entry:
    """One planner of an episode's rows: `method` (the rows' name), the planner, the seed
    stream of its plans (`episode_seed(seed, episode, stream)`), and the rows' model label and
    seed where they are not the run's (the planners on the simulator: "simulator", -1)."""

    method: str
    planner: object
    stream: int
    model_label: str | None = None
    model_seed: int | None = None

    def describe(self) -> dict:
        """What a results folder's config.json records of it."""
        return {"method": self.method, "planner": repr(self.planner), "stream": self.stream,
                "model": self.model_label, "model_seed": self.model_seed}


def entries(methods, scale: Scale) -> list[Entry]:
    """`methods` as `Entry`s: a name is the registry's planner with the scale's options,
    seeded from the stream of its place in the list (10, 11, ...); an `Entry` stays as it is."""
    from .optimisers.planners import get_planner

    return [m if isinstance(m, Entry) else Entry(m, get_planner(m, scale), 10 + i)
            for i, m in enumerate(methods)]


@dataclass
class Episode:
    index: int
    image_target: np.ndarray  # (42, 64) float32
    joints_target: np.ndarray  # joints when I_target was taken (deg)
    image_t: np.ndarray
    joints_t: np.ndarray
    snapshot: dict | None
    target_mask: np.ndarray  # I_target on the common EMD grid (see emd_mask)


def episode_seed(seed: int, index: int, stream: int) -> int:
    """An independent 32-bit seed for (experiment seed, episode, stream)."""
    return int(np.random.SeedSequence([seed, index, stream]).generate_state(1)[0])


def emd_mask(obs) -> np.ndarray:
    """An observation on the common EMD grid: its dilated camera mask (the rig's own, when it
    has a calibrated threshold) through `imaging.to_grid`, the function that made the model's
    training images; for the simulator this is `obs.image` exactly."""
    mask = obs.mask if obs.mask is not None else imaging.process(obs.rgb).dilated
    return imaging.to_grid(mask)


def draw_streams(draw: int) -> tuple[int, int]:
    """The seed streams (reset, random steps) of an episode's draw `draw`: 0 is the episode
    every method of the paired protocol shares; under the paper's protocol method k of the
    episode runs draw k, its own reset and six random steps."""
    if not isinstance(draw, (int, np.integer)) or draw < 0:
        raise ValueError(f"draw must be a non-negative integer, got {draw!r}")
    return (0, 1) if draw == 0 else (1000 + 2 * int(draw), 1001 + 2 * int(draw))


def make_episode(rig, scale: Scale, index: int, seed: int | None = None,
                 draw: int = 0) -> Episode:
    """Section V-D: six random steps from a seeded reset; I_target after step 3.  `draw`
    picks the episode's reset and steps (`draw_streams`)."""
    seed = scale.seed if seed is None else seed
    reset_stream, step_stream = draw_streams(draw)
    rig.reset(seed=episode_seed(seed, index, reset_stream))
    rng = np.random.default_rng(episode_seed(seed, index, step_stream))
    target = joints_target = None
    obs = rig.observe()
    for step in range(1, scale.episode_steps + 1):
        obs = rig.move(kinematics.random_target(rng), unit="deg")
        if step == scale.target_step:
            target, joints_target, mask = obs.image.copy(), obs.joints.copy(), emd_mask(obs)
    if target is None:
        raise ValueError(f"target_step {scale.target_step} is not within {scale.episode_steps} steps")
    snap = rig.snapshot() if rig.supports_snapshot else None
    return Episode(index, target, joints_target, obs.image.copy(), obs.joints.copy(), snap, mask)


def sim_rig(noise: str) -> Rig:
    """The simulator at uncertainty level `noise`."""
    from .rigfactory import make_rig

    return make_rig(f"sim:{noise}")


def emd_columns(images: dict, prefix: str = "emd") -> dict:
    """The three pairs of section V-D, both costs: {"emd_target_robot_w2": ..., ...}."""
    out = {}
    for a, b in TABLE1_PAIRS:
        if images.get(a) is None or images.get(b) is None:
            vals = {c: float("nan") for c in emd_mod.COSTS}
        else:
            vals = emd_mod.emd_table(images[a], images[b], EMD_FLOOR)
        for c in emd_mod.COSTS:
            out[f"{prefix}_{a}_{b}_{c}"] = vals[c]
    return out


def execute_from(rig, joints, snapshot=None) -> tuple:
    """Execute `joints` (from `snapshot`, restored, when given): (obs, mask, seconds)."""
    t0 = time.perf_counter()
    if snapshot is not None:
        rig.restore(snapshot)
    obs = rig.move(joints, unit="deg")
    return obs, emd_mask(obs), time.perf_counter() - t0


def executable(rig, joints, start) -> tuple[np.ndarray, bool]:
    """J* as `rig` may execute it, and whether it had to change: a rig that keeps the
    end-effector inside the workspace (the real arm refuses any other target) gets a J*
    outside it brought back along the way from J_t (`kinematics.toward_workspace`)."""
    joints = np.asarray(joints, np.float64)
    if not getattr(rig, "check_workspace", False) or kinematics.in_workspace(joints):
        return joints, False
    return kinematics.toward_workspace(joints, start), True


def plan_row(index: int, entry: Entry, p, model_label: str, model_seed: int, target_mask,
              robot_mask, exec_s: float) -> dict:
    """One planner's row of an episode."""
    return {
        "episode": index, "method": entry.method,
        "model": model_label if entry.model_label is None else entry.model_label,
        "model_seed": model_seed if entry.model_seed is None else entry.model_seed,
        **{f"j{k + 1}_planned": float(p.joints_deg[k]) for k in range(3)},
        **{f"j{k + 1}": float(p.executed_deg[k]) for k in range(3)},
        "clipped": bool(p.clipped), "sigma2": p.sigma2, "plan_mse": float(p.mse),
        "plan_s": float(p.seconds), "exec_s": exec_s,
        **emd_columns({"target": target_mask, "inferred": p.inferred, "robot": robot_mask}),
    }


def reference_row(index: int, method: str, p, target_mask, robot, exec_s: float) -> dict:
    """One reference's row of an episode (model "none")."""
    return {"episode": index, "method": method, "model": "none", "model_seed": -1,
            **{f"j{k + 1}": float(p.executed_deg[k]) for k in range(3)},
            "clipped": bool(p.clipped), "plan_s": float(p.seconds), "exec_s": exec_s,
            **emd_columns({"target": target_mask, "inferred": None, "robot": robot})}


def plan_entry(entry: Entry, problem, scale: Scale, index: int, journals, method: str) -> Plan:
    """`entry`'s plan for episode `index` (its seed stream), its journal saved in `journals`."""
    from .optimisers import study as study_mod

    p = entry.planner.plan(problem, seed=episode_seed(scale.seed, index, entry.stream))
    if journals is not None and p.study is not None:
        study_mod.save_journal(p.study, study_mod.journal_file(journals, index, method))
    return p
