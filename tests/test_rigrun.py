"""The book from a rig run: the run's steps on the emulated arm and software camera (collect,
train, the robot experiment under the paper's protocol, Figs. 3-5), the cells a page keeps
for a rig build, and the Table I and Fig. 2 pages executed from such a run by papermill."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import nbformat
import pytest

from cablerepro import bookbuild, pages
from cablerepro.config import QUICK
from cablerepro.paths import ROOT
from cablerepro.rigrun import RigRun, for_page, resolved


def _cell(kind: str, source: str, tags=()):
    make = nbformat.v4.new_code_cell if kind == "code" else nbformat.v4.new_markdown_cell
    cell = make(source)
    if tags:
        cell.metadata["tags"] = list(tags)
    return cell


def test_a_rig_build_drops_the_simulator_cells_and_a_simulator_build_the_rig_cells():
    def book():
        return nbformat.v4.new_notebook(cells=[
            _cell("markdown", "# title"), _cell("code", "shared = 1"),
            _cell("code", "oracle()", [pages.SIM_ONLY]),
            _cell("markdown", "left out: the oracle", [pages.RIG_ONLY]),
            _cell("code", "x = 2", ["remove-input", pages.SIM_ONLY])])

    on_rig = [c.source for c in pages.select_cells(book(), on_rig=True).cells]
    on_sim = [c.source for c in pages.select_cells(book(), on_rig=False).cells]
    assert on_rig == ["# title", "shared = 1", "left out: the oracle"]
    assert on_sim == ["# title", "shared = 1", "oracle()", "x = 2"]


def test_every_page_takes_the_rig_parameter_and_says_what_a_rig_build_leaves_out():
    """Each notebook of the book has the `rig` parameter (default the simulator), a rig-only
    cell that names the run (the glued `rig_note`), and, when it has cells only a simulator
    can make, says in a rig-only cell what is left out."""
    for rel in bookbuild.toc_notebooks():
        nb = pages.read_notebook(ROOT / rel)
        params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
        assert len(params) == 1 and 'rig = "sim"' in params[0].source, rel
        rig_only = [c for c in nb.cells if pages.RIG_ONLY in c.metadata.get("tags", [])]
        assert any("rig_note" in c.source for c in rig_only), f"{rel}: no rig-only note"
        sim_only = [c for c in nb.cells if pages.SIM_ONLY in c.metadata.get("tags", [])]
        if sim_only:
            assert any("Left out" in c.source or "left out" in c.source for c in rig_only), \
                f"{rel}: {len(sim_only)} simulator-only cells and no statement of what is left out"


def test_a_rig_run_needs_a_rig_spec_and_its_calibration(tmp_path, monkeypatch):
    monkeypatch.setenv("CABLEREPRO_RIGS", str(tmp_path / "rigs"))
    assert for_page("sim") is None
    with pytest.raises(ValueError, match="is the simulator"):
        RigRun("sim:default")
    with pytest.raises(ValueError, match="bad rig spec"):
        RigRun("robot")
    with pytest.raises(FileNotFoundError, match="no calibration file at"):
        for_page(f"real:{tmp_path / 'rig.json'}")
    with pytest.raises(ValueError, match="page parameter rig"):
        for_page("")
    (tmp_path / "lab-arm.json").write_text("{}")
    run = RigRun(f"real:{tmp_path / 'lab-arm.json'}")
    assert run.name == "lab-arm" and run.folder == tmp_path / "rigs" / "lab-arm"
    assert run.calibration == tmp_path / "lab-arm.json"
    assert RigRun("import:mylab.rigs:open_arm").name == "mylab.rigs-open_arm"
    monkeypatch.chdir(tmp_path)  # a relative calibration path is made absolute for the pages
    assert resolved("real:lab-arm.json") == f"real:{tmp_path / 'lab-arm.json'}"
    assert resolved("import:mylab.rigs:open_arm") == "import:mylab.rigs:open_arm"
    with pytest.raises(ValueError, match="is the simulator"):
        bookbuild.execute("quick", 60, root=tmp_path, rig="sim:default")


@pytest.fixture(scope="module")
def rig_run(tmp_path_factory):
    """A quick-scale run on the emulated arm and software camera, made once: the camera
    calibrated from a saved frame by `cablerepro calibrate` (corners, Otsu's threshold), then
    the run's steps."""
    import cv2

    from cablerepro.cli import main
    from cablerepro.real.calibration import Calibration
    from cablerepro.real.synthetic import EmulatedSetup, example_corners

    where = tmp_path_factory.mktemp("rig")
    mp = pytest.MonkeyPatch()
    mp.setenv("CABLEREPRO_RIGS", str(where / "rigs"))
    with EmulatedSetup(where) as setup:
        cv2.imwrite(str(where / "raw.png"), cv2.cvtColor(setup.frame(), cv2.COLOR_RGB2BGR))
        corners = " ".join(f"{x:.0f},{y:.0f}" for x, y in example_corners())
        assert main(["calibrate", "--out", str(setup.calibration_path), "--update",
                     "--frame", str(where / "raw.png"), "--corners", corners]) == 0
        calibration = Calibration.load(setup.calibration_path)
        assert calibration.bus.port == setup.emulator.port  # --update kept the bus
        run = RigRun(f"real:{setup.calibration_path}", options=setup.rig_options())
        made = run.reproduce(QUICK, progress=False)
        assert setup.emulator.violations == []  # nothing outside the range reached a servo
    yield run, made
    mp.undo()


def test_a_rig_run_collects_trains_and_runs_the_papers_protocol(rig_run):
    from cablerepro.dataset import load_dataset
    from cablerepro.paper import TABLE1_METHODS

    run, made = rig_run
    assert [p.parent for p in made] == [run.folder] * 6
    ds = load_dataset(made[0], QUICK)
    assert len(ds) == QUICK.n_chains * QUICK.frames_per_chain
    assert ds.meta["rig"] == "real"
    df, images, _ = run.evaluation_frame(QUICK)
    assert df["episode"].nunique() == QUICK.n_episodes and not df["draw"].isna().any()
    assert set(TABLE1_METHODS) <= set(df["method"]) and "oracle" not in set(df["method"])
    assert {f"{m}_target" for m in TABLE1_METHODS} <= set(images)
    config = json.loads((made[2] / "config.json").read_text())
    assert config["protocol"] == "paper"
    sha = run.calibrations(QUICK)
    assert sha["dataset"] == sha["experiment"] == config["rig_description"]["calibration_sha256"]
    # asking again computes nothing: the same artifacts, found in the run's folder
    assert run.reproduce(QUICK, progress=False) == made


def test_the_table_i_and_fig_2_pages_build_from_the_rig_run(rig_run, tmp_path):
    """Both pages executed by papermill with the run's spec as the `rig` parameter: every
    cell ran, none of the simulator's is there, and the pages say whose run they show and
    what they leave out."""
    run, _ = rig_run
    for name in ("_config.yml", "_toc.yml"):
        shutil.copy2(ROOT / name, tmp_path / name)
    shutil.copytree(ROOT / "book", tmp_path / "book",
                    ignore=shutil.ignore_patterns("*.ipynb", ".ipynb_checkpoints"))
    pages_ = ["fig6_table1_robot_experiment", "fig2_forward_model", "table1_continued",
              "models_compared", "method_or_model"]
    done = bookbuild.execute("quick", 600, root=tmp_path, only=pages_, rig=run.spec)
    assert sorted(p.stem for p in done) == sorted(pages_)
    for path in done:
        nb = json.loads(Path(path).read_text())
        assert nb["metadata"]["papermill"]["parameters"]["rig"] == run.spec
        tags = [t for c in nb["cells"] for t in c.get("metadata", {}).get("tags", [])]
        assert pages.SIM_ONLY not in tags and pages.RIG_ONLY in tags
        text = json.dumps(nb)
        assert f"the rig run `{run.name}`" in text and "Left out here" in text
        assert f"calibration SHA-256 {run.calibrations(QUICK)['experiment'][:12]}" in text
    table = json.dumps(json.loads(Path(done[[p.stem for p in done].index(pages_[0])]).read_text()))
    assert "Target-Robot" in table and "Do nothing" in table and "Oracle" not in table
    assert "unpaired" in table
