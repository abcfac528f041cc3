"""Data behind Figs. 3, 4 and 5 of the paper (book/specification.md, section Figures).

The arrays each figure's page plots; `cablerepro.pipeline` stores them as artifacts and
`cablerepro.notebook` holds what the pages draw them with.

Every function takes plain numpy inputs (grid images (42, 64) float in [0, 1], joints in
degrees), so the experiment and the book can feed episodes from the rig or the dataset.

- `fig3_rows`: per episode, the target, I_t, and for gradient and gradient_dt the image at
  the random start and at the result, and the BBO result, each with its loss (section V-A).
- `fig4_data`: for one target and several (I_t, J_t), the IK grid solutions around the
  target's end-effector, `runs` BBO and `runs` gradient solutions per start (section V-B).
- `fig5_data`: one MOBBO study with sigma^2 in `scale.sigma2_pareto`: all trials
  (g1, sigma^2), the Pareto front and f(I_t, J_t, mu) along it (section V-C).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import torch

from . import optimisers as O
from .config import Scale
from .kinematics import approximate_ik, end_effector
from .optimisers.planners import PlanProblem, get_planner

Episode = Mapping[str, Any] | Sequence[Any]


def _episode(ep: Episode) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(image_t, joints_t_deg, image_target) from a tuple or a mapping with those keys."""
    if isinstance(ep, Mapping):
        return ep["image_t"], ep["joints_t"], ep["image_target"]
    image_t, joints_t, image_target = ep[:3]
    return image_t, joints_t, image_target


def fig3_rows(model: torch.nn.Module, episodes: Iterable[Episode], scale: Scale,
              seed: int = 0, n_trials: int | None = None) -> list[dict]:
    """Fig. 3: for each episode, gradient and gradient_dt (random start image and result)
    and BBO (result), all with MSE to the target; the gradient methods share one random
    start per episode so the rows compare the losses, not the luck of the start."""
    rows = []
    for k, ep in enumerate(episodes):
        image_t, joints_t, target = _episode(ep)
        s = seed + k
        row: dict[str, Any] = {"target": O.check_image(target, "image_target"),
                               "image_t": O.check_image(image_t, "image_t"),
                               "joints_t": np.asarray(joints_t, dtype=np.float64), "seed": s}
        problem = PlanProblem(image_t, joints_t, target, model=model)
        for method in ("gradient", "gradient_dt"):
            p = get_planner(method, scale).plan(problem, seed=s)
            init_img = O.predict(model, image_t, joints_t, p.init_deg)
            row[method] = {
                "init_deg": p.init_deg, "init_image": init_img,
                "init_mse": float(np.mean((init_img - row["target"]) ** 2)),
                "joints_deg": p.joints_deg, "executed_deg": p.executed_deg,
                "clipped": p.clipped, "image": p.inferred, "mse": p.mse,
                "loss_history": np.asarray(p.trace), "seconds": p.seconds}
        p = get_planner("bbo", scale, n_trials=n_trials).plan(problem, seed=s)
        row["bbo"] = {"joints_deg": p.joints_deg, "image": p.inferred, "mse": p.mse,
                      "best_value_history": np.minimum.accumulate(p.trace), "seconds": p.seconds}
        rows.append(row)
    return rows


def fig4_data(model: torch.nn.Module, image_target, target_joints_deg,
              starts: Sequence[tuple[Any, Any]], scale: Scale, runs: int | None = None,
              seed: int = 0, delta_mm: float = 5.0, step_deg: float = 2.0,
              bbo_trials: int | None = None,
              progress: Callable[[str, int, int], None] | None = None) -> dict:
    """Fig. 4: IK grid solutions (kinematics.approximate_ik within +-delta_mm of the
    end-effector of `target_joints_deg`) and, for each (I_t, J_t) of `starts`, `runs` BBO
    solutions (`scale.fig4_trials` trials each, seeds seed..seed+runs-1) and `runs`
    gradient solutions from seeded uniform random starts.

    The gradient runs of one start go through Adam as one batch (Adam is elementwise, so
    this equals `runs` separate runs).  Cost: runs x len(starts) BBO studies; at full scale
    (200 x 3 x 1000 trials) that is hours on a CPU, so pass `progress` to follow it."""
    runs = scale.fig4_runs if runs is None else int(runs)
    n_trials = scale.fig4_trials if bbo_trials is None else int(bbo_trials)
    target = O.check_image(image_target, "image_target")
    tj = O.check_plan_joints(target_joints_deg, "target_joints")
    ee = end_effector(tj)
    out: dict[str, Any] = {"target": target, "target_joints": tj, "target_ee_mm": ee,
                           "ik": approximate_ik(ee, delta_mm=delta_mm, step_deg=step_deg),
                           "delta_mm": delta_mm, "runs": runs, "bbo_trials": n_trials,
                           "starts": []}
    gradient = get_planner("gradient", scale)
    bbo_planner = get_planner("bbo", scale, n_trials=n_trials)
    for si, (image_t, joints_t) in enumerate(starts):
        problem = PlanProblem(image_t, joints_t, target, model=model)
        rng = np.random.default_rng(np.random.SeedSequence([seed, si, 5]))
        g = gradient.plan_batch(problem, rng.uniform(0.0, 1.0, (runs, 3)))
        bbo = np.zeros((runs, 3))
        b_mse = np.zeros(runs)
        t1 = time.perf_counter()
        for r in range(runs):
            p = bbo_planner.plan(problem, seed=seed + r)
            bbo[r], b_mse[r] = p.joints_deg, p.mse
            if progress is not None:
                progress(f"start {si + 1}/{len(starts)} bbo", r + 1, runs)
        out["starts"].append({
            "image_t": g.image_t, "joints_t": np.asarray(joints_t, dtype=np.float64),
            "gradient_init": g.init_deg, "gradient": g.joints_deg,
            "gradient_executed": g.executed_deg, "gradient_clipped": g.clipped,
            "gradient_mse": g.mse, "gradient_final_loss": g.final_loss, "bbo": bbo,
            "bbo_mse": b_mse, "seconds_gradient": g.seconds,
            "seconds_bbo": time.perf_counter() - t1})
    return out


