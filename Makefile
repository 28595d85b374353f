# vitagloc: every target sets itself up from nothing but python3.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
# pytest-xdist workers: one per core (override: make test JOBS=1)
JOBS   ?= auto

.PHONY: install test test-fast lint format demo clean

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[server,dev]'
	@touch $(STAMP)

install: $(STAMP)  ## create .venv and install vitagloc with the server extras and the dev tools

test: $(STAMP)  ## the whole suite, in parallel (what CI runs)
	$(BIN)/python -m pytest -n $(JOBS)

test-fast: $(STAMP)  ## the unit tests only (no end-to-end runs), in parallel
	$(BIN)/python -m pytest -n $(JOBS) -m "not slow"

lint: $(STAMP)  ## ruff lint and format check, the type checker, the rooms' import layers
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python tools/static_checks.py

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

demo: $(STAMP)  ## simulated robot + service over Zenoh, ATE table and plot in out/demo/
	$(BIN)/vitagloc demo

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache .mypy_cache *.egg-info
