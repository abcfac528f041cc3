"""Execute the book's notebooks with papermill, check them, and build the site.

`python -m cablerepro.bookbuild --scale full` stages the pages listed in `_toc.yml` into
`_build/<scale>/`, turns every notebook (stored as MyST Markdown, `cablerepro.pages`) into an
.ipynb there and executes it with papermill (kernel `python3`, the `scale` parameter, an
execution timeout), checks that each one ran cleanly, and builds the HTML with Jupyter Book,
warnings as errors, into `_build/html`.  `--rig real:rig.json` builds every page from that
rig's run instead (the `rig` parameter; `cablerepro.rigrun`): each page keeps its cells for a
rig run and drops those only a simulator can make (`pages.select_cells`).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from . import legible, pages, paths, store
from .paths import ROOT
from .rigrun import SIMULATOR, RigRun, resolved

#: The file in the staged tree that names the cache folder its pages computed into.
CACHE_RECORD = "cache-folder.txt"


class NotebookCheckError(RuntimeError):
    """An executed notebook with an error, without outputs, or without papermill metadata."""


def toc_files(root: Path = ROOT) -> list[str]:
    """Every file the table of contents lists, in order (paths without suffix)."""
    toc = yaml.safe_load((root / "_toc.yml").read_text())
    files = [toc["root"]]

    def walk(entries):
        for entry in entries or []:
            if "file" in entry:
                files.append(entry["file"])
            walk(entry.get("sections"))
            for part in entry.get("parts", []) or []:
                walk(part.get("chapters"))

    walk(toc.get("chapters"))
    for part in toc.get("parts", []) or []:
        walk(part.get("chapters"))
    return files


def toc_notebooks(root: Path = ROOT) -> list[Path]:
    """The notebooks the table of contents lists: their text sources (relative .md paths)."""
    return [Path(f + ".md") for f in toc_files(root) if pages.is_text_notebook(root / (f + ".md"))]


def check_executed(path: Path) -> None:
    """Raise `NotebookCheckError` unless `path` was executed by papermill, has outputs and
    holds no error output."""
    nb = json.loads(Path(path).read_text())
    meta = nb.get("metadata", {}).get("papermill")
    if not meta:
        raise NotebookCheckError(f"{path}: no papermill metadata (not executed by papermill)")
    if meta.get("exception"):
        raise NotebookCheckError(f"{path}: papermill recorded an exception")
    code = [c for c in nb.get("cells", []) if c.get("cell_type") == "code"]
    if not any(c.get("outputs") for c in code):
        raise NotebookCheckError(f"{path}: no code cell has any output")
    for i, cell in enumerate(code):
        for out in cell.get("outputs", []):
            if out.get("output_type") == "error":
                raise NotebookCheckError(f"{path}: code cell {i} has an error: {out.get('ename')}")


def hide_injected_parameters(path: Path) -> None:
    """Tag the cell papermill injects with the page's parameters "remove-cell", so the
    built page does not show it (the executed notebook keeps it)."""
    nb = json.loads(Path(path).read_text())
    changed = False
    for cell in nb.get("cells", []):
        tags = cell.setdefault("metadata", {}).setdefault("tags", [])
        if "injected-parameters" in tags and "remove-cell" not in tags:
            tags.append("remove-cell")
            changed = True
    if changed:
        from .store import atomic_write_text

        atomic_write_text(path, json.dumps(nb, indent=1, ensure_ascii=False) + "\n")


def stage(scale: str, root: Path = ROOT) -> Path:
    """Copy the configuration and the pages into `_build/<scale>/src`."""
    dest = root / "_build" / scale / "src"
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    for name in ("_config.yml", "_toc.yml"):
        shutil.copy2(root / name, dest / name)
    def ignore(folder: str, names: list[str]) -> set[str]:
        # checkpoints, pairings and the notebooks' text sources: the staged .ipynb replaces them
        return {n for n in names if n == ".ipynb_checkpoints" or n.endswith(".ipynb")
                or pages.is_text_notebook(Path(folder) / n)}

    shutil.copytree(root / "book", dest / "book", ignore=ignore)
    return dest


#: Where the staged site keeps MathJax (`_config.yml`: html_extra_path and mathjax_path);
#: not under _static, whose every script the book's theme would load on every page.
MATHJAX_DIR = Path("_mathjax") / "mathjax"


def stage_mathjax(src: Path) -> Path:
    """Copy MathJax (2.7, as the `jupyter-server-mathjax` package ships it) into the staged
    site, so that the built pages typeset their maths without loading anything from outside
    the site."""
    import jupyter_server_mathjax

    origin = Path(jupyter_server_mathjax.__file__).parent / "static"
    dest = src / MATHJAX_DIR
    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(origin, dest)
    return dest


#: Attributes that make a browser fetch something as the page loads (links to other sites
#: that a reader may follow, `<a href>`, are not among them).
_FETCHING = re.compile(r"<(script|link|img|iframe|source|video|audio)\b[^>]*?\b(src|href)\s*=\s*"
                       r"[\"']?((?:https?:)?//[^\"'\s>]+)", re.IGNORECASE)
_CSS_URL = re.compile(r"url\(\s*[\"']?((?:https?:)?//[^\"')\s]+)", re.IGNORECASE)


def outside_requests(html_dir: Path) -> list[str]:
    """Every script, style sheet, font, image or frame a built page (or its CSS) would load
    from outside the site: "<file>: <url>"; empty when the site works offline."""
    found = []
    for path in sorted(Path(html_dir).rglob("*")):
        if path.suffix not in (".html", ".css") or not path.is_file():
            continue
        text = path.read_text(errors="replace")
        urls = ([m.group(3) for m in _FETCHING.finditer(text)] if path.suffix == ".html"
                else []) + [m.group(1) for m in _CSS_URL.finditer(text)]
        found += [f"{path.relative_to(html_dir)}: {u}" for u in urls]
    return found


def execute(scale: str, timeout: int, root: Path = ROOT, only: list[str] | None = None,
            rig: str = SIMULATOR) -> list[Path]:
    """Execute every notebook of the table of contents with papermill into the staged tree,
    with the parameters `scale` and `rig` (the simulator, or a rig run's spec: then each page
    has its rig-run cells, `pages.select_cells`)."""
    import papermill as pm

    on_rig = rig != SIMULATOR
    if on_rig:
        rig = resolved(rig)  # each page runs in its own folder
        RigRun(rig)  # a bad spec or a missing calibration file fails here, before any page
    dest = stage(scale, root)
    done = []
    for rel in toc_notebooks(root):
        out = dest / rel.with_suffix(".ipynb")
        source = pages.to_notebook(root / rel, dest / rel.with_suffix(".source.ipynb"),
                                   on_rig=on_rig)
        if only and rel.stem not in only:
            shutil.move(source, out)
            continue
        t0 = time.perf_counter()
        print(f"[book] executing {rel} (scale={scale}, rig={rig})", flush=True)
        try:
            pm.execute_notebook(
                str(source), str(out), parameters={"scale": scale, "rig": rig},
                kernel_name="python3",
                execution_timeout=timeout, cwd=str(root / rel.parent), progress_bar=False,
            )
        finally:
            source.unlink(missing_ok=True)
        check_executed(out)
        hide_injected_parameters(out)
        print(f"[book] {rel}: ok in {time.perf_counter() - t0:.0f} s", flush=True)
        for problem in legible.page_problems(out):  # the page still builds; whoever builds it is told
            print(f"[book] {rel}: warning: {problem}", flush=True)
        done.append(out)
    store.atomic_write_bytes(dest / CACHE_RECORD, f"{paths.cache_dir().resolve()}\n".encode())
    return done


def cache_of(scale: str, root: Path = ROOT) -> Path | None:
    """The cache folder the pages of `scale` last executed in `_build` computed into (results
    that are not committed are read from there), or None where they were not executed."""
    record = root / "_build" / scale / "src" / CACHE_RECORD
    return Path(record.read_text().strip()) if record.is_file() else None


def build_html(src: Path, root: Path = ROOT) -> Path:
    """Jupyter Book 1.x, warnings as errors, into `_build/html`, with MathJax staged beside
    the pages (`stage_mathjax`)."""
    stage_mathjax(src)
    with tempfile.TemporaryDirectory(dir=root / "_build") as tmp:
        jb = Path(sys.executable).with_name("jupyter-book")
        cmd = [str(jb), "build", str(src), "-W", "-n",
               "--keep-going", "--path-output", tmp]
        subprocess.run(cmd, check=True)
        html = root / "_build" / "html"
        if html.exists():
            shutil.rmtree(html)
        shutil.move(str(Path(tmp) / "_build" / "html"), html)
    return html


def code_on_pages(html_dir: Path) -> list[str]:
    """The built pages that show a code cell's source (`_config.yml`: nb_remove_code_source
    keeps the code in the page's source only): their paths, relative to `html_dir`."""
    return [str(p.relative_to(html_dir)) for p in sorted(Path(html_dir).rglob("*.html"))
            if 'class="cell_input' in p.read_text(errors="replace")]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cablerepro.bookbuild", description=__doc__)
    p.add_argument("--scale", default="full", choices=["quick", "full"])
    p.add_argument("--timeout", type=int, default=1800, help="papermill execution timeout per cell (s)")
    p.add_argument("--no-html", action="store_true", help="execute and check only")
    p.add_argument("--fresh-cache", action="store_true",
                   help="compute everything into an empty cache folder (CI's quick run)")
    p.add_argument("--only", nargs="*", help="execute only these notebooks (by name)")
    p.add_argument("--rig", default=SIMULATOR,
                   help="build the pages from a rig run: 'real:<rig.json>' (or "
                        "'import:<module>:<callable>'); default: the simulator")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    if args.fresh_cache:
        cache = ROOT / "_build" / args.scale / "cache"
        if cache.exists():
            shutil.rmtree(cache)
        os.environ["CABLEREPRO_CACHE"] = str(cache)
    try:
        execute(args.scale, args.timeout, only=args.only, rig=args.rig)
    except NotebookCheckError as e:
        print(f"[book] {e}", file=sys.stderr)
        return 1
    if not args.no_html:
        html = build_html(ROOT / "_build" / args.scale / "src")
        outside = outside_requests(html)
        if outside:
            print("[book] the built site loads from outside itself (it must work offline):\n  "
                  + "\n  ".join(outside[:20]), file=sys.stderr)
            return 1
        code = code_on_pages(html)
        if code:
            print(f"[book] pages show code cells: {', '.join(code)}", file=sys.stderr)
            return 1
        print(f"[book] site in {html.relative_to(ROOT)}")
    print(f"[book] done in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