def fig5_data(model: torch.nn.Module, image_t, joints_t_deg, image_target, scale: Scale,
              seed: int = 0, n_trials: int | None = None, n_images: int = 6,
              storage=None) -> dict:
    """Fig. 5: one MOBBO study (eqs. 3-4) with sigma^2 in `scale.sigma2_pareto`; all trials
    (g1, sigma^2, mu), the Pareto front sorted by sigma^2, and f(I_t, J_t, mu) for
    `n_images` front members spread evenly along it."""
    planner = get_planner("ours", scale, sigma2_range=scale.sigma2_pareto, n_trials=n_trials,
                            storage=storage)
    p = planner.plan(PlanProblem(image_t, joints_t_deg, image_target, model=model), seed=seed)
    trials = O.complete_trials(p.study)
    mu = np.array([[t.params[f"mu{i}"] for i in (1, 2, 3)] for t in trials], dtype=np.float64)
    front = sorted(O.pareto_front(p.study), key=lambda t: t.params["sigma2"])
    f_mu = np.array([[t.params[f"mu{i}"] for i in (1, 2, 3)] for t in front], dtype=np.float64)
    k = min(n_images, len(front))
    pick = np.unique(np.linspace(0, len(front) - 1, k).round().astype(int))
    images = O.predict(model, image_t, joints_t_deg, f_mu[pick])
    return {
        "g1": np.array([t.values[0] for t in trials]),
        "sigma2": np.array([t.params["sigma2"] for t in trials]), "mu": mu,
        "number": np.array([t.number for t in trials]),
        "front_g1": np.array([t.values[0] for t in front]),
        "front_sigma2": np.array([t.params["sigma2"] for t in front]), "front_mu": f_mu,
        "front_number": np.array([t.number for t in front]),
        "images": images, "images_sigma2": np.array([front[i].params["sigma2"] for i in pick]),
        "images_mu": f_mu[pick], "plan": p, "sigma2_range": tuple(scale.sigma2_pareto),
    }



def gradient_far_near(model: torch.nn.Module, episodes: Iterable[Sequence[Any]], n_starts: int = 8,
                      seed: int = 0, near_deg: float = 5.0, far_cells: float = 8.0,
                      max_draws: int = 256) -> dict:
    """Section V-A (Fig. 3): how much of the MSE gradient is left where the predicted cable
    does not meet the target.

    `episodes`: (image_t, joints_t, image_target, joints_near) tuples, joints_near a J whose
    prediction lies on the target (e.g. a BBO solution).  Per episode, `n_starts` near starts
    (joints_near + uniform +-`near_deg`, kept when the predicted cable, the cells at least half
    as bright as the prediction's brightest, overlaps the target's) and `n_starts` far starts
    (uniform random joints in the workspace whose predicted cable lies more than `far_cells`
    cells from every target cable cell).  At each start, the
    norm of d MSE / d J (`optimisers.joint_gradient`, normalised joints) and of the gradient of
    the overlap term alone, -2 mean(P * I_target): the only part of the MSE that knows where
    the target is (the rest, mean(P^2), moves with the prediction alone).  Returns the median
    norms near and far, and the ratios near / far."""
    from .kinematics import JOINT_LIMIT_DEG, normalise, random_target

    rng = np.random.default_rng(seed)
    norms: dict[str, list[list[float]]] = {"near": [], "far": []}
    for image_t, joints_t, image_target, joints_near in episodes:
        ctx = O.make_context(model, image_t, joints_t, image_target)
        dist = O.distance_image(ctx.target_np)
        tgt = ctx.target_np > 0.5

        def both(j: np.ndarray, ctx=ctx, image_t=image_t, joints_t=joints_t,
                 image_target=image_target) -> list[float]:
            g = O.joint_gradient(model, image_t, joints_t, image_target, j, "mse")
            x = torch.tensor(normalise(j), dtype=torch.float32, device=ctx.device).reshape(1, 3)
            x.requires_grad_(True)
            (gc,) = torch.autograd.grad(-2 * (ctx.decode(x) * ctx.target).mean(), x)
            return [float(np.linalg.norm(g)), float(gc.norm())]

        for kind in ("near", "far"):
            found, draws = 0, 0
            while found < n_starts and draws < max_draws:
                if kind == "near":
                    j = np.clip(np.asarray(joints_near, np.float64)
                                + rng.uniform(-near_deg, near_deg, (32, 3)),
                                -JOINT_LIMIT_DEG, JOINT_LIMIT_DEG)
                else:
                    j = np.stack([random_target(rng) for _ in range(32)])
                draws += len(j)
                for jk, img in zip(j, ctx.predict_deg(j), strict=True):
                    pred = img >= 0.5 * img.max()  # the (blurry) predicted cable
                    if found < n_starts and img.max() > 0.05 and (
                            (pred & tgt).any() if kind == "near" else dist[pred].min() > far_cells):
                        norms[kind].append(both(jk))
                        found += 1
    if not norms["near"] or not norms["far"]:
        raise ValueError("no near or no far start found: more episodes or draws are needed")
    near, far = np.asarray(norms["near"]), np.asarray(norms["far"])
    mn, mf = np.median(near, axis=0), np.median(far, axis=0)
    return {"near_mse": float(mn[0]), "far_mse": float(mf[0]), "ratio_mse": float(mn[0] / mf[0]),
            "near_overlap": float(mn[1]), "far_overlap": float(mf[1]),
            "ratio_overlap": float(mn[1] / mf[1]), "n_near": len(near), "n_far": len(far),
            "near_norms": near, "far_norms": far}


