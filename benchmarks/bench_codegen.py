"""Benchmark: compiled interval derivatives and the CVODES re-integration.

Prints medians (no thresholds) of:

- ``iteration``: ms per IPOPT iteration of a warm-started case-1 point (paper vehicle,
  max-L/D, 50 intervals), compiled vs interpreted, with IPOPT's per-call times of the
  Lagrangian Hessian and the constraint Jacobian;
- ``build``: NLP build + compile time per arm count (6, 8, 10, 12) with an empty disk
  cache and with a warm one (graph, compiled pieces, the warm IPOPT set-up), and the
  interpreted build;
- ``betts``: the Betts shuttle crossrange solve (IPOPT call) and build + solve with the
  disk cache warm (in a fresh process, after loading the IPOPT plugin, which is timed
  apart), compiled vs interpreted;
- ``reint``: re-integration + dense metrics per job, SciPy DOP853 (old) vs CVODES (new),
  with the max defect and end errors each reports;
- ``job``: a warm-started paper_case1 job end to end (solve, check, metrics, columns)
  through the pipeline's solve_job.

Each compiled measurement runs in a fresh subprocess where a cold start matters
(empty/warm disk cache), pointed at its own TRADESPACE_CACHE.

    .venv/bin/python benchmarks/bench_codegen.py [--repeats 5] [--only iteration,build]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ARMS = (6, 8, 10, 12)


def _child(code: str, env: dict) -> dict:
    """Run ``code`` in a fresh interpreter; it prints one JSON line last."""
    out = subprocess.run([sys.executable, "-c", code], env={**os.environ, **env},
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


_BUILD = """
import json, time
from tradespace.model.aero import MorphingAeroshell
from tradespace.model.constants import EARTH
from tradespace.ocp.skip import skip_entry_spec
from tradespace.ocp.transcription import MultipleShooting
t = time.perf_counter()
ms = MultipleShooting(skip_entry_spec(MorphingAeroshell(n_arms={n}), EARTH, ()), 50, 1)
graph = time.perf_counter() - t
ms.warm_solver
print(json.dumps({{"graph_s": graph, "build_s": time.perf_counter() - t,
                  "compiled": ms.compiled}}))
"""

_BETTS = """
import json, time
import casadi as ca
from tradespace.betts.problems import build_betts, solve_betts
t = time.perf_counter()
x = ca.SX.sym("x")
ca.nlpsol("load", "ipopt", {{"x": x, "f": x * x}}, {{"print_time": False, "ipopt.sb": "yes",
          "ipopt.print_level": 0}})(x0=1)  # loads the IPOPT plugin (once per process)
t0 = time.perf_counter()
p = build_betts("shuttle_crossrange", cache=False)
t1 = time.perf_counter()
r = solve_betts("shuttle_crossrange", problem=p, reint=False)
t2 = time.perf_counter()
print(json.dumps({{"plugin_load_s": t0 - t, "build_s": t1 - t0, "build_solve_s": t2 - t0,
                  "solve_s": r.solve_s, "iterations": r.iterations, "ours": r.ours,
                  "compiled": p.ms.compiled}}))
