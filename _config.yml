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
  # each page loads every script once (cablerepro/sphinxext.py)
  extra_extensions: [cablerepro.sphinxext]
  config:
    # the theme's light mode on a first visit (without it the theme reports an empty mode as
    # an error in the browser's console)
    html_context: {default_mode: light}
    # MathJax ships with the site (bookbuild.stage_mathjax copies it to _mathjax/mathjax/,
    # which the build puts at the site's root): nothing loads from outside the site
    html_extra_path: ["_mathjax"]
    mathjax_path: "../mathjax/MathJax.js?config=TeX-AMS-MML_HTMLorMML-full"
    # MathJax 2: the pages mark notebook content tex2jax_ignore; typeset Sphinx's maths
    mathjax2_config:
      tex2jax:
        processClass: "math|tex2jax_process|mathjax_process|output_area"
        inlineMath: [["\\(", "\\)"]]
        displayMath: [["\\[", "\\]"]]
        processEscapes: true
      # the STIX web fonts are the ones the package ships; the blank font that HTML-CSS
      # measures against is named locally, not fetched from about:blank (which a browser
      # refuses, with an error in its console)
      HTML-CSS:
        availableFonts: []
        preferredFont: null
        webFont: "STIX-Web"
        imageFont: null
        styles: {"@font-face": {font-family: "MathJax_Blank", src: "local('MathJax_Blank')"}}
      SVG: {font: "STIX-Web"}
    html_show_copyright: false
    suppress_warnings: ["mystnb.unknown_mime_type"]
    nb_merge_streams: true
    # the pages show figures, tables and prose; the code stays in the page's source (the
    # download button, or `make lab`)
    nb_remove_code_source: true
