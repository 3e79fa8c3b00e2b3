# Fresh machine: `make demo` (set up, then run the main job) and `make test` (set up, then test).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= demo

.PHONY: setup demo test test-all lint docs bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(BIN)/mqr-discover generate --preset paper --out $(OUT)/paper --force
	$(BIN)/mqr-discover generate --preset paper --parameters data/calibrated_parameters.json \
		--out $(OUT)/paper-calibrated --force --quiet
	$(BIN)/mqr-discover predict-anomaly --data $(OUT)/paper --out $(OUT)/anomaly --force \
		--compare-with $(OUT)/paper-calibrated
	$(BIN)/mqr-discover generate --preset sindy --out $(OUT)/sindy-data --force --quiet
	$(BIN)/mqr-discover fit-sindy --data $(OUT)/sindy-data --out $(OUT)/sindy --force
	@echo
	@echo "The paper's mode and speed statements (default mobilities, then calibrated):"
	@cat $(OUT)/paper/modes_comparison.md
	@cat $(OUT)/paper-calibrated/modes_comparison.md
	@echo
	@echo "Outputs:"
	@echo "  $(OUT)/paper/       rollers.parquet, trajectories.parquet, trajectories.png, manifest.json,"
	@echo "                      modes.csv, modes.png, modes_comparison.md/.json (docs/modes.md)"
	@echo "  $(OUT)/paper-calibrated/  the same campaign with the calibrated mobilities (data/calibrated_parameters.json)"
	@echo "  $(OUT)/anomaly/     fig4.png (+ one PNG per panel), paper_comparison.md (both models), metrics.json, model.skops"
	@echo "  $(OUT)/sindy/       equations.txt (recovered beside true), sindy.json, rollout.png"

test: setup
	$(BIN)/python -m pytest -n 2

test-all: setup
	$(BIN)/python -m pytest -n 2 -m ""

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# The API reference from the docstrings and the pages of docs/: nitpicky, warnings are errors.
docs: setup
	rm -rf docs/_build docs/generated
	$(BIN)/sphinx-build -n -W --keep-going -q -b html docs docs/_build/html

bench: setup
	$(BIN)/python bench/results.py

clean:
	rm -rf $(OUT) .pytest_cache .ruff_cache .mypy_cache
