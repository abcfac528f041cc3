"""The built site works offline: MathJax ships with it (`bookbuild.stage_mathjax`, the
mathjax_path of `_config.yml`), and the build fails on anything a page would load from
outside the site (`bookbuild.outside_requests`) and on a page that shows code
(`bookbuild.code_on_pages`)."""

from __future__ import annotations

from pathlib import Path

import yaml

from cablerepro import bookbuild
from cablerepro.paths import ROOT


def test_outside_requests_finds_what_a_page_would_fetch_and_nothing_else(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "ok.html").write_text(
        '<script src="_static/a.js"></script><link rel="stylesheet" href="../b.css">'
        '<a href="https://arxiv.org/abs/1">the paper</a><img src="img/x.png">')
    (tmp_path / "sub" / "bad.html").write_text(
        '<script defer src="https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js"></script>'
        "<link href='//fonts.example.org/css?family=X' rel=stylesheet>"
        '<IMG SRC=http://example.org/p.png>')
    (tmp_path / "style.css").write_text(
        "a { background: url(local.png) } @font-face { src: url('https://fonts.example.org/f.woff') }")
    found = bookbuild.outside_requests(tmp_path)
    assert found == [
        "style.css: https://fonts.example.org/f.woff",
        "sub/bad.html: https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js",
        "sub/bad.html: //fonts.example.org/css?family=X",
        "sub/bad.html: http://example.org/p.png",
    ]
    (tmp_path / "sub" / "bad.html").unlink()
    (tmp_path / "style.css").unlink()
    assert bookbuild.outside_requests(tmp_path) == []


def test_the_site_ships_the_mathjax_its_configuration_loads(tmp_path):
    config = yaml.safe_load((ROOT / "_config.yml").read_text())["sphinx"]["config"]
    extra = config["html_extra_path"]
    assert extra == [bookbuild.MATHJAX_DIR.parts[0]]
    dest = bookbuild.stage_mathjax(tmp_path)
    assert dest == tmp_path / bookbuild.MATHJAX_DIR
    # mathjax_path is relative to the built site's _static folder; the extra path's contents
    # land at the site's root
    script, _, query = config["mathjax_path"].partition("?")
    built = (Path("site/_static") / script).as_posix()
    assert built.startswith("site/_static/../")
    shipped = tmp_path / extra[0] / Path(script).relative_to("..")
    assert shipped.is_file() and shipped.name == "MathJax.js"
    combined = query.removeprefix("config=")
    assert (dest / "config" / f"{combined}.js").is_file()
    webfont = config["mathjax2_config"]["HTML-CSS"]["webFont"]
    assert (dest / "fonts" / "HTML-CSS" / webfont / "woff").is_dir()


def test_code_on_pages_finds_the_pages_that_show_a_code_cell(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "page.html").write_text(
        '<div class="cell docutils container"><div class="cell_input docutils container">'
        "<pre>x = 1</pre></div></div>")
    (tmp_path / "clean.html").write_text(
        '<div class="cell docutils container"><div class="cell_output docutils container">'
        "<img src='x.png'></div></div>")
    assert bookbuild.code_on_pages(tmp_path) == ["a/page.html"]
    config = yaml.safe_load((ROOT / "_config.yml").read_text())["sphinx"]["config"]
    assert config["nb_remove_code_source"] is True
