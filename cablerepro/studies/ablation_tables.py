"""The readings of the ablation file (`data/results/model-ablation-full.json`, written by
`studies.ablation`) that the Fig. 2 page shows: what the unseen state costs, the spread over
training seeds, what a change of training recipe bought, and the scaling curves with the
collection each point was measured on.

Each function takes the file's dict and returns a table (pandas) or plain numbers; the page
words and plots them.  A section that is missing gives None (or an empty table), never an
error: the file grows one section at a time.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .. import imaging

if TYPE_CHECKING:
    import pandas as pd

#: The collection the book's models were trained on; later collections (another dataset at
#: the same noise level) are B, C, ... in the order they are first met.
FIRST_COLLECTION = "A"


def read(path: str | Path) -> dict:
    """The ablation file's sections ({} when the file does not exist)."""
    path = Path(path)
    return json.loads(path.read_text()) if path.exists() else {}


def sections(ablation: dict) -> list[dict]:
    """The measured sections (those with settings), the top level included."""
    return [sec for sec in ablation.values() if isinstance(sec, dict) and "settings" in sec]


def unseen_state(ablation: dict) -> pd.DataFrame | None:
    """What the cable's state that I_t does not show costs, per bend of the hidden part:
    sigma_deg, the change of I_t it makes (share of cells, and cells), the floor of the
    outcome's MSE it sets and that floor over the change.  None when not measured."""
    import pandas as pd

    rows = (ablation.get("unseen-state") or {}).get("rows")
    if not rows:
        return None
    table = pd.DataFrame(rows)[["sigma_deg", "image_change", "floor_mse"]]
    table["cells changed in I_t"] = table["image_change"] * imaging.GRID_H * imaging.GRID_W
    table["outcome floor / I_t change"] = table["floor_mse"] / table["image_change"]
    return table


def seed_spread(ablation: dict, base_seed: int, bar_mse: float) -> pd.DataFrame | None:
    """Validation MSE per variant (rows) and training seed (columns) for the variants trained
    with more than one seed on the split of section "full", with the spread (largest over
    smallest, minus 1) and whether every seed is within `bar_mse`.  None when no variant was
    trained with a second seed."""
    import pandas as pd

    full = ablation.get("full", {})
    data_key = full.get("settings", {}).get("data_key")
    rows = [{"seed": base_seed, "variant": r["variant"], "val_mse": r["val_mse"]}
            for r in full.get("rows", [])]
    for name, sec in sorted(ablation.items()):
        if (name.startswith("full-seed-") and isinstance(sec, dict)
                and sec["settings"]["data_key"] == data_key):
            rows += [{"seed": int(name.removeprefix("full-seed-")), "variant": r["variant"],
                      "val_mse": r["val_mse"]} for r in sec.get("rows", [])]
    seeds = pd.DataFrame(rows)
    retrained = sorted(set(seeds[seeds.seed != base_seed].variant)) if len(seeds) else []
    if not retrained:
        return None
    per_seed = seeds[seeds.variant.isin(retrained)].pivot(index="variant", columns="seed",
                                                          values="val_mse")
    return per_seed.assign(spread=per_seed.max(axis=1) / per_seed.min(axis=1) - 1,
                           **{"all within the bar": per_seed.le(bar_mse).all(axis=1)})


