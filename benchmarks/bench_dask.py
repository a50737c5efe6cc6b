"""Dask executor benchmarks: its overhead against the local process pool on the same cores.

    .venv/bin/python benchmarks/bench_dask.py [--workers 2] [--repeats 1] [--jobs 200]
                                              [--skip-paper]

Prints one JSON object (stores go to a temporary directory, never to data/):

* ``paper_case1``: wall time of ``studies/paper_case1.toml`` (25 real solves, 50
  intervals) with ``--executor local --jobs N`` and with ``--executor dask`` on a
  LocalCluster of N single-threaded workers (what ``tradespace run … -e dask -j N``
  does), both through :func:`tradespace.pipeline.run.run_study`; median over ``--repeats``
  (alternating the two). ``ratio`` = dask / local median wall time,
  ``paired_ratios`` the same per back-to-back pair. ``start_s`` is the
  executor's start-up (worker processes; for Dask also the scheduler and a solver
  probe); every worker still builds its solver (~2.5 s) in its first job.
* ``overhead``: scheduling overhead per job with the trivial closed-form stand-in
  solver (``--jobs`` jobs, ~1 ms each), for each executor with 1 and N workers:
  ``(loop wall − Σ job time) / jobs`` where loop wall excludes the executor start-up
  and Σ job time sums the workers' time inside the solve call (the rows' ``wall_s``).
  With 1 worker this is the full per-job round trip (submit → worker → result → store
  write → next submit); with N workers jobs overlap, so ``loop_ms_per_job`` (loop wall /
  jobs) is the throughput figure. Both include the store's durable writes (~2–5 ms per
  job, see bench_pipeline.py), so ``dask_minus_local_ms`` is what Dask itself adds.
* ``load``: the 1-minute load average before and after (other processes on the machine
  distort the numbers).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tradespace.pipeline.executors.base import make_executor  # noqa: E402
from tradespace.pipeline.run import run_study  # noqa: E402
from tradespace.study import load_study, loads_study  # noqa: E402

TRIVIAL = "tradespace.testing:closed_form_solve"


def _timed_executor(name: str, n_workers: int, solver: str | None):
    """An executor whose start-up time is recorded in ``exe.start_s``."""
    exe = make_executor(name, solver=solver, n_workers=n_workers)
    start = exe.start

    def timed_start():
        t0 = time.perf_counter()
        start()
        exe.start_s = time.perf_counter() - t0

    exe.start = timed_start
    return exe


def one_run(study, name: str, n_workers: int, solver: str | None = None) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench_dask_") as d:
        exe = _timed_executor(name, n_workers, solver)
        t0 = time.perf_counter()
        summary = run_study(study, d, executor=exe)
        wall = time.perf_counter() - t0
        runs = pd.read_parquet(Path(d) / study.name / "runs")
    assert summary.ok + summary.failed == study.n_jobs, summary.format()
    job_s = float(runs.wall_s.sum())
    return {
        "wall_s": wall, "start_s": exe.start_s, "loop_s": wall - exe.start_s,
        "sum_job_s": job_s, "ok": summary.ok, "failed": summary.failed,
        "warm": summary.warm, "iterations": int(runs.iterations.fillna(0).sum()),
        "solve_s": float(runs.solve_s.fillna(0).sum()),
    }


def bench_paper(n_workers: int, repeats: int) -> dict:
    study = load_study(ROOT / "studies" / "paper_case1.toml")
    res: dict[str, list[dict]] = {"local": [], "dask": []}
    for _ in range(repeats):
        for name in ("local", "dask"):
            res[name].append(one_run(study, name, n_workers))
    out = {"jobs": study.n_jobs, "workers": n_workers, "repeats": repeats}
    for name, runs in res.items():
        out[name] = {
            "wall_s": round(statistics.median(r["wall_s"] for r in runs), 2),
            "walls_s": [round(r["wall_s"], 2) for r in runs],
            "start_s": round(statistics.median(r["start_s"] for r in runs), 2),
            "sum_job_s": round(statistics.median(r["sum_job_s"] for r in runs), 2),
            "ok": runs[-1]["ok"], "warm": runs[-1]["warm"],
            "iterations": runs[-1]["iterations"],
        }
    out["ratio"] = round(out["dask"]["wall_s"] / out["local"]["wall_s"], 3)
    # each repeat runs local then dask back to back: their ratio is less sensitive to
    # load from other processes than the ratio of medians
    out["paired_ratios"] = [round(d["wall_s"] / l["wall_s"], 3)
                            for l, d in zip(res["local"], res["dask"], strict=True)]
    out["ratio_excluding_start"] = round(
        (out["dask"]["wall_s"] - out["dask"]["start_s"])
        / (out["local"]["wall_s"] - out["local"]["start_s"]), 3)
    return out


def bench_overhead(n_jobs: int, n_workers: int) -> dict:
    study = loads_study(
        'name = "overhead"\n[solver]\nn_intervals = 10\nmax_wall_s = 30\n[grid]\n'
        f"delta_i_target_deg = {{start = 0.1, stop = 60, num = {n_jobs}}}\n", "o.toml")
    out: dict = {"jobs": n_jobs, "solver": TRIVIAL}
    for workers in sorted({1, n_workers}):
        per = {}
        for name in ("local", "dask"):
            r = one_run(study, name, workers, TRIVIAL)
            per[name] = {
                "start_s": round(r["start_s"], 2),
                "loop_s": round(r["loop_s"], 3),
                "sum_job_ms": round(1e3 * r["sum_job_s"], 1),
                "overhead_ms_per_job": round(1e3 * (r["loop_s"] - r["sum_job_s"]) / n_jobs, 2),
                "loop_ms_per_job": round(1e3 * r["loop_s"] / n_jobs, 2),
            }
        per["dask_minus_local_ms"] = round(
            per["dask"]["overhead_ms_per_job"] - per["local"]["overhead_ms_per_job"], 2)
        out[f"workers_{workers}"] = per
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=200, help="jobs of the overhead sweep")
    ap.add_argument("--skip-paper", action="store_true",
                    help="only the scheduling-overhead part (no real solves)")
    args = ap.parse_args(argv)
    result: dict = {"cpus": len(os.sched_getaffinity(0)), "load_before": os.getloadavg()[0]}
    result["overhead"] = bench_overhead(args.jobs, args.workers)
    if not args.skip_paper:
        result["paper_case1"] = bench_paper(args.workers, args.repeats)
    result["load_after"] = os.getloadavg()[0]
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
