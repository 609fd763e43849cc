# Quick start: `make compare` then `make test`. Both set themselves up first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup test compare clean

setup: $(STAMP)

# Re-installs only when the project's metadata changes, so a second call costs seconds.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

test: setup
	$(BIN)/python -m pytest -q

compare: setup
	$(BIN)/testbed compare --out reports/compare

clean:
	rm -rf $(VENV) reports/compare reports/paper
