"""Dask executor benchmarks: its overhead against the local process pool on the same cores.

    .venv/bin/python benchmarks/bench_dask.py [--workers 2] [--repeats 1] [--jobs 200]
                                              [--skip-paper] [--worker-counts 1,2]
                                              [--variants local,dask0,dask]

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
  Variants: ``local`` (the process pool), ``dask0`` (Dask, ``queue_ahead=0``: a task
  only when a thread is free, the behaviour before queue-ahead) and ``dask`` (Dask
  with the default queue-ahead); ``--worker-counts`` and ``--variants`` pick a subset.
  ``profile_ms_per_job`` splits the client's loop time by where it is spent (exclusive
  time, nested calls not counted twice): ``scheduler`` (the
  :class:`~tradespace.pipeline.scheduler.Scheduler`: construction, ``next_task``,
  ``report``, ``has_work``, ``drain``), ``task`` (building each task: its job and
  warm start), ``store`` (building and writing rows, compactions), ``bookkeeping``
  (the rest of handling an outcome), ``executor`` (inside the executor's
  ``capacity`` / ``queue_room`` / ``submit`` / ``running`` / ``wait``, which includes
  waiting for the workers) and ``other``; ``executor_minus_jobs`` is ``executor`` less
  the workers' solve-call time Σ job time (with 1 worker: the executor's own round
  trip per job; with N workers jobs overlap, so it can be negative).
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

TRIVIAL = "tradespace.pipeline.standin:closed_form_solve"


def _timed_executor(name: str, n_workers: int, solver: str | None, **options):
    """An executor whose start-up time is recorded in ``exe.start_s``."""
    exe = make_executor(name, solver=solver, n_workers=n_workers, **options)
    start = exe.start

    def timed_start():
        t0 = time.perf_counter()
        start()
        exe.start_s = time.perf_counter() - t0

    exe.start = timed_start
    return exe


#: Variants of the overhead sweep: (executor name, its options).
VARIANTS = {"local": ("local", {}), "dask0": ("dask", {"queue_ahead": 0}),
            "dask": ("dask", {})}


class _Profile:
    """Exclusive wall time per category of wrapped methods (nested wrapped calls are
    charged to their own category only). Single-threaded: wraps only methods the run
    loop calls."""

    def __init__(self):
        self.s: dict[str, float] = {}
        self._stack: list[float] = []
        self._undo: list = []

    def wrap(self, cls, names, category: str) -> None:
        for name in names:
            fn = cls.__dict__[name]

            def timed(*a, _fn=fn, **k):
                self._stack.append(0.0)
                t0 = time.perf_counter()
                try:
                    return _fn(*a, **k)
                finally:
                    el = time.perf_counter() - t0
                    inner = self._stack.pop()
                    self.s[category] = self.s.get(category, 0.0) + el - inner
                    if self._stack:
                        self._stack[-1] += el

            setattr(cls, name, timed)
            self._undo.append((cls, name, fn))

    def restore(self) -> None:
        for cls, name, fn in reversed(self._undo):
            setattr(cls, name, fn)
        self._undo.clear()


def _profiled(exe) -> _Profile:
    from tradespace.pipeline import run as run_mod
    from tradespace.pipeline.scheduler import Scheduler

    prof = _Profile()
    prof.wrap(Scheduler, ("__init__", "next_task", "report", "has_work", "drain"),
              "scheduler")
    prof.wrap(run_mod._RunState, ("task",), "task")
    prof.wrap(run_mod._RunState, ("flush",), "store")
    prof.wrap(run_mod._RunState, ("handle", "release"), "bookkeeping")
    cls = type(exe)
    names = [n for n in ("capacity", "queue_room", "submit", "running", "wait")
             if n in cls.__dict__]
    prof.wrap(cls, names, "executor")
    return prof


def one_run(study, name: str, n_workers: int, solver: str | None = None,
            options: dict | None = None, profile: bool = False) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench_dask_") as d:
        exe = _timed_executor(name, n_workers, solver, **(options or {}))
        prof = _profiled(exe) if profile else None
        t0 = time.perf_counter()
        try:
            summary = run_study(study, d, executor=exe)
        finally:
            if prof is not None:
                prof.restore()
        wall = time.perf_counter() - t0
        runs = pd.read_parquet(Path(d) / study.name / "runs")
    assert summary.ok + summary.failed == study.n_jobs, summary.format()
    job_s = float(runs.wall_s.sum())
    out = {
        "wall_s": wall, "start_s": exe.start_s, "loop_s": wall - exe.start_s,
        "sum_job_s": job_s, "ok": summary.ok, "failed": summary.failed,
        "warm": summary.warm, "iterations": int(runs.iterations.fillna(0).sum()),
        "solve_s": float(runs.solve_s.fillna(0).sum()),
    }
    if prof is not None:
        n = study.n_jobs
        per = {k: round(1e3 * v / n, 3) for k, v in sorted(prof.s.items())}
        per["other"] = round(1e3 * (out["loop_s"] - sum(prof.s.values())) / n, 3)
        per["executor_minus_jobs"] = round(
            1e3 * (prof.s.get("executor", 0.0) - job_s) / n, 3)
        out["profile_ms_per_job"] = per
    if hasattr(exe, "stats"):
        out["stats"] = dict(exe.stats)
    return out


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


def overhead_study(n_jobs: int, n_mass: int | None = None):
    """About ``n_jobs`` jobs on a Δi × mass grid of ``n_mass`` masses (default: 100 Δi values
    per mass from 1000 jobs on, else 1 mass): a 2-D grid's frontier of warm-startable
    jobs is wide enough to queue ahead, a 1-D chain's is at most 2 jobs."""
    if n_mass is None:
        n_mass = max(1, n_jobs // 100) if n_jobs >= 1000 else 1
    n_di = n_jobs // n_mass
    masses = ", ".join(f"{800 + 500 * i / max(1, n_mass - 1):.3f}" for i in range(n_mass))
    return loads_study(
        'name = "overhead"\n[solver]\nn_intervals = 10\nmax_wall_s = 30\n[grid]\n'
        f"delta_i_target_deg = {{start = 0.1, stop = 60, num = {n_di}}}\n"
        f"mass_kg = [{masses}]\n", "o.toml")


def bench_overhead(n_jobs: int, worker_counts, variants, n_mass: int | None = None) -> dict:
    study = overhead_study(n_jobs, n_mass)
    out: dict = {"jobs": study.n_jobs, "grid": dict(zip(study.axes, study.shape, strict=True)),
                 "solver": TRIVIAL}
    for workers in worker_counts:
        per = {}
        for variant in variants:
            name, options = VARIANTS[variant]
            r = one_run(study, name, workers, TRIVIAL, options, profile=True)
            per[variant] = {
                "start_s": round(r["start_s"], 2),
                "loop_s": round(r["loop_s"], 3),
                "sum_job_ms": round(1e3 * r["sum_job_s"], 1),
                "overhead_ms_per_job": round(
                    1e3 * (r["loop_s"] - r["sum_job_s"]) / study.n_jobs, 2),
                "loop_ms_per_job": round(1e3 * r["loop_s"] / study.n_jobs, 2),
                "warm": r["warm"],
                "profile_ms_per_job": r["profile_ms_per_job"],
            }
            if "stats" in r:
                per[variant]["stats"] = {k: r["stats"][k] for k in (
                    "submitted", "queued_ahead", "max_in_flight") if k in r["stats"]}
        for variant in ("dask0", "dask"):
            if variant in per and "local" in per:
                per[f"{variant}_minus_local_ms"] = round(
                    per[variant]["overhead_ms_per_job"]
                    - per["local"]["overhead_ms_per_job"], 2)
        out[f"workers_{workers}"] = per
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=200, help="jobs of the overhead sweep")
    ap.add_argument("--skip-paper", action="store_true",
                    help="only the scheduling-overhead part (no real solves)")
    ap.add_argument("--worker-counts", default=None,
                    help="comma-separated worker counts of the overhead sweep "
                         "(default: 1 and --workers)")
    ap.add_argument("--masses", type=int, default=None,
                    help="mass values of the overhead grid (1: a 1-D Δi chain; default: "
                         "jobs // 100 from 1000 jobs on)")
    ap.add_argument("--variants", default="local,dask0,dask",
                    help=f"overhead-sweep variants, of {','.join(VARIANTS)}")
    args = ap.parse_args(argv)
    counts = (sorted({int(c) for c in args.worker_counts.split(",")}) if args.worker_counts
              else sorted({1, args.workers}))
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = set(variants) - set(VARIANTS)
    if unknown:
        ap.error(f"unknown variants {sorted(unknown)}; choose from {sorted(VARIANTS)}")
    result: dict = {"cpus": len(os.sched_getaffinity(0)), "load_before": os.getloadavg()[0]}
    result["overhead"] = bench_overhead(args.jobs, counts, variants, args.masses)
    if not args.skip_paper:
        result["paper_case1"] = bench_paper(args.workers, args.repeats)
    result["load_after"] = os.getloadavg()[0]
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
