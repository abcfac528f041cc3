"""`cablerepro bench NAME`: benchmarks that print figures (not timed tests).

Each benchmark is a function `bench_<name>(args)` that prints its figures; `BENCHMARKS` names
them for the command line (`cablerepro.cli`).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import optuna
import torch

from . import dataset, episodes, experiment, kinematics, optimisers, paper, pipeline, train
from .config import Scale, get_scale
from .imaging import CAMERA_H, CAMERA_W, GRID_SHAPE, dilate, mm_to_px, to_grid
from .kinematics import joint_positions
from .models import (
    ARCHITECTURES,
    ForwardModel,
    MirrorAveraged,
    build_model,
    count_parameters,
    decode_repeats,
    for_planning,
    load_checkpoint,
    mirror_label,
    save_checkpoint,
    time_decoder,
)
from .optimisers.planners import PlanProblem, get_planner
from .rigfactory import make_rig

# --- sim: the simulator (section IV-B) ------------------------------------------------------


def _bench_worker(job: tuple[int, int, str]) -> tuple[int, float, float, int]:
    seed, frames, noise = job
    rig = make_rig(f"sim:{noise}", seed=seed)
    rng = np.random.default_rng(seed)
    t0, c0 = time.perf_counter(), time.process_time()
    capped = 0
    for _ in range(frames):
        rig.move(kinematics.random_target(rng))
        capped += rig.last_move.capped
    return frames, time.perf_counter() - t0, time.process_time() - c0, capped


def bench_sim(args=None) -> int:
    """`cablerepro bench sim`: frames per second of data collection (one move, render and
    image per frame, section IV-B) in `workers` processes (default: all cores), the projected
    time of the full 12,002 frames and the ratio to the real rig's 1 frame/s.  CPU time per
    frame is printed too, as it does not depend on what else the machine runs."""
    frames = getattr(args, "frames", None) or 600
    workers = getattr(args, "workers", None) or os.cpu_count() or 1
    per = [frames // workers + (i < frames % workers) for i in range(workers)]
    jobs = [(1000 + i, n, "default") for i, n in enumerate(per) if n > 0]
    with ProcessPoolExecutor(max_workers=len(jobs)) as pool:
        results = list(pool.map(_bench_worker, jobs))
    done = sum(r[0] for r in results)
    wall = max(r[1] for r in results)  # the workers run side by side
    cpu = sum(r[2] for r in results)
    capped = sum(r[3] for r in results)
    fps = done / wall
    cpu_fps = len(jobs) * done / cpu  # what the same cores give when nothing else runs
    full = 12002
    print(f"simulator: {done} frames in {wall:.1f} s with {len(jobs)} worker(s)")
    print(f"  {fps:.1f} frames/s; {1000 * cpu / done:.1f} ms CPU per frame "
          f"({cpu_fps:.1f} frames/s on {len(jobs)} idle core(s)); "
          f"{capped} frame(s) hit the settle cap")
    print(f"  projected full dataset ({full} frames): {full / fps:.0f} s "
          f"= {full / fps / 60:.1f} min (idle cores: {full / cpu_fps / 60:.1f} min)")
    print(f"  {fps:.0f} x the real rig's 1 frame/s ({full / 3600:.1f} h there)")
    return 0


# --- model: decode time of each forward-model architecture ----------------------------


def bench_model(args=None) -> int:
    """`cablerepro bench model`: decode time of every architecture for one MOBBO batch of
    m = 200 candidates against one encoded I_t, on one CPU thread (median of repeated runs
    after a warm-up, all in this one run), and their ratios.  Default sizes, freshly
    initialised (the time does not depend on the weights), each also mirror-averaged
    (`models.MirrorAveraged`), one that predicts points also mirror-averaged as points;
    `--data CHECKPOINT` adds a trained checkpoint's row.  Target for the model the book
    uses: <= 25 ms."""
    batch = 200
    rows: list[tuple[str, torch.nn.Module]] = []
    for arch in ARCHITECTURES:
        torch.manual_seed(0)
        net = build_model(arch).eval()
        rows += [(arch, net), (f"{arch}, mirror-averaged", MirrorAveraged(net).eval())]
        if net.predicts_points:
            rows.append((f"{arch}, mirror-averaged as points",
                         MirrorAveraged(net, combine="points").eval()))
    path = getattr(args, "data", None) if args is not None else None
    if path:
        net, meta = load_checkpoint(path, device="cpu")
        rows.append((f"{meta['arch']} ({Path(path).name})", net))
    ms = {}
    for name, net in rows:
        n = decode_repeats(net, budget_s=20.0, most=200)  # a slow model fewer times
        ms[name] = 1e3 * time_decoder(net, batch=batch, repeats=n, threads=1, warmup=min(20, n))
    base = ms["paper"]
    print(f"decode of {batch} candidates against one code, 1 thread, median of up to 200 runs "
          "(about 20 s per model)")
    print(f"{'model':<34}{'params':>10}{'ms / 200':>10}{'x paper':>9}")
    for name, net in rows:
        print(f"{name:<34}{count_parameters(net):>10,}{ms[name]:>10.2f}{ms[name] / base:>9.1f}")
    print("target for the model the book uses: <= 25 ms (Ours plans 1000 trials x m = 200 in "
          "<= 30 s)")
    return 0


# --- train: the forward model (section II-A) ----------------------------------------------


def bench_train(args) -> int:
    """`cablerepro bench train`: time to a validation-loss plateau (the paper: about 5 min
    on a V100; the target here: under 10 min on 2 CPU cores), and the decoder's time for
    one MOBBO batch of m = 200 samples on one thread."""
    scale = get_scale(getattr(args, "scale", None) or "full", getattr(args, "seed", None))
    seed = scale.seed
    data = Path(args.data) if getattr(args, "data", None) else pipeline.existing_dataset(scale)
    if data is None or not data.exists():
        where = f" at {data}" if data is not None else ""
        print(f"no dataset{where}; make it with `cablerepro collect --scale {scale.name}` "
              f"(then pass it with --data PATH)", file=sys.stderr)
        return 1
    ds = dataset.load_dataset(data, scale=scale)
    train_pairs, val_pairs = ds.split(scale.n_val_pairs)
    model, rec = train.fit(train_pairs, val_pairs, scale, device="cpu", progress=True, seed=seed)
    with tempfile.TemporaryDirectory() as tmp:  # the save is part of what training costs
        save_checkpoint(model, Path(tmp) / "model.pt", scale=scale.to_dict(),
                        history=rec["history"])
    dec = time_decoder(model, batch=scale.m_samples, threads=1)
    print(f"scale            {scale.name}: {rec['n_train']} training, {rec['n_val']} "
          f"validation pairs")
    print(f"model            {count_parameters(model):,} parameters")
    print(f"device           cpu, {rec['threads']} threads")
    print(f"training time    {rec['seconds']:.1f} s to {rec['stopped']} "
          f"({len(rec['history'])} epochs, best at epoch {rec['best_epoch']}; "
          f"paper: ~300 s on a V100; target < 600 s)")
    print(f"best val loss    {rec['best_val_loss']:.6f} (MSE per pixel)")
    print(f"decoder          {dec * 1e3:.2f} ms per batch of {scale.m_samples} "
          f"(1 thread, inference mode; target well under 3 ms)")
    return 0


# --- mobbo: model vs sampler time in one MOBBO run (section V-C) ---------------------------


def _synthetic_frame(joints_deg, shape: tuple[int, int] = GRID_SHAPE) -> np.ndarray:
    """A plausible cable image for timing: a 250-mm curve from the end-effector onwards."""
    pts = joint_positions(joints_deg)
    p, heading = pts[-1], np.arctan2(*(pts[-1] - pts[-2])[::-1])
    s = np.linspace(0, 250, 60)
    ang = heading + 0.006 * s
    curve = p + np.cumsum(np.stack([np.cos(ang), np.sin(ang)], 1) * (s[1] - s[0]), axis=0)
    mask = np.zeros((CAMERA_H, CAMERA_W), np.uint8)
    px = np.round(mm_to_px(curve)).astype(np.int32)
    cv2.polylines(mask, [px], False, 255, thickness=4)
    return to_grid(dilate(mask), shape)


def _benchmark_model(scale: Scale, path: str | None = None) -> tuple[torch.nn.Module, str]:
    """The trained model at `path` or the one the book uses for `scale` when it has been
    made, else a freshly initialised ForwardModel (the timing does not depend on the weights);
    mirror-averaged where the scale's planners use it so (`models.for_planning`)."""
    if path is None:
        path = str(pipeline.existing_model(scale))
    how = f", {mirror_label(scale.mirror_average)}" if scale.mirror_average else ""
    if path is not None and Path(path).is_file():
        model, _ = load_checkpoint(path, device="cpu")
        which = f"trained checkpoint {path}{how}"
    else:
        torch.manual_seed(0)
        model = ForwardModel()
        which = f"freshly initialised ForwardModel{how} (no trained checkpoint at {path})"
    return for_planning(model, mirror_average=scale.mirror_average), which


