# tradespace: common tasks. `make install`, then `make paper`; `make test` runs the tests.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STORE ?= data
JOBS ?= 2

.PHONY: install test test-slow lint paper figures trade bench validate clean

install: $(BIN)/tradespace

$(BIN)/tradespace: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install -e ".[dev]"
	@touch $@

test: install
	$(BIN)/pytest -q

test-slow: install
	$(BIN)/pytest -q -m slow

lint: install
	$(BIN)/ruff check tradespace tests benchmarks

validate: install
	$(BIN)/tradespace validate

clean:
	rm -rf build *.egg-info .pytest_cache
