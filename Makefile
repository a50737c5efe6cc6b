# tradespace: common tasks. `make install`, then `make paper`; `make test` runs the tests.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STORE ?= data
JOBS ?= 2

.PHONY: install test test-slow lint paper trade bench validate clean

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

# The paper's case studies: sweeps into $(STORE)/ (resumable), then their summary tables.
paper: install
	$(BIN)/tradespace run studies/paper_case1.toml --store $(STORE) --jobs $(JOBS)
	$(BIN)/tradespace run studies/paper_case2.toml --store $(STORE) --jobs $(JOBS)
	$(BIN)/tradespace query studies/paper_case1.toml --store $(STORE) \
	  --columns delta_i_target_deg,status,dv_total_mps,savings_pct,max_q_kpa,max_g,peak_heat_w_cm2,heat_load_kj_cm2,duration_s
	$(BIN)/tradespace query studies/paper_case2.toml --store $(STORE) \
	  --columns delta_i_target_deg,status,dv_total_mps,savings_parking_pct,max_q_kpa,max_g,peak_heat_w_cm2,heat_load_kj_cm2,duration_s

# The design trade (a few hundred solves).
trade: install
	$(BIN)/tradespace run studies/geometry_trade.toml --store $(STORE) --jobs $(JOBS)
	$(BIN)/tradespace status studies/geometry_trade.toml --store $(STORE)

bench: install
	$(BIN)/python benchmarks/bench_ocp.py
	$(BIN)/python benchmarks/bench_pipeline.py

clean:
	rm -rf build *.egg-info .pytest_cache
