"""The two protocols of the robot experiment (book/specification.md, The robot experiment).

"paired": every method's J* is executed from the restored snapshot of one episode
(`experiment.run_episode`), so the methods are compared on the same physical state and noise;
only a rig that restores its state (the simulator) can follow it.  "paper": as the paper ran
its experiment on hardware, each method's episodes run their own six random steps and the
methods take turns episode by episode (`paper_episode`); the comparisons are then unpaired.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import episodes as ex

#: The protocols of the robot experiment (book/specification.md, The robot experiment):
#: "paired", every method executed from the episode's restored state (the simulator), and
#: "paper", each method its own six random steps, the methods interleaved (the paper's run
#: on hardware; the only one a rig without snapshots can follow).
PROTOCOLS = ("paired", "paper")


def protocol_for(rig, protocol: str | None = None) -> str:
    """The protocol an evaluation on `rig` (None: the simulator) follows: by default "paired"
    where the rig restores its state, else "paper"; one asked for must be one the rig can
    follow."""
    restores = rig is None or rig.supports_snapshot
    if protocol is None:
        return "paired" if restores else "paper"
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {PROTOCOLS}, got {protocol!r}")
    if protocol == "paired" and not restores:
        raise ValueError(f"the paired protocol executes every method from the episode's "
                         f"restored state, and {type(rig).__name__} cannot restore its state; "
                         "use protocol 'paper' (each method its own six random steps)")
    return protocol


def paper_episode(model, scale, index: int, plan_entries: list, rig, *,
                  model_label: str = "main", model_seed: int = 0, references: bool = True,
                  journals: str | Path | None = None) -> dict:
    """Episode `index` under the paper's protocol: method k (the planners, then the floors
    that need no simulator: nothing, random, target_joints) runs its own draw k
    (`draw_streams`: a reset and six random steps of its own), plans from it and is executed
    there and then (on a rig that keeps the end-effector inside the workspace, a J* outside
    it is brought back inside first: `episodes.executable`, rows `into_workspace`).  The
    methods take turns in an order rotated by one each episode, so that
    none always runs first and drift in light, cable or servos falls on all of them alike.
    Rows carry `draw` (k) and `order` (the turn); the images of each method's episode are
    `<method>_target` and `<method>_start`, and `target`/`start` are draw 0's."""
    from .optimisers.planners import PlanProblem, get_planner
    from .optimisers.references import FLOOR_METHODS

    jobs = [(e.method, e) for e in plan_entries]
    jobs += [(m, None) for m in FLOOR_METHODS] if references else []
    n = len(jobs)
    rows: list = [None] * n
    images: dict[str, np.ndarray] = {}
    draws = {"draw_joints_t": np.zeros((n, 3)), "draw_joints_target": np.zeros((n, 3))}
    for turn in range(n):
        k = (index + turn) % n
        method, entry = jobs[k]
        ep = ex.make_episode(rig, scale, index, draw=k)
        if entry is not None:
            problem = PlanProblem(ep.image_t, ep.joints_t, ep.image_target, model=model)
            p = ex.plan_entry(entry, problem, scale, index, journals, method)
            joints, moved = ex.executable(rig, p.executed_deg, ep.joints_t)
            _, robot, exec_s = ex.execute_from(rig, joints)
            row = ex.plan_row(index, entry, p, model_label, model_seed, ep.target_mask, robot,
                              exec_s)
            if getattr(rig, "check_workspace", False):  # J* as executed, and whether it moved
                row.update({f"j{j + 1}": float(joints[j]) for j in range(3)},
                           clipped=row["clipped"] or moved, into_workspace=moved)
            images[f"{method}_inferred"] = p.inferred
        else:
            problem = PlanProblem(ep.image_t, ep.joints_t, ep.target_mask,
                                  joints_target_deg=ep.joints_target)
            p = get_planner(method, scale).plan(
                problem, seed=ex.episode_seed(scale.seed, index, ex.REFERENCE_STREAMS[method]))
            if p.execute:
                _, robot, exec_s = ex.execute_from(rig, p.executed_deg)
            else:  # `nothing`: I_robot is I_t itself
                robot, exec_s = np.asarray(ep.image_t, np.float64), 0.0
            row = ex.reference_row(index, method, p, ep.target_mask, robot, exec_s)
        rows[k] = {**row, "draw": k, "order": turn}
        images.update({f"{method}_target": ep.image_target, f"{method}_start": ep.image_t,
                       f"{method}_robot": robot})
        draws["draw_joints_t"][k], draws["draw_joints_target"][k] = ep.joints_t, ep.joints_target
        if k == 0:
            first = ep
    images.update(target=first.image_target, start=first.image_t, target_mask=first.target_mask)
    return {"rows": rows, "images": images, "joints_t": first.joints_t,
            "joints_target": first.joints_target, "arrays": draws}
