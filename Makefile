# Two commands set a fresh machine up (see README.md):
#   make demo   - create .venv if missing, install robotom (core only), run a quick end-to-end reproduction
#   make test   - create .venv if missing, install robotom with its test extra (pytest, Hypothesis, Ray, pycma, JAX)
#                 and the engines the paper used where the machine allows (make engines), run every test
# `make test-fast` runs the tests not marked slow (about a minute).
# `make engines` installs Enki (Debian's python3-enki2, with apt-get as root; its one module linked
# into .venv, tools/install-enki) and PhysX (SAPIEN, with only what physics-only simulation needs).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= results/quick
SEED ?= 0

# SAPIEN's declared dependencies include opencv and others that physics-only simulation never
# imports (about 290 MB of its 480 MB install); these are the ones it does import.
PHYSX_DEPS ?= transforms3d requests
SAPIEN ?= sapien==3.0.3

.PHONY: demo test test-fast venv engines clean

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

# The engines, where the machine allows: a machine without apt-get, root or the package gets a
# note, and robotom runs on its fast worlds (--world enki|physx then say how to install them).
# The marker is written only when both engines import, so that a later `make engines` (as root,
# say) tries again.
$(VENV)/.installed-engines: $(VENV)/.installed-core
	sh tools/install-enki $(BIN)/python
	($(BIN)/python -m pip install --quiet --no-deps "$(SAPIEN)" && $(BIN)/python -m pip install --quiet $(PHYSX_DEPS)) || \
		echo "make engines: SAPIEN (PhysX) could not be installed here; --world physx stays unavailable" >&2
	if $(BIN)/python -c "import pyenki, sapien" >/dev/null 2>&1; then touch $@; fi

venv: $(VENV)/.installed-core

engines: $(VENV)/.installed-engines

demo: $(VENV)/.installed-core
	$(BIN)/robotom run --env car --scale quick --seed $(SEED) --out $(OUT)

test: $(VENV)/.installed-test $(VENV)/.installed-engines
	$(BIN)/python -m pytest -q

test-fast: $(VENV)/.installed-test $(VENV)/.installed-engines
	$(BIN)/python -m pytest -q -m "not slow"

clean:
	rm -rf $(VENV) results .pytest_cache
