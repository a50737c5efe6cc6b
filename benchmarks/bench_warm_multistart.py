"""Warm vs cold starts and multi-start wins on the paper's case-1 sweep.

For every Δi of paper_case1 (1..25°, max-L/D mode, paper vehicle):
- cold: from the simulated guess (1 start);
- warm: from the solution at Δi − 1° (the neighbour a sweep would use), primal-dual;
- multi-start: 3 simulated guesses, best kept — counted as a "win" when its cost is
  lower than the single start's by more than 1e-6 (relative);
and, in free mode (the whole Table-2 box), the same single vs multi-start count.
Prints JSON with medians of iterations and solve times.

    .venv/bin/python benchmarks/bench_warm_multistart.py [--targets 1:25] [--free]
"""

from __future__ import annotations

import argparse
import json
import statistics

from tradespace.model.aero import MorphingAeroshell
from tradespace.ocp import BuildCache, ControlBands, SkipEntrySolver, SolveOptions, Target

BANDS = ControlBands(arm_deg=2.0, alpha_deg=1.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", default="1:25", help="first:last (1-degree steps)")
    ap.add_argument("--free", action="store_true", help="also count multi-start wins in free mode")
    a = ap.parse_args(argv)
    lo, hi = (int(x) for x in a.targets.split(":"))
    cache = BuildCache()
    s = SkipEntrySolver(MorphingAeroshell(), options=SolveOptions(warm_duals=True), cache=cache)
    cold, warm, wins, ms_rows = [], [], 0, []
    prev = None
    for di in range(lo, hi + 1):
        t = Target("delta_i", float(di))
        c = s.solve(t, mode="max_ld", bands=BANDS)
        cold.append((c.iterations, c.solve_s, c.success))
        if prev is not None:
            w = s.solve(t, mode="max_ld", bands=BANDS, warm=prev)
            if w.success and w.attempts[0][0] == "warm":
                warm.append((w.iterations, w.solve_s, w.success))
        m = s.solve(t, mode="max_ld", bands=BANDS, multistart=3)
        win = m.success and (not c.success or m.objective < c.objective * (1 - 1e-6))
        wins += bool(win)
        ms_rows.append({"delta_i": di, "single": c.objective, "multi": m.objective, "win": bool(win)})
        prev = c if c.success else prev
    out = {
        "cold_median_iterations": statistics.median(x[0] for x in cold),
        "cold_median_s": statistics.median(x[1] for x in cold),
        "cold_success": sum(x[2] for x in cold), "n": len(cold),
        "warm_median_iterations": statistics.median(x[0] for x in warm),
        "warm_median_s": statistics.median(x[1] for x in warm), "warm_n": len(warm),
        "multistart_wins_max_ld": wins,
    }
    out["iteration_ratio_cold_over_warm"] = out["cold_median_iterations"] / out[
        "warm_median_iterations"]
    if a.free:
        fw = 0
        for di in range(lo, hi + 1, 3):
            t = Target("delta_i", float(di))
            c = s.solve(t, mode="free", bands=BANDS)
            m = s.solve(t, mode="free", bands=BANDS, multistart=3)
            fw += bool(m.success and (not c.success or m.objective < c.objective * (1 - 1e-6)))
        out["multistart_wins_free"] = fw
        out["free_n"] = len(range(lo, hi + 1, 3))
    out["multistart_detail"] = ms_rows
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
