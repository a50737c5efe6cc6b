"""Store benchmarks: constant cost per job, bounded writer memory, plain-read time.

    .venv/bin/python benchmarks/bench_store.py writer --rows 10000 100000 1000000
    .venv/bin/python benchmarks/bench_store.py run --jobs 10000 100000 [--workers 2] [--no-checks] [--stop-after S]

Prints one JSON object per size (one line each):

* ``writer``: a :class:`~tradespace.store.StudyWriter` fed synthetic full rows (every
  runs column filled) with a 41-node, 8-arm trajectory each, without the scheduler
  (``maybe_compact`` after every row, as the run loop does). Reports the wall time, the
  per-row cost, the writer process's peak RSS, the store size on disk, the number of
  files left, and the time of a plain ``pandas.read_parquet`` of ``runs``. Each size
  runs in its own process so the peak RSS is that size's.
* ``run``: a full sweep (``tradespace.pipeline.run.run_study``) with the closed-form
  stand-in solver (``tradespace.pipeline.standin:closed_form_solve``) on ``--workers`` local
  workers: wall time, per-job cost, peak RSS of the main (writer) process, also as they
  were when the sweep ended and the checks after it
  (:mod:`tradespace.pipeline.safeguards`) started (``sweep_*``; ``--no-checks`` leaves
  the checks out), and the load average at the end. ``--stop-after S`` interrupts each
  sweep after S seconds (as Ctrl-C does; ``interrupted``, ``ok``): a size too large
  for the time at hand still shows its memory, the per-job cost over the jobs done.
  The scheduler's cost per job (the nearest-solved warm-start bookkeeping) is part of
  this number, so the writer-only numbers are the store's own.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa


def _synthetic_row(i: int, schema: pa.Schema) -> dict:
    row = {}
    for f in schema:
        if pa.types.is_floating(f.type):
            row[f.name] = float(i % 997) + 0.25
        elif pa.types.is_integer(f.type):
            row[f.name] = i % 50
        elif pa.types.is_boolean(f.type):
            row[f.name] = True
        elif pa.types.is_timestamp(f.type):
            row[f.name] = None
        else:
            row[f.name] = f"{f.name}-{i % 13}"
    row["key"] = f"{i:016x}"
    row["status"] = "ok"
    row["params_json"] = json.dumps({"i": i, "pad": "x" * 400})
    row["finished_at"] = None
    return row


def _trajectory(n: int = 41, n_arms: int = 8) -> dict:
    tr = {c: np.linspace(0.0, 1.0, n) for c in
          ("t_s", "alt_m", "v_mps", "gamma_deg", "lat_deg", "lon_deg", "heading_deg",
           "heat_w_cm2", "q_kpa", "g_load")}
    tr["alpha_deg"] = np.append(np.full(n - 1, 9.0), np.nan)
    for j in range(1, n_arms + 1):
        tr[f"arm{j}_deg"] = np.append(np.full(n - 1, 18.0), np.nan)
    return tr


def _du(path: Path) -> int:
    out = subprocess.run(["du", "-sb", str(path)], capture_output=True, text=True)
    return int(out.stdout.split()[0])


def writer_bench(rows: int, durable: bool) -> dict:
    from tradespace.store import Store
    from tradespace.store.schema import runs_schema, trajectory_schema

    schema = runs_schema()
    traj_names = set(trajectory_schema(8).names)
    tr = {k: v for k, v in _trajectory().items() if k in traj_names}
    with tempfile.TemporaryDirectory() as d:
        store = Store(d, durable=durable)
        t0 = time.perf_counter()
        with store.open("bench") as w:
            for i in range(rows):
                w.write(_synthetic_row(i, schema), tr)
                w.maybe_compact()
        wall = time.perf_counter() - t0
        writer_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        runs = Path(d) / "bench" / "runs"
        t1 = time.perf_counter()
        df = pd.read_parquet(runs)
        read_s = time.perf_counter() - t1
        assert len(df) == rows and df.key.is_unique
        n_files = {t: len(list((Path(d) / "bench" / t).glob("*.parquet")))
                   for t in ("runs", "trajectories")}
        return {"bench": "writer", "rows": rows, "durable": durable, "wall_s": round(wall, 2),
                "ms_per_row": round(1e3 * wall / rows, 4),
                "writer_peak_rss_mb": round(writer_rss, 1),
                "peak_rss_with_read_mb": round(
                    resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
                "store_mb": round(_du(Path(d) / "bench") / 2**20, 1),
                "files": n_files, "pd_read_parquet_runs_s": round(read_s, 2)}


def _timed_checks(record: dict, skip: bool):
    """A stand-in for the run's checks after the sweep that records the main process's
    peak RSS and the time when they start, then runs them (or, with ``skip``, not)."""
    from tradespace.pipeline import run

    checks = run._checks

    def wrapped(*args, **kwargs):
        record["sweep_rss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        record["sweep_end"] = time.perf_counter()
        if not skip:
            checks(*args, **kwargs)
    return wrapped


def _stop_after(seconds: float | None) -> None:
    """Interrupt the run like Ctrl-C after ``seconds`` (None: never)."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, seconds or 0.0)


