# The two commands of the README are `make book` and `make test`; both set up first.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
SCALE ?= full
NB_TIMEOUT ?= 1800
# The quick-scale book that `make test` checks (see below).
QUICK_BOOK := _build/quick/.executed
QUICK_SOURCES := _toc.yml _config.yml $(shell find book -name '*.ipynb' -o -name '*.md') \
  $(shell find cablerepro -name '*.py')
QUICK_RUN := $(BIN)/python -m cablerepro.bookbuild --scale quick --no-html --fresh-cache \
  --timeout $(NB_TIMEOUT)

.PHONY: setup book test notebooks-quick reproduce lint mutate lab browser-check clean

# A virtual environment from environment.lock (rebuilt when the lock changes), the
# package itself, and Debian's libusb that pyrealsense2 links against.
$(BIN)/.installed: environment.lock pyproject.toml
	@ldconfig -p | grep -q 'libusb-1.0.so.0' || { \
	  echo "installing Debian's libusb-1.0-0 (needed by pyrealsense2)"; \
	  (apt-get update -qq && apt-get install -y -qq libusb-1.0-0) || \
	  { echo "could not install libusb-1.0-0: run 'apt-get install libusb-1.0-0' as root"; exit 1; }; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -r environment.lock
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	$(BIN)/python -m ipykernel install --sys-prefix --name python3 >/dev/null
	touch $@

setup: $(BIN)/.installed

# Execute every notebook of the table of contents with papermill (scale $(SCALE), reading
# the committed results in data/), then build the site into _build/html with warnings as errors.
# RIG=real:rig.json builds every page from that rig's run instead (data/rigs/<name>/; a step
# that is missing runs on the rig: book/real_rig.md, section The book from a rig).
RIG ?= sim
book: setup
	$(BIN)/python -m cablerepro.bookbuild --scale $(SCALE) --timeout $(NB_TIMEOUT) --rig $(RIG)

# The suite, book checks included: tests/test_book.py checks the notebooks executed at quick
# scale in _build/quick/src, so `make test` first executes them when they are missing or older
# than the notebooks or the package (the stamp $(QUICK_BOOK)); CABLEREPRO_BOOK_CHECKS=1 makes
# a missing executed notebook a failure instead of a skip.  CI runs `make notebooks-quick`
# first, which leaves the stamp fresh, so `make test` does not execute the notebooks again.
test: setup $(QUICK_BOOK)
	CABLEREPRO_BOOK_CHECKS=1 $(BIN)/python -m pytest -q

# What CI runs besides the tests: every notebook at quick scale from an empty cache.

notebooks-quick: setup
	$(QUICK_RUN)
	touch $(QUICK_BOOK)

$(QUICK_BOOK): $(QUICK_SOURCES) $(BIN)/.installed
	$(QUICK_RUN)
	touch $@

# Mutation testing (mutmut) of the modules that make the paper's numbers, each against the
# tests that are about it (not in CI: hours for every mutant on two cores).  MUTATE names the
# modules; tests/mutate.py maps each to its tests and prints the score and the surviving mutants
# per module; MUTATE_ARGS="--sample N" scores a seeded sample of N mutants per module.
MUTATE ?= emd stats verdicts optimisers episodes experiment dataset store
MUTATE_ARGS ?=
mutate: setup
	$(BIN)/python tests/mutate.py $(MUTATE) $(MUTATE_ARGS)

# Regenerate every committed full-scale result from nothing (dataset, model, studies, evaluation).
reproduce: setup
	$(BIN)/cablerepro reproduce --scale full

# JupyterLab on the book's notebooks with the project's kernel, on loopback, at port PORT;
# LAB_ARGS adds options of `cablerepro lab` (e.g. LAB_ARGS=--no-browser).
PORT ?= 8888
LAB_ARGS ?=
lab: setup
	$(BIN)/python -m cablerepro lab --port $(PORT) $(LAB_ARGS)

# Every page of the built site (_build/html; `make book` first when it is missing) rendered in
# headless Chromium: fails on console or script errors, missing images, untypeset maths and any
# request outside the site; a screenshot per page in _build/screenshots (not in CI: it needs
# Debian's chromium, installed here when missing, as root).
browser-check: setup
	@command -v chromium >/dev/null || { echo "installing Debian's chromium"; \
	  (apt-get update -qq && apt-get install -y -qq chromium) || \
	  { echo "could not install chromium: run 'apt-get install chromium' as root"; exit 1; }; }
	test -f _build/html/index.html || $(MAKE) book
	$(BIN)/python -m cablerepro.browsercheck --site _build/html --shots _build/screenshots

lint: setup
	$(BIN)/ruff check cablerepro tests

clean:
	rm -rf _build