"""


def bench_iteration(repeats: int) -> dict:
    from tradespace.model.aero import MorphingAeroshell
    from tradespace.ocp import BuildCache, ControlBands, SkipEntrySolver, Target

    bands = ControlBands(arm_deg=2.0, alpha_deg=1.0)
    res = {}
    for mode, flag in (("compiled", "1"), ("interpreted", "0")):
        os.environ["TRADESPACE_CODEGEN"] = flag
        s = SkipEntrySolver(MorphingAeroshell(), cache=BuildCache())
        base = s.solve(Target("delta_i", 10.0), mode="max_ld", bands=bands)
        per_it, hess, jac, solve, iters = [], [], [], [], []
        for _ in range(repeats):
            sol = s.solve(Target("delta_i", 11.0), mode="max_ld", bands=bands, warm=base)
            st = s.ms.warm_solver.stats() if s.ms._warm_solver is not None else s.ms.solver.stats()
            per_it.append(1e3 * sol.solve_s / max(sol.iterations, 1))
            hess.append(1e3 * st["t_wall_nlp_hess_l"] / max(st["n_call_nlp_hess_l"], 1))
            jac.append(1e3 * st["t_wall_nlp_jac_g"] / max(st["n_call_nlp_jac_g"], 1))
            solve.append(sol.solve_s)
            iters.append(sol.iterations)
        res[mode] = {"ms_per_iteration": statistics.median(per_it),
                     "hess_ms": statistics.median(hess), "jac_ms": statistics.median(jac),
                     "solve_s": statistics.median(solve), "iterations": statistics.median(iters),
                     "dv_total_mps": sol.dv_total_mps, "compiled": s.ms.compiled}
    os.environ.pop("TRADESPACE_CODEGEN", None)
    c, i = res["compiled"], res["interpreted"]
    res["ratio_interpreted_over_compiled"] = i["ms_per_iteration"] / c["ms_per_iteration"]
    res["dv_rel_diff"] = abs(c["dv_total_mps"] - i["dv_total_mps"]) / abs(i["dv_total_mps"])
    return res


def bench_build(repeats: int) -> dict:
    res = {}
    for n in ARMS:
        with tempfile.TemporaryDirectory() as d:
            empty = _child(_BUILD.format(n=n), {"TRADESPACE_CACHE": d})
            warm = [_child(_BUILD.format(n=n), {"TRADESPACE_CACHE": d})["build_s"]
                    for _ in range(repeats)]
        interp = _child(_BUILD.format(n=n), {"TRADESPACE_CODEGEN": "0"})
        res[n] = {"empty_cache_s": empty["build_s"], "warm_cache_s": statistics.median(warm),
                  "interpreted_s": interp["build_s"], "compiled": empty["compiled"]}
    return res


def _betts_summary(runs) -> dict:
    out = {k: statistics.median(r[k] for r in runs)
           for k in ("plugin_load_s", "build_s", "build_solve_s", "solve_s")}
    out.update(iterations=runs[0]["iterations"], ours=runs[0]["ours"],
               compiled=runs[0]["compiled"])
    return out


def bench_betts(repeats: int) -> dict:
    res = {}
    with tempfile.TemporaryDirectory() as d:
        _child(_BETTS.format(), {"TRADESPACE_CACHE": d})  # fills the disk cache
        runs = [_child(_BETTS.format(), {"TRADESPACE_CACHE": d}) for _ in range(repeats)]
    res["compiled"] = _betts_summary(runs)
    runs = [_child(_BETTS.format(), {"TRADESPACE_CODEGEN": "0"}) for _ in range(repeats)]
    res["interpreted"] = _betts_summary(runs)
    return res


def bench_reint(repeats: int) -> dict:
    import numpy as np

    from tradespace.model.aero import MorphingAeroshell
    from tradespace.model.constants import K_SUTTON_GRAVES_PAPER
    from tradespace.model.dynamics import density
    from tradespace.model.heating import trajectory_metrics
    from tradespace.ocp import BuildCache, ControlBands, SkipEntrySolver, Target
    from tradespace.ocp.reintegrate import reintegrate
    from tradespace.ocp.skip import STATE_SCALE

    v = MorphingAeroshell()
    s = SkipEntrySolver(v, cache=BuildCache())
    sol = s.solve(Target("delta_i", 10.0), mode="max_ld", bands=ControlBands(arm_deg=2.0, alpha_deg=1.0))
    planet = s.planet

    def check(method):
        ri = reintegrate(sol.X, sol.U, sol.tf, v, planet, STATE_SCALE, method=method)
        rho = density(ri.x[:, 0] - planet.radius, planet)
        Ck = ri.coefficients[ri.u_index]
        qS = 0.5 * rho * ri.x[:, 3] ** 2 * Ck[:, 3]
        m = trajectory_metrics(ri.t, rho, ri.x[:, 3], (qS * Ck[:, 2], qS * Ck[:, 0], qS * Ck[:, 1]),
                               v.mass_kg, v.nose_radius_m, planet.g_sl, K_SUTTON_GRAVES_PAPER)
        return ri, m

    res = {}
    out = {}
    for method in ("dop853", "cvodes"):
        check(method)  # first call builds the CVODES functions (once per process)
        ts = []
        for _ in range(repeats):
            t = time.perf_counter()
            out[method] = check(method)
            ts.append(time.perf_counter() - t)
        ri, m = out[method]
        res[method] = {"ms": 1e3 * statistics.median(ts), "max_defect": ri.max_defect,
                       "end_error": [float(e) for e in ri.end_error],
                       "metrics": {k: float(x) for k, x in m._asdict().items()}}
    a, b = out["dop853"][0], out["cvodes"][0]
    res["interval_defect_abs_diff_max"] = float(np.max(np.abs(a.interval_defects
                                                               - b.interval_defects)))
    res["dense_scaled_abs_diff_max"] = float(np.max(np.abs(a.x - b.x) / STATE_SCALE))
    res["ratio_old_over_new"] = res["dop853"]["ms"] / res["cvodes"]["ms"]
    return res


def bench_job(repeats: int) -> dict:
    from pathlib import Path

    from tradespace.pipeline.jobsolve import solve_job
    from tradespace.study import load_study

    study = load_study(Path(__file__).resolve().parents[1] / "studies" / "paper_case1.toml")
    jobs = study.jobs
    scratch: dict = {}
    first = solve_job(dict(jobs[9].params), cache=scratch)  # Δi = 10°, builds the NLP
    ts = []
    for k in range(repeats):
        job = jobs[10 + k % 5]
        t = time.perf_counter()
        r = solve_job(dict(job.params), first.warm, cache=scratch)
        ts.append(time.perf_counter() - t)
        assert r.run["status"] == "ok", r.run.get("message")
    return {"job_ms_median": 1e3 * statistics.median(ts), "job_ms_min": 1e3 * min(ts)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--only", default="iteration,build,betts,reint,job")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    os.environ.setdefault("TRADESPACE_CACHE", tempfile.mkdtemp(prefix="tradespace-bench-"))
    benches = {"iteration": bench_iteration, "build": bench_build, "betts": bench_betts,
               "reint": bench_reint, "job": bench_job}
    res = {"uptime": open("/proc/loadavg").read().split()[:3] if os.path.exists("/proc/loadavg")
           else None}
    for name in a.only.split(","):
        res[name] = benches[name](a.repeats)
        if not a.json:
            print(name, json.dumps(res[name], indent=1, default=str), flush=True)
    res["load_after"] = (open("/proc/loadavg").read().split()[:3]
                         if os.path.exists("/proc/loadavg") else None)
    if a.json:
        print(json.dumps(res, indent=1, default=str))
    else:
        print("load average before/after:", res["uptime"], res["load_after"])


if __name__ == "__main__":
    main()
