# Thin targets; the work is in the reachgate CLI and pytest. Each target installs the
# extras it uses (pyproject.toml): the server itself needs none of them.
#   make demo   - create .venv, install .[sim], run scenario S3 end to end, print the report
#   make test   - check for Mosquitto, create .venv, install .[test,sim,bench,ros2], run the suite
#                 (real-timer tests one at a time, then the simulations on every core)
#   make test-fast - the same without the tests marked slow (the inner loop)
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
BIN    := $(VENV)/bin
PYTEST_ARGS ?=
# Test processes (pytest-xdist): `make test TEST_WORKERS=2` runs the suite on two cores.
# The default is one process: the pipeline tests run every service and Mosquitto on real
# timers, and on a 2-core machine two workers slow them past their freshness bounds.
TEST_WORKERS ?= 0
# The simulations on the simulated clock (marker `sim_clock`) know no wall clock: `make
# test` runs them afterwards, on every core.
SIM_WORKERS ?= auto
PYTEST := $(BIN)/python -m pytest

.PHONY: demo test test-fast lint bench schemas up clean mosquitto kernels

$(BIN)/python:
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "reachgate needs Python >= 3.11, found " + sys.version.split()[0]'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# One stamp per set of extras: `make demo` does not install the test tools, and a
# changed pyproject.toml reinstalls.
$(VENV)/.installed-%: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[$(subst +,$(comma),$*)]'
	@touch $@

comma := ,
SIM_ENV  := $(VENV)/.installed-sim
TEST_ENV := $(VENV)/.installed-test+sim+bench+ros2
BENCH_ENV := $(VENV)/.installed-bench

demo: $(SIM_ENV)
	$(BIN)/reachgate sim --scenario S3 --out runs/demo

# The Mosquitto check comes first: it fails in a second, the install takes minutes.
# Two runs: the tests on real timers one at a time, then the simulations on every core.
# pytest exits 5 when a selection holds no test (PYTEST_ARGS naming one file): fine for
# one of the runs, an error for both.
test: mosquitto $(TEST_ENV) kernels
	@rc=0; $(PYTEST) -n $(TEST_WORKERS) -m "not sim_clock" $(PYTEST_ARGS) || rc=$$?; \
	if [ $$rc -ne 0 ] && [ $$rc -ne 5 ]; then exit $$rc; fi; \
	rc2=0; $(PYTEST) -n $(SIM_WORKERS) -m sim_clock $(PYTEST_ARGS) || rc2=$$?; \
	if [ $$rc -eq 5 ] && [ $$rc2 -eq 5 ]; then echo "make test: no test selected" >&2; exit 5; fi; \
	if [ $$rc2 -ne 0 ] && [ $$rc2 -ne 5 ]; then exit $$rc2; fi

test-fast: mosquitto $(TEST_ENV) kernels
	$(PYTEST) -n $(TEST_WORKERS) -m "not slow" $(PYTEST_ARGS)

mosquitto:
	@sh deploy/ensure-mosquitto.sh

# The reach gate's compiled kernels, compiled once into their on-disk cache before the
# tests (~10 s the first time, ~1 s when cached): a reach service started cold by a
# real-timer test would otherwise spend its first cycle compiling.
kernels: $(TEST_ENV)
	$(BIN)/python -m services.reach.warm

lint: $(TEST_ENV)
	$(BIN)/ruff check .
	$(BIN)/mypy shared services contracts
	$(BIN)/python tools/check_imports.py

bench: $(BENCH_ENV)
	$(BIN)/reachgate bench reach --robots 2
	$(BIN)/reachgate bench reach --robots 16
	$(BIN)/reachgate bench geometry --detections 10

schemas: $(TEST_ENV)
	$(BIN)/reachgate schemas --write

up: mosquitto $(SIM_ENV)
	$(BIN)/reachgate up

clean:
	rm -rf $(VENV) runs .pytest_cache .mypy_cache .ruff_cache .hypothesis