def recipe_changes(ablation: dict) -> pd.DataFrame | None:
    """Each architecture trained earlier with another recipe (sections "full-recipe-*", on
    the split of section "full") against its row of "full": batch, epochs and validation MSE
    then and now, the relative change of the MSE, and how many times the optimiser steps and
    the training time grew.  None when no such section exists."""
    import pandas as pd

    full = ablation.get("full", {})
    now_rows = {r["variant"]: r for r in full.get("rows", [])}
    data_key = full.get("settings", {}).get("data_key")
    rows = []
    for name, sec in sorted(ablation.items()):
        if not name.startswith("full-recipe-") or not isinstance(sec, dict):
            continue
        if sec["settings"]["data_key"] != data_key:
            continue  # another split: not comparable
        for r in sec.get("rows", []):
            now = now_rows.get(r["arch"])
            if now is None:
                continue
            steps = [e * -(-full["settings"]["n_train"] // b) for e, b in
                     ((r["epochs"], r.get("batch")), (now["epochs"], now.get("batch")))]
            rows.append({
                "arch": r["arch"], "section": name, "batch then": r.get("batch"),
                "epochs then": r["epochs"], "val MSE then": r["val_mse"],
                "batch now": now.get("batch"), "epochs now": now["epochs"],
                "val MSE now": now["val_mse"], "MSE change": now["val_mse"] / r["val_mse"] - 1,
                "steps ×": steps[1] / steps[0],
                "training time ×": now["train_seconds"] / r["train_seconds"]})
    return pd.DataFrame(rows) if rows else None


def remeasured(ablation: dict) -> list[tuple[float, float]]:
    """(earlier, later) validation MSE of every point measured twice on the very same pairs:
    a section without a validation key (recorded before sections carried one) and a later
    section with one on the same data key, same architecture."""
    secs = sections(ablation)
    return [(a["rows"][0]["val_mse"], b["rows"][0]["val_mse"]) for a in secs for b in secs
            if a["settings"].get("val_key") is None and b["settings"].get("val_key")
            and a["settings"].get("data_key") == b["settings"].get("data_key")
            and a.get("rows") and b.get("rows") and a["rows"][0]["arch"] == b["rows"][0]["arch"]]


class Collections:
    """Names the collection a section was measured on: `FIRST_COLLECTION` for the book's
    models' split (section "full"'s validation key, a section without a validation key, or
    one measured again on the pairs of one without), else B, C, ... per noise level in the
    order met."""

    def __init__(self, ablation: dict) -> None:
        secs = sections(ablation)
        first_data_keys = {sec["settings"].get("data_key") for sec in secs
                           if sec["settings"].get("val_key") is None}
        self.first_val_keys = {ablation.get("full", {}).get("settings", {}).get("val_key")} | {
            sec["settings"]["val_key"] for sec in secs
            if sec["settings"].get("val_key")
            and sec["settings"].get("data_key") in first_data_keys}
        self.val_keys: dict[tuple[str, str], str] = {}

    def of(self, settings: dict) -> str:
        """The collection of a section's settings."""
        vk = settings.get("val_key")
        if vk is None or vk in self.first_val_keys:
            return FIRST_COLLECTION
        return self.val_keys.setdefault((settings["sim_noise"], vk), chr(ord("B") + sum(
            1 for noise, _ in self.val_keys if noise == settings["sim_noise"])))


def scaling_curves(ablation: dict) -> pd.DataFrame:
    """One row per (arch, noise, collection, n_train): the validation MSE against the number
    of training pairs, from the kin screen's scaling points, the "scaling*" sections, the
    paper architecture's rows in the screen and at all pairs, and the all-pairs row of every
    other design with a "scaling*" section; sorted along each curve.  A curve is named by
    its rows' variant: the architecture, or a labelled earlier design of it ("state, 384
    wide"), each with its mirror-averaged rows as a curve of its own."""
    import pandas as pd

    collections = Collections(ablation)

    def point(arch: str, sec: dict, r: dict) -> dict[str, Any]:
        return {"arch": arch, "noise": sec["settings"]["sim_noise"],
                "collection": collections.of(sec["settings"]),
                "n_train": sec["settings"]["n_train"], "epochs": r["epochs"],
                "best_epoch": r.get("best_epoch"), "val_mse": r["val_mse"],
                "ratio_to_floor": r["ratio_to_floor"], "train_seconds": r["train_seconds"]}

    points = [{"arch": "kin", "noise": "default", "collection": FIRST_COLLECTION, **p}
              for p in ablation.get("scaling", {}).get("points", [])]
    for name, sec in sorted(ablation.items()):
        if name.startswith("scaling") and isinstance(sec, dict) and sec.get("rows"):
            design = sec["rows"][0]["variant"]  # the architecture, or a labelled earlier design
            points.append(point(design, sec, sec["rows"][0]))
            for r in sec["rows"][1:]:  # the same model mirror-averaged: a curve of its own
                if r["variant"] == f"{design}, mirror-averaged":
                    points.append(point(r["variant"], sec, r))
    # the paper architecture's rows of the screen and at all pairs, and the all-pairs row of
    # every other design (or its mirror-averaged row) that has a curve
    curved = {p["arch"] for p in points}
    for sec in (ablation, ablation.get("full", {})):
        for r in sec.get("rows", []) if isinstance(sec, dict) else []:
            if r["variant"] == "paper" == r.get("arch", "paper") or sec is not ablation \
                    and r["variant"] in curved:
                points.append(point(r["variant"], sec, r))
    curve = ["arch", "noise", "collection"]
    if not points:
        return pd.DataFrame(columns=[*curve, "n_train", "val_mse"])
    return (pd.DataFrame(points).drop_duplicates([*curve, "n_train"])
            .sort_values([*curve, "n_train"]).reset_index(drop=True))


def curve_point(scaling: pd.DataFrame, arch: str, noise: str, collection: str,
                n_train: int) -> float | None:
    """The validation MSE of one point of `scaling_curves` (None where not measured)."""
    p = scaling[(scaling.arch == arch) & (scaling.noise == noise)
                & (scaling.collection == collection) & (scaling.n_train == n_train)]
    return float(p.iloc[0]["val_mse"]) if len(p) else None
