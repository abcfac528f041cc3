"""The built book as a reader's browser shows it: every page of `_build/html` rendered in
headless Chromium (Debian's `chromium`, driven by Playwright), served from a local HTTP
server, with a screenshot per page.  A page fails on

- a console error or an uncaught script error;
- a request to any host but the local server (the site must work offline; such a request is
  aborted, never sent);
- a request that fails or answers 4xx/5xx (a missing image, script, style sheet or font);
- an image that did not load;
- maths left untypeset: ``\\(``, ``\\[`` or ``$$`` in the visible text once MathJax is done.

Per page it also reports the reading time of its visible text, how far its most shrunk figure
is scaled down, and how many tables are wider than the text column (scrollable).

``python -m cablerepro.browsercheck [--site _build/html] [--shots _build/screenshots]``;
`make browser-check`.  The verdict on what a page recorded is `page_problems`, a plain
function of the recorded events (tested without a browser).
"""

from __future__ import annotations

import argparse
import functools
import http.server
import shutil
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

from .pages import WORDS_PER_MINUTE
from .paths import ROOT

#: Pages Sphinx writes that are not the book's (no content of their own to check).
SKIPPED_PAGES = ("genindex.html", "search.html", "py-modindex.html")
#: The reader's window: a laptop screen.
VIEWPORT = {"width": 1366, "height": 900}
#: The longest a page may take to load and typeset (ms).
PAGE_TIMEOUT_MS = 60_000
#: Markers of maths that MathJax did not typeset, in a page's visible text.
RAW_MATHS = ("\\(", "\\[", "$$")

_WAIT_FOR_MATHS = """async () => {
  if (window.MathJax && MathJax.Hub && MathJax.Hub.Queue) {
    await new Promise(done => MathJax.Hub.Queue(done));
  } else if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
    await MathJax.startup.promise;
  }
}"""

_BROKEN_IMAGES = """() => Array.from(document.images)
  .filter(i => !i.complete || i.naturalWidth === 0)
  .map(i => i.getAttribute('src') || '(no src)')"""

_VISIBLE_TEXT = "() => document.querySelector('main') ? " \
                "document.querySelector('main').innerText : document.body.innerText"

_FIGURES = """() => Array.from(document.querySelectorAll('main img'))
  .filter(i => i.naturalWidth > 0)
  .map(i => [i.getAttribute('src') || '', i.naturalWidth, Math.round(i.getBoundingClientRect().width)])"""

_TABLES = """() => { const col = document.querySelector('main article') || document.querySelector('main');
  const right = col.getBoundingClientRect().right;
  return Array.from(document.querySelectorAll('main table'))
    .filter(t => t.getBoundingClientRect().right > right + 1).length; }"""


@dataclass
class PageRecord:
    """What a browser recorded while one page loaded."""

    page: str
    console_errors: list[str] = field(default_factory=list)
    script_errors: list[str] = field(default_factory=list)
    outside: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)  # "<url>: <reason or status>"
    broken_images: list[str] = field(default_factory=list)
    text: str = ""
    figures: list = field(default_factory=list)  # [src, natural px, displayed px]
    tables_wider: int = 0  # tables wider than the text column (shown scrollable)

    @property
    def reading_minutes(self) -> float:
        """The page's visible text at `WORDS_PER_MINUTE`."""
        return len(self.text.split()) / WORDS_PER_MINUTE

    @property
    def smallest_figure_scale(self) -> float | None:
        """The smallest displayed / natural width of the page's figures (None: no figure)."""
        scales = [shown / natural for _src, natural, shown in self.figures if natural]
        return min(scales) if scales else None

    def summary(self) -> str:
        scale = self.smallest_figure_scale
        return (f"{len(page_problems(self))} problem(s); reading {self.reading_minutes:.1f} min; "
                f"{len(self.figures)} figure(s)"
                + (f", the most shrunk shown at {100 * scale:.0f} % of its width" if scale else "")
                + f"; {self.tables_wider} table(s) wider than the text column")


def raw_maths(text: str) -> list[str]:
    """The lines of a page's visible text that still hold maths markers."""
    return [line.strip()[:120] for line in text.splitlines() if any(m in line for m in RAW_MATHS)]


