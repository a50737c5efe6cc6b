"""How long a hard time limit takes to stop a hung job (moved out of the tests, where a
wall-clock bound made pass/fail depend on the machine's load).

    .venv/bin/python benchmarks/bench_time_limits.py [--repeats 3]

A study of two jobs, the second of which sleeps 30 s, with max_wall_s = 0.2 and a kill
margin of 0.2 s, through the serial and the local (2-process) executors. Prints one JSON
object: per executor, the median sweep wall time over ``--repeats`` runs and its ratio
to the hard limit max_wall_s + margin (the overhead of noticing, killing and recording).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time

from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.study import loads_study

LIMIT_S, MARGIN_S = 0.2, 0.2


def sleepy_solve(params, warm=None, *, cache=None):
    if params["delta_i_target_deg"] == 2:
        time.sleep(30)
    return closed_form_solve(params, warm)


def one(executor: str) -> float:
    s = loads_study(f'name = "t"\n[solver]\nn_intervals = 10\nmax_wall_s = {LIMIT_S}\n'
                    "[grid]\ndelta_i_target_deg = [1, 2]\n", "t.toml")
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        kw = {"n_workers": 2} if executor == "local" else {}
        run_study(s, d, executor=executor, solver=sleepy_solve if executor == "serial"
                  else "bench_time_limits:sleepy_solve", kill_margin_s=MARGIN_S, **kw)
        return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    sys.path.insert(0, __file__.rsplit("/", 1)[0])   # workers import this module
    out = {}
    for exe in ("serial", "local"):
        times = [one(exe) for _ in range(args.repeats)]
        med = statistics.median(times)
        out[exe] = {"median_s": round(med, 3), "ratio_to_limit": round(med / (LIMIT_S + MARGIN_S), 2)}
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