def run_bench(jobs: int, workers: int, skip_checks: bool = False,
              stop_after: float | None = None) -> dict:
    from tradespace.pipeline import run
    from tradespace.pipeline.run import run_study
    from tradespace.study import loads_study

    n_di = max(1, jobs // 100)
    step = 50.0 / n_di
    text = (f'name = "bench"\n[solver]\nn_intervals = 10\nmax_wall_s = 60\n[grid]\n'
            f"delta_i_target_deg = {{start = {step}, stop = {50.0 + step / 2}, "
            f"step = {step}}}\n"
            f"arm_length_m = {{start = 1.0, stop = {1.0 + 0.1 * 99 + 0.05}, step = 0.1}}\n")
    study = loads_study(text)
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "bench.toml").write_text(text, encoding="utf-8")
        record: dict = {}
        run._checks = _timed_checks(record, skip_checks)
        t0 = time.perf_counter()
        _stop_after(stop_after)
        s = run_study(study, Path(d), executor="local", n_workers=workers,
                      solver="tradespace.pipeline.standin:closed_form_solve")
        _stop_after(None)
        wall = time.perf_counter() - t0
        sweep = record.get("sweep_end", t0 + wall) - t0
        done = s.resolved
        main_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        t1 = time.perf_counter()
        n = len(pd.read_parquet(Path(d) / "bench" / "runs"))
        read_s = time.perf_counter() - t1
        t2 = time.perf_counter()
        status = subprocess.run([str(Path(sys.executable).with_name("tradespace")), "status",
                                 str(Path(d) / "bench.toml"), "--store", d],
                                capture_output=True, text=True)
        status_s = time.perf_counter() - t2
        if status.returncode != 0:
            raise SystemExit(f"tradespace status failed: {status.stderr}")
        return {"bench": "run", "jobs": study.n_jobs, "ok": s.ok, "stored": n,
                "interrupted": s.interrupted, "workers": workers, "wall_s": round(wall, 1),
                "ms_per_job": round(1e3 * wall / max(done, 1), 3),
                "sweep_ms_per_job": round(1e3 * sweep / max(done, 1), 3),
                "checks": not skip_checks,
                "main_peak_rss_mb": round(main_rss, 1),
                "sweep_peak_rss_mb": round(record.get("sweep_rss", main_rss), 1),
                "load_avg": [round(x, 2) for x in os.getloadavg()],
                "store_mb": round(_du(Path(d) / "bench") / 2**20, 1),
                "pd_read_parquet_runs_s": round(read_s, 2),
                "tradespace_status_s": round(status_s, 2)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["writer", "run"])
    ap.add_argument("--rows", type=int, nargs="*", default=[10_000, 100_000])
    ap.add_argument("--jobs", type=int, nargs="*", default=[10_000, 100_000])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-durable", action="store_true", help="skip fsyncs (writer)")
    ap.add_argument("--no-checks", action="store_true",
                    help="run: leave out the checks after the sweep (the sweep alone)")
    ap.add_argument("--stop-after", type=float, metavar="S",
                    help="run: interrupt each sweep after S seconds (like Ctrl-C); the "
                         "per-job cost is then over the jobs done")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)   # child process
    a = ap.parse_args(argv)
    if a.one is not None:
        out = (writer_bench(a.one, not a.no_durable) if a.what == "writer"
               else run_bench(a.one, a.workers, a.no_checks, a.stop_after))
        print(json.dumps(out), flush=True)
        return
    for n in (a.rows if a.what == "writer" else a.jobs):
        cmd = [sys.executable, __file__, a.what, "--one", str(n), "--workers",
               str(a.workers)] + (["--no-durable"] if a.no_durable else []) \
            + (["--no-checks"] if a.no_checks else []) \
            + (["--stop-after", str(a.stop_after)] if a.stop_after else [])
        subprocess.run(cmd, check=True)


if __name__ == "__main__":
    main()
