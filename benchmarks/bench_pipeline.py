"""Pipeline benchmarks: what the store costs per job, and how fast the runs table reads.

    .venv/bin/python benchmarks/bench_pipeline.py [--solve-s 0.5] [--jobs 20] [--repeats 7]

Prints one JSON object:

* ``store_overhead``: a sweep of ``--jobs`` jobs through
  :func:`tradespace.pipeline.run.run_study` (serial executor, durable writes with fsync) with a stand-in solve function that
  takes ``--solve-s`` seconds (the issue-3 target for a warm solve is 0.5 s) and returns
  a full-size result (50 intervals, 8 arms). ``write_ms_median`` is the time of one
  job's two atomic Parquet writes; ``runner_overhead_ms_per_job`` everything the
  runner adds per job (scheduling, row building, writes, compactions) = (sweep wall
  time − Σ solve-call times) / jobs; ``overhead_ratio`` = that / solve time (issue
  target ≤ 5 %).
* ``read_10000``: a synthetic 10,000-row runs table (every column filled) written and
  compacted by the store; median over ``--repeats`` of ``pandas.read_parquet(dir)``
  (target ≤ 1 s), of the store's de-duplicating reader, and of a DuckDB aggregate over
  ``read_parquet('…/*.parquet')``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from tradespace.pipeline.executors import serial as serial_executor
from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.store import Store, part_name, rows_to_table, write_parquet_atomic
from tradespace.store.schema import RESULT_FIELDS
from tradespace.study import loads_study

SOLVE_S = {"value": 0.5}


def timed_solve(params, warm=None, *, cache=None):
    """The closed-form stand-in, made to take SOLVE_S seconds like a real solve."""
    t0 = time.perf_counter()
    out = closed_form_solve(params, warm, cache=cache)
    time.sleep(max(0.0, SOLVE_S["value"] - (time.perf_counter() - t0)))
    out.run["solve_s"] = time.perf_counter() - t0
    return out


class _TimedWriter:
    """Wraps StudyWriter.write to time each job's writes."""

    def __init__(self):
        self.times: list[float] = []

    def patch(self):
        from tradespace import store as S

        original = S.StudyWriter.write
        times = self.times

        def write(self, row, trajectory=None):
            t0 = time.perf_counter()
            original(self, row, trajectory)
            times.append(time.perf_counter() - t0)

        S.StudyWriter.write = write
        return original


def bench_store_overhead(n_jobs: int, solve_s: float) -> dict:
    SOLVE_S["value"] = solve_s
    study = loads_study(
        'name = "bench"\n[solver]\nn_intervals = 50\n[grid]\n'
        f"delta_i_target_deg = {{start = 0.1, stop = 60, num = {n_jobs}}}\n", "bench.toml")
    solve_walls: list[float] = []
    original_execute = serial_executor.execute_task   # what the serial executor calls

    def execute(task, solve, loader, cache):
        out = original_execute(task, solve, loader, cache)
        solve_walls.append(out.finished - out.started)
        return out

    timer = _TimedWriter()
    from tradespace import store as S
    original_write = timer.patch()
    serial_executor.execute_task = execute
    try:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            summary = run_study(study, Store(d), executor="serial", solver=timed_solve)
            wall = time.perf_counter() - t0
    finally:
        serial_executor.execute_task = original_execute
        S.StudyWriter.write = original_write
    assert summary.ok == n_jobs, summary.format()
    per_job = (wall - sum(solve_walls)) / n_jobs
    return {
        "jobs": n_jobs,
        "solve_s": solve_s,
        "sweep_wall_s": round(wall, 3),
        "write_ms_median": round(1e3 * statistics.median(timer.times), 2),
        "write_ms_max": round(1e3 * max(timer.times), 2),
        "runner_overhead_ms_per_job": round(1e3 * per_job, 2),
        "overhead_ratio": round(per_job / solve_s, 4),
    }


def synthetic_rows(n: int) -> list[dict]:
    rng = np.random.default_rng(0)
    now = dt.datetime.now(dt.timezone.utc)
    rows = []
    for i in range(n):
        r = {name: float(rng.normal(1000, 100)) for name in RESULT_FIELDS}
        r.update(key=f"{i:016x}", study="big", mode="max_ld",
                 delta_i_target_deg=float(1 + i % 25), n_arms=int(6 + 2 * (i % 4)),
                 arm_length_m=4.52, nose_radius_m=0.5, mass_kg=1250.0, n_intervals=50,
                 multistart=False, arm_band_deg=2.0, alpha_band_deg=1.0, bank_band_deg=30.0,
                 parking_alt_km=500.0, objective="interface", max_iter=1000, max_wall_s=60.0,
                 params_json='{"mode":"max_ld","n_arms":8}' + " " * 300,
                 status="ok" if i % 10 else "failed", solver_status="Solve_Succeeded",
                 message="Optimal Solution Found.", iterations=int(rng.integers(5, 60)),
                 solve_s=float(rng.uniform(0.2, 2)), build_s=0.0, wall_s=1.0,
                 warm_start_from=f"{i - 1:016x}" if i else None, attempts=1,
                 worker="host:1234", model_version="1", code_version="0.1.0+gabcdef0",
                 started_at=now, finished_at=now, has_trajectory=True)
        rows.append(r)
    return rows


def bench_read(n: int, repeats: int) -> dict:
    with tempfile.TemporaryDirectory() as d:
        store = Store(d)
        runs = Path(d) / "big" / "runs"
        runs.mkdir(parents=True)
        table = rows_to_table(synthetic_rows(n))
        # written as per-job-sized parts would be too slow to set up; write 10 parts and let
        # the store compact them as it does at the end of a run
        for chunk in range(10):
            part = table.slice(chunk * n // 10, n // 10)
            write_parquet_atomic(part, runs, part_name("p"))
        store.open("big").close()
        files = sorted(runs.glob("*.parquet"))

        def median_time(fn):
            ts = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                fn()
                ts.append(time.perf_counter() - t0)
            return round(statistics.median(ts), 4)

        import duckdb

        con = duckdb.connect()
        sql = (f"SELECT n_arms, min(dv_total_mps) FROM read_parquet('{runs}/*.parquet') "
               "WHERE status = 'ok' GROUP BY n_arms")
        assert len(pd.read_parquet(runs)) == n
        return {
            "rows": n,
            "files": len(files),
            "bytes": sum(f.stat().st_size for f in files),
            "pandas_read_parquet_s_median": median_time(lambda: pd.read_parquet(runs)),
            "store_read_runs_s_median": median_time(lambda: store.read_runs("big")),
            "duckdb_groupby_s_median": median_time(lambda: con.execute(sql).fetchall()),
            "repeats": repeats,
        }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solve-s", type=float, default=0.5)
    ap.add_argument("--jobs", type=int, default=20)
    ap.add_argument("--rows", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    result = {
        "store_overhead": bench_store_overhead(args.jobs, args.solve_s),
        "read_10000": bench_read(args.rows, args.repeats),
    }
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
