# Two commands set a fresh machine up (see README.md):
#   make demo   - create .venv if missing, install robotom (core only), run a quick end-to-end reproduction
#   make test   - create .venv if missing, install robotom with its test extra (pytest, Hypothesis, Ray, pycma, JAX), run every test
# `make test-fast` runs the tests not marked slow (about a minute).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= results/quick
SEED ?= 0

.PHONY: demo test test-fast venv clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# The core install: what `make demo` needs (numpy, numba, matplotlib, click).
$(VENV)/.installed-core: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e .
	touch $@

# The test extra on top: pytest, Hypothesis, Ray, pycma, JAX (for robotom bench's comparison).
$(VENV)/.installed-test: $(VENV)/.installed-core
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $@

venv: $(VENV)/.installed-core

demo: $(VENV)/.installed-core
	$(BIN)/robotom run --env car --scale quick --seed $(SEED) --out $(OUT)

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q

test-fast: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q -m "not slow"

clean:
	rm -rf $(VENV) results .pytest_cache
