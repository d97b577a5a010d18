# exo4: one-command setup, tests and the main job.  `make help` lists the targets.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
PKGS   := exo4_description exo4_drivers exo4_control exo4_sim
STAMP  := $(VENV)/.exo4-installed
# Cores that must type-check (no rclpy in them).
MYPY_TARGETS := exo4_description/exo4_description exo4_control/exo4_control exo4_sim/exo4_sim exo4_drivers/exo4_drivers

.PHONY: help venv lint test test-fast demo figures bench clean

help:
	@echo "make test     - create .venv if needed, run linters and the whole test suite"
	@echo "make demo     - main job: KUKA coupling trial over real topics, bags + Table 2 summary"
	@echo "make figures  - reproduce the paper's simulation figures (exo4-experiment all)"
	@echo "make bench    - benchmarks (see bench/README.md)"

$(STAMP): requirements.txt $(foreach p,$(PKGS),$(p)/setup.py)
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -r requirements.txt
	$(BIN)/python -m pip install -q --no-deps --config-settings editable_mode=compat $(foreach p,$(PKGS),-e ./$(p))
	@touch $@

venv: $(STAMP)

lint: venv
	$(BIN)/ruff check .
	$(BIN)/mypy $(MYPY_TARGETS)

test: lint
	$(BIN)/python -m pytest

demo: venv
	$(BIN)/exo4-bringup demo

figures: venv
	$(BIN)/exo4-experiment all

bench: venv
	$(BIN)/python bench/run_all.py

clean:
	rm -rf $(VENV) build install log .pytest_cache .mypy_cache .ruff_cache
