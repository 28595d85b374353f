# vitagloc: every target sets itself up from nothing but python3.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
# pytest-xdist workers: one per core (override: make test JOBS=1)
JOBS   ?= auto

.PHONY: install test test-fast lint format demo clean chromium

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[server,dev]'
	@$(MAKE) --no-print-directory chromium
	@touch $(STAMP)

# The live view's browser test drives Debian's chromium (Playwright pointed at it); installed
# when missing and we are root, else that test skips and says why.
chromium:
	@if command -v chromium >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing Debian's chromium for the live view's browser test"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	    || echo "chromium could not be installed: the browser test will skip"; \
	else echo "no chromium (not root, or no apt-get): the browser test will skip"; fi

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
