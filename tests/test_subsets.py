"""One set of numbers (`cablerepro.subsets`): the parts of the robot experiment a page may
quote, their Table I quantities, a number glued from a part without a label found and one
with a label, from Table I itself or too plain to tell let pass; and on the executed book,
no page showing a part's number unlabelled."""

from __future__ import annotations

import os

import nbformat
import numpy as np
import pandas as pd
import pytest

from cablerepro import bookbuild, pipeline, subsets, units
from cablerepro.config import get_scale
from cablerepro.experiment import load_evaluation
from cablerepro.paths import ROOT
from tests.test_book import REQUIRE_BOOK, TOC_NOTEBOOKS

FIT = units.UnitFit("w2", 200.0, 180.0, 220.0, 0.95, 0, 1, 0)
COLUMNS = ("emd_target_inferred_w2", "emd_target_robot_w2", "emd_robot_inferred_w2")


def _frame(seeds=(0, 1), episodes=6) -> pd.DataFrame:
    rng = np.random.default_rng(3)
    rows = []
    for s in seeds:
        for e in range(episodes if s == 0 else episodes // 2):
            for m in ("gradient", "bbo", "ours"):
                rows.append({"episode": e, "method": m, "model": "main", "model_seed": s,
                             **{c: float(rng.uniform(500, 9000)) for c in COLUMNS}})
    for e in range(episodes):
        for m in ("random", "oracle"):
            rows.append({"episode": e, "method": m, "model": "none", "model_seed": -1,
                         **{c: float(rng.uniform(500, 9000)) for c in COLUMNS}})
    return pd.DataFrame(rows)


def _page(glued: dict, prose: str = "Some words.") -> nbformat.NotebookNode:
    outputs = [nbformat.v4.new_output("display_data", data={
        "application/papermill.record/text/plain": repr(v)},
        metadata={"scrapbook": {"name": k, "mime_prefix": "application/papermill.record/"}})
        for k, v in glued.items()]
    return nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell(prose),
                                           nbformat.v4.new_code_cell("glue()", outputs=outputs)])


def test_the_parts_are_each_seed_and_the_first_episodes_of_the_shorter_studies():
    df = _frame()
    scale = get_scale("quick").replace(sim_episodes=2, protocol_episodes=2, seed_episodes=3)
    parts = subsets.subsets(df, scale)
    assert list(parts) == ["training seed 0", "training seed 1", "first 2 episodes",
                           "first 2 episodes, training seed 0", "first 3 episodes",
                           "first 3 episodes, training seed 0"]
    two = parts["first 2 episodes, training seed 0"]
    assert set(two.episode) == {0, 1} and set(two[two.model != "none"].model_seed) == {0}
    assert set(two[two.model == "none"].method) == {"random", "oracle"}  # the floors come along
    # one training seed and every episode: nothing but Table I itself
    assert subsets.subsets(_frame(seeds=(0,)), get_scale("quick").replace(
        sim_episodes=6, protocol_episodes=6, seed_episodes=6)) == {}


def test_the_quantities_are_table_is_statistics_of_the_rows():
    df = _frame()
    q = subsets.quantities(df, FIT)
    x = df.loc[df.method == "bbo", "emd_target_robot_w2"].to_numpy()
    assert q[("target_robot", "bbo", "mean")] == pytest.approx(x.mean())
    assert q[("target_robot", "bbo", "mean, paper unit")] == pytest.approx(FIT.to_paper(x.mean()))
    assert q[("target_robot", "bbo", "median")] == pytest.approx(np.median(x))
    t175 = FIT.thresholds()[175.0]
    assert q[("target_robot", "bbo", "share within 175")] == pytest.approx(100 * np.mean(x <= t175))
    assert ("target_robot", "oracle", "mean") in q and ("target_inferred", "oracle", "mean") not in q
    with pytest.raises(ValueError, match="W2²'s; got a w1 fit"):
        subsets.quantities(df, units.UnitFit("w1", 200.0, 180.0, 220.0, 0.95, 0, 1, 0))


def test_a_number_from_a_part_is_found_unless_the_page_labels_it():
    df = _frame()
    scale = get_scale("quick").replace(sim_episodes=2, protocol_episodes=2, seed_episodes=3)
    canonical = subsets.quantities(df, FIT)
    parts = {k: subsets.quantities(v, FIT) for k, v in subsets.subsets(df, scale).items()}
    seed0 = parts["training seed 0"][("target_robot", "ours", "mean")]
    found = subsets.unlabelled_numbers(_page({"ours_mean": seed0}), canonical, parts)
    assert len(found) == 1 and "ours_mean" in found[0] and "training seed 0" in found[0]
    labelled = _page({"ours_mean": seed0}, f"Ours ({subsets.LABEL}: training seed 0 only).")
    assert subsets.unlabelled_numbers(labelled, canonical, parts) == []
    table1 = canonical[("target_robot", "ours", "mean")]
    assert subsets.unlabelled_numbers(_page({"ours_mean": table1, "n": 50.0, "share": 25.0}),
                                      canonical, parts) == []


def test_glued_numbers_are_the_numbers_a_page_glues_not_its_sentences():
    page = _page({"a": 3033.2, "b": 7, "c": float("inf")})
    page.cells[1].outputs.append(nbformat.v4.new_output("display_data", data={
        "application/papermill.record/text/markdown": "3,033",
        "application/papermill.record/text/plain": "<IPython.core.display.Markdown object>"},
        metadata={"scrapbook": {"name": "sentence"}}))
    assert subsets.glued_numbers(page) == {"a": 3033.2, "b": 7.0, "c": float("inf")}
    assert subsets.distinctive(3033.2) and not subsets.distinctive(62.5)
    assert not subsets.distinctive(float("nan")) and subsets.distinctive(100 / 3)


# ----------------------------------------------------------------------- on the executed book


def _frame_of(scale_name: str) -> pd.DataFrame:
    cache = bookbuild.cache_of(scale_name)
    if cache is None:
        if REQUIRE_BOOK and scale_name == "quick":
            pytest.fail("the quick book was not executed (make notebooks-quick)")
        pytest.skip(f"the pages were not executed at {scale_name} scale")
    old = os.environ.get("CABLEREPRO_CACHE")
    os.environ["CABLEREPRO_CACHE"] = str(cache)
    try:
        folders = pipeline.existing_evaluations(get_scale(scale_name))
    finally:
        os.environ.pop("CABLEREPRO_CACHE") if old is None else os.environ.update(
            CABLEREPRO_CACHE=old)
    if folders is None:
        pytest.fail(f"the {scale_name} robot experiment the pages read is not in {cache}")
    return pd.concat([load_evaluation(f)[0] for f in folders], ignore_index=True)


@pytest.mark.parametrize("scale_name", ["quick", "full"])
def test_no_page_shows_a_parts_number_unlabelled(scale_name):
    df = _frame_of(scale_name)
    scale = get_scale(scale_name)
    fit = units.fit_paper_unit(df, "w2", n_boot=10, seed=scale.seed)
    canonical = subsets.quantities(df, fit)
    parts = {k: subsets.quantities(v, fit) for k, v in subsets.subsets(df, scale).items()}
    found = {}
    for rel in TOC_NOTEBOOKS:
        path = ROOT / "_build" / scale_name / "src" / (rel + ".ipynb")
        if path.exists():
            hits = subsets.unlabelled_numbers(nbformat.read(path, as_version=4), canonical, parts)
            if hits:
                found[rel] = hits
    assert found == {}
