# exo4: one-command setup, tests and the main job.  `make help` lists the targets.
#
# `make test` is the README's test command and what .ci/run calls: it creates .venv when
# there is none, installs requirements.txt and the four packages (editable) into it, then
# runs ruff, mypy and the whole pytest suite, and fails when any of them fails.  The
# install is redone only when requirements.txt, a package's setup.py/setup.cfg/package.xml
# or this Makefile changed (the stamp file below).
SHELL  := /bin/bash
.SHELLFLAGS := -euo pipefail -c
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
PKGS   := exo4_description exo4_drivers exo4_control exo4_sim
STAMP  := $(VENV)/.exo4-installed
PKG_METADATA := $(foreach p,$(PKGS),$(p)/setup.py $(p)/setup.cfg $(p)/package.xml)
# Type-check every package's Python package that exists (others may still be being written),
# the graph tests' harness (its injector runs as a node process) and the shared test code.
MYPY_TARGETS := $(wildcard $(foreach p,$(PKGS),$(p)/$(p))) test/fault_harness test/testkit
PYTEST_ARGS ?=
# Both test targets end with the 20 slowest tests, so a test that grows slow shows.
DURATIONS := --durations=20

.PHONY: help venv lint test test-fast demo figures bench clean

help:
	@echo "make test       - create .venv if needed, run ruff, mypy and the whole test suite;"
	@echo "                  prints the 20 slowest tests"
	@echo "make test-fast  - the same without the tests marked slow (graph runs, colcon build,"
	@echo "                  the paper's sweeps, ...): under 2 minutes, every package"
	@echo "make demo       - main job: KUKA coupling trial over real topics, bags + Table 2 summary"
	@echo "make figures    - reproduce the paper's simulation figures (exo4-experiment all)"
	@echo "make bench      - benchmarks (see bench/README.md)"
	@echo "make clean      - remove .venv and build/install/log/cache folders"

# The ROS wheels are built for CPython 3.11, hence PYTHON.  pip is pinned in
# requirements.txt and upgraded first, so that the resolver is the same everywhere.
# The packages are installed editable in compat mode (a .pth entry per package root): the
# default strict mode would let the package root dirs (exo4_description/ holding
# exo4_description/) shadow the Python packages as namespace packages.
# --no-build-isolation builds them with the pinned setuptools and wheel of the venv.
$(STAMP): requirements.txt $(PKG_METADATA) Makefile
	@command -v $(PYTHON) >/dev/null || { echo "$(PYTHON) not found: exo4 needs CPython 3.11" \
	    "(the ROS 2 wheels are cp311); set PYTHON=/path/to/python3.11" >&2; exit 1; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q "$$(grep -E '^pip==' requirements.txt)"
	$(BIN)/python -m pip install -q -r requirements.txt
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation \
	    --config-settings editable_mode=compat $(foreach p,$(PKGS),-e ./$(p))
	@touch $@

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy $(MYPY_TARGETS)

test: lint
	$(BIN)/python -m pytest $(DURATIONS) $(PYTEST_ARGS)

test-fast: lint
	$(BIN)/python -m pytest -m "not slow" $(DURATIONS) $(PYTEST_ARGS)

demo: $(STAMP)
	$(BIN)/exo4-bringup demo

figures: $(STAMP)
	$(BIN)/exo4-experiment all

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

clean:
	rm -rf $(VENV) build install log .pytest_cache .mypy_cache .ruff_cache .hypothesis
