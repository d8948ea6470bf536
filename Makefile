# The two commands of the set-up contract: `make demo` and `make test`.
# Both create .venv/ from the pinned versions in requirements.lock when it is missing, and
# install both packages into it in editable mode (console scripts in .venv/bin).

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.ppc-installed
PIP_VERSION := 26.3
PKG_META := $(wildcard ppc_*/setup.py ppc_*/setup.cfg ppc_*/package.xml)

CASE ?= t1
ROBOT ?=
DURATION ?= 10
OUT ?= runs/demo
PYTEST_ARGS ?=

.PHONY: demo test venv bench lint clean

venv: $(STAMP)

$(STAMP): requirements.lock $(PKG_META)
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@# The pinned pip installs the editable packages by PEP 660, console scripts in .venv/bin;
	@# the venv's own pip 23 runs `setup.py develop`, whose [develop] script_dir (the ament
	@# layout for colcon) would put them in .venv/lib/<pkg>.
	$(BIN)/python -m pip install --quiet --disable-pip-version-check pip==$(PIP_VERSION)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e ./ppc_controller_pkg -e ./ppc_sim_pkg
	@test -x $(BIN)/sim_node && test -x $(BIN)/controller_node || { echo "console scripts missing in $(BIN)"; exit 1; }
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python scripts/demo.py --case $(or $(ROBOT),$(CASE)) --duration $(DURATION) --out $(OUT)

# The linters first, then the whole suite (PYTEST_ARGS: more pytest options, e.g. -m core).
# A run in which no test ran fails (pytest's exit status 5, see tests/conftest.py).
test: lint
	$(BIN)/python -m pytest tests $(PYTEST_ARGS)

# Benchmarks are scripts, not tests: numbers depend on the machine (run it on a quiet one).
bench: $(STAMP)
	$(BIN)/python scripts/bench_core.py
	$(BIN)/python scripts/bench_live.py
	$(BIN)/python scripts/bench_recorder.py
	@bash -c 'TIMEFORMAT="ppc-check, full run: %R s wall"; time $(BIN)/ppc-check --params config/paper_t1.yaml > /dev/null || true'

# ruff (its docstring rules included, ruff.toml) on all the Python code; mypy --strict on
# every module that imports no ROS (the `files` of mypy.ini, kept complete by
# tests/test_lint_coverage.py), then on each setup.py alone (both are the module `setup`).
# Every check runs and prints its findings; the target fails if any of them failed.
lint: $(STAMP)
	status=0; \
	$(BIN)/ruff check ppc_controller_pkg ppc_sim_pkg tests scripts || status=1; \
	$(BIN)/mypy --strict || status=1; \
	for setup in ppc_*/setup.py; do $(BIN)/mypy --strict $$setup || status=1; done; \
	exit $$status

clean:
	rm -rf $(VENV) build install log runs
