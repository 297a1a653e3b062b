# `make demo` and `make test` each create .venv if it is missing, install the package, then run.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# A second, clean venv that gets the built wheel (not the checkout): what a user of `pip install` gets.
WHEEL_VENV ?= .venv-wheel

.PHONY: demo tables test lint format wheel-check bench install clean

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(VENV)/.installed: $(BIN)/activate pyproject.toml
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $@

$(VENV)/.installed-bench: $(VENV)/.installed
	$(BIN)/python -m pip install -q -e '.[dev,bench]'
	touch $@

install: $(VENV)/.installed

demo: $(VENV)/.installed
	$(BIN)/lfdpso-pin demo paper --out results/paper

# The paper's table into README.md and docs/benchmarks.md, from a fresh demo (CI checks them with --check).
tables: demo
	$(BIN)/python benchmarks/readme_tables.py

lint: $(VENV)/.installed
	$(BIN)/ruff check lfdpso_pin demos tests benchmarks urdf
	$(BIN)/ruff format --check lfdpso_pin demos tests benchmarks urdf

format: $(VENV)/.installed
	$(BIN)/ruff format lfdpso_pin demos tests benchmarks urdf
	$(BIN)/ruff check --fix lfdpso_pin demos tests benchmarks urdf

test: lint $(VENV)/.installed
	$(BIN)/python -m pytest -q tests --nbmake notebooks
	$(MAKE) wheel-check

# Build the wheel, install it non-editable into a clean venv, and plan from a folder outside the
# checkout: catches data files (the paper arm's URDF, the demo scripts) missing from the wheel.
wheel-check: $(VENV)/.installed
	rm -rf dist $(WHEEL_VENV)
	$(BIN)/python -m build --wheel --outdir dist . >/dev/null
	$(PYTHON) -m venv $(WHEEL_VENV)
	$(WHEEL_VENV)/bin/python -m pip install -q dist/*.whl
	bash tests/wheel_check.sh $(abspath $(WHEEL_VENV))

bench: $(VENV)/.installed-bench
	$(BIN)/python benchmarks/run_all.py --out results/bench

clean:
	rm -rf $(VENV) $(WHEEL_VENV) dist build results .pytest_cache
