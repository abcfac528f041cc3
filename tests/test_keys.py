"""Cache keys (`pipeline.key`, `pipeline.*_FIELDS`): a configuration field that changes an
artifact changes its key, and one that does not, does not.

Which fields an artifact depends on is derived from the code: every `scale.<field>` read in
the functions its computation reaches (the call graph of the package, followed by name from
the artifact's function in `pipeline`)."""

from __future__ import annotations

import ast
import dataclasses
from functools import cache
from pathlib import Path

import pytest

import cablerepro
from cablerepro import models
from cablerepro import pipeline as P
from cablerepro.config import FULL, QUICK, Scale

PKG = Path(cablerepro.__file__).parent
FIELDS = [f.name for f in dataclasses.fields(Scale)]
PROPERTIES = {"n_frames": ("n_chains", "frames_per_chain"), "n_pairs": ("n_chains", "frames_per_chain")}
ARTIFACTS = {"dataset": P.DATA_FIELDS, "model": P.MODEL_FIELDS, "evaluation": P.EVAL_FIELDS,
             "fig3": P.FIG3_FIELDS, "fig4": P.FIG4_FIELDS, "fig5": P.FIG5_FIELDS,
             "method_or_model": P.METHOD_FIELDS}
# Read only for labels, file names and the record of what made an artifact, not its content.
NOT_CONTENT = {"name", "extra"}
# Names of (configuration) arguments through which functions receive a Scale.
SCALE_NAMES = {"scale", "sc"}


def _changed(scale: Scale, field: str) -> Scale:
    v = getattr(scale, field)
    if isinstance(v, bool):
        new = not v
    elif isinstance(v, int | float):
        new = v + 1
    elif isinstance(v, tuple):
        new = tuple(x + 1 for x in v)
    elif isinstance(v, str):
        new = v + "-other"
    elif field == "recipes":  # a change to the recipe of the scale's own architecture
        new = {**v, scale.model_arch: {**v.get(scale.model_arch, {}), "epochs": 99}}
    elif isinstance(v, dict):
        new = {**v, "other": 1}
    elif v is None:  # an optional field left unset (an architecture's own batch)
        new = 16
    else:
        raise AssertionError(f"no way to change {field} = {v!r}")
    return scale.replace(**{field: new})


@pytest.mark.parametrize("artifact", list(ARTIFACTS))
@pytest.mark.parametrize("field", FIELDS)
def test_a_field_changes_the_key_exactly_when_it_is_one_of_the_artifacts(artifact, field):
    fields = ARTIFACTS[artifact]
    for base in (QUICK, FULL, QUICK.replace(model_arch="kin")):
        # a training field the architecture does not read (models.unused_fields)
        other = models.unused_fields(base)
        changed = _changed(base, field)
        if field == "model_arch":
            changed = base.replace(model_arch="kin" if base.model_arch == "paper" else "paper")
        same = P.key(base, fields) == P.key(changed, fields)
        assert same == (field not in fields or field in other), (artifact, field, base.model_arch)


def test_keys_of_different_scales_differ():
    for fields in ARTIFACTS.values():
        assert P.key(QUICK, fields) != P.key(FULL, fields)


# ------------------------------------------------------------------ fields read by the code