def g1_distance_costs(model: torch.nn.Module, image_t, joints_t_deg, image_target, mu_deg,
                      sigma2: float, m: int, seed: int, reps_mse: int = 20,
                      reps_emd: int = 3) -> dict:
    """Beyond the paper: g1 of eq. 3 with the paper's MSE and with the EMD (W2^2, mm^2) as the
    distance, for one (mu, sigma^2) and the m samples of `seed`, and the time one evaluation of
    each takes (mean over `reps_*` repeats).  The EMD's floor is `emd.FLOOR` where every
    prediction has a cell above it, else 0 (every cell carries mass: the largest transport
    problem a prediction can make); `floor` says which was used."""
    from . import emd

    eps = O.draw_eps(m, seed)
    samples = O.samples_deg(mu_deg, sigma2, eps)
    t0 = time.perf_counter()
    for _ in range(reps_mse):
        g_mse = O.g1(model, image_t, joints_t_deg, image_target, mu_deg, sigma2, m=m, seed=seed)
    t_mse = (time.perf_counter() - t0) / reps_mse
    preds = O.predict(model, image_t, joints_t_deg, samples)
    floor = emd.FLOOR if all((p > emd.FLOOR).any() for p in preds) else 0.0
    t0 = time.perf_counter()
    for _ in range(reps_emd):
        preds = O.predict(model, image_t, joints_t_deg, samples)
        g_emd = float(np.mean([emd.emd_mm(np.clip(p, 0, 1), image_target, floor=floor)
                               for p in preds]))
    t_emd = (time.perf_counter() - t0) / reps_emd
    return {"g1_mse": float(g_mse), "g1_emd": g_emd, "seconds_mse": t_mse,
            "seconds_emd": t_emd, "floor": floor, "m": int(m)}


#: The most extra random steps a Fig. 4 start takes to bring the cable into the camera's view.
FIG4_VIEW_STEPS = 20


def fig4_starts(scale: Scale, episode: int) -> tuple[np.ndarray, np.ndarray, list]:
    """One target (episode `episode`'s image after step `scale.target_step`) and
    `scale.fig4_starts` different (I_t, J_t) that lead on from it: each start continues from
    the target's state with its own random steps, and with more (at most `FIG4_VIEW_STEPS`)
    while its I_t shows fewer than `scale.fig4_view_share` of I_target's cable cells, so that
    the model sees the cable it plans from."""
    from . import kinematics
    from .episodes import episode_seed, make_episode
    from .rigfactory import make_rig

    rig = make_rig(f"sim:{scale.sim_noise}")
    ep = make_episode(rig, scale.replace(episode_steps=scale.target_step), episode)
    wanted = scale.fig4_view_share * float(np.sum(ep.image_target > 0.5))
    starts = []
    for s in range(scale.fig4_starts):
        rig.restore(ep.snapshot)
        rng = np.random.default_rng(episode_seed(scale.seed, episode, 100 + s))
        for step in range(scale.episode_steps - scale.target_step + FIG4_VIEW_STEPS):
            obs = rig.move(kinematics.random_target(rng))
            if (step >= scale.episode_steps - scale.target_step - 1
                    and np.sum(obs.image > 0.5) >= wanted):
                break
        starts.append((obs.image.copy(), obs.joints.copy()))
    return ep.image_target, ep.joints_target, starts
