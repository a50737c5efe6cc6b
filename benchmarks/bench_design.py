"""Sampled designs against grids, and the scheduler's cost per job.

``python benchmarks/bench_design.py`` (the default, ``solve``): the 64-design Sobol
study ``studies/design_sobol.toml`` (Δi = 10°, arm length, nose radius and mass
sampled) against its 64-point grid twin (4 × 4 × 4 levels over the same bounds, the
same file with ``kind = "grid"``), each with the real solver on 2 local workers in a
fresh store: wall time and their ratio, the fraction of jobs warm-started, the median
IPOPT iterations of warm and of cold starts.

``python benchmarks/bench_design.py scheduler [N ...]``: the scheduler alone (no store,
no solver: a loop of ``next_task`` / ``report`` with two jobs in flight, every job
solved) on grids and sampled studies of N jobs (default 10k, 100k, 1M): µs per job.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tradespace.study import load_study, loads_study  # noqa: E402

SOBOL = ROOT / "studies" / "design_sobol.toml"


def _grid_twin(text: str) -> str:
    return text.replace('kind = "sobol"', 'kind = "grid"').replace(
        'name = "design_sobol"', 'name = "design_grid"')


def _grid_study(n: int):
    """A grid of about n jobs over Δi × arm length (× nose radius)."""
    if n <= 100_000:
        a = 100
        b = n // a
        grid = (f"delta_i_target_deg = {{start = 1, stop = 50, num = {a}}}\n"
                f"arm_length_m = {{start = 3, stop = 6, num = {b}}}\n")
    else:
        a = round(n ** (1 / 3))
        grid = (f"delta_i_target_deg = {{start = 1, stop = 50, num = {a}}}\n"
                f"arm_length_m = {{start = 3, stop = 6, num = {a}}}\n"
                f"nose_radius_m = {{start = 0.3, stop = 0.9, num = {n // (a * a)}}}\n")
    return loads_study(f'name = "g"\n[grid]\n{grid}', max_jobs=None)


def _sampled_study(n: int):
    return loads_study(f'name = "s"\n[mission]\ndelta_i_target_deg = 10\n[design]\n'
                       f'kind = "sobol"\nn = {n}\nseed = 1\n[design.bounds]\n'
                       'arm_length_m = [3, 6]\nnose_radius_m = [0.3, 0.9]\n'
                       'mass_kg = [800, 1700]\n', max_jobs=None)


def bench_scheduler(sizes) -> None:
    from tradespace.pipeline.scheduler import Scheduler

    print(f"{'study':>8s} {'jobs':>9s} {'keys s':>7s} {'init s':>7s} {'loop s':>7s} "
          f"{'µs/job':>7s} {'cold':>5s}")
    for kind, make in (("grid", _grid_study), ("sobol", _sampled_study)):
        for n in sizes:
            study = make(n)
            t0 = time.perf_counter()
            keys = list(study.iter_keys())
            t1 = time.perf_counter()
            sched = Scheduler(study, keys, keys=keys)
            t2 = time.perf_counter()
            running, cold = [], 0
            while sched.has_work():
                while len(running) < 2:
                    nxt = sched.next_task()
                    if nxt is None:
                        break
                    cold += nxt[1] is None
                    running.append(nxt[0])
                sched.report(running.pop(0), True)
            t3 = time.perf_counter()
            print(f"{kind:>8s} {len(keys):9d} {t1 - t0:7.2f} {t2 - t1:7.2f} {t3 - t2:7.2f} "
                  f"{1e6 * (t3 - t2) / len(keys):7.1f} {cold:5d}", flush=True)


def _run(study, store, jobs: int):
    from tradespace.pipeline.run import run_study
    from tradespace.store import Store

    t0 = time.perf_counter()
    summary = run_study(study, store, executor="local", n_workers=jobs)
    wall = time.perf_counter() - t0
    runs = Store(store).read_runs(study.name)
    warm = runs.warm_start_from.notna()
    it_w = runs.iterations[warm & (runs.status == "ok")].dropna()
    it_c = runs.iterations[~warm & (runs.status == "ok")].dropna()
    return dict(wall=wall, ok=summary.ok, failed=summary.failed, warm=float(warm.mean()),
                it_warm=statistics.median(it_w) if len(it_w) else float("nan"),
                it_cold=statistics.median(it_c) if len(it_c) else float("nan"),
                n_cold=int((~warm).sum()),
                dist=float(runs.warm_start_distance.dropna().median())
                if "warm_start_distance" in runs else float("nan"))


def bench_solve(jobs: int) -> None:
    text = SOBOL.read_text(encoding="utf-8")
    sobol = load_study(SOBOL)
    grid = loads_study(_grid_twin(text), "design_grid.toml")
    print(f"load average before: {os.getloadavg()}")
    out = {}
    for name, study in (("grid 4×4×4", grid), ("sobol 64", sobol)):
        with tempfile.TemporaryDirectory() as d:
            r = out[name] = _run(study, d, jobs)
        print(f"{name:12s}: {study.n_jobs} jobs, {r['wall']:6.1f} s wall, {r['ok']} ok "
              f"{r['failed']} failed, {100 * r['warm']:.0f} % warm ({r['n_cold']} cold), "
              f"median iterations warm {r['it_warm']:.0f} / cold {r['it_cold']:.0f}, "
              f"median warm distance {r['dist']:.3f}", flush=True)
    print(f"wall-time ratio sobol / grid: "
          f"{out['sobol 64']['wall'] / out['grid 4×4×4']['wall']:.2f}")
    print(f"load average after: {os.getloadavg()}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", nargs="?", default="solve", choices=("solve", "scheduler"))
    ap.add_argument("sizes", nargs="*", type=int)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    if a.what == "scheduler":
        bench_scheduler(a.sizes or [10_000, 100_000, 1_000_000])
    else:
        bench_solve(a.jobs)


if __name__ == "__main__":
    main()
