"""Benchmark: a binding heat-rate limit reached by continuation vs the cold path.

The free solve at Δi = 20° under 100 W/cm² (studies/morphing_value.toml's vehicle and
settings: Table 2 shell, 30 intervals, total-ΔV objective ``interface_sum``), cold,
solved by the strategy with ``limit_continuation`` on (the problem without the limit,
then the limit tightened in ``CONTINUATION_STEPS`` steps) and off (the cold path before
it: banded and rigid seeds under the limit, their retries and the reach proof).
Reports for each: IPOPT iterations over every solve of the path, the wall time of the
solve call (median over the repeats; the NLP build is apart and shared), the ΔV found,
and the ratios continuation / cold measured in this run. Then the iterations of 1, 2
and 3 continuation steps (the choice of ``CONTINUATION_STEPS``).

    .venv/bin/python benchmarks/bench_continuation.py [--repeats 3] [--objective interface] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics

from tradespace.ocp import BuildCache
from tradespace.ocp import strategy as S
from tradespace.pipeline.config import JobConfig

PARAMS = dict(n_arms=8, arm_length_m=4.52, nose_radius_m=0.5, mass_kg=1250.0,
              parking_alt_km=500.0, n_intervals=30, max_wall_s=60.0, mode="free",
              delta_i_target_deg=20.0, max_heat_rate_w_cm2=100.0)


def _solve(cfg: JobConfig, cache: BuildCache, continuation: bool):
    c = dataclasses.replace(cfg, options=dataclasses.replace(
        cfg.options, limit_continuation=continuation))
    return c.solve(c.solver(cache))


def _bench(cfg, cache, continuation: bool, repeats: int) -> dict:
    times, iters, dv, ok = [], [], None, True
    for _ in range(repeats):
        sol = _solve(cfg, cache, continuation)
        times.append(sol.solve_s)
        iters.append(sol.iterations)
        dv, ok = sol.dv_total_mps, ok and sol.success
    return {"success": ok, "iterations": statistics.median(iters),
            "median_s": statistics.median(times), "dv_total_mps": dv}


def _steps(cfg, cache) -> dict:
    """Iterations of the continuation with 1, 2, 3 steps."""
    out, keep = {}, S.CONTINUATION_STEPS
    try:
        for n in (1, 2, 3):
            S.CONTINUATION_STEPS = n
            sol = _solve(cfg, cache, True)
            out[n] = {"iterations": sol.iterations, "dv_total_mps": sol.dv_total_mps,
                      "success": sol.success}
    finally:
        S.CONTINUATION_STEPS = keep
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--objective", default="interface_sum")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    cfg = JobConfig.from_params(dict(PARAMS, objective=a.objective))
    cache = BuildCache()
    cfg.solver(cache)   # build once, outside the timings
    res = {"continuation": _bench(cfg, cache, True, a.repeats),
           "cold": _bench(cfg, cache, False, a.repeats)}
    res["ratio_iterations"] = res["continuation"]["iterations"] / res["cold"]["iterations"]
    res["ratio_time"] = res["continuation"]["median_s"] / res["cold"]["median_s"]
    res["steps"] = _steps(cfg, cache)
    if a.json:
        print(json.dumps(res, indent=2))
        return
    print(f"free, Δi = 20°, 100 W/cm², {a.objective}, 30 intervals, cold start "
          f"({a.repeats} repeats)")
    for name in ("continuation", "cold"):
        r = res[name]
        print(f"  {name:>12}: {r['iterations']:6.0f} iterations  {r['median_s']:6.2f} s  "
              f"ΔV {r['dv_total_mps']:.2f} m/s  success {r['success']}")
    print(f"  continuation / cold: iterations {res['ratio_iterations']:.3f}, "
          f"time {res['ratio_time']:.3f}")
    for n, r in res["steps"].items():
        print(f"  {n} step(s): {r['iterations']} iterations, ΔV {r['dv_total_mps']:.2f} m/s")


if __name__ == "__main__":
    main()