def bench_mobbo(args) -> int:
    """`cablerepro bench mobbo`: the sampler alone (trivial objective) vs the real MOBBO run,
    side by side, and the model's share of the real run."""
    scale = get_scale(getattr(args, "scale", "full") or "full", getattr(args, "seed", None))
    n = 1000
    model, which = _benchmark_model(scale, getattr(args, "data", None))
    model.eval()
    jt, jn = np.array([10.0, -20.0, 30.0]), np.array([-30.0, 40.0, 10.0])
    jg = np.array([40.0, -30.0, 20.0])
    image_t, target = _synthetic_frame(jt), _synthetic_frame(jg)
    print(f"model: {which}; torch threads: {torch.get_num_threads()}; "
          f"optuna {optuna.__version__}; m = {scale.m_samples}; {n} trials")

    lo, hi = scale.bbo_range
    s_lo, s_hi = scale.sigma2_robot
    study = optimisers.open_study("sampler-alone", ["minimize", "maximize"], scale.seed,
                                  None)

    def trivial(trial):
        mu = [trial.suggest_int(f"mu{i + 1}", lo, hi) for i in range(optimisers.N_JOINTS)]
        s2 = trial.suggest_float("sigma2", s_lo, s_hi)
        return float(sum((a - b) ** 2 for a, b in zip(mu, jn, strict=True)) * 1e-4 + s2), s2

    t0, c0 = time.perf_counter(), time.thread_time()
    study.optimize(trivial, n_trials=n)
    alone, alone_cpu = time.perf_counter() - t0, time.thread_time() - c0
    problem = PlanProblem(image_t, jt, target, model=model)
    p = get_planner("ours", scale, n_trials=n).plan(problem, seed=scale.seed)
    q = p.meta
    rows = [("sampler alone (trivial objective)", alone, alone_cpu),
            ("real MOBBO run (Optuna loop)", q["study_seconds"], q["study_cpu_seconds"]),
            ("  of which model (objective)", q["model_seconds"], q["model_cpu_seconds"]),
            ("  of which Optuna sampler", q["sampler_seconds"], q["sampler_cpu_seconds"])]
    print(f"{'':36s}{'wall s':>9s}{'ms/trial':>10s}{'CPU s':>9s}{'ms/trial':>10s}")
    for name, w, c in rows:
        print(f"{name:36s}{w:9.2f}{w / n * 1e3:10.2f}{c:9.2f}{c / n * 1e3:10.2f}")
    for label, mt, st, sa in (("wall", q["model_seconds"], q["sampler_seconds"], alone),
                              ("CPU", q["model_cpu_seconds"], q["sampler_cpu_seconds"],
                               alone_cpu)):
        r1, r2 = mt / max(st, 1e-9), mt / max(sa, 1e-9)
        print(f"{label:4s}: model share of the run {mt / (mt + st):.1%}; model / sampler "
              f"{r1:.2f} (same run), {r2:.2f} (sampler alone); target <= 0.50: "
              f"{'met' if max(r1, r2) <= 0.5 else 'NOT met'}")
    print(f"torch threads while planning: {optimisers.PLAN_TORCH_THREADS}; timings on a shared machine "
          "vary, compare the rows of one run")
    return 0


