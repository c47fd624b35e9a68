# The two commands: `make demo` (the main job) and `make test` (the whole suite).
# Both create the virtual environment on first use and install the package into it.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test venv clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/flier simulate paper-drop --out results/paper-drop

test: $(STAMP)
	$(PY) -m pytest -q

clean:
	rm -rf $(VENV) build results
