# Jupyter Book 1.x configuration.  Notebooks are executed by papermill before the build
# (`python -m cablerepro.bookbuild`), so the build itself never executes them.
title: "cablerepro: dynamic cable manipulation, reproduced"
author: cablerepro contributors
copyright: "2026"
only_build_toc_files: true
exclude_patterns: [_build, .venv, "**.ipynb_checkpoints", README.md, data, tests]

execute:
  execute_notebooks: "off"

parse:
  myst_enable_extensions:
    - dollarmath
    - amsmath
    - colon_fence

html:
  use_repository_button: false
  use_issues_button: false
  use_edit_page_button: false
  extra_footer: ""

sphinx:
  config:
    html_show_copyright: false
    suppress_warnings: ["mystnb.unknown_mime_type"]
    nb_merge_streams: true
