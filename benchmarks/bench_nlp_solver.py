"""Benchmark: IPOPT against FATROP (``nlp_solver``) on problem (28)'s NLP, same run.

The paper's case-1 point (paper vehicle, Δi = 10°, 50 intervals), per mode:
- cold: rigid and max-L/D from the simulated guess, free from the max-L/D optimum (as
  the strategy seeds it);
- warm: Δi = 11° from the Δi = 10° optimum with its multipliers (primal-dual warm
  start, as a sweep's neighbour).
IPOPT solves the public NLP (with the compiled derivatives when they are on), FATROP
the stage-wise form of it (:mod:`tradespace.ocp.stagewise`). The two take turns, the
order alternating between repeats, so a change of the machine's load hits both;
reported: the median wall time of the NLP solve, iterations, ms per iteration, the
ratios FATROP / IPOPT, FATROP's share of time in function evaluations, whether FATROP
fell back to IPOPT, the costs, and the load average before and after.

    .venv/bin/python benchmarks/bench_nlp_solver.py [--repeats 3] [--n-intervals 50] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

from tradespace.model.aero import MorphingAeroshell
from tradespace.ocp import (
    BuildCache,
    ControlBands,
    SkipEntrySolver,
    SkipProblem,
    SolveOptions,
    Target,
)
from tradespace.ocp.codesign import nlp_params
from tradespace.ocp.strategy import SolveJob, picked_guesses

BANDS = ControlBands(arm_deg=2.0, alpha_deg=1.0)
SOLVERS = ("ipopt", "fatrop")


def _job(solver, mode: str, delta_i: float) -> SolveJob:
    problem = SkipProblem(Target("delta_i", delta_i), solver.vehicle, mode, bands=BANDS)
    return SolveJob(problem, solver.bounds(problem), nlp_params(problem, solver.ms.spec.params))


def _cases(solvers: dict) -> list:
    """(name, job, start w, multipliers or None) of the benchmarked solves, the starts
    from IPOPT's solves."""
    s = solvers["ipopt"]
    out, optimum = [], {}
    for mode in ("rigid", "max_ld", "free"):
        job = _job(s, mode, 10.0)
        if mode == "free":
            w0 = optimum["max_ld"].w
        else:
            g = picked_guesses(s, job, 1)[0]
            w0 = s.ms.pack(g.X, g.U, g.tf)
        out.append((f"{mode}/cold", job, w0, None))
        optimum[mode] = raw = s.ms.solve(job.bounds, w0, job.params)
        if raw.success:
            out.append((f"{mode}/warm", _job(s, mode, 11.0), raw.w, (raw.lam_x, raw.lam_g)))
    return out


def _one(ms, job, w0, lam):
    """One solve; ``wall_s`` its wall time with the mapping to and from the stage-wise
    form (``solve_s`` is the solver call)."""
    t0 = time.perf_counter()
    raw = ms.solve(job.bounds, w0, job.params, *(lam or (None, None)),
                   use="warm" if lam else "cold")
    raw.wall_s = time.perf_counter() - t0
    st = (getattr(ms, "last_fatrop", None) or {}).get("stats", {})
    evals = sum(v for k, v in st.items() if k.startswith("eval_") and k.endswith("_time"))
    raw.eval_share = evals / st["time_total"] if st.get("time_total") else float("nan")
    return raw


def _summary(runs: list) -> dict:
    t = [r.wall_s for r in runs]
    it = [r.iterations for r in runs]
    return {"median_s": statistics.median(t), "iterations": statistics.median(it),
            "ms_per_iteration": 1e3 * statistics.median(a / max(b, 1) for a, b in zip(t, it, strict=True)),
            "success": all(r.success for r in runs), "objective": runs[-1].objective,
            "fallback": any(bool(r.note) for r in runs), "note": runs[-1].note,
            # FATROP: the share of its time spent evaluating the NLP's functions
            "eval_share": statistics.median(r.eval_share for r in runs)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--n-intervals", type=int, default=50)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    load0 = os.getloadavg()
    cache = BuildCache()
    solvers = {n: SkipEntrySolver(MorphingAeroshell(), cache=cache, options=SolveOptions(
        n_intervals=a.n_intervals, nlp_solver=n)) for n in SOLVERS}
    res = {"n_intervals": a.n_intervals, "compiled_ipopt": solvers["ipopt"].ms.compiled}
    for name, job, w0, lam in _cases(solvers):
        for n in SOLVERS:  # first calls build the solver instances: not timed
            _one(solvers[n].ms, job, w0, lam)
        runs = {n: [] for n in SOLVERS}
        for rep in range(a.repeats):
            for n in (SOLVERS if rep % 2 == 0 else SOLVERS[::-1]):
                runs[n].append(_one(solvers[n].ms, job, w0, lam))
        row = {n: _summary(runs[n]) for n in SOLVERS}
        ip, fa = row["ipopt"], row["fatrop"]
        row["ratio_time"] = fa["median_s"] / ip["median_s"]
        row["ratio_iterations"] = fa["iterations"] / max(ip["iterations"], 1)
        row["ratio_ms_per_iteration"] = fa["ms_per_iteration"] / ip["ms_per_iteration"]
        row["objective_rel_diff"] = float(abs(fa["objective"] - ip["objective"])
                                          / abs(ip["objective"]))
        res[name] = row
    res["build_s"] = {n: solvers[n].ms.build_s for n in SOLVERS}
    res["loadavg_before"], res["loadavg_after"] = load0, os.getloadavg()
    if a.json:
        print(json.dumps(res, indent=2, default=float))
        return
    print(f"N = {a.n_intervals}, IPOPT compiled derivatives: {res['compiled_ipopt']}, "
          f"build IPOPT {res['build_s']['ipopt']:.2f} s, FATROP {res['build_s']['fatrop']:.2f} s "
          f"(incl. the IPOPT fallback), load {load0[0]:.2f} -> {res['loadavg_after'][0]:.2f}")
    for name, row in res.items():
        if not isinstance(row, dict) or "ratio_time" not in row:
            continue
        ip, fa = row["ipopt"], row["fatrop"]
        print(f"{name:12s} IPOPT {ip['median_s']:.3f} s {ip['iterations']:.0f} it "
              f"{ip['ms_per_iteration']:.1f} ms/it | FATROP {fa['median_s']:.3f} s "
              f"{fa['iterations']:.0f} it {fa['ms_per_iteration']:.1f} ms/it "
              f"({100 * fa['eval_share']:.0f} % evaluations)"
              f"{' FALLBACK' if fa['fallback'] else ''} | ratio time {row['ratio_time']:.2f} "
              f"it {row['ratio_iterations']:.2f} ms/it {row['ratio_ms_per_iteration']:.2f} "
              f"| cost {ip['objective']:.6f} vs {fa['objective']:.6f}"
              f"{'' if ip['success'] and fa['success'] else ' (a solve failed)'}")
        if fa["note"]:
            print(f"{'':12s} {fa['note'][:200]}")


if __name__ == "__main__":
    main()