# --- tpe: the planners' sampler against Optuna's own ----------------------------------------


def bench_tpe(args) -> int:
    """`cablerepro bench tpe`: `make_sampler`'s TPE against Optuna's `TPESampler`, same
    settings and seed, on the planners' search spaces (`optimisers.tpe.compare_samplers`)."""
    scale = get_scale(getattr(args, "scale", "full") or "full", getattr(args, "seed", None))
    n = 1000
    print(f"optuna {optuna.__version__}; {n} trials; seed {scale.seed}; "
          f"settings {optimisers.study.TPE_SETTINGS}")
    print(f"{'study':6s}{'Optuna ms/trial':>17s}{'cached ms/trial':>17s}{'ratio':>8s}  same trials")
    for name, (stock, cached, same) in optimisers.tpe.compare_samplers(
            n, scale.seed, optimisers.study.TPE_SETTINGS, scale.bbo_range,
            scale.sigma2_robot).items():
        print(f"{name:6s}{stock / n * 1e3:17.2f}{cached / n * 1e3:17.2f}{cached / stock:8.2f}  "
              f"{'yes' if same else 'NO'}")
    print("CPU seconds of this thread; the ratio is what compares on a shared machine")
    return 0


# --- evaluate: the robot experiment (section V-D) ------------------------------------------


