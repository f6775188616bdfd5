# Every install step lives here: `make test` works from a fresh clone with no .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test serve lint bench reproduce browser-deps node-deps clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,ray]'
	touch $(STAMP)

install: $(STAMP)

# Debian's Chromium for the browser tests (Playwright's own browser download does not work here).
browser-deps:
	@if [ ! -x /usr/bin/chromium ]; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
	  else echo "chromium missing: make test's browser tests will fail (apt-get install chromium)"; fi; \
	fi

# axe-core for the browser tests' accessibility checks (tests/frontend/test_frontend_a11y.py), from the npm
# registry at the version package-lock.json pins, into node_modules/ (git-ignored); npm from Debian if missing.
NPM ?= npm
AXE := node_modules/axe-core/axe.min.js

node-deps: $(AXE)

$(AXE): package.json package-lock.json
	@if ! command -v $(NPM) >/dev/null 2>&1; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq npm >/dev/null; \
	  else echo "npm missing (apt-get install npm): axe-core cannot be installed"; exit 1; fi; \
	fi
	$(NPM) ci --no-audit --no-fund --loglevel=error
	touch $@

# HTLAB_FULL_SUITE=1: a skipped test is a failure (tests/conftest.py); by hand, pytest skips what is missing.
# TEST_JOBS pytest-xdist processes (tests/conftest.py groups what must share one); TEST_JOBS=0: one process.
# 3 on 2 cores: the processes wait on the servers and workers their tests start (1511 tests: 969 s at 3, 1098 s
# at 2, the same clone on an idle 2-core EPYC).
TEST_JOBS ?= 3
test: $(STAMP) browser-deps node-deps
	$(BIN)/ruff check .
	HTLAB_FULL_SUITE=1 HTLAB_AXE=$(CURDIR)/$(AXE) $(BIN)/python -m pytest -n $(TEST_JOBS) --dist loadgroup

serve: $(STAMP)
	$(BIN)/htlab serve

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/htlab bench

reproduce: $(STAMP)
	$(BIN)/htlab reproduce --quick --out reproduce-quick

clean:
	rm -rf $(VENV) build dist *.egg-info
