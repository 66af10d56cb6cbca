# uamkit: two commands do everything on a fresh machine.
#   make demo   set up .venv if missing, then run the headline task end to end
#   make test   set up .venv if missing, then run the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.uamkit-installed
DEMO_OUT ?= results/demo

.PHONY: setup peer demo test lint typecheck golden reference docs gallery clean

setup: $(STAMP)

$(STAMP): pyproject.toml requirements.lock
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --upgrade "pip==26.3"
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c requirements.lock -e ".[dev,rig]"
	@touch $(STAMP)

# optional: C++ TrajOpt for `uamkit bench planning --peer trajopt`
peer: setup
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c requirements.lock -e ".[dev,rig,peer]"

demo: setup
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/uamkit demo --out $(DEMO_OUT)

test: setup
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/python -m pytest -q

lint: setup
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests
	$(BIN)/lint-imports

typecheck: setup
	$(BIN)/mypy

# regenerate docs/reference/ (settings and files) from their definitions
reference: setup
	$(BIN)/python -m uamkit.cli.reference docs/reference

# regenerate tests/golden/ (the shipped tasks' plans and flights) after a change meant to alter them
golden: setup
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/python tests/golden.py --write

# the documentation site (build/site), warnings as errors; a test builds it too
docs: setup
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# plan and fly the paper's tasks again for the gallery (docs/gallery/, docs/gallery.md)
gallery: setup
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/python examples/gallery.py docs

clean:
	rm -rf $(VENV) results build *.egg-info src/*.egg-info