def bench_evaluate(args) -> int:
    """Time a few full-scale episodes on all cores and project the 150-episode run."""
    scale = get_scale(args.scale, getattr(args, "seed", None))
    workers = args.workers or os.cpu_count() or 1
    n = max(workers, 2 * workers)
    model_path = args.data or pipeline.model(scale)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        experiment.evaluate(scale.replace(n_episodes=n), model_path, tmp, workers=workers, progress=False)
        dt = time.perf_counter() - t0
        df, _, _ = experiment.load_evaluation(tmp)
    per = df.groupby("method")["plan_s"].mean()
    print(f"{n} episodes x {len(paper.TABLE1_METHODS)} methods on {workers} workers: {dt:.1f} s")
    for m, s in per.items():
        print(f"  plan time per episode, {m}: {s:.2f} s")
    print(f"projected {scale.n_episodes} episodes: {dt / n * scale.n_episodes / 60:.1f} min "
          "(target: under 60 min)")
    return 0


# --- arm: the real rig's driver on the emulated bus (cablerepro.real) -----------------------


def bench_arm(args) -> int:
    """`cablerepro bench arm`: on the emulated Dynamixel bus (instant servos, 57600 baud, so
    a move is its bus traffic alone), the time of one move (`ArmDriver.move_to`: the
    hardware-error check, the goal's sync write, the polls) and of the hardware-error check
    alone (one sync read of Hardware Error Status), alternately in one run, and the check's
    share of a move; on the real rig a move also waits for the servos and the cable (1 s at
    the paper's 1 Hz)."""
    from .real.dynamixel import ArmDriver
    from .real.emulator import BusEmulator
    from .real.synthetic import EMULATED_DIRECTION, EMULATED_IDS, EMULATED_ZERO_TICKS, allowed_ticks

    n = getattr(args, "frames", None) or 100
    with BusEmulator(EMULATED_IDS, allowed=allowed_ticks(), instant=True,
                     start_ticks=dict(zip(EMULATED_IDS, EMULATED_ZERO_TICKS, strict=True))) as emu:
        arm = ArmDriver(emu.port, 57600, EMULATED_IDS, zero_ticks=EMULATED_ZERO_TICKS,
                        direction=EMULATED_DIRECTION, poll_s=0.0)
        arm.open()
        try:
            moves, checks = [], []
            for k in range(n):
                t0 = time.perf_counter()
                arm.move_to([10.0 * (k % 2), -5.0, 5.0], unit="deg")
                t1 = time.perf_counter()
                arm.latched_errors()
                moves.append(t1 - t0)
                checks.append(time.perf_counter() - t1)
        finally:
            arm.close()
    move, check = 1e3 * float(np.median(moves)), 1e3 * float(np.median(checks))
    print(f"emulated bus, 3 servos at 57600 baud, instant motion; median of {n} each, "
          "alternating")
    print(f"  a move (check, sync write, polls)   {move:7.2f} ms")
    print(f"  the hardware-error check alone      {check:7.2f} ms  ({check / move:.0%} of the "
          f"move)")
    # on the wire: the sync read (header 4, ID, length 2, instruction, address 2, length 2,
    # one byte per ID, CRC 2) and a 12-byte status packet per servo, 10 bits a byte
    ids = len(EMULATED_IDS)
    wire = (12 + ids + 12 * ids) * 10 / 57600 * 1e3
    print(f"  on a real bus: {12 + ids + 12 * ids} bytes, {wire:.1f} ms of wire time at 57600 "
          f"baud plus the USB adapter's latency (up to 16 ms at its default timer): at most "
          f"{(wire + 16) / 1e3:.1%} of the rig's 1 s cadence")
    return 0


