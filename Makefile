# tradespace: common tasks. `make install`, then `make paper`; `make test` runs the tests.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STORE ?= data
JOBS ?= 2
TEST_WORKERS ?= 2
REPORTS ?= reports
REPORT := $(BIN)/tradespace report

.PHONY: install browser test lint paper figures sensitivity trade atmosphere limits morphing design codesign robustness bench mutation validate clean

# A C compiler for the compiled derivatives (the one tradespace.ocp.codegen.compiler picks:
# TRADESPACE_CC, else cc, else gcc): without one the package runs interpreted (slower) and
# says so here; CI (CI set) needs one, so there it is an error.
HAS_CC := from tradespace.ocp.codegen import compiler; print(compiler() is not None)
NO_CC := make install: no C compiler found (cc or gcc on PATH, or TRADESPACE_CC): \
  tradespace will use interpreted derivatives (slower) and the tests of compiled ones \
  skip; install one (Debian: apt-get install gcc)

install: $(BIN)/tradespace
	@has_cc="$$($(BIN)/python -c '$(HAS_CC)')" || exit 1; \
	if [ "$$has_cc" != True ]; then \
	  echo "$(NO_CC)" >&2; \
	  case "$${CI:-0}" in 0|false|False|FALSE|no|No|NO) ;; \
	    *) echo "make install: CI (CI=$$CI) needs a C compiler" >&2; exit 1;; esac; \
	fi

$(BIN)/tradespace: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install -e ".[dev]"
	@touch $@

# Debian's Chromium for the browser tests of the reports' explorer (needs root or sudo;
# without it those tests skip locally, and fail in CI).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	  $$SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; }

# The tests run in TEST_WORKERS pytest-xdist processes (2: the machines CI runs on).
test: install
	$(BIN)/pytest -q -n $(TEST_WORKERS)

lint: install
	$(BIN)/ruff check tradespace tests benchmarks

validate: install
	$(BIN)/tradespace validate

# The paper's case studies: sweeps into $(STORE)/ (resumable), then their reports in
# $(REPORTS)/paper_case1/ and $(REPORTS)/paper_case2/ (figures, Table 3, comparison).
paper: install
	$(BIN)/tradespace run studies/paper_case1.toml --store $(STORE) --jobs $(JOBS)
	$(BIN)/tradespace run studies/paper_case2.toml --store $(STORE) --jobs $(JOBS)
	@$(MAKE) --no-print-directory $(REPORTS)/paper_case1/sensitivity.csv \
	  $(REPORTS)/paper_case2/sensitivity.csv
	$(REPORT) studies/paper_case1.toml --store $(STORE) --out $(REPORTS)/paper_case1
	$(REPORT) studies/paper_case2.toml --store $(STORE) --out $(REPORTS)/paper_case2

# Redraw every report from the stored results only (no solving).
figures: install
	$(REPORT) studies/paper_case1.toml --store $(STORE) --out $(REPORTS)/paper_case1
	$(REPORT) studies/paper_case2.toml --store $(STORE) --out $(REPORTS)/paper_case2
	@if [ -d $(STORE)/geometry_trade/runs ]; then \
	  $(REPORT) studies/geometry_trade.toml --store $(STORE) --out $(REPORTS)/geometry_trade; \
	else echo "geometry_trade: no results in $(STORE)/ (make trade), skipped"; fi

# The measured effect of each modelling choice on the paper comparison: re-solves the
# paper's points under model variants (~1.5 min) and rewrites sensitivity.csv. `make paper`
# makes the file only when it is missing (it is committed with the reports).
sensitivity: install
	$(REPORT) studies/paper_case1.toml --store $(STORE) --out $(REPORTS)/paper_case1 --sensitivity
	$(REPORT) studies/paper_case2.toml --store $(STORE) --out $(REPORTS)/paper_case2 --sensitivity

$(REPORTS)/%/sensitivity.csv:
	$(REPORT) studies/$*.toml --store $(STORE) --out $(REPORTS)/$* --sensitivity

# The design trade (a few hundred solves) and its report (Pareto fronts).
trade: install
	$(BIN)/tradespace run studies/geometry_trade.toml --store $(STORE) --jobs $(JOBS)
	$(BIN)/tradespace status studies/geometry_trade.toml --store $(STORE)
	$(REPORT) studies/geometry_trade.toml --store $(STORE) --out $(REPORTS)/geometry_trade

