"""Mutation testing of the modules that make the paper's numbers (`make mutate`).

Each module is mutated by mutmut in a copy of the repository of its own and run against the
tests that are about it only (MODULES), which keeps a run to minutes.  Prints, per module and
in all, the mutants killed, survived and the score (killed / (killed + survived); timeouts
count as killed, mutants no test reaches as survived), and the surviving mutants by name;
`python -m mutmut show NAME` in the copy (printed) shows one.

    python tests/mutate.py [emd stats verdicts optimisers experiment dataset] [--keep]
    python tests/mutate.py optimisers/planners dataset/files      # one file of a package
    python tests/mutate.py --again /tmp/mutate-emd-XXXX ...        # a kept run's survivors,
                                                                   # against today's tests
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODULES: dict[str, list[str]] = {
    "emd": ["tests/test_emd.py", "tests/test_emd_checks.py", "tests/test_properties.py"],
    "stats": ["tests/test_emd.py", "tests/test_stats_checks.py", "tests/test_mutants.py",
              "tests/test_table1.py"],
    "verdicts": ["tests/test_book.py", "tests/test_table1.py", "tests/test_verdicts_checks.py",
                 "tests/test_mutants.py::test_verdict_interval_covers_the_truth_at_its_level",
                 "tests/test_mutants.py::test_paired_compare_interval_covers_the_true_difference"],
    "optimisers": ["tests/test_model_ops.py", "tests/test_optimisers.py", "tests/test_planners.py",
                   "tests/test_mutants.py"],
    "experiment": ["tests/test_experiment.py", "tests/test_repeat_spread.py",
                   "tests/test_real_e2e.py::test_evaluate_on_emulated_rig_replays_each_episode",
                   "tests/test_mutants.py", "tests/test_atomic.py"],
    "dataset": ["tests/test_dataset.py", "tests/test_atomic.py",
                "tests/test_real_e2e.py::test_collect_resume_on_emulated_rig"],
}


def tests_of(module: str) -> list[str]:
    """The tests of `module`; one file of a package ("optimisers/planners") has the
    package's tests."""
    name = module.split("/")[0]
    if name not in MODULES or ("/" in module and not
                               (ROOT / "cablerepro" / f"{module}.py").is_file()):
        raise SystemExit(f"unknown module {module!r}; choose from {list(MODULES)} or "
                         "PACKAGE/FILE for one file of a package")
    return MODULES[name]


IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis")
MODULE_FILE = ".mutate-module"


def mutated_files(module: str) -> str:
    """The files mutmut mutates for `module`: the module's file, or every file of a package."""
    if (ROOT / "cablerepro" / module).is_dir():
        return f"cablerepro/{module}/*"
    return f"cablerepro/{module}.py"


def _copy(work: Path, module: str) -> None:
    for d in ("cablerepro", "tests", "book"):  # tests/test_book.py reads the book
        shutil.copytree(ROOT / d, work / d, ignore=IGNORE)
    for f in ("_toc.yml", "_config.yml"):
        shutil.copy2(ROOT / f, work / f)
    (work / "data").mkdir()
    shutil.copytree(ROOT / "data" / "results", work / "data" / "results")
    (work / MODULE_FILE).write_text(module)
    _configure(work, module)


def _configure(work: Path, module: str) -> None:
    cfg = (ROOT / "pyproject.toml").read_text()
    cfg += ("\n[tool.mutmut]\n"
            'source_paths = ["cablerepro"]\n'
            f'only_mutate = ["{mutated_files(module)}"]\n'
            f"pytest_add_cli_args_test_selection = {json.dumps(tests_of(module))}\n"
            'pytest_add_cli_args = ["-p", "no:cacheprovider", "-q"]\n'
            'also_copy = ["data", "book", "_toc.yml", "_config.yml"]\n'
            # torch's thread pool is not fork-safe: a worker forked from a process that ran
            # the suite can hang until its time limit, which mutmut counts as a kill
            'process_isolation = "forkserver"\n')
    (work / "pyproject.toml").write_text(cfg)