# --- simplan: BBO and Ours on the simulator (cablerepro.optimisers.simulated) --------------


def bench_simplan(args) -> int:
    """`cablerepro bench simplan`: ``bbo_sim`` and ``ours_sim`` planning one full-scale
    episode (``sim_trials`` trials of ``m_sim`` rollouts each) with each objective, one
    after the other in this process: rollouts per second, seconds per plan, the sampler's
    share, and the projected wall time of the method-or-model run
    (`studies.method_or_model`: five plans on the simulator and two short ones on the
    model per episode) on the given workers."""
    from .studies import method_or_model

    scale = get_scale(getattr(args, "scale", None) or "full", getattr(args, "seed", None))
    workers = getattr(args, "workers", None) or os.cpu_count() or 1
    rig = make_rig(f"sim:{scale.sim_noise}")
    ep = episodes.make_episode(rig, scale, 0)
    problem = PlanProblem(ep.image_t, ep.joints_t, ep.image_target, rig=rig, snapshot=ep.snapshot)
    print(f"one episode, {scale.sim_trials} trials x {scale.m_sim} rollouts per plan "
          f"(scale {scale.name}), {scale.sim_noise} noise, 1 process")
    print(f"{'planner':16s}{'rollouts':>10s}{'s / plan':>10s}{'rollouts/s':>12s}"
          f"{'ms / rollout':>14s}{'sampler s':>11s}")
    per_rollout = []
    for objective in optimisers.OBJECTIVES:
        for name in optimisers.SIM_METHODS:
            t0 = time.perf_counter()
            p = get_planner(name, scale, objective=objective).plan(
                problem, seed=episodes.episode_seed(scale.seed, 0, 11))
            dt = time.perf_counter() - t0
            n = p.meta["rollouts"]
            per_rollout.append(dt / n)
            print(f"{name + ', ' + objective:16s}{n:>10d}{dt:>10.1f}{n / dt:>12.1f}"
                  f"{1e3 * p.meta['model_seconds'] / n:>14.1f}{p.meta['sampler_seconds']:>11.2f}")
    # an episode: its random steps, the plans on the simulator and one execution per plan
    plans = sum(method_or_model.TABLE_ROWS[m][1] == "simulator"
                for m in method_or_model.RUN_METHODS)
    moves = scale.episode_steps + plans * (scale.sim_trials * scale.m_sim + 1) + len(
        method_or_model.RUN_METHODS)
    episode = moves * float(np.mean(per_rollout))
    n_ep = method_or_model.n_run_episodes(scale)
    print(f"projected method-or-model run: {episode:.0f} s an episode ({plans} plans on the "
          f"simulator, its moves and executions), {n_ep} episodes on {workers} workers: "
          f"{episode * n_ep / workers / 60:.1f} min (target: at most 25 min on 2 workers)")
    return 0


