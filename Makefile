# Entry points: make install | make run | make check | make test | make bench
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-dev
# pytest-xdist workers of make test (1 core each: the tests and the daemons they start are
# CPU-bound); TEST_WORKERS=0 runs in this process. make check stays in one process: its short
# tests gain nothing from two workers that each import everything first (measured: 65 s in
# one process, 77 s on two).
TEST_WORKERS ?= 2
PYTEST_XDIST := -n $(TEST_WORKERS) --dist loadgroup

.PHONY: install run check test lint bench openapi clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

$(VENV)/.installed: $(BIN)/python pyproject.toml
	$(BIN)/pip install --quiet -e .
	touch $@

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $@ $(VENV)/.installed

install: $(VENV)/.installed

# No flags: every setting (database, address, port, ...) comes from ROOMREC_* or its default.
run: $(VENV)/.installed
	$(BIN)/roomrec serve

lint: $(STAMP)
	$(BIN)/ruff check roomrec_core service roomrec_eval roomrec_client tests bench examples
	$(BIN)/mypy

# The fast loop: lint and the core and service tests.
check: $(STAMP) lint
	$(BIN)/pytest tests/core tests/service -q

# The whole suite: end-to-end, real logs, packaging (several minutes).
test: $(STAMP) lint
	$(BIN)/pytest $(PYTEST_XDIST) -q

bench: $(STAMP)
	$(BIN)/python -m bench

openapi: $(VENV)/.installed
	$(BIN)/roomrec export-openapi > openapi.json

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
