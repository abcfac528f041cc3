"""A Sphinx extension of the book's build (`_config.yml`: sphinx.extra_extensions): each page
loads every script once.  The theme's live-code add-on (sphinx-thebe) declares its settings
in an inline script that the build adds twice, so a browser stopped at the second copy with
"Identifier 'THEBE_JS_URL' has already been declared" on every page."""

from __future__ import annotations

from typing import Any


def script_key(script: Any) -> tuple:
    """What makes two of a page's scripts the same: the file and the attributes (an inline
    script's body among them); an inline script's file is None or "" as it was added."""
    attributes = getattr(script, "attributes", {}) or {}
    filename = getattr(script, "filename", script) or ""
    return (str(filename), tuple(sorted((k, str(v)) for k, v in attributes.items())))


def unique_scripts(scripts: list) -> list:
    """`scripts` in their order, each first copy only."""
    seen: set[tuple] = set()
    out = []
    for s in scripts:
        k = script_key(s)
        if k not in seen:
            seen.add(k)
            out.append(s)
    return out


def _page_context(app, pagename, templatename, context, doctree) -> None:
    # in place: the list is the builder's, to which later listeners (MathJax's) still add
    scripts = context.get("script_files")
    if isinstance(scripts, list):
        scripts[:] = unique_scripts(scripts)


def setup(app) -> dict:
    # first among the listeners: the event stops at the first that returns a template name
    app.connect("html-page-context", _page_context, priority=100)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
