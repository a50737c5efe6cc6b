"""Benchmark: what infeasible jobs cost, with and without the reachable-set proof
(:mod:`tradespace.ocp.reach`); prints JSON.

The study is a heat-limited trade of nose radius × arm length at Δi = 8° and 14°
under a 90 W/cm² heat-rate limit with a sized mass (1000 kg payload): most short-arm
designs cannot turn 14° under that limit. It is run twice, serially, into fresh
stores: ``searching`` (``SolveOptions.prove_infeasible`` off: a failed job tries every
start of the strategy and is retried from the next neighbour, then cold) and
``proving`` (the default: the failed warm start is followed by the max-Δi solve, which
stops the job when the target is beyond reach, and the failure is final). For each:
the run's wall time, the solver time, and the ratio of the median ``solve_s`` (and
``wall_s``) of failed jobs to that of ok jobs; and whether the ok rows agree.

``--grid small`` (default) is a 2 × 2 × 2 twin (8 jobs, 30 intervals, ~1 min in
all); ``--grid full`` the 3 × 4 × 2 study (24 jobs, 50 intervals; several minutes).

Usage::

    .venv/bin/python benchmarks/bench_infeasible.py [--grid small|full]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from tradespace.pipeline import config
from tradespace.pipeline.run import run_study
from tradespace.study import loads_study

GRIDS = {
    "small": dict(n_intervals=30, nose=[0.3, 0.5], arm=[3.5, 4.9]),
    "full": dict(n_intervals=50, nose=[0.3, 0.4, 0.5], arm=[3.5, 4.2, 4.9, 5.6]),
}


def study_text(grid: str) -> str:
    g = GRIDS[grid]
    return f"""name = "heat_limited_{grid}"
[vehicle]
mass_model = "sized"
payload_mass_kg = 1000.0
[mission]
mode = "max_ld"
max_heat_rate_w_cm2 = 90.0
[solver]
n_intervals = {g['n_intervals']}
max_wall_s = 90.0
[grid]
nose_radius_m = {g['nose']}
arm_length_m = {g['arm']}
delta_i_target_deg = [8.0, 14.0]
"""


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_variant(study, root: Path, prove: bool) -> pd.DataFrame:
    """Run the study into a fresh store under ``root`` with the proof on or off (the
    job options of :func:`tradespace.pipeline.config.options_from_params`, replaced)."""
    original = config.options_from_params

    def options(params):
        return dataclasses.replace(original(params), prove_infeasible=prove)

    config.options_from_params = options
    try:
        t0 = time.perf_counter()
        run_study(study, root, executor="serial")
        wall = time.perf_counter() - t0
    finally:
        config.options_from_params = original
    runs = pd.read_parquet(root / study.name / "runs")
    runs.attrs["run_wall_s"] = wall
    return runs


def summary(runs: pd.DataFrame) -> dict:
    ok, bad = runs[runs.status == "ok"], runs[runs.status != "ok"]

    def ratio(col):
        if ok.empty or bad.empty:
            return None
        return statistics.median(bad[col]) / statistics.median(ok[col])

    return {
        "run_wall_s": round(runs.attrs["run_wall_s"], 2),
        "solve_s_total": round(float(runs.solve_s.sum()), 2),
        "solve_s_failed_total": round(float(bad.solve_s.sum()), 2),
        "ok": len(ok), "failed": len(bad),
        "median_solve_s_ok": round(statistics.median(ok.solve_s), 3) if len(ok) else None,
        "median_solve_s_failed": round(statistics.median(bad.solve_s), 3) if len(bad) else None,
        "ratio_solve_s_failed_to_ok": ratio("solve_s"),
        "ratio_wall_s_failed_to_ok": ratio("wall_s"),
        "attempts_failed": sorted(int(a) for a in bad.attempts),
        "reachable_deg": sorted(round(float(v), 3) for v in bad.delta_i_reachable_deg.dropna()),
        "best_iterate_delta_i_deg": sorted(round(float(v), 3)
                                           for v in bad.best_iterate_delta_i_deg.dropna()),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", choices=sorted(GRIDS), default="small")
    args = ap.parse_args(argv)
    study = loads_study(study_text(args.grid), f"<{args.grid} heat-limited study>")
    out = {"grid": args.grid, "jobs": study.n_jobs}
    with tempfile.TemporaryDirectory() as tmp:
        runs = {}
        for name, prove in (("searching", False), ("proving", True)):
            log(f"{name}: {study.n_jobs} jobs")
            runs[name] = run_variant(study, Path(tmp) / name, prove)
            out[name] = summary(runs[name])
        a, b = (runs[n].set_index("key") for n in ("searching", "proving"))
        both = a.index[(a.status == "ok") & (b.status.reindex(a.index) == "ok")]
        out["same_status"] = bool((a.status == b.status.reindex(a.index)).all())
        out["ok_dv_total_max_abs_diff_mps"] = float(
            (a.loc[both, "dv_total_mps"] - b.loc[both, "dv_total_mps"]).abs().max())
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