# --- sweep: the Dask grid (cablerepro.sweep) -------------------------------------------------

#: The grid the sweep's tests run (tests/test_sweep.py): deliberately tiny quick-scale cells.
SWEEP_TINY = get_scale("quick").replace(n_chains=1, frames_per_chain=12, n_val_pairs=3, epochs=1,
                                        patience=1, n_trials=4, m_samples=4, grad_steps=2,
                                        n_episodes=2)
SWEEP_AXES = {"sim_noise": ("zero", "default"), "train_seeds": (0, 1)}
#: Known full-scale figures on this project's 2-core machine: collection of the dataset
#: (`bench sim`), training one model (`bench train`), the whole robot experiment of 150 episodes
#: with floors, oracle and ablation (`bench evaluate`), each in minutes of wall time on 2 cores.
FULL_MINUTES = {"collect": 2.5, "train": 1.0, "evaluate": 50.0}
FULL_CORES = 2
#: The planners' share of the evaluation's compute when no committed evaluation tells it
#: (from data/results at the time of writing: plan seconds of gradient, BBO and Ours against
#: those of the oracle).
PLANNERS_SHARE = 0.84


def _planners_share() -> tuple[float, str]:
    """The planners' share of a full evaluation's plan time, from the committed evaluation."""
    from . import paths

    try:
        folder = pipeline.existing_evaluation(get_scale("full"))
        if folder.parent != paths.RESULTS or not folder.exists():
            raise FileNotFoundError(folder)
        df, _, _ = experiment.load_evaluation(folder)
    except (FileNotFoundError, ValueError):
        return PLANNERS_SHARE, "assumed"
    per = df.groupby("method")["plan_s"].sum()
    planners = float(per.reindex(list(paper.TABLE1_METHODS)).sum())
    return planners / (planners + float(per.get("oracle", 0.0))), f"from {folder.name}"


def sweep_estimate(n_episodes: int = 150, seeds_per_dataset: int = 1,
                   episode_values_per_model: int = 1, planners_share: float = PLANNERS_SHARE
                   ) -> dict[str, float]:
    """Core-minutes of one full-scale sweep cell: its share of the dataset and the model (shared
    by the cells that differ only in training seed / number of episodes) and its evaluation
    (the planners only, on `n_episodes`)."""
    collect = FULL_MINUTES["collect"] * FULL_CORES / (seeds_per_dataset * episode_values_per_model)
    train = FULL_MINUTES["train"] * FULL_CORES / episode_values_per_model
    evaluate = FULL_MINUTES["evaluate"] * FULL_CORES * planners_share * n_episodes / 150
    return {"collect": collect, "train": train, "evaluate": evaluate,
            "total": collect + train + evaluate}


def _warm_worker() -> None:
    """Import what a sweep task imports (torch, the package), once per worker process."""
    from . import experiment, pipeline, train  # noqa: F401


