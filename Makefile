# Pneumarm: `make run` (the whole system, embedded) and `make test` (everything CI runs).
# Needs only Python >= 3.11, Node >= 20 and make; everything else is installed into .venv.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PYTEST_ARGS ?=

.PHONY: help install run test lint typecheck contracts frontend-test pytest bench bench-quick verify verify-quick clean

help:
	@echo "make run     start server + SQLite + Viser + one simulated robot (URL and login printed)"
	@echo "make test    lint, types (mypy strict on controller/), import contracts, all tests"
	@echo "make bench   all benchmarks beside their peers; results into docs/benchmarks.md"
	@echo "make verify  long soak / chaos / attack suite"

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python >= 3.11 is required (found %s)" % sys.version.split()[0])'
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check --upgrade pip
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[dev]'
	@touch $@

FRONTEND_STAMP := frontend/node_modules/.installed

$(FRONTEND_STAMP): frontend/package.json frontend/package-lock.json
	cd frontend && npm ci --no-audit --no-fund --loglevel=error
	@touch $@

frontend/dist/index.html: $(FRONTEND_STAMP) $(shell find frontend/src -type f 2>/dev/null) frontend/index.html frontend/vite.config.ts
	cd frontend && npm run build --silent

install: $(STAMP) frontend/dist/index.html

frontend-test: $(FRONTEND_STAMP)
	cd frontend && npm run typecheck --silent && npm test --silent

run: install
	$(BIN)/pneumarm run

lint: install
	$(BIN)/ruff check .

typecheck: install
	$(BIN)/mypy controller

contracts: install
	$(BIN)/lint-imports

# The browser suite runs in its own pytest process: Playwright's sync API owns an event loop in
# the main thread, which must not leak into the asyncio tests that follow it.
pytest: install
	$(BIN)/pytest $(PYTEST_ARGS) --ignore=tests/e2e
	$(BIN)/pytest $(PYTEST_ARGS) tests/e2e

test: lint typecheck contracts frontend-test pytest

bench: install
	$(BIN)/pneumarm bench all --write-docs

bench-quick: install
	$(BIN)/pneumarm bench all --quick

# Long runs: the slow-marked durability tests (30 s network cut, kill -9 of server and
# controller) with the long settings. The soak / chaos / attack suite of issue 9 joins here.
# 20 robots: protocol robots (their link traffic from one process; 20 twin controllers need
# ~2.4 cores); real twin controllers at the count this 2-core machine holds.
verify: install
	PNEUMARM_LINK_CUT_S=30 $(BIN)/pytest -m slow tests
	$(BIN)/python -m benchmarks.soak --name load20 --robots 20 --minutes 2 --users 10 --viewers 20 --reps 3 --robot-kind protocol --check
	$(BIN)/python -m benchmarks.soak --robots 20 --minutes 10 --users 50 --viewers 20 --robot-kind protocol --check
	$(BIN)/python -m benchmarks.soak --name soak-twin --robots 5 --minutes 3 --users 10 --viewers 5 --robot-kind twin --check
	$(BIN)/python -m benchmarks.chaos --robots 4 --faults 12 --check

verify-quick: install
	$(BIN)/pytest -m slow tests -k "not 30_s"
	$(BIN)/python -m benchmarks.soak --name soak-short --robots 4 --minutes 1 --users 10 --viewers 4 --reps 2 --check
	$(BIN)/python -m benchmarks.chaos --robots 2 --faults 4 --check

clean:
	rm -rf $(VENV) .venv-peers .pytest_cache .mypy_cache .ruff_cache
