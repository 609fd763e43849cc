# Quick start: `make compare` then `make test`. Both set themselves up first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup browser test compare barn dynabarn clean

setup: $(STAMP)

# Re-installs only when the project's metadata changes, so a second call costs seconds.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,ray]'
	touch $(STAMP)

# The report's browser test drives Debian's Chromium (not a downloaded browser build).
browser:
	@test -x /usr/bin/chromium || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
	  else echo "make test needs Debian's chromium: sudo apt-get install chromium" >&2; exit 1; fi; }

# pytest in two processes (pytest-xdist), each taking whole test files (their module fixtures are built once).
test: setup browser
	$(BIN)/ruff check testbed planners tests
	$(BIN)/mypy
	$(BIN)/lint-imports --no-cache
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

compare: setup
	$(BIN)/testbed compare --out reports/compare

# Every planner on BARN's 50 test worlds, the compact (Jackal-sized) robot, one seed, no video; the paper's
# method both with the safety layer and raw.
BARN_PLANNERS := apf,apf-improved,apf-tangential,apf-tangential@safety=off,apf-guided,dwa,rrtstar,shortest
barn: setup
	$(BIN)/testbed compare --suite barn-test --planners $(BARN_PLANNERS) --robot compact --seeds 1 --video none \
	  --out reports/barn

# Every planner on DynaBARN's 60 worlds of moving cylinders, the compact robot, one seed, no video: a table per
# difficulty class in the report. First one hard world filmed, the best planner of the 10-seed sweep (0.3.0.dev8) beside the
# paper's method, side by side: the report's DynaBARN section shows that video.
DYNABARN_PLANNERS := apf,apf-improved,apf-tangential,apf-guided,dwa,rrtstar,shortest,rrtstar@map=sensed,apf-guided@map=sensed
DYNABARN_FILMED := dynabarn:53
DYNABARN_FILMED_PLANNERS := shortest,apf-tangential
dynabarn: setup
	$(BIN)/testbed compare $(DYNABARN_FILMED) --planners $(DYNABARN_FILMED_PLANNERS) --robot compact --seeds 1 \
	  --video all --out reports/dynabarn
	$(BIN)/testbed compare --suite dynabarn --planners $(DYNABARN_PLANNERS) --robot compact --seeds 1 --video none \
	  --out reports/dynabarn

clean:
	rm -rf $(VENV) reports/compare reports/paper reports/barn reports/dynabarn