def _module_name(f: Path) -> str:
    rel = f.relative_to(PKG.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.parts[-1] == "__init__" else rel.parts
    return ".".join(parts)  # a package's __init__ is the package


@cache
def _modules() -> dict[str, tuple[dict[str, ast.AST], dict[str, str]]]:
    """Per module of the package: its top-level functions by name, and the names it imports
    from the package (anywhere in the module): alias -> "module" or "module:function"."""
    out = {}
    for f in PKG.rglob("*.py"):
        mod = _module_name(f)
        tree = ast.parse(f.read_text())
        funcs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
        imports: dict[str, str] = {}
        pkg = mod.rsplit(".", 1)[0] if not f.name == "__init__.py" else mod
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = pkg.rsplit(".", node.level - 1)[0] if node.level > 1 else pkg
                src = f"{base}.{node.module}" if node.module else base
                for a in node.names:
                    target = f"{src}.{a.name}" if node.module is None else f"{src}:{a.name}"
                    imports[a.asname or a.name] = target
        out[mod] = (funcs, imports)
    return out


def _reads_and_calls(fn: ast.AST, mod: str, imports: dict[str, str], funcs) -> tuple[set, set]:
    """Scale fields read in `fn` (nested functions included) and the package functions it
    calls, as "module:function"."""
    reads, calls = set(), set()
    for node in ast.walk(fn):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                and node.value.id in SCALE_NAMES:
            if node.attr in FIELDS:
                reads.add(node.attr)
            reads.update(PROPERTIES.get(node.attr, ()))
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Name):
            if f.id == "getattr" and node.args and isinstance(node.args[0], ast.Name) \
                    and node.args[0].id in SCALE_NAMES:
                reads.add("<dynamic>")
            elif f.id in funcs:
                calls.add(f"{mod}:{f.id}")
            elif ":" in imports.get(f.id, ""):
                calls.add(imports[f.id])
        elif isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
            target = imports.get(f.value.id, "")
            if target and ":" not in target:
                calls.add(f"{target}:{f.attr}")
    return reads, calls


# The key function itself reads the architecture only to leave out the other architecture's
# training fields (models.unused_fields); that read makes no content, so the walk does not enter it.
KEY_FUNCTIONS = {"cablerepro.pipeline:key"}
# Fields read with getattr over a list (e.g. dataset.collection_config).
DYNAMIC = {"cablerepro.dataset.files:collection_config": ("cablerepro.dataset", "COLLECTION_FIELDS")}


def fields_read(entry: str) -> set[str]:
    """Scale fields read by pipeline.<entry> and everything it calls in the package."""
    import importlib

    mods = _modules()
    seen, todo, reads = set(), [f"cablerepro.pipeline:{entry}"], set()
    while todo:
        name = todo.pop()
        mod, fn_name = name.split(":")
        if name in seen or name in KEY_FUNCTIONS or mod not in mods:
            continue
        if fn_name not in mods[mod][0]:  # a name a package re-exports from one of its modules
            target = mods[mod][1].get(fn_name, "")
            if ":" in target:
                todo.append(target)
            continue
        seen.add(name)
        funcs, imports = mods[mod]
        r, c = _reads_and_calls(funcs[fn_name], mod, imports, funcs)
        if "<dynamic>" in r:
            assert name in DYNAMIC, f"{name} reads Scale fields dynamically"
            m, attr = DYNAMIC[name]
            r = (r - {"<dynamic>"}) | set(getattr(importlib.import_module(m), attr))
        reads |= r
        todo.extend(c)
    return reads - NOT_CONTENT


@pytest.mark.parametrize("artifact", list(ARTIFACTS))
def test_every_field_the_computation_reads_is_in_its_key_and_no_other(artifact):
    read = fields_read(artifact)
    fields = set(ARTIFACTS[artifact])
    assert read - fields == set(), f"{artifact} reads {sorted(read - fields)}, not in its key"
    assert fields - read == set(), f"{artifact}'s key has {sorted(fields - read)}, never read"


def test_the_derivation_can_tell():
    """The call graph reaches what each artifact is computed from."""
    assert {"n_chains", "frames_per_chain", "sim_noise", "seed"} <= fields_read("dataset")
    assert {"epochs", "lr", "batch_size"} <= fields_read("model")
    assert {"n_trials", "m_samples", "target_step", "n_episodes"} <= fields_read("evaluation")
    assert "fig4_runs" in fields_read("fig4") and "sigma2_pareto" in fields_read("fig5")
    assert "n_episodes" not in fields_read("fig5")
