# Thin targets; the work is in the reachgate CLI and pytest.
#   make demo   - create .venv, install, run scenario S3 end to end, print the report
#   make test   - create .venv, install test extras and Mosquitto, run the test suite
#   make test-fast - the same without the tests marked slow (the inner loop)
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
BIN    := $(VENV)/bin
PYTEST_ARGS ?=

.PHONY: demo test test-fast lint bench schemas up clean mosquitto

$(BIN)/python:
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "reachgate needs Python >= 3.11, found " + sys.version.split()[0]'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test,ros2]'
	@touch $@

demo: $(VENV)/.installed
	$(BIN)/reachgate sim --scenario S3 --out runs/demo

test: $(VENV)/.installed mosquitto
	$(BIN)/python -m pytest $(PYTEST_ARGS)

test-fast: $(VENV)/.installed mosquitto
	$(BIN)/python -m pytest -m "not slow" $(PYTEST_ARGS)

mosquitto:
	@sh deploy/ensure-mosquitto.sh

lint: $(VENV)/.installed
	$(BIN)/ruff check .
	$(BIN)/mypy shared services contracts

bench: $(VENV)/.installed
	$(BIN)/reachgate bench reach --robots 2 --obstacles 10
	$(BIN)/reachgate bench reach --robots 16 --obstacles 10
	$(BIN)/reachgate bench geometry --detections 10

schemas: $(VENV)/.installed
	$(BIN)/reachgate schemas --write

up: $(VENV)/.installed mosquitto
	$(BIN)/reachgate up

clean:
	rm -rf $(VENV) runs .pytest_cache .mypy_cache .ruff_cache .hypothesis
