# Two entry points that work on a fresh clone with only Python >= 3.11 and make:
#   make run   - create .venv, install stabjax, run the default sweep, write a results file and a figure
#   make test  - create .venv, install stabjax with its test extra, run the test suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# test processes (pytest-xdist); a module's tests stay in one process, so its fixtures are built once
TEST_PROCESSES ?= 2

.PHONY: run test test-all lint figures bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/stabjax sweep sweeps/unicycle_paper.toml -o results/unicycle_paper.nc --overwrite
	$(BIN)/stabjax plot results/unicycle_paper.nc -o results/unicycle_paper.png --overwrite
	@echo "wrote results/unicycle_paper.nc and results/unicycle_paper.png"

test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_PROCESSES) --dist loadfile

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test-all: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_PROCESSES) --dist loadfile -m ''

figures: $(STAMP)
	$(BIN)/python figures/make_figures.py

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python -m benchmarks.unicycle_throughput

clean:
	rm -rf $(VENV) results