def bench_sweep(args) -> int:
    """`cablerepro bench sweep`: wall time of a 2-noise x 2-seed sweep on a local cluster of 1
    and of 2 workers (each from an empty cache, the cluster's start timed apart), and the
    estimated cost of a full-scale cell.  `--grid tiny` (default) is the tests' grid of tiny
    cells; `--grid quick` the quick scale's own cells."""
    from . import sweep

    grid = getattr(args, "grid", None) or "tiny"
    base = SWEEP_TINY if grid == "tiny" else get_scale("quick", getattr(args, "seed", None))
    cells = sweep.grid(base, sim_noise=SWEEP_AXES["sim_noise"],
                       train_seeds=SWEEP_AXES["train_seeds"])
    max_workers = getattr(args, "workers", None) or 2
    print(f"sweep of {len(cells)} {grid} cells ({len({c.dataset_name for c in cells})} datasets, "
          f"{len({c.model_name for c in cells})} models; {base.n_pairs} pairs, {base.n_episodes} "
          f"episodes, {base.n_trials} trials each) on {os.cpu_count()} cores")
    walls = {}
    for n in range(1, max_workers + 1):
        with tempfile.TemporaryDirectory() as tmp:
            old = os.environ.get("CABLEREPRO_CACHE")
            os.environ["CABLEREPRO_CACHE"] = tmp
            try:
                t0 = time.perf_counter()
                with sweep.connect(n_workers=n) as client:
                    client.run(_warm_worker)
                    start = time.perf_counter() - t0
                    t1 = time.perf_counter()
                    result = sweep.run(cells, client=client, write=False)
                    walls[n] = time.perf_counter() - t1
            finally:
                if old is None:
                    os.environ.pop("CABLEREPRO_CACHE", None)
                else:
                    os.environ["CABLEREPRO_CACHE"] = old
        assert len(result.computed) == len(cells)
        print(f"  {n} worker(s): cluster start and imports {start:.1f} s, sweep {walls[n]:.1f} s "
              f"({walls[n] / len(cells):.1f} s per cell; x{walls[1] / walls[n]:.2f} of 1 worker)")
    share, where = _planners_share()
    one = sweep_estimate(planners_share=share)
    grid9 = sweep_estimate(seeds_per_dataset=3, planners_share=share)
    print(f"full-scale cell (150 episodes; known figures on {FULL_CORES} cores: collection "
          f"{FULL_MINUTES['collect']} min, training {FULL_MINUTES['train']} min per model, "
          f"evaluation {FULL_MINUTES['evaluate']} min of which the planners are {share:.0%}, {where}):")
    chain = 2 * FULL_MINUTES["collect"] + FULL_MINUTES["train"] + one["evaluate"]
    print(f"  one cell alone: {one['total']:.0f} core-min (collection {one['collect']:.0f}, "
          f"training {one['train']:.0f}, planners' evaluation {one['evaluate']:.0f}); its tasks "
          f"run one after another, each in one worker process: ~{chain:.0f} min wall however "
          "many workers")
    print(f"  a 3-noise x 3-seed grid (a dataset per noise level): {grid9['total']:.0f} core-min "
          f"per cell, {9 * grid9['total'] / 60:.1f} core-h for the 9 cells: "
          f"~{9 * grid9['total'] / FULL_CORES / 60:.1f} h on {FULL_CORES} workers, "
          f"~{chain / 60:.1f} h on 9 or more")
    return 0


BENCHMARKS = {
    "sim": (bench_sim, "simulator frames per second, and the ratio to the real rig's 1 frame/s"),
    "model": (bench_model, "forward-model decode ms per batch of 200 on one thread, per architecture"),
    "train": (bench_train, "full-scale training time to a validation-loss plateau"),
    "mobbo": (bench_mobbo, "model time vs Optuna sampler time in one 1000-trial MOBBO run"),
    "tpe": (bench_tpe, "the planners' TPE sampler against Optuna's own: ms per trial, same trials"),
    "evaluate": (bench_evaluate, "time of the robot experiment, all methods"),
    "arm": (bench_arm, "the real rig's move on the emulated bus, and its hardware-error check"),
    "simplan": (bench_simplan, "rollouts per second and seconds per plan of bbo_sim and ours_sim"),
    "sweep": (bench_sweep, "a 2 x 2 Dask sweep on 1 and 2 workers; cost of a full-scale cell"),
}
