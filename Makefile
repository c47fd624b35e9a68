# The two commands: `make demo` (the main job) and `make test` (the whole suite).
# Both create the virtual environment on first use and install the package into it.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test venv bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/flier build
	$(VENV)/bin/flier simulate paper-drop --out results/paper-drop
	$(VENV)/bin/flier cosim co_sim/cases/paper_drop.toml --out results/cosim/paper_drop
	$(VENV)/bin/flier verify --out results/verify
	$(VENV)/bin/flier plot results/paper-drop
	$(VENV)/bin/flier report results/paper-drop

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) -m pip install --quiet "mujoco>=3.2"
	$(PY) benchmarks/fmu_vs_mujoco.py

clean:
	rm -rf $(VENV) build results
