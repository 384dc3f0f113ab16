# Every target creates .venv with pip when it is absent, then does its job.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
export MPLBACKEND := Agg

.PHONY: demo test test-fast lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e '.[test,bench]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/jerkocp demo --out demo-output

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples docs/make_api.py
	$(BIN)/python -m pytest src tests

test-fast: $(STAMP)
	$(BIN)/python -m pytest src tests -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples docs/make_api.py

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) build dist src/*.egg-info demo-output .pytest_cache .ruff_cache
