"""Benchmark: problem (28) solve times for a case-1 point (paper vehicle, max-L/D mode).

Reports medians over repeats of the solve call (the NLP build is measured apart):
- build_s: building the SX NLP and IPOPT (once per arm count, per process);
- cold: Δi = 10° from the simulated guess;
- warm_primal / warm_dual: Δi = 11° started from the Δi = 10° solution (primal only,
  or primal + IPOPT multipliers with warm-start options);
- free_cold: the whole Table-2 box (max-L/D-seeded);
- iterations and ms per IPOPT iteration for each;
- whether the NLP uses the compiled interval derivatives (``TRADESPACE_CODEGEN=0``
  for the interpreted SX; ``benchmarks/bench_codegen.py`` compares the two).

    .venv/bin/python benchmarks/bench_ocp.py [--repeats 5] [--json]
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
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    cache = BuildCache()
    s = SkipEntrySolver(MorphingAeroshell(), cache=cache)
    sw = SkipEntrySolver(MorphingAeroshell(), options=SolveOptions(warm_duals=True), cache=cache)
    res = {}

    def bench(name, fn):
        times, iters = [], []
        for _ in range(a.repeats):
            sol = fn()
            times.append(sol.solve_s)
            iters.append(sol.iterations)
            assert sol.success, sol.message
        res[name] = {"median_s": statistics.median(times), "min_s": min(times),
                     "median_iterations": statistics.median(iters),
                     "ms_per_iteration": 1e3 * statistics.median(
                         t / max(i, 1) for t, i in zip(times, iters, strict=True))}
        return sol

    base = bench("cold", lambda: s.solve(Target("delta_i", 10.0), mode="max_ld", bands=BANDS))
    bench("warm_primal", lambda: s.solve(Target("delta_i", 11.0), mode="max_ld", bands=BANDS,
                                         warm=base))
    sw.solve(Target("delta_i", 11.0), mode="max_ld", bands=BANDS, warm=base)  # builds warm solver
    bench("warm_dual", lambda: sw.solve(Target("delta_i", 11.0), mode="max_ld", bands=BANDS,
                                        warm=base))
    bench("free_cold", lambda: s.solve(Target("delta_i", 10.0), mode="free", bands=BANDS))
    res["reint_max_defect"] = base.reint.max_defect
    # IPOPT set-ups are built lazily on first use: the NLP graph plus each set-up
    res["build_s"] = cache.build_s
    res["compiled"] = s.ms.compiled
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"build {res['build_s']:.2f} s (NLP graph + cold and warm IPOPT set-ups), "
              f"compiled derivatives: {res['compiled']}")
        for k, v in res.items():
            if isinstance(v, dict):
                print(f"{k:12s} median {v['median_s']:.3f} s  min {v['min_s']:.3f} s  "
                      f"iterations {v['median_iterations']:.0f}  "
                      f"{v['ms_per_iteration']:.1f} ms/iteration")


if __name__ == "__main__":
    main()
