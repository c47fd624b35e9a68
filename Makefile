# The two commands: `make demo` (the main job) and `make test` (the whole suite); `make test-fast`
# leaves out the tests marked slow, for everyday work.
# Both create the virtual environment on first use and install the package into it.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint venv chromium bench clean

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
	$(VENV)/bin/flier simulate paper-fall --out results/paper-fall
	$(VENV)/bin/flier plot results/paper-fall
	$(VENV)/bin/flier report results/paper-fall

# The report test opens the HTML report in Debian's chromium: `chromium` installs it when it is
# missing (as root or with sudo), or stops at once with the command that does. It comes first,
# so a machine that cannot run the suite is told so before the environment is built.
test: chromium lint
	$(PY) -m pytest -q

# The tests not marked `slow` (pyproject.toml's markers): 648 of the 744; `.ci/run` on a fresh
# clone of this 2-core machine otherwise idle, 2026-12-25: 9.1 min with the install and the
# builds, 8.6 min of it pytest (the 741 took 15.6 min of pytest beside a 2-worker sweep earlier that day).
test-fast: chromium lint
	$(PY) -m pytest -q -m "not slow"

lint: $(STAMP)
	$(PY) -m ruff check .

chromium:
	@sh .ci/ensure-chromium

# The speed benchmark of issue 10 (targets B1-B4 as ratios measured side by side, best of N; a
# script, never a timed test): a few minutes. BENCH_ARGS="--quick" for a smoke run, "--only B1,B4"
# for some targets. MuJoCo and Drake (the references) are installed here only.
BENCH_ARGS ?=
bench: $(STAMP)
	$(PY) -m pip install --quiet "mujoco>=3.2"
	$(PY) -m pip install --quiet "drake>=1.40" || echo "drake has no wheel here: B3 runs without Drake's SAP"
	$(PY) benchmarks/bench.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) build results
