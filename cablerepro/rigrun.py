"""The study on a rig other than the simulator (book/real_rig.md, section The book from a rig).

A rig run is what the paper did on its hardware: the dataset collected on the rig (section
IV-B), the forward model trained on it (III-C) and the robot experiment under the paper's
protocol (V-D; each method its own six random steps, `protocols.paper_episode`).  Each is
an artifact of `cablerepro.store`, keyed by the scale as the simulator's are, in the run's
own folder `data/rigs/<name>/` (`CABLEREPRO_RIGS` overrides the parent): git-ignored, and
no cleaning target removes it, since hours of hardware time are not a cache.  `<name>` is
the calibration file's name without its suffix, so a recalibration of the same rig (new
zeros, a new threshold) keeps the run's finished steps; each step records the calibration
it ran with (`RigRun.calibrations`), and an experiment in progress refuses to continue with
another (`experiment.check_config`), so its episodes never mix two set-ups.

The book built with `rig=<spec>` (`make book RIG=real:rig.json`) reads these artifacts; a
page that needs one that is missing runs that step on the rig, as the simulator's pages
compute theirs.  `cablerepro reproduce --rig <spec>` runs the three steps and Figs. 3-5
without the book.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import paths, store
from .config import DATA_FIELDS, MODEL_FIELDS, Scale
from .pipeline import PLAN_FIELDS
from .rig import Rig

if TYPE_CHECKING:
    import pandas as pd

#: The simulator's name as a page parameter: the book as it is built by default.
SIMULATOR = "sim"
#: The fields of `Scale` a rig run's robot experiment depends on (the planners' and the
#: protocol's; no oracle, no ablation).
EXPERIMENT_FIELDS = PLAN_FIELDS + ("n_episodes", "episode_steps", "target_step")
#: The copy of the calibration file a rig's dataset keeps (the one its last frames used).
CALIBRATION_COPY = "calibration.json"


def rigs_dir() -> Path:
    """The parent folder of every rig run (`CABLEREPRO_RIGS`, default data/rigs)."""
    return Path(os.environ.get("CABLEREPRO_RIGS", paths.DATA / "rigs"))


@dataclass(frozen=True)
class RigRun:
    """The run of the study on the rig named by `spec` ("real:<rig.json>" or
    "import:<module>:<callable>"; `rigfactory`), opened with `options` when a step must
    run on it (tests pass the software camera)."""

    spec: str
    options: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        from .rigfactory import check_spec

        kind, rest = check_spec(self.spec)
        if kind == "sim":
            raise ValueError(f"{self.spec!r} is the simulator: its pages are the book's default "
                             f"(rig={SIMULATOR!r}); a rig run needs 'real:<rig.json>' or "
                             "'import:<module>:<callable>'")
        if kind == "real" and not Path(rest).is_file():
            raise FileNotFoundError(f"no calibration file at {rest} (rig spec {self.spec!r}); "
                                    "make one with `cablerepro calibrate`")

    @property
    def kind(self) -> str:
        return self.spec.partition(":")[0]

    @property
    def name(self) -> str:
        """The run's folder name: the calibration file's stem, or the factory's name."""
        rest = self.spec.partition(":")[2]
        if self.kind == "real":
            return Path(rest).stem
        return rest.replace(":", "-")

    @property
    def calibration(self) -> Path | None:
        """The calibration file of a real rig's spec (None for a factory's)."""
        return Path(self.spec.partition(":")[2]) if self.kind == "real" else None

    @property
    def folder(self) -> Path:
        return rigs_dir() / self.name

    def key(self, scale: Scale, fields: tuple[str, ...]) -> str:
        """An artifact's key in the run's folder: the scale's values of `fields`."""
        from .models import scale_key

        return f"{scale_key(scale, fields)}-rig"

    def open(self) -> Rig:
        """The rig itself, opened (torque on, for the real arm)."""
        from .rigfactory import make_rig

        return make_rig(self.spec, **self.options)

    def _collect_args(self) -> tuple[str, dict]:
        rest = self.spec.partition(":")[2]
        if self.kind == "real":
            return "real", dict(self.options, calibration=rest)
        return rest, dict(self.options)

    # ----------------------------------------------------------------- the three steps

    def dataset(self, scale: Scale, *, progress: bool = True) -> Path:
        """Section IV-B on the rig: `scale.n_chains` chains of `scale.frames_per_chain`
        frames, resumable after the last complete shard (`dataset.collect`)."""
        from .dataset import collect

        rig, options = self._collect_args()

        def compute(work: Path) -> None:
            collect(scale, scale.seed, work, rig=rig, rig_options=options, progress=progress)
            if "calibration" in options:  # the calibration the frames were taken with
                store.atomic_write_bytes(work / CALIBRATION_COPY,
                                         Path(options["calibration"]).read_bytes())

        return store.artifact("dataset", scale, self.key(scale, DATA_FIELDS), compute,
                              into=self.folder)

    def model(self, scale: Scale, *, device: str | None = None, progress: bool = True) -> Path:
        """The scale's forward model trained on the rig's dataset."""
        from .train import train

        def compute(work: Path) -> None:
            train(scale, self.dataset(scale, progress=progress), work, seed=scale.seed,
                  device=device, progress=progress)

        return store.artifact("model", scale, self.key(scale, MODEL_FIELDS), compute,
                              suffix=".pt", into=self.folder)

    def experiment(self, scale: Scale, *, progress: bool = True) -> Path:
        """Section V-D on the rig under the paper's protocol: `scale.n_episodes` episodes,
        every method its own six random steps, the methods taking turns; one file per
        episode, resumable (`experiment.evaluate`)."""
        from .experiment import evaluate

        ckpt = self.model(scale, progress=progress)

        def compute(work: Path) -> None:
            rig = self.open()
            try:
                evaluate(scale, ckpt, work, rig=rig, protocol="paper", progress=progress)
            finally:
                rig.close()

        return store.artifact("experiment", scale, self.key(scale, EXPERIMENT_FIELDS), compute,
                              into=self.folder)

    def reproduce(self, scale: Scale, *, progress: bool = True) -> list[Path]:
        """The three steps on the rig, each continued where an earlier run stopped, then the
        figures made from them (no rig needed)."""
        return [self.dataset(scale, progress=progress), self.model(scale, progress=progress),
                self.experiment(scale, progress=progress), self.fig3(scale), self.fig4(scale),
                self.fig5(scale)]

    # ----------------------------------------------------------------- Figs. 3-5

    def cases(self, scale: Scale) -> list[tuple]:
        """(I_t, J_t, I_target) of every episode of the robot experiment, each the first
        draw's (the states the rig was in; the figures plan from them with the run's model)."""
        _, images, arrays = self.evaluation_frame(scale)
        return [(images["start"][e], arrays["joints_t"][e], images["target"][e])
                for e in range(len(images["start"]))]

    def fig4_starts(self, scale: Scale) -> tuple:
        """Fig. 4's target and starts on a rig: the target of the first episode and the starts
        of the next `scale.fig4_starts` (a rig cannot return to the state its target was taken
        in, so the starts are other states the rig was in, not ones leading on from it)."""
        _, images, arrays = self.evaluation_frame(scale)
        if len(images["start"]) < scale.fig4_starts + 1:
            raise ValueError(f"Fig. 4 needs {scale.fig4_starts + 1} episodes of the rig run's "
                             f"robot experiment, it has {len(images['start'])}")
        starts = [(images["start"][e], arrays["joints_t"][e])
                  for e in range(1, scale.fig4_starts + 1)]
        return images["target"][0], arrays["joints_target"][0], starts

    def fig3(self, scale: Scale, n_cases: int | None = None) -> Path:
        """Fig. 3 (`pipeline.fig3_arrays`) on the first episodes of the rig's experiment."""
        from . import pipeline

        n_cases = n_cases or pipeline.fig3_n_cases(scale)

        def compute(work: Path) -> None:
            net, _ = self.load_model(scale)
            arrays, meta = pipeline.fig3_arrays(net, scale, n_cases, cases=self.cases(scale))
            store.save_npz(work, arrays, {"scale": scale.to_dict(), "rig": self.spec, **meta})

        return store.artifact("fig3", scale, self.key(scale, EXPERIMENT_FIELDS) + f"-{n_cases}",
                              compute, suffix=".npz", into=self.folder)

    def fig4(self, scale: Scale) -> Path:
        """Fig. 4 (`pipeline.fig4_arrays`) from the rig's target and starts (`fig4_starts`)."""
        from . import pipeline

        def compute(work: Path) -> None:
            # the workers read the run's results only: no rig options (a camera) to send them
            arrays, meta = pipeline.fig4_arrays(scale, run=RigRun(self.spec))
            store.save_npz(work, arrays, {"scale": scale.to_dict(), "rig": self.spec, **meta})

        fields = EXPERIMENT_FIELDS + ("fig4_runs", "fig4_starts", "fig4_trials")
        return store.artifact("fig4", scale, self.key(scale, fields), compute, suffix=".npz",
                              into=self.folder)

    def fig5(self, scale: Scale) -> Path:
        """Fig. 5 (`pipeline.fig5_arrays`) on the first episode of the rig's experiment."""
        from . import pipeline

        def compute(work: Path) -> None:
            net, _ = self.load_model(scale)
            arrays, meta = pipeline.fig5_arrays(net, scale, self.cases(scale)[0])
            store.save_npz(work, arrays, {**meta, "rig": self.spec})

        fields = EXPERIMENT_FIELDS + ("sigma2_pareto",)
        return store.artifact("fig5", scale, self.key(scale, fields), compute, suffix=".npz",
                              into=self.folder)

    # ----------------------------------------------------------------- what pages read

    def evaluation_frame(self, scale: Scale) -> tuple[pd.DataFrame, dict, dict]:
        """The robot experiment's rows, images and arrays (`experiment.load_evaluation`)."""
        from .experiment import load_evaluation

        return load_evaluation(self.experiment(scale))

    def load_model(self, scale: Scale) -> tuple[Any, dict]:
        """(the forward model as the planners used it, checkpoint meta)."""
        from .models import for_planning, load_checkpoint

        net, meta = load_checkpoint(self.model(scale))
        return for_planning(net, mirror_average=scale.mirror_average), meta

    def calibrations(self, scale: Scale) -> dict[str, str | None]:
        """The calibration SHA-256 each finished step recorded (None where it recorded
        none): {"dataset": ..., "experiment": ...}."""
        out: dict[str, str | None] = {}
        ds = self.folder / store.artifact_name("dataset", scale, self.key(scale, DATA_FIELDS))
        ex = self.folder / store.artifact_name("experiment", scale,
                                               self.key(scale, EXPERIMENT_FIELDS))
        copy = ds / CALIBRATION_COPY
        out["dataset"] = hashlib.sha256(copy.read_bytes()).hexdigest() if copy.is_file() else None
        config = ex / "config.json"
        described = (json.loads(config.read_text()).get("rig_description") or {}
                     if config.is_file() else {})
        out["experiment"] = described.get("calibration_sha256")
        return out


def resolved(spec: str) -> str:
    """`spec` with a real rig's calibration path made absolute, so that a page executed in
    another folder (papermill runs each in its own) finds the same file."""
    kind, _, rest = spec.partition(":")
    return f"real:{Path(rest).resolve()}" if kind == "real" and rest else spec


def for_page(rig: str) -> RigRun | None:
    """The rig run a page is built from: None for the simulator (`SIMULATOR`, the default),
    else the `RigRun` of the spec."""
    if not isinstance(rig, str) or not rig:
        raise ValueError(f"the page parameter rig must be {SIMULATOR!r} or a rig spec, got {rig!r}")
    return None if rig == SIMULATOR else RigRun(rig)
