# `make demo` and `make test` each create .venv if it is missing, install the package, then run.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: demo test bench install clean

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

test: $(VENV)/.installed
	$(BIN)/python -m pytest -q tests --nbmake notebooks

bench: $(VENV)/.installed-bench
	$(BIN)/python benchmarks/run_all.py --out results/bench

clean:
	rm -rf $(VENV) results .pytest_cache
