"""Benchmark of the Betts validation solves (tradespace.betts.problems); prints JSON.

For each case: the NLP build time (once) and the median / min wall time of the IPOPT
call over ``--repeats`` cold solves from the case's own initial guess (build
excluded), iterations, the metric against Betts and the re-integration defect.

``--study`` adds the discretisation study: the metric against N (intervals) and
substeps M, plus the shuttle heating case with the heat limit imposed at the nodes
instead of the interval midpoints (single solves, times indicative).

``--dymos`` (default when dymos is importable) runs the Dymos shuttle reentry
example as set up in its docs (Radau, 15 segments, order 3, SLSQP, coloring),
with SciPy's SLSQP through ``om.ScipyOptimizeDriver`` (the docs use pyOptSparse's
SLSQP, which is not on PyPI): the timed call is ``dm.run_problem`` (driver run,
coloring included; ``setup`` excluded). dymos is an optional extra
(``pip install dymos``), never a core dependency.

Usage::

    .venv/bin/python benchmarks/bench_betts.py [--repeats 5] [--study] [--no-dymos]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import statistics
import sys
import tempfile
import time

from tradespace.betts import problems as betts
from tradespace.model.constants import DEG


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def bench_case(case: str, repeats: int, n_intervals=None, substeps=None, **kw) -> dict:
    t0 = time.perf_counter()
    prob = betts.build_betts(case, n_intervals, substeps, cache=False, **kw)
    build_wall = time.perf_counter() - t0
    times, iters = [], []
    res = None
    for i in range(repeats):
        res = betts.solve_betts(case, problem=prob, reint=(i == repeats - 1))
        times.append(res.solve_s)
        iters.append(res.iterations)
    d = res.to_dict()
    d.update(
        solve_s_median=statistics.median(times), solve_s_min=min(times),
        solve_s_all=times, iterations_all=iters, build_s=prob.build_s,
        build_wall_s=build_wall, repeats=repeats,
    )
    return d


def study(cases, Ns=(50, 75, 100, 150, 200, 300), Ms=(1, 2)) -> list[dict]:
    rows = []
    for case in cases:
        variants = [{}]
        if case == "shuttle_crossrange_heating":
            variants.append({"heat_at": "node"})
        for kw in variants:
            for M in Ms:
                for N in Ns:
                    prob = betts.build_betts(case, N, M, cache=False, **kw)
                    r = betts.solve_betts(case, problem=prob)
                    row = {
                        "case": case, "heat_at": kw.get("heat_at", "midpoint"),
                        "n_intervals": N, "substeps": M, "ours": r.ours,
                        "abs_error": r.abs_error, "rel_error": r.rel_error, "tf": r.tf,
                        "iterations": r.iterations, "solve_s": r.solve_s,
                        "build_s": r.build_s, "status": r.status,
                        "max_defect": r.max_defect, "path_max_dense": r.path_max_dense,
                    }
                    rows.append(row)
                    log(f"study {case} {row['heat_at']} N={N} M={M}: ours={r.ours:.5f} "
                        f"err={r.abs_error:+.5f} it={r.iterations} {r.solve_s:.3f}s")
    return rows


# --------------------------------------------------------------------------------------
# Dymos (optional)


@contextlib.contextmanager
def _chdir(path):
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


def dymos_shuttle(repeats: int = 1) -> dict:
    try:
        import dymos as dm
        import numpy as np
        import openmdao.api as om
        from dymos.examples.shuttle_reentry.shuttle_ode import ShuttleODE
    except ImportError as exc:
        return {"available": False, "reason": f"dymos not importable ({exc}); "
                "install with `.venv/bin/pip install dymos` to compare"}
    os.environ.setdefault("OPENMDAO_REPORTS", "0")
    runs = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp, _chdir(tmp):
            p = om.Problem(model=om.Group())
            p.driver = om.ScipyOptimizeDriver(optimizer="SLSQP", maxiter=500, tol=1e-8)
            p.driver.declare_coloring()
            traj = p.model.add_subsystem("traj", dm.Trajectory())
            phase0 = traj.add_phase("phase0", dm.Phase(
                ode_class=ShuttleODE, transcription=dm.Radau(num_segments=15, order=3)))
            phase0.set_time_options(fix_initial=True, units="s", duration_ref=200)
            phase0.add_state("h", fix_initial=True, fix_final=True, units="ft",
                             rate_source="hdot", lower=0, ref0=75000, ref=300000,
                             defect_ref=1000)
            phase0.add_state("gamma", fix_initial=True, fix_final=True, units="rad",
                             rate_source="gammadot", lower=-89 * DEG, upper=89 * DEG)
            phase0.add_state("phi", fix_initial=True, fix_final=False, units="rad",
                             rate_source="phidot", lower=0, upper=89 * DEG)
            phase0.add_state("psi", fix_initial=True, fix_final=False, units="rad",
                             rate_source="psidot", lower=0, upper=90 * DEG)
            phase0.add_state("theta", fix_initial=True, fix_final=False, units="rad",
                             rate_source="thetadot", lower=-89 * DEG, upper=89 * DEG)
            phase0.add_state("v", fix_initial=True, fix_final=True, units="ft/s",
                             rate_source="vdot", lower=0, ref0=2500, ref=25000)
            phase0.add_control("alpha", units="rad", opt=True, lower=-np.pi / 2,
                               upper=np.pi / 2)
            phase0.add_control("beta", units="rad", opt=True, lower=-89 * DEG, upper=1 * DEG)
            phase0.add_timeseries_output("q", shape=(1,))
            phase0.add_objective("theta", loc="final", ref=-0.01)
            t0 = time.perf_counter()
            with contextlib.redirect_stdout(sys.stderr):
                p.setup(check=False)
            setup_s = time.perf_counter() - t0
            phase0.set_time_val(initial=0, duration=2000, units="s")
            phase0.set_state_val("h", [260000, 80000], units="ft")
            phase0.set_state_val("gamma", [-1, -5], units="deg")
            phase0.set_state_val("phi", [0, 75], units="deg")
            phase0.set_state_val("psi", [90, 10], units="deg")
            phase0.set_state_val("theta", [0, 25], units="deg")
            phase0.set_state_val("v", [25600, 2500], units="ft/s")
            phase0.set_control_val("alpha", 17.4, units="deg")
            phase0.set_control_val("beta", [-75, 0], units="deg")
            t0 = time.perf_counter()
            with contextlib.redirect_stdout(sys.stderr):
                failed = dm.run_problem(p, run_driver=True, simulate=False)
            solve_s = time.perf_counter() - t0
            theta = float(p.get_val("traj.phase0.timeseries.theta", units="deg")[-1, 0])
            tf = float(p.get_val("traj.phase0.timeseries.time")[-1, 0])
            # run_problem returns the driver's "failed" flag (a bool, or a result object)
            ok = bool(getattr(failed, "success", not failed))
            runs.append({"solve_s": solve_s, "setup_s": setup_s, "theta_f_deg": theta,
                         "tf": tf, "success": ok})
            log(f"dymos: theta_f={theta:.4f} tf={tf:.2f} {solve_s:.2f}s success={ok}")
    times = [r["solve_s"] for r in runs]
    return {
        "available": True, "version": dm.__version__, "optimizer": "scipy SLSQP",
        "transcription": "Radau, 15 segments, order 3", "repeats": repeats,
        "solve_s_median": statistics.median(times), "solve_s_all": times,
        "setup_s": runs[0]["setup_s"], "theta_f_deg": runs[-1]["theta_f_deg"],
        "abs_error_deg": runs[-1]["theta_f_deg"] - betts.CASES["shuttle_crossrange"].published,
        "tf": runs[-1]["tf"], "success": runs[-1]["success"],
    }


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--case", action="append", choices=list(betts.CASES),
                    help="case(s) to run (default: all)")
    ap.add_argument("--study", action="store_true", help="add the N / substeps study")
    ap.add_argument("--dymos", dest="dymos", action="store_true", default=None)
    ap.add_argument("--no-dymos", dest="dymos", action="store_false")
    ap.add_argument("--dymos-repeats", type=int, default=1)
    args = ap.parse_args(argv)
    cases = args.case or list(betts.CASES)
    out = {"machine": {"cpus": os.cpu_count(), "load_avg_1m": os.getloadavg()[0]},
           "cases": []}
    for case in cases:
        d = bench_case(case, args.repeats)
        log(f"{case}: ours={d['ours']:.5f} published={d['published']} err={d['abs_error']:+.5f} "
            f"median solve={d['solve_s_median']:.3f}s build={d['build_s']:.2f}s "
            f"it={d['iterations']} passed={d['passed']}")
        out["cases"].append(d)
    if args.study:
        out["study"] = study(cases)
    if args.dymos is not False:
        out["dymos_shuttle"] = dymos_shuttle(args.dymos_repeats)
        if not out["dymos_shuttle"]["available"]:
            log(out["dymos_shuttle"]["reason"])
    out["machine"]["load_avg_1m_end"] = os.getloadavg()[0]
    print(json.dumps(_clean(out), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