# The paper's exponential atmosphere against US 1976 and NRLMSIS: case 1's Δi sweep
# (20 solves) and case 2's band (8 solves), and their reports.
atmosphere: install
	$(BIN)/tradespace run studies/atmosphere_trade.toml --store $(STORE) --jobs $(JOBS)
	$(REPORT) studies/atmosphere_trade.toml --store $(STORE) --out $(REPORTS)/atmosphere_trade
	$(BIN)/tradespace run studies/atmosphere_band.toml --store $(STORE) --jobs $(JOBS)
	$(REPORT) studies/atmosphere_band.toml --store $(STORE) --out $(REPORTS)/atmosphere_band

# ΔV against the allowed peak heat rate (the design limit as a constraint).
limits: install
	$(BIN)/tradespace run studies/heating_limit_trade.toml --store $(STORE) --jobs $(JOBS) \
	  --allow-failures  # limits too tight to meet are expected failures (rows with reasons)
	$(REPORT) studies/heating_limit_trade.toml --store $(STORE) --out $(REPORTS)/heating_limit_trade

# What morphing buys (rigid / banded / free, with and without a heat-rate limit) and the
# geometry trade with a sized entry mass; their reports.
morphing: install
	$(BIN)/tradespace run studies/morphing_value.toml --store $(STORE) --jobs $(JOBS) \
	  --allow-failures  # a fixed shape can be infeasible under the limit (rows with reasons)
	$(REPORT) studies/morphing_value.toml --store $(STORE) --out $(REPORTS)/morphing_value
	$(BIN)/tradespace run studies/sized_trade.toml --store $(STORE) --jobs $(JOBS)
	$(REPORT) studies/sized_trade.toml --store $(STORE) --out $(REPORTS)/sized_trade

# What morphing buys under dispersions: the three modes solved, then 100 dispersed,
# re-planned flights of each design (resumable), and the report's Robustness section.
robustness: install
	$(BIN)/tradespace run studies/robustness.toml --store $(STORE) --jobs $(JOBS) \
	  --allow-failures  # a fixed shape can be infeasible under the limit (rows with reasons)
	$(REPORT) studies/robustness.toml --store $(STORE) --out $(REPORTS)/robustness

# A sampled design study: 64 scrambled-Sobol' designs at Δi = 10°, then one round of 16
# designs added where they most improve the (ΔV, peak heat rate) front (once: later
# `make design` calls only resume), and its report (Sobol' indices, Pareto front).
design: install
	$(BIN)/tradespace run studies/design_sobol.toml --store $(STORE) --jobs $(JOBS)
	@test -e $(STORE)/design_sobol/designs/refine-0001.json || \
	  $(BIN)/tradespace refine studies/design_sobol.toml --n 16 --store $(STORE) --jobs $(JOBS)
	$(BIN)/tradespace run studies/design_sobol.toml --store $(STORE) --jobs $(JOBS)
	$(REPORT) studies/design_sobol.toml --store $(STORE) --out $(REPORTS)/design_sobol

# Control co-design: arm length and nose radius chosen by the optimizer for the least gross
# mass (sized entry mass in the NLP), per arm count, Δi and heat-rate limit; its report
# compares with the best point of sized_trade's grid (run here too) at the same point.
codesign: install
	$(BIN)/tradespace run studies/sized_trade.toml --store $(STORE) --jobs $(JOBS)
	$(BIN)/tradespace run studies/codesign.toml --store $(STORE) --jobs $(JOBS)
	$(REPORT) studies/codesign.toml --store $(STORE) --out $(REPORTS)/codesign

bench: install
	$(BIN)/python benchmarks/bench_ocp.py
	$(BIN)/python benchmarks/bench_pipeline.py

# Mutation testing: realistic one-line bugs applied one at a time to a temporary copy of
# the repository, each against the tests that cover it; prints killed/survived per bug
# and the kill rate (CPU-heavy: ~7 min on 2 cores). E.g. MUTATION_ARGS="--list" or
# MUTATION_ARGS="--only aero-normal-y-sign".
mutation: install
	nice -n 10 $(BIN)/python benchmarks/mutation.py $(MUTATION_ARGS)

clean:
	rm -rf build *.egg-info .pytest_cache
