"""Benchmark: cost per IPOPT iteration of the tabulated atmospheres against the paper's
exponential one, in the same process (ratios only, no thresholds).

For each atmosphere (exponential, us76, nrlmsis) it builds the case-1 NLP (paper vehicle,
max-L/D, 50 intervals, compiled derivatives as configured), solves Δi = 10° cold
``--repeats`` times and reports the median wall time of the IPOPT call per iteration
(``SkipSolution.solve_s`` includes the post-processing, so the re-integration is timed
on its own and subtracted), the iteration count, and the ratio to the exponential one.

    .venv/bin/python benchmarks/bench_atmosphere.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

from tradespace.model.atmosphere import NRLMSIS, US76
from tradespace.model.constants import EARTH
from tradespace.ocp.reintegrate import reintegrate
from tradespace.ocp.skip import STATE_SCALE, Target
from tradespace.ocp.solve import SkipEntrySolver, SolveOptions

MODELS = {"exponential": None, "us76": US76(), "nrlmsis": NRLMSIS(f107=150.0, f107a=150.0)}


def measure(name: str, model, repeats: int) -> dict:
    planet = EARTH if model is None else EARTH.replace(atmosphere=model)
    solver = SkipEntrySolver(_vehicle(), planet, SolveOptions(n_intervals=50))
    per_iter, iters, reint = [], 0, []
    for _ in range(repeats):
        sol = solver.solve(Target("delta_i", 10.0), mode="max_ld")
        t0 = time.perf_counter()
        reintegrate(sol.X, sol.U, sol.tf, sol.vehicle, planet, STATE_SCALE)
        r = time.perf_counter() - t0
        reint.append(r)
        iters = sol.iterations
        per_iter.append((sol.solve_s - r) / max(sol.iterations, 1))
    return {"name": name, "ms_per_iter": 1e3 * statistics.median(per_iter),
            "iterations": iters, "reint_ms": 1e3 * statistics.median(reint)}


def _vehicle():
    from tradespace.model.aero import MorphingAeroshell

    return MorphingAeroshell()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rows = [measure(n, m, args.repeats) for n, m in MODELS.items()]
    base = rows[0]["ms_per_iter"]
    print(f"{'atmosphere':12s} {'ms/iter':>8s} {'ratio':>6s} {'iters':>5s} {'reint ms':>8s}")
    for r in rows:
        print(f"{r['name']:12s} {r['ms_per_iter']:8.3f} {r['ms_per_iter'] / base:6.2f} "
              f"{r['iterations']:5d} {r['reint_ms']:8.2f}")


if __name__ == "__main__":
    main()
