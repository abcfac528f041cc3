"""The real-browser check of the built site: its verdict on recorded events (no browser
needed), and, where Debian's chromium is installed, a constructed site rendered for real."""

from __future__ import annotations

import shutil

import pytest

from cablerepro import browsercheck as bc


def test_a_clean_record_has_no_problems():
    assert bc.page_problems(bc.PageRecord("a.html", text="typeset maths and prose")) == []


@pytest.mark.parametrize("field, value, words", [
    ("console_errors", ["boom"], "console error: boom"),
    ("script_errors", ["ReferenceError: x"], "script error: ReferenceError: x"),
    ("outside", ["https://cdn.example.com/m.js"], "request outside the site"),
    ("failed", ["http://127.0.0.1:1/x.png: HTTP 404"], "failed request"),
    ("broken_images", ["fig.png"], "image did not load: fig.png"),
    ("text", "where \\(I_t\\) is the image", "maths not typeset"),
    ("text", "display $$x^2$$ here", "maths not typeset"),
])
def test_each_kind_of_problem_is_named_with_its_page(field, value, words):
    problems = bc.page_problems(bc.PageRecord("p/q.html", **{field: value}))
    assert len(problems) == 1 and problems[0].startswith("p/q.html: ") and words in problems[0]


def test_a_record_reports_reading_time_figure_scale_and_wide_tables():
    rec = bc.PageRecord("a.html", text="word " * 400, figures=[["a.png", 1400, 700], ["b.png", 500, 500]],
                        tables_wider=2)
    assert rec.reading_minutes == 2.0 and rec.smallest_figure_scale == 0.5
    assert rec.summary() == ("0 problem(s); reading 2.0 min; 2 figure(s), the most shrunk shown at "
                             "50 % of its width; 2 table(s) wider than the text column")
    assert bc.PageRecord("b.html").smallest_figure_scale is None


def test_raw_maths_keeps_only_lines_with_markers():
    assert bc.raw_maths("plain\nstill \\[x\\] raw\nprice in $ only") == ["still \\[x\\] raw"]


def test_site_pages_skip_sphinx_pages_and_static_folders(tmp_path):
    for rel in ("index.html", "book/a.html", "genindex.html", "search.html",
                "_static/x.html", "_mathjax/y.html", "book/b.txt"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("<html></html>")
    assert bc.site_pages(tmp_path) == ["book/a.html", "index.html"]


def test_no_chromium_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(FileNotFoundError, match="apt-get install chromium"):
        bc.find_chromium()


def test_a_folder_without_a_site_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no index.html"):
        bc.check_site(tmp_path, chromium="/nonexistent")


@pytest.mark.skipif(not any(shutil.which(n) for n in ("chromium", "chromium-browser")),
                    reason="needs Debian's chromium")
def test_a_constructed_site_in_a_real_browser(tmp_path):
    site = tmp_path / "site"
    (site / "img").mkdir(parents=True)
    # a 1 x 1 PNG
    (site / "img" / "ok.png").write_bytes(bytes.fromhex(
        "89504e470d0a1a0a0000000d49484452000000010000000108060000001f15c4890000000d4944415478"
        "da63f8cfc0f01f0005000201a2f4a9e80000000049454e44ae426082"))
    (site / "index.html").write_text(
        "<html><body><main><p>a clean page</p><img src='img/ok.png'></main></body></html>")
    (site / "bad.html").write_text(
        "<html><body><main><p>raw \\(x\\)</p><img src='img/missing.png'>"
        "<script>console.error('boom')</script>"
        "<script src='https://cdn.example.com/a.js'></script></main></body></html>")
    records, problems = bc.check_site(site, tmp_path / "shots")
    by_page = {r.page: bc.page_problems(r) for r in records}
    assert by_page["index.html"] == []
    bad = " | ".join(by_page["bad.html"])
    for words in ("console error: boom", "outside the site (aborted): https://cdn.example.com",
                  "image did not load: img/missing.png", "HTTP 404", "maths not typeset"):
        assert words in bad
    assert problems == by_page["bad.html"]
    assert (tmp_path / "shots" / "index.png").stat().st_size > 0
    clean = next(r for r in records if r.page == "index.html")
    assert clean.figures == [["img/ok.png", 1, 1]] and clean.tables_wider == 0


def test_the_build_keeps_each_script_once_in_order():
    from sphinx.builders.html._assets import _JavaScript

    from cablerepro import sphinxext

    a = _JavaScript(None, body="const THEBE_JS_URL = 1")
    same = _JavaScript("", body="const THEBE_JS_URL = 1")  # added again, with "" for None
    f, g = _JavaScript("_static/a.js"), _JavaScript("_static/a.js", **{"async": "async"})
    scripts = [f, a, g, same, _JavaScript("_static/a.js")]
    assert sphinxext.unique_scripts(scripts) == [f, a, g]


def test_the_book_config_loads_the_extension_and_names_a_theme_mode():
    import yaml

    from cablerepro.paths import ROOT

    cfg = yaml.safe_load((ROOT / "_config.yml").read_text())["sphinx"]
    assert "cablerepro.sphinxext" in cfg["extra_extensions"]
    assert cfg["config"]["html_context"]["default_mode"] in ("light", "dark", "auto")
    blank = cfg["config"]["mathjax2_config"]["HTML-CSS"]["styles"]["@font-face"]
    assert "about:blank" not in blank["src"]
