"""The Fig. 2 study: forward-model variants trained (or loaded) on one split and measured
side by side, into one JSON file of sections (`data/results/model-ablation-full.json`).

Each row: what changed, validation MSE and its ratios to the simulator's noise floor and to
the mean image, training time, decode time of a planning batch on one thread, and block
artefacts; a rerun keeps the rows already measured from the same checkpoint or training
recipe (`recipe_key`).  `architecture_choice` applies the book's rule (the most accurate
model within the decode budget) and `pairs_to_reach` reads a data-scaling curve;
`cablerepro ablation` (the command) builds its variants with `variants_for`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

from .. import models, store, train
from ..config import MODEL_FIELDS, Scale
from ..models import (
    Ensemble,
    KinConfig,
    block_artefact_ratio,
    decode_repeats,
    for_planning,
    load_checkpoint,
    recipe,
    time_decoder,
)
from .floors import noise_floor_mse, unseen_state_floor


def recipe_key(scale: Scale) -> str:
    """What makes a trained row: the short hash of the model key's values of `scale`
    (`models.key_values` of `config.MODEL_FIELDS`, without the simulator's part)."""
    return models.scale_key(scale, MODEL_FIELDS)


def ablation_variants() -> list[dict]:
    """The screen of forward-model variants on the Fig. 2 page: name, what changed against
    "kin", the Scale changes ("scale"), the changes to the variant's architecture's recipe
    ("recipe") and the model configuration."""
    return [
        {"variant": "paper", "change": "the paper's architecture: CNN encoder, FC join, patch "
         "decoder; Adam at a constant rate, early stop", "scale": {"model_arch": "paper"},
         "config": None},
        {"variant": "kin", "change": "chosen: I_t's features once per plan, the arm's kinematics "
         "drawn as maps, FiLM head, mirrored pairs, cosine schedule", "scale": {}, "config": None},
        {"variant": "kin, no mirror", "change": "without the mirrored pairs",
         "recipe": {"mirror": False}, "config": None},
        {"variant": "kin, no arm maps", "change": "without the kinematic maps (joints by FiLM "
         "only)", "scale": {}, "config": KinConfig(draw_arm=False)},
        {"variant": "kin, constant lr", "change": "a constant learning rate of 1e-3 instead of "
         "the cosine schedule", "recipe": {"schedule": "constant", "lr": 1e-3},
         "config": None},
        {"variant": "kin, 1 block", "change": "one FiLM block in the head instead of two",
         "scale": {}, "config": KinConfig(head_blocks=1)},
    ]


def parse_checkpoints(items: list[str]) -> list[tuple[str, list[Path]]]:
    """`ARCH[, LABEL]=PATH[,PATH...]` items -> (row name, files): one file makes the row ARCH
    (or "ARCH, LABEL": an earlier design of the architecture beside its current one), several
    the row "ARCH, ensemble of N" (their `models.Ensemble`); a clear error for a bad item, an
    unknown architecture, a row named twice or a missing file."""
    out: list[tuple[str, list[Path]]] = []
    for item in items:
        head, sep, given = item.partition("=")
        arch, comma, label = (x.strip() for x in head.partition(","))
        given = given.split(",") if given else []
        if not sep or not arch or not given or not all(given) or comma and not label:
            raise ValueError(f"--checkpoint takes ARCH[, LABEL]=PATH[,PATH...], got {item!r}")
        files = [Path(f) for f in given]
        if arch not in models.ARCHITECTURES:
            raise ValueError(f"--checkpoint {item!r}: unknown architecture {arch!r}; "
                             f"choose one of {sorted(models.ARCHITECTURES)}")
        if label and len(files) > 1:
            raise ValueError(f"--checkpoint {item!r}: a labelled row takes one file")
        name = (f"{arch}, {label}" if label else arch if len(files) == 1
                else f"{arch}, ensemble of {len(files)}")
        if name in {n for n, _ in out}:
            raise ValueError(f"--checkpoint names the row {name!r} twice")
        for f in files:
            if not f.is_file():
                raise ValueError(f"--checkpoint {item!r}: no file at {f}")
        out.append((name, files))
    return out


def checkpoint_rows(checkpoints: list[tuple[str, list[Path]]]) -> list[dict]:
    """The variants that measure the checkpoints of `parse_checkpoints`."""
    rows = []
    for name, files in checkpoints:
        arch, _, label = name.partition(", ")
        change = (models.get(arch).description if len(files) == 1 and not label
                  else f"an earlier design of {arch} ({label}): {files[0].name}"
                  if len(files) == 1 else
                  f"the mean prediction of {len(files)} {arch} models trained alike (other "
                  f"seeds): {', '.join(f.name for f in files)}")
        rows.append({"variant": name, "change": change,
                     "checkpoint": str(files[0]) if len(files) == 1 else [str(f) for f in files]})
    return rows


def mirror_rows(variants: list[dict] | None, archs: list[str],
                points: list[str] | None = None) -> list[dict] | None:
    """`variants` and, after each row of an architecture in `archs`, the same made
    mirror-averaged (`models.MirrorAveraged`), and after each of one in `points`, the same
    mirror-averaged as points (`combine="points"`); a clear error for an architecture that
    has no row, or whose model predicts images where `points` names it."""
    points = list(points or [])
    if not archs and not points:
        return variants
    have = [v["variant"] for v in variants or []]
    for flag, named in (("--mirror-average", archs), ("--mirror-points", points)):
        missing = [a for a in named if a not in {h.split(",")[0] for h in have}]
        if missing:
            raise ValueError(f"{flag} {' '.join(missing)}: no such row; it averages rows given "
                             f"by --checkpoint or --arch ({', '.join(have) or 'none given'})")
    images = [a for a in points if not getattr(models.get(a).model, "predicts_points", False)]
    if images:
        raise ValueError(f"--mirror-points {' '.join(images)}: that architecture predicts "
                         "images, not points; use --mirror-average")
    out = []
    for v in variants:
        out.append(v)
        arch = v["variant"].split(",")[0]
        if arch in archs:
            out.append({**v, "variant": f"{v['variant']}, mirror-averaged", "mirror_average": True,
                        "change": f"{v['variant']}'s weights, each prediction averaged with the "
                        "mirror of its prediction for the mirrored pair (the rig's symmetry, "
                        "exact; twice the decode)"})
        if arch in points:
            out.append({**v, "variant": f"{v['variant']}, mirror-averaged as points",
                        "mirror_average": "points",
                        "change": f"{v['variant']}'s weights, each predicted chain averaged with "
                        "the mirror of its chain for the mirrored pair and drawn once, spread "
                        "by the two chains' distance (exact symmetry; twice the dynamics, one "
                        "drawing)"})
    return out


def variants_for(checkpoints: list[str] | None = None, archs: list[str] | None = None,
                 mirror_average: list[str] | None = None,
                 mirror_points: list[str] | None = None) -> list[dict] | None:
    """The rows `cablerepro ablation` measures: the checkpoints named (ARCH=PATH[,PATH...])
    or the architectures named, trained at their default sizes, each of `mirror_average`'s
    also mirror-averaged, each of `mirror_points`'s also mirror-averaged as points; None
    (the screen, `ablation_variants`) when neither is named."""
    parsed = parse_checkpoints(checkpoints or [])
    if parsed and archs:
        raise ValueError("give --checkpoint or --arch, not both")
    variants = None
    if parsed:
        variants = checkpoint_rows(parsed)
    elif archs:
        variants = [{"variant": a, "change": models.get(a).description,
                     "scale": {"model_arch": a}, "config": None} for a in archs]
    return mirror_rows(variants, mirror_average or [], mirror_points)


def checkpoint_batch(meta: dict) -> int | None:
    """The minibatch size a checkpoint was trained at: as its training record says, else
    from its stored scale (a recipe's batch, also in the flat form ``<arch>_batch`` a scale
    may be stored in, else `batch_size`); None when it holds neither."""
    recorded = (meta.get("extra") or {}).get("batch")
    if recorded is not None:
        return recorded
    sc = meta.get("scale") or {}
    arch = meta.get("arch")
    own = ((sc.get("recipes") or {}).get(arch) or {}).get("batch", sc.get(f"{arch}_batch"))
    return own if own is not None else sc.get("batch_size")


def mean_image_mse(train_pairs: train.PairsLike, val_pairs: train.PairsLike) -> float:
    """MSE of predicting the training set's mean next image for every validation pair."""
    mean = train_pairs.image_next.mean(axis=0, dtype=np.float64)
    return float(np.mean((val_pairs.image_next - mean) ** 2))


def _validation_predictions(model: torch.nn.Module, val_pairs: train.PairsLike) -> np.ndarray:
    img_t, jt, jn, _ = train.tensors(val_pairs, torch.device("cpu"))
    model = model.to("cpu").eval()
    with torch.inference_mode():
        return torch.cat([model(img_t[i:i + train.EVAL_BATCH], jt[i:i + train.EVAL_BATCH],
                                jn[i:i + train.EVAL_BATCH], check=False)
                          for i in range(0, len(img_t), train.EVAL_BATCH)]).numpy()


def _take(pairs, index: np.ndarray):
    """The pairs at `index` (every field of the dataclass)."""
    return dataclasses.replace(pairs, **{f.name: None if getattr(pairs, f.name) is None
                                         else getattr(pairs, f.name)[index]
                                         for f in dataclasses.fields(pairs)})


#: Validation pairs whose predictions the Fig. 2 page shows for every row of a table.
EXAMPLE_PAIRS = 8


def example_index(n_val: int) -> np.ndarray:
    """The validation pairs shown for every row: `EXAMPLE_PAIRS` spread evenly over them."""
    return np.unique(np.linspace(0, n_val - 1, min(EXAMPLE_PAIRS, n_val)).round().astype(int))


def examples_path(out_path: str | Path, section: str | None) -> Path:
    """The file beside the ablation table holding a section's example predictions."""
    out_path = Path(out_path)
    return out_path.with_name(f"{out_path.stem}-examples-{section or 'top'}.npz")


def read_examples(path: str | Path, settings: dict | None = None) -> tuple[dict, dict]:
    """(arrays, meta) of an examples file: "image_t", "image_next" and "index" of the pairs
    and one prediction array per row, meta["variants"] naming each row's array; empty for a
    missing or unreadable file and for one measured with other `settings`."""
    try:
        arrays, meta = store.load_npz(path)
    except (OSError, ValueError, KeyError):
        return {}, {}
    if settings is not None and meta.get("settings") != settings:
        return {}, {}
    return arrays, meta


def write_example(path: Path, settings: dict, val_pairs, index: np.ndarray, variant: str,
                  pred: np.ndarray) -> None:
    """Add (or replace) one row's predictions (n, H, W) of the pairs `index` to the examples
    file of a table measured with `settings`."""
    arrays, meta = read_examples(path, settings)
    names = dict(meta.get("variants", {}))
    name = names.get(variant, f"pred_{len(names):02d}")
    names[variant] = name
    arrays.update({"image_t": val_pairs.image_t[index], "image_next": val_pairs.image_next[index],
                   "index": index, name: np.asarray(pred, dtype=np.float16)})
    store.save_npz(path, arrays, {"settings": settings, "variants": names})


def ablation(scale: Scale, data_path: str | Path, out_path: str | Path, *,
             kin_epochs: int | None = None, variants: list[dict] | None = None,
             floor: float | None = None, seed: int = 0, progress: bool = False,
             n_train: int | None = None, threads: int | None = None,
             section: str | None = None, extra_data: str | Path | None = None) -> Path:
    """Train each variant on the same split and write a JSON table to `out_path`: per
    variant, what changed, validation MSE, its ratio to the simulator's noise floor
    (`floors.noise_floor_mse`, None where the floor is 0) and to the mean image,
    training seconds, decode ms for a batch of 200 candidates on one thread (and its ratio
    to the paper architecture's in the same run, where the table has one) and the block
    artefact ratios of its validation predictions across the paper's 7 x 8 cells and across
    2 x 2 sub-pixels (`models.block_artefact_ratio`).  A variant with a "checkpoint" (a file
    from `cablerepro train` on the same split, checked by its data key) is measured, not
    trained; its row names the file and its SHA-256.  A "checkpoint" that is a list of files
    is measured as their `models.Ensemble` (its training seconds the members' sum).  A
    variant with "mirror_average" true is measured as `models.MirrorAveraged` of the trained
    or loaded model (decode time included).

    Every row's predictions of the same `EXAMPLE_PAIRS` validation pairs go into the file
    beside the table (`examples_path`, read by `read_examples`), so that the page can show
    what each architecture draws.  The table sits at the top of the file, or under
    `section` (the file's other parts are kept either way).  Rewritten after every
    variant; a rerun keeps the rows already measured for the same settings from the same
    checkpoint or training recipe (an interrupted run resumes; a changed recipe or
    checkpoint is measured again).  `n_train` keeps only the first that many training pairs
    (for a data-scaling curve); `extra_data`, a further
    collection from other seeds (`pipeline.extra_dataset`), appends all its pairs to the
    training pairs first, so a curve can pass the dataset's own size on the same
    validation pairs."""
    from ..dataset import load_dataset

    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    base = load_dataset(data_path, scale=scale)
    train_pairs, val_pairs = base.split(scale.n_val_pairs)
    if extra_data is not None:
        more = load_dataset(extra_data)
        if more.meta.get("seed") == base.meta.get("seed"):
            raise ValueError(f"extra_data {extra_data} was collected with the dataset's own seed "
                             f"({base.meta.get('seed')}): its chains would repeat the dataset's, "
                             "validation pairs included")
        mine, theirs = (d.meta.get("collection", {}).get("sim_noise") for d in (base, more))
        if mine != theirs or more.meta.get("rig") != base.meta.get("rig"):
            raise ValueError(f"extra_data {extra_data} comes from rig {more.meta.get('rig')!r} "
                             f"at noise {theirs!r}, the dataset from {base.meta.get('rig')!r} at "
                             f"{mine!r}: a curve must not mix them")
        added = more.take(more.pairs())
        train_pairs = dataclasses.replace(train_pairs, **{
            f.name: np.concatenate([getattr(train_pairs, f.name), getattr(added, f.name)])
            for f in dataclasses.fields(train_pairs)})
    if n_train is not None:
        if not 1 <= n_train <= len(train_pairs.image_t):
            raise ValueError(f"n_train must be in [1, {len(train_pairs.image_t)}], got {n_train}")
        train_pairs = dataclasses.replace(train_pairs, **{
            f.name: getattr(train_pairs, f.name)[:n_train] for f in dataclasses.fields(train_pairs)})
    if kin_epochs is not None:
        scale = scale.with_recipe("kin", epochs=kin_epochs)
    if floor is None:
        floor = noise_floor_mse(scale.sim_noise, seed=scale.seed)
    mean_mse = mean_image_mse(train_pairs, val_pairs)
    data_key = train.pairs_key(train_pairs, val_pairs)
    # val_key names the validation pairs alone: points of one scaling curve share it
    settings = {"scale": scale.name, "data_key": data_key, "val_key": train.arrays_key(val_pairs),
                "sim_noise": scale.sim_noise,
                "kin_epochs": recipe(scale.replace(model_arch="kin")).epochs, "seed": seed,
                "n_train": len(train_pairs.image_t), "n_val": len(val_pairs.image_t)}

    ex_path, ex_index = examples_path(out_path, section), example_index(len(val_pairs.image_t))
    have_examples = set(read_examples(ex_path, settings)[1].get("variants", {}))

    def read_whole() -> dict:
        try:
            whole = json.loads(out_path.read_text()) if out_path.exists() else {}
        except ValueError:
            return {}
        return whole if isinstance(whole, dict) else {}

    whole = read_whole()
    old = whole if section is None else whole.get(section, {})
    done: dict[str, dict] = {}
    if isinstance(old, dict) and old.get("settings") == settings:
        done = {r["variant"]: r for r in old.get("rows", []) if isinstance(r, dict) and "variant" in r}

    def write(rows: list[dict]) -> None:
        # the file as it is now: another section may have been written while this one trained
        whole = read_whole()
        table = {"settings": settings, "floor_mse": floor, "mean_image_mse": mean_mse, "rows": rows}
        if section is None:
            merged = {**table, **{k: v for k, v in whole.items() if k not in table}}
        else:
            merged = {**whole, section: table}
        store.atomic_write_json(out_path, merged, sort_keys=False)

    rows = []
    last = None  # (what made it, model, record, history, source): a mirror-averaged row reuses it
    for v in variants or ablation_variants():
        # what makes the row: the checkpoint's bytes, or the training recipe (the model key
        # of the variant's scale, and its model configuration where it names one); a row
        # made otherwise is measured again, not reused
        files = ([Path(v["checkpoint"])] if isinstance(v.get("checkpoint"), (str, Path))
                 else [Path(f) for f in v.get("checkpoint") or []])
        vs = scale.replace(**v.get("scale", {}))
        if v.get("recipe"):
            vs = vs.with_recipe(vs.model_arch, **v["recipe"])
        if files:
            shas = [store.sha256(f) for f in files]
            made_by = {"checkpoint_sha256": shas[0] if len(shas) == 1 else shas}
        else:
            made_by = {"recipe": recipe_key(vs)}
        config = v["config"].to_dict() if v.get("config") is not None else None
        weights = (made_by, config)  # the same weights, mirror-averaged or not
        mirrored = v.get("mirror_average") or False  # True, "points" (as points) or False
        made_by = {**made_by, "mirror_average": mirrored}
        old_row = done.get(v["variant"])
        if (old_row is not None and all(old_row.get(k, val) == val for k, val in made_by.items())
                and (config is None or old_row.get("config") == config)):
            rows.append(old_row)
            if files and v["variant"] not in have_examples:  # measured before they were kept
                loaded = [load_checkpoint(f, expect_data_key=data_key, device="cpu")[0]
                          for f in files]
                model = loaded[0] if len(loaded) == 1 else Ensemble(loaded)
                model = for_planning(model, mirror_average=mirrored)
                write_example(ex_path, settings, val_pairs, ex_index, v["variant"],
                              _validation_predictions(model, _take(val_pairs, ex_index))[:, 0])
            continue
        if last is not None and last[0] == weights:  # loaded or trained for the row before
            model, rec, history, source = last[1:]
        elif files:
            loaded = [load_checkpoint(f, expect_data_key=data_key, device="cpu") for f in files]
            model = loaded[0][0] if len(loaded) == 1 else Ensemble([m for m, _ in loaded])
            meta = loaded[0][1]
            history, extra = meta["history"], meta["extra"]
            seconds = [m_["extra"].get("seconds") for _, m_ in loaded]
            rec = {"seconds": None if None in seconds else sum(seconds),  # all members' training
                   "best_epoch": extra.get("best_epoch") if len(loaded) == 1 else None,
                   "threads": extra.get("threads"), "batch": checkpoint_batch(meta)}
            source = {"checkpoint": " + ".join(f.name for f in files)}
        else:
            model, rec = train.fit(train_pairs, val_pairs, vs, model_config=v.get("config"),
                             progress=progress, seed=seed, device="cpu", threads=threads)
            history, source = rec["history"], {}
        last = (weights, model, rec, history, source)
        if mirrored:  # the trained weights, averaged with their own mirror image at use
            model = for_planning(model, mirror_average=mirrored)
        pred = _validation_predictions(model, val_pairs)
        write_example(ex_path, settings, val_pairs, ex_index, v["variant"], pred[ex_index, 0])
        # a checkpoint's (or a mirror-averaged model's) MSE from the same predictions (one
        # pass over the validation set); a trained model's from its training record
        mse = rec["best_val_loss"] if "best_val_loss" in rec and not mirrored else float(
            np.mean((pred[:, 0].astype(np.float64) - val_pairs.image_next) ** 2))
        rows.append({
            "variant": v["variant"], "change": v["change"], "arch": model.arch, **source, **made_by,
            "config": model.config.to_dict(), "val_mse": mse,
            "ratio_to_floor": mse / floor if floor > 0 else None,
            "ratio_to_mean_image": mse / mean_mse, "train_seconds": rec["seconds"],
            "epochs": len(history), "best_epoch": rec["best_epoch"], "batch": rec["batch"],
            "train_mse_last": history[-1]["train_loss"] if history else None,
            "threads": rec["threads"],
            "decode_ms_per_200": 1e3 * time_decoder(model, batch=200, repeats=(n := decode_repeats(model)),
                                                    threads=1, warmup=min(20, n)),
            "block_artefact_ratio_7x8": block_artefact_ratio(pred, (7, 8)),
            "block_artefact_ratio_2x2": block_artefact_ratio(pred, (2, 2)),
        })
        write(rows)
    paper = [r["decode_ms_per_200"] for r in rows if r["arch"] == "paper"]
    for r in rows:  # decode times are only comparable within one run on one machine
        r["decode_x_paper"] = r["decode_ms_per_200"] / paper[0] if paper else None
    write(rows)
    return out_path


def record_unseen_floor(out_path: str | Path, section: str = "unseen-state", *,
                        sigmas_deg=(0.0, 0.25, 0.5, 1.0, 2.0), n_states: int = 40,
                        repeats: int = 8, seed: int = 0) -> Path:
    """Write `floors.unseen_state_floor` into the ablation file under `section` (the
    file's other parts are kept): what the cable's state that I_t does not show costs a
    model, beside the noise floor."""
    out_path = Path(out_path)
    rows = unseen_state_floor(sigmas_deg, n_states=n_states, repeats=repeats, seed=seed)
    try:
        whole = json.loads(out_path.read_text()) if out_path.exists() else {}
    except ValueError:
        whole = {}
    whole = whole if isinstance(whole, dict) else {}
    whole[section] = {"settings": {"n_states": n_states, "repeats": repeats, "seed": seed,
                                   "noise": "zero"}, "rows": rows}
    store.atomic_write_json(out_path, whole, sort_keys=False)
    return out_path


#: The project's bars for the forward model: validation MSE at paper-scale data, and the time
#: to decode a planning batch of 200 candidates on one CPU thread (Ours, 1000 trials, in 30 s).
BARS = {"val_mse": 0.0060, "decode_ms": 25.0}


def architecture_choice(rows: list[dict], bars: dict | None = None) -> dict:
    """Which of the measured architectures (`ablation` rows: variant, val_mse,
    decode_ms_per_200) meet the bars, and which the book should use: the most accurate one
    within the decode budget.  Returns most_accurate, in_budget, accurate (within the MSE
    bar), met_both, best_in_budget (None when none is fast enough) and a sentence."""
    bars = {**BARS, **(bars or {})}
    if not rows:
        raise ValueError("architecture_choice needs at least one measured architecture")
    by = {r["variant"]: r for r in rows}
    most_accurate = min(by, key=lambda v: by[v]["val_mse"])
    in_budget = [v for v, r in by.items() if r["decode_ms_per_200"] <= bars["decode_ms"]]
    accurate = [v for v, r in by.items() if r["val_mse"] <= bars["val_mse"]]
    met_both = [v for v in in_budget if v in accurate]
    best_in_budget = min(in_budget, key=lambda v: by[v]["val_mse"]) if in_budget else None
    def named(variants: list[str]) -> str:  # row names hold commas: quote each
        q = [f'"{v}"' for v in variants]
        return q[0] if len(q) == 1 else f"{', '.join(q[:-1])} and {q[-1]}"

    one = {True: ("meets", "reaches", "decodes"), False: ("meet", "reach", "decode")}
    if met_both:
        sentence = f"**{named(met_both)} {one[len(met_both) == 1][0]} both bars**"
    elif accurate:
        _, reach, decode = one[len(accurate) == 1]
        sentence = (f"**no architecture meets both bars**: {named(accurate)} {reach} the "
                    f"accuracy bar but {decode} too slowly to plan with")
    else:
        best = by[most_accurate]
        sentence = (f"**no architecture reaches the accuracy bar**, let alone both: the most "
                    f"accurate, \"{most_accurate}\", is {best['val_mse'] / bars['val_mse']:.2f} times "
                    f"the bar and {best['decode_ms_per_200'] / bars['decode_ms']:.0f} times the "
                    "decode budget")
    return {"most_accurate": most_accurate, "in_budget": in_budget, "accurate": accurate,
            "met_both": met_both, "best_in_budget": best_in_budget, "sentence": sentence}


def pairs_to_reach(n_train, val_mse, target: float = BARS["val_mse"]) -> dict:
    """Where a data-scaling curve heads: from its last two points (training pairs, validation
    MSE), the local power law MSE ∝ n^slope and the pairs that would reach `target` if that
    rate held.  Returns slope, the percent gain of the last step, the step's factor in pairs,
    and pairs (the last n when it is already at or below `target`; inf when the last step
    bought nothing, so more data alone would not get there at that rate)."""
    n = np.asarray(n_train, dtype=np.float64)
    mse = np.asarray(val_mse, dtype=np.float64)
    if n.ndim != 1 or n.shape != mse.shape or len(n) < 2:
        raise ValueError("pairs_to_reach needs at least two (n_train, val_mse) points of equal "
                         f"length, got shapes {n.shape} and {mse.shape}")
    if not (np.all(np.isfinite(n)) and np.all(n > 0) and np.all(np.isfinite(mse))
            and np.all(mse > 0)) or not target > 0:
        raise ValueError("pairs_to_reach takes positive finite pair counts, MSEs and target")
    order = np.argsort(n)
    n, mse = n[order], mse[order]
    if n[-2] == n[-1]:
        raise ValueError(f"the last two points have the same number of pairs ({n[-1]:.0f})")
    slope = float(np.log(mse[-1] / mse[-2]) / np.log(n[-1] / n[-2]))
    if mse[-1] <= target:
        pairs = float(n[-1])
    elif slope >= 0:
        pairs = float("inf")
    else:
        pairs = float(n[-1] * (target / mse[-1]) ** (1.0 / slope))
    return {"slope": slope, "gain_last_pct": float(100 * (1 - mse[-1] / mse[-2])),
            "step_factor": float(n[-1] / n[-2]), "pairs": pairs}
