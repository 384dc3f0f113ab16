# Every target creates .venv with pip when it is absent, then does its job.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
export MPLBACKEND := Agg

.PHONY: demo test test-all test-fast lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e '.[test,bench,distributed]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/jerkocp demo --out demo-output

# `make test`: ruff and every test but the `slow` ones, which repeat what others cover
# in a longer form (every bad CLI invocation as a subprocess, the whole demo, every
# benchmark script on tiny sizes); `make test-all` runs those too.
test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples docs/make_api.py
	$(BIN)/python -m pytest src tests -m "not slow" --durations=15

test-all: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples docs/make_api.py
	$(BIN)/python -m pytest src tests

test-fast: test

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples docs/make_api.py

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) build dist src/*.egg-info demo-output .pytest_cache .ruff_cache

# `make fuzz`: the properties of tests/test_properties.py under the `fuzz` hypothesis
# profile (tests/strategies.py), in rounds with fresh seeds until FUZZ_SECONDS have
# passed (the last round is stopped at the deadline); each round's log and failures go
# to FUZZ_DIR, a summary of everything found is printed at the end (docs/fuzzing.md).
FUZZ_SECONDS ?= 600
FUZZ_DIR     ?= $(or $(TMPDIR),/tmp)/jerkocp-fuzz
.PHONY: fuzz
fuzz: $(STAMP)
	@mkdir -p $(FUZZ_DIR); rm -f $(FUZZ_DIR)/round-*.log; \
	start=$$(date +%s); end=$$((start + $(FUZZ_SECONDS))); round=0; \
	while [ $$(date +%s) -lt $$((end - 20)) ]; do \
	  round=$$((round + 1)); seed=$$(od -An -N4 -tu4 /dev/urandom | tr -d ' '); \
	  log=$(FUZZ_DIR)/round-$$round.log; left=$$((end - $$(date +%s))); \
	  echo "== fuzz round $$round (seed $$seed, at most $$left s) -> $$log"; \
	  HYPOTHESIS_PROFILE=fuzz PYTHONPATH=src$${PYTHONPATH:+:$$PYTHONPATH} \
	    COLUMNS=200 timeout -s INT -k 60 $$left $(BIN)/python -m pytest tests/test_properties.py -q \
	    -p no:cacheprovider --hypothesis-seed=$$seed --hypothesis-show-statistics \
	    >$$log 2>&1; \
	  grep -E '^(FAILED|ERROR) |^[0-9]+ (passed|failed)|[0-9]+ (passed|failed).* in |Interrupted' $$log \
	    | sed 's/^/   /'; \
	done; \
	echo "== fuzz: $$round rounds in $$(( $$(date +%s) - start )) s; logs in $(FUZZ_DIR)"; \
	if grep -qh '^FAILED ' $(FUZZ_DIR)/round-*.log; then \
	  echo "== properties that failed (rounds in which they failed; the failing example,"; \
	  echo "   shrunk, and a @reproduce_failure blob are in the round's log):"; \
	  grep -h '^FAILED ' $(FUZZ_DIR)/round-*.log | sed 's/ - .*//' | sort | uniq -c; \
	  echo "== distinct errors (count over all rounds, shrinking included):"; \
	  sed -nE 's/^(    \| |E +)(([A-Za-z]+Error|[A-Za-z]+Warning|Exception)(: .*)?)$$/\2/p' $(FUZZ_DIR)/round-*.log \
	    | cut -c1-150 | sort | uniq -c | sort -rn | head -40; \
	else echo "== no property failed"; fi