def page_problems(rec: PageRecord) -> list[str]:
    """Every problem of one page's record, as a sentence; empty when the page is fine."""
    out = [f"console error: {m}" for m in rec.console_errors]
    out += [f"script error: {m}" for m in rec.script_errors]
    out += [f"request outside the site (aborted): {u}" for u in rec.outside]
    out += [f"failed request: {m}" for m in rec.failed]
    out += [f"image did not load: {s}" for s in rec.broken_images]
    out += [f"maths not typeset: {line}" for line in raw_maths(rec.text)]
    return [f"{rec.page}: {p}" for p in out]


def site_pages(site: Path) -> list[str]:
    """The book's pages in `site`, as paths relative to it."""
    pages = sorted(str(p.relative_to(site)) for p in site.rglob("*.html")
                   if not any(part.startswith(("_", ".")) for part in p.relative_to(site).parts))
    return [p for p in pages if Path(p).name not in SKIPPED_PAGES]


def find_chromium() -> str:
    """The Chromium executable; a clear error naming how to install it when there is none."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    raise FileNotFoundError("no Chromium on this machine: install Debian's 'chromium' "
                            "(apt-get install chromium) to render the book's pages")


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:  # the check reports what matters
        pass


def serve(site: Path) -> tuple[http.server.ThreadingHTTPServer, str]:
    """`site` on an HTTP server on a free local port, in a thread -> (server, base URL)."""
    handler = functools.partial(_Quiet, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_address[1]}/"


def record_page(browser, base: str, page_path: str, shot: Path | None) -> PageRecord:
    """Load one page in a fresh browser context and record what happened."""
    rec = PageRecord(page_path)
    own = urlsplit(base).netloc
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()

    def route(r) -> None:
        url = r.request.url
        if urlsplit(url).scheme in ("data", "blob") or urlsplit(url).netloc == own:
            r.continue_()
        else:
            rec.outside.append(url)
            r.abort()

    def response(resp) -> None:
        if resp.status >= 400:
            rec.failed.append(f"{resp.url}: HTTP {resp.status}")

    def failed(req) -> None:
        if req.url not in rec.outside:
            rec.failed.append(f"{req.url}: {req.failure}")

    page.route("**/*", route)
    page.on("console", lambda m: rec.console_errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: rec.script_errors.append(str(e)))
    page.on("response", response)
    page.on("requestfailed", failed)
    try:
        page.goto(base + page_path, wait_until="networkidle", timeout=PAGE_TIMEOUT_MS)
        page.evaluate(_WAIT_FOR_MATHS)
        rec.broken_images = page.evaluate(_BROKEN_IMAGES)
        rec.text = page.evaluate(_VISIBLE_TEXT)
        rec.figures = page.evaluate(_FIGURES)
        rec.tables_wider = page.evaluate(_TABLES)
        if shot is not None:
            shot.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(shot), full_page=True)
    finally:
        context.close()
    return rec


def check_site(site: Path, shots: Path | None = None,
               chromium: str | None = None) -> tuple[list[PageRecord], list[str]]:
    """Render every page of `site` -> (the records, every problem found)."""
    from playwright.sync_api import sync_playwright

    site = Path(site)
    if not (site / "index.html").is_file():
        raise FileNotFoundError(f"{site} holds no built site (no index.html): build the book "
                                "first (make book)")
    pages = site_pages(site)
    server, base = serve(site)
    records = []
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium or find_chromium(),
                                         args=["--no-sandbox"])
            try:
                for p in pages:
                    shot = shots / Path(p).with_suffix(".png") if shots is not None else None
                    records.append(record_page(browser, base, p, shot))
            finally:
                browser.close()
    finally:
        server.shutdown()
    return records, [msg for r in records for msg in page_problems(r)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cablerepro.browsercheck", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--site", default=str(ROOT / "_build" / "html"), help="the built site")
    p.add_argument("--shots", default=str(ROOT / "_build" / "screenshots"),
                   help="where each page's full-page screenshot goes")
    args = p.parse_args(argv)
    try:
        records, problems = check_site(Path(args.site), Path(args.shots))
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for r in records:
        print(f"[browser] {r.page}: {r.summary()}")
    if problems:
        print("[browser] problems:\n  " + "\n  ".join(problems), file=sys.stderr)
        return 1
    print(f"[browser] {len(records)} page(s) fine; screenshots in {args.shots}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