def _env(work: Path) -> dict:
    # one thread per mutant: mutmut already runs one worker per core, and its time limit is
    # CPU seconds, which a multi-threaded test spends faster than wall time
    return {**os.environ, "PYTHONPATH": str(work), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _mutmut(work: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mutmut", *args], cwd=work, env=_env(work),
                          capture_output=True, text=True)


def survivors_in(work: Path) -> list[str]:
    """The mutants of a run in `work` that no test killed, by name."""
    return [ln.split(":")[0].strip() for ln in _mutmut(work, "results").stdout.splitlines()
            if ln.strip() and not ln.strip().endswith("killed")]


def _collect(work: Path, module: str, proc: subprocess.CompletedProcess, seconds: float,
             keep: bool) -> dict:
    _mutmut(work, "export-cicd-stats")
    stats_file = work / "mutants" / "mutmut-cicd-stats.json"
    if not stats_file.exists():
        print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n")
        raise SystemExit(f"mutmut produced no results for {module} (in {work})")
    stats = json.loads(stats_file.read_text())
    if stats.get("killed", 0) + stats.get("survived", 0) + stats.get("no_tests", 0) == 0:
        print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n")
        raise SystemExit(f"mutmut checked no mutant of {module} (did the tests fail unmutated? {work})")
    res = _mutmut(work, "results").stdout
    survivors = [ln.strip() for ln in res.splitlines() if ln.strip() and not ln.strip().endswith("killed")]
    if not keep:
        shutil.rmtree(work, ignore_errors=True)
    return {"module": module, "stats": stats, "survivors": survivors, "seconds": seconds,
            "work": str(work) if keep else None}


def run_module(module: str, keep: bool) -> dict:
    work = Path(tempfile.mkdtemp(prefix=f"mutate-{module.replace('/', '-')}-"))
    _copy(work, module)
    t0 = time.perf_counter()
    proc = _mutmut(work, "run")
    return _collect(work, module, proc, time.perf_counter() - t0, keep)


def _verdicts(work: Path) -> dict[Path, dict]:
    """Every mutant's exit code in the copy `work`, per mutmut result file."""
    return {f: json.loads(f.read_text()) for f in (work / "mutants").rglob("*.meta")}


def run_again(work: Path) -> dict:
    """The survivors of a kept run (`--keep`) run again against today's tests (the library
    copy stays as it was mutated): what new tests kill, without mutating everything anew.

    mutmut forgets every verdict when the test selection changes; the kills of the first run
    are carried over (the tests were only added to, so what they killed stays killed), the
    survivors get the verdict of this run."""
    work = Path(work)
    if not (work / MODULE_FILE).is_file():
        raise SystemExit(f"{work} is no copy that `mutate.py --keep` left")
    module = (work / MODULE_FILE).read_text().strip()
    before = _verdicts(work)
    names = survivors_in(work)
    shutil.rmtree(work / "tests")
    shutil.copytree(ROOT / "tests", work / "tests", ignore=IGNORE)
    _configure(work, module)
    t0 = time.perf_counter()
    proc = _mutmut(work, "run", *names) if names else subprocess.CompletedProcess([], 0, "", "")
    seconds = time.perf_counter() - t0
    for f, old in before.items():
        meta = json.loads(f.read_text())
        codes = meta["exit_code_by_key"]
        for k, code in old["exit_code_by_key"].items():
            if codes.get(k) is None:
                codes[k] = code
        f.write_text(json.dumps(meta))
    return _collect(work, module, proc, seconds, keep=True)


def score(stats: dict) -> tuple[int, int, float]:
    killed = stats.get("killed", 0) + stats.get("timeout", 0)
    survived = stats.get("survived", 0) + stats.get("no_tests", 0)
    return killed, survived, killed / max(killed + survived, 1)


def main(argv: list[str]) -> int:
    keep = "--keep" in argv
    again = "--again" in argv
    args = [a for a in argv if not a.startswith("--")]
    if again:
        if not args:
            raise SystemExit("--again needs the folders a --keep run printed")
        runs = [lambda w=w: run_again(Path(w)) for w in args]
    else:
        names = args or list(MODULES)
        for name in names:
            tests_of(name)
        runs = [lambda n=n: run_module(n, keep) for n in names]
    total_k = total_s = 0
    for run in runs:
        r = run()
        name = r["module"]
        k, s, sc = score(r["stats"])
        total_k, total_s = total_k + k, total_s + s
        print(f"[mutate] {name}: {k} killed, {s} survived, score {sc:.1%} "
              f"({r['seconds']:.0f} s; tests {' '.join(tests_of(name))})"
              + (f"; copy in {r['work']}" if r["work"] else ""), flush=True)
        print(f"[mutate]   mutmut: {json.dumps(r['stats'])}")
        for line in r["survivors"]:
            print(f"[mutate]   {line}")
    print(f"[mutate] all: {total_k} killed, {total_s} survived, score "
          f"{total_k / max(total_k + total_s, 1):.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
