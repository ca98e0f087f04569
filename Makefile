# AMB toolkit — top-level entry points. Everything runs inside .venv + install/
# (scripts/setup.sh creates both; env.sh puts them on the paths).
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := test

ENV := source ./env.sh &&
SCENARIO ?= src/amb_plant/scenarios/default.yaml
BAG ?= runs/default
RUN_ARGS ?=
PYTEST_ARGS ?=
# pytest-xdist workers for `make test` (auto: one per core); each test file runs whole on one worker, so a
# module's shared fixture is computed once. TEST_WORKERS=0 runs the suite in this process.
TEST_WORKERS ?= auto

.PHONY: setup build run test lint bench clean distclean

setup:  ## create/refresh .venv and colcon-build into install/ (fast no-op when up to date)
	bash scripts/setup.sh

build:  ## force a colcon build (the venv is refreshed only if requirements.txt changed)
	AMB_FORCE_BUILD=1 bash scripts/setup.sh

run: setup  ## run the default scenario and record a bag under runs/
	mkdir -p "$(dir $(BAG))" && rm -rf "$(BAG)"
	$(ENV) run_scenario $(SCENARIO) --bag $(BAG) $(RUN_ARGS)

test: setup  ## the lint gate, then pytest over src/*/test and test/ (see pytest.ini)
	$(ENV) ruff check .
	$(ENV) python -m pytest -n $(TEST_WORKERS) --dist loadfile $(PYTEST_ARGS)

lint: setup  ## ruff over the whole tree (rules and reasons in pyproject.toml)
	$(ENV) ruff check .

bench: setup  ## every bench/bench_*.py in turn
	$(ENV) python bench/run_all.py

clean:  ## remove colcon output and runs (keeps .venv)
	rm -rf build install log runs
	find . -path ./.venv -prune -o -name __pycache__ -type d -prune -exec rm -rf {} + 2>/dev/null || true
	find src -name '*.egg-info' -type d -prune -exec rm -rf {} + 2>/dev/null || true

distclean: clean  ## also remove .venv
	rm -rf .venv
