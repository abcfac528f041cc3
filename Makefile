# The two commands of the README are `make book` and `make test`; both set up first.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
SCALE ?= full
NB_TIMEOUT ?= 1800

.PHONY: setup book test notebooks-quick reproduce lint clean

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
book: setup
	$(BIN)/python -m cablerepro.bookbuild --scale $(SCALE) --timeout $(NB_TIMEOUT)

test: setup
	$(BIN)/python -m pytest -q

# What CI runs besides the tests: every notebook at quick scale from an empty cache.
notebooks-quick: setup
	$(BIN)/python -m cablerepro.bookbuild --scale quick --no-html --fresh-cache --timeout $(NB_TIMEOUT)

# Regenerate every committed full-scale result from nothing (dataset, model, studies, evaluation).
reproduce: setup
	$(BIN)/cablerepro reproduce --scale full

lint: setup
	$(BIN)/ruff check cablerepro tests

clean:
	rm -rf _build
