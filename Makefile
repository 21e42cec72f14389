# Two commands set a fresh machine up (see README.md):
#   make demo   - create .venv if missing, install robotom, run a quick end-to-end reproduction
#   make test   - create .venv if missing, install robotom with its test extra, run the tests
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= results/quick
SEED ?= 0

.PHONY: demo test venv clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $@

venv: $(VENV)/.installed

demo: venv
	$(BIN)/robotom run --env car --scale quick --seed $(SEED) --out $(OUT)

test: venv
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) results .pytest_cache
