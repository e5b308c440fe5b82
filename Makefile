# The two commands of the README:  make demo  and  make test.
# Each creates .venv on first use (torch pinned to the local CPU build) and reuses it after.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint typecheck bench clean

$(STAMP): pyproject.toml
	@command -v $(PY) >/dev/null 2>&1 || { echo "need $(PY) on PATH (Python 3.11+)"; exit 1; }
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch first and exactly pinned: a range would pull a multi-GB CUDA build.
	$(BIN)/python -m pip install -q "torch==2.13.0"
	$(BIN)/python -m pip install -q -e ".[train,viewer,spot,franka,ray,dev,test-robots]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/unitac demo

test: $(STAMP)
	@bash scripts/ensure_chromium.sh || echo "chromium unavailable: browser tests will skip"
	$(BIN)/python -m ruff check src tests benchmarks
	$(BIN)/python -m mypy
	PYTHONFAULTHANDLER=1 $(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/python -m ruff check src tests benchmarks
	$(BIN)/python -m ruff format --check src tests benchmarks

typecheck: $(STAMP)
	$(BIN)/python -m mypy

bench: $(STAMP)
	$(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
