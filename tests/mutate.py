"""Mutation testing of the modules that make the paper's numbers (`make mutate`).

Each module is mutated by mutmut in a copy of the repository of its own and run against the
tests that are about it only (MODULES), which keeps a run to minutes.  Prints, per module and
in all, the mutants killed, survived and the score (killed / (killed + survived); timeouts
count as killed, mutants no test reaches as survived), and the surviving mutants by name;
`python -m mutmut show NAME` in the copy (printed) shows one.

    python tests/mutate.py [emd stats verdicts optimisers experiment dataset
                            optimisers/model_ops dataset/files] [--keep]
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
    "optimisers": ["tests/test_optimisers.py", "tests/test_planners.py", "tests/test_mutants.py"],
    "experiment": ["tests/test_experiment.py", "tests/test_mutants.py", "tests/test_atomic.py"],
    "dataset": ["tests/test_dataset.py", "tests/test_atomic.py"],
    # one module of a package, where the whole package is too long a run
    "optimisers/model_ops": ["tests/test_optimisers.py", "tests/test_planners.py",
                             "tests/test_mutants.py"],
    "dataset/files": ["tests/test_dataset.py", "tests/test_atomic.py"],
}


def mutated_files(module: str) -> str:
    """The files mutmut mutates for `module`: the module's file, or every file of a package."""
    if (ROOT / "cablerepro" / module).is_dir():
        return f"cablerepro/{module}/*"
    return f"cablerepro/{module}.py"


def _copy(work: Path, module: str) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis")
    for d in ("cablerepro", "tests"):
        shutil.copytree(ROOT / d, work / d, ignore=ignore)
    shutil.copytree(ROOT / "book", work / "book", ignore=ignore)  # tests/test_book.py reads it
    for f in ("_toc.yml", "_config.yml"):
        shutil.copy2(ROOT / f, work / f)
    (work / "data").mkdir()
    shutil.copytree(ROOT / "data" / "results", work / "data" / "results")
    tests = MODULES[module]
    cfg = (ROOT / "pyproject.toml").read_text()
    cfg += ("\n[tool.mutmut]\n"
            'source_paths = ["cablerepro"]\n'
            f'only_mutate = ["{mutated_files(module)}"]\n'
            f"pytest_add_cli_args_test_selection = {json.dumps(tests)}\n"
            'pytest_add_cli_args = ["-p", "no:cacheprovider", "-q"]\n'
            'also_copy = ["data", "book", "_toc.yml", "_config.yml"]\n')
    (work / "pyproject.toml").write_text(cfg)


def run_module(module: str, keep: bool) -> dict:
    work = Path(tempfile.mkdtemp(prefix=f"mutate-{module.replace('/', '-')}-"))
    _copy(work, module)
    env = {**os.environ, "PYTHONPATH": str(work)}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "mutmut", "run"], cwd=work, env=env,
                          capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    subprocess.run([sys.executable, "-m", "mutmut", "export-cicd-stats"], cwd=work, env=env,
                   capture_output=True, text=True)
    stats_file = work / "mutants" / "mutmut-cicd-stats.json"
    if not stats_file.exists():
        print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n")
        raise SystemExit(f"mutmut produced no results for {module} (in {work})")
    stats = json.loads(stats_file.read_text())
    if stats.get("killed", 0) + stats.get("survived", 0) + stats.get("no_tests", 0) == 0:
        print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n")
        raise SystemExit(f"mutmut checked no mutant of {module} (did the tests fail unmutated? {work})")
    res = subprocess.run([sys.executable, "-m", "mutmut", "results"], cwd=work, env=env,
                         capture_output=True, text=True).stdout
    survivors = [ln.strip() for ln in res.splitlines() if ln.strip() and not ln.strip().endswith("killed")]
    if not keep:
        shutil.rmtree(work, ignore_errors=True)
    return {"module": module, "stats": stats, "survivors": survivors, "seconds": seconds,
            "work": str(work) if keep else None}


def score(stats: dict) -> tuple[int, int, float]:
    killed = stats.get("killed", 0) + stats.get("timeout", 0)
    survived = stats.get("survived", 0) + stats.get("no_tests", 0)
    return killed, survived, killed / max(killed + survived, 1)


def main(argv: list[str]) -> int:
    keep = "--keep" in argv
    names = [a for a in argv if not a.startswith("--")] or [m for m in MODULES if "/" not in m]
    unknown = [n for n in names if n not in MODULES]
    if unknown:
        raise SystemExit(f"unknown module(s) {unknown}; choose from {list(MODULES)}")
    total_k = total_s = 0
    for name in names:
        r = run_module(name, keep)
        k, s, sc = score(r["stats"])
        total_k, total_s = total_k + k, total_s + s
        print(f"[mutate] {name}: {k} killed, {s} survived, score {sc:.1%} "
              f"({r['seconds']:.0f} s; tests {' '.join(MODULES[name])})"
              + (f"; copy in {r['work']}" if r["work"] else ""), flush=True)
        print(f"[mutate]   mutmut: {json.dumps(r['stats'])}")
        for line in r["survivors"]:
            print(f"[mutate]   {line}")
    print(f"[mutate] all: {total_k} killed, {total_s} survived, score "
          f"{total_k / max(total_k + total_s, 1):.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
