"""Benchmark: the Monte Carlo of one design (``--samples`` dispersed flights, replan
guidance every ``--replan-s`` s) on the local process pool and on a Dask LocalCluster
with the same number of workers, in one process (ratios only, no thresholds).

The design is the robustness study's banded one (``studies/robustness.toml``'s vehicle
and solver, ``mode = "max_ld"``, Δi = 10°, no limit), solved once into a temporary store;
each executor then flies the same samples into its own copy of that store through
:func:`tradespace.pipeline.montecarlo.run_samples` (what ``tradespace run`` does after
the runs). Printed as one JSON object:

* ``local`` / ``dask``: wall time of the Monte Carlo (executor start-up included),
  samples per minute, the flights' own time summed (``samples.solve_s``), outcomes;
* ``dask_over_local``: the ratio of the two wall times; ``dask_over_local_per_flight_s``
  the ratio of their wall times per second of flight (wall / Σ ``solve_s``), which
  takes out a change of the machine's load between the two (the flights themselves
  slow down under load; what is left is the executors' own overhead and idle time);
* ``identical``: whether both stored the same samples (every column but where and when
  a sample flew);
* ``load``: the 1-minute load average before and after (other processes on the machine
  distort the numbers).

    .venv/bin/python benchmarks/bench_montecarlo.py [--samples 200] [--workers 2]
                                                    [--replan-s 20] [--intervals 30]
                                                    [--executors local,dask]

``--executors local`` measures the local pool alone (no ratio then).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from tradespace.pipeline.montecarlo import run_samples
from tradespace.pipeline.run import run_study
from tradespace.store import Store
from tradespace.study import loads_study

ROOT = Path(__file__).resolve().parents[1]
WHEN_AND_WHERE = ["worker", "started_at", "finished_at", "solve_s", "code_version"]


def _load() -> str:
    if not os.path.exists("/proc/loadavg"):
        return "n/a"
    return " ".join(open("/proc/loadavg").read().split()[:3])


def study_text(samples: int, replan_s: float, intervals: int) -> str:
    """The robustness study reduced to its max_ld design at Δi = 10° without a limit."""
    text = (ROOT / "studies" / "robustness.toml").read_text()
    head, mc = text.split("[grid]")[0], "[dispersions]" + text.split("[dispersions]")[1]
    head = head.replace("n_intervals = 30", f"n_intervals = {intervals}")
    head = head.replace("[mission]", '[mission]\nmode = "max_ld"\ndelta_i_target_deg = 10.0')
    mc = mc.replace("n = 100", f"n = {samples}").replace("replan_s = 20.0",
                                                         f"replan_s = {replan_s}")
    return head.replace('name = "robustness"', 'name = "bench_mc"') + mc


def fly(study, nominal: Path, out: Path, executor: str, workers: int) -> dict:
    shutil.copytree(nominal, out, symlinks=True)
    t0 = time.perf_counter()
    s = run_samples(study, Store(out), executor=executor, n_workers=workers)
    wall = time.perf_counter() - t0
    df = Store(out).read_samples("bench_mc")
    return {"wall_s": round(wall, 1), "samples": s.flown,
            "samples_per_min": round(60 * s.flown / wall, 2),
            "flight_s_sum": round(float(df.solve_s.sum()), 1),
            "outcomes": df.outcome.astype(str).value_counts().to_dict()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--replan-s", type=float, default=20.0)
    ap.add_argument("--intervals", type=int, default=30)
    ap.add_argument("--executors", default="local,dask")
    args = ap.parse_args()
    executors = [e for e in args.executors.split(",") if e]
    study = loads_study(study_text(args.samples, args.replan_s, args.intervals))
    out = {"load": {"before": _load()}, "samples": args.samples, "workers": args.workers,
           "replan_s": args.replan_s, "intervals": args.intervals}
    with tempfile.TemporaryDirectory(prefix="bench-mc-") as tmp:
        nominal = Path(tmp) / "nominal"
        base = loads_study(study_text(args.samples, args.replan_s, args.intervals)
                           .split("[dispersions]")[0])
        assert run_study(base, nominal, executor="serial").ok == 1, "the design failed"
        for name in executors:
            out[name] = fly(study, nominal, Path(tmp) / name, name, args.workers)
        if {"local", "dask"} <= set(executors):
            a, b = (Store(Path(tmp) / n).read_samples("bench_mc").sort_values("key")
                    .drop(columns=WHEN_AND_WHERE).reset_index(drop=True)
                    for n in ("local", "dask"))
            out["identical"] = bool(a.equals(b))
            out["dask_over_local"] = round(out["dask"]["wall_s"] / out["local"]["wall_s"], 3)
            per = {n: out[n]["wall_s"] / out[n]["flight_s_sum"] for n in ("local", "dask")}
            out["dask_over_local_per_flight_s"] = round(per["dask"] / per["local"], 3)
    out["load"]["after"] = _load()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
