"""Benchmark: cost per IPOPT iteration of the tabulated atmospheres (us76, nrlmsis)
against the paper's exponential one, from IPOPT's own timings, in one process (ratios
only, no thresholds).

For each atmosphere it builds the case-1 NLP (paper vehicle, max-L/D, 50 intervals,
compiled derivatives as configured) and solves Δi = 11° from the same warm start (the
exponential atmosphere's Δi = 10° solution, with its multipliers) ``--repeats`` times,
the atmospheres taking turns so that a change of the machine's load falls on all of them.
Per solve: the wall time of the IPOPT call over IPOPT's ``iter_count`` (the whole
iteration, linear algebra included; this CasADi's ``stats()`` has no ``t_wall_total``),
and from ``stats()`` the callbacks that evaluate the model, atmosphere included
(``nlp_f``, ``nlp_g``, ``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l``): their summed wall
and process time per iteration and the wall time per call of each. Medians over the
repeats; ratios to the exponential one; the load average before and after. Last, the
cost of one evaluation of ρ with its first and second derivative, interpreted and
compiled (:func:`spline_call_ns`): the exponential, the NLP's fits of US76 and NRLMSIS,
and the fit's earlier form (a CasADi B-spline interpolant through every 1 km).

    .venv/bin/python benchmarks/bench_atmosphere.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import os
import statistics

from tradespace.model.aero import MorphingAeroshell
from tradespace.model.atmosphere import NRLMSIS, US76
from tradespace.model.constants import EARTH
from tradespace.ocp import BuildCache, ControlBands, SkipEntrySolver, SolveOptions, Target

MODELS = {"exponential": None, "us76": US76(), "nrlmsis": NRLMSIS(f107=150.0, f107a=150.0)}
CALLBACKS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")
BANDS = ControlBands(arm_deg=2.0, alpha_deg=1.0)


def _load() -> str:
    if not os.path.exists("/proc/loadavg"):
        return "n/a"
    return " ".join(open("/proc/loadavg").read().split()[:3])


def _solver(model) -> SkipEntrySolver:
    planet = EARTH if model is None else EARTH.replace(atmosphere=model)
    return SkipEntrySolver(MorphingAeroshell(), planet, SolveOptions(n_intervals=50),
                           cache=BuildCache())


class _LastStats:
    """The stats and wall time of the last IPOPT call of a transcription (what its
    ``_raw_result`` receives: ``solver.stats()`` right after the call)."""

    def __init__(self, ms):
        self.stats, self.solve_s = None, None
        inner = ms._raw_result

        def record(sol, st, solve_s):
            self.stats, self.solve_s = dict(st), solve_s
            return inner(sol, st, solve_s)

        ms._raw_result = record


def _one(solver: SkipEntrySolver, last: _LastStats, warm) -> dict:
    sol = solver.solve(Target("delta_i", 11.0), mode="max_ld", bands=BANDS, warm=warm)
    st = last.stats
    n = max(int(st["iter_count"]), 1)
    row = {"wall_ms_per_iter": 1e3 * last.solve_s / n, "iterations": n,
           "cb_wall_ms_per_iter": 1e3 * sum(st[f"t_wall_{cb}"] for cb in CALLBACKS) / n,
           "cb_proc_ms_per_iter": 1e3 * sum(st[f"t_proc_{cb}"] for cb in CALLBACKS) / n,
           "dv_total_mps": sol.dv_total_mps}
    for cb in CALLBACKS:
        row[f"{cb}_ms"] = 1e3 * st[f"t_wall_{cb}"] / max(st[f"n_call_{cb}"], 1)
    return row


def measure(repeats: int) -> dict[str, dict]:
    solvers = {name: _solver(m) for name, m in MODELS.items()}
    last = {name: _LastStats(s.ms) for name, s in solvers.items()}
    warm = solvers["exponential"].solve(Target("delta_i", 10.0), mode="max_ld", bands=BANDS)
    for name, s in solvers.items():         # build the IPOPT set-ups before timing
        _one(s, last[name], warm)
    rows: dict[str, list[dict]] = {name: [] for name in MODELS}
    for _ in range(repeats):
        for name, s in solvers.items():
            rows[name].append(_one(s, last[name], warm))
    return {name: {k: statistics.median(r[k] for r in rs) for k in rs[0]}
            for name, rs in rows.items()}


def _ns_per_eval(f, x, loops: int) -> float:
    import time

    f(x)
    t0 = time.perf_counter()
    for _ in range(loops):
        f(x)
    return 1e9 * (time.perf_counter() - t0) / (loops * x.shape[1])


def spline_call_ns(n: int = 2000, loops: int = 20) -> dict[str, tuple[float, float]]:
    """ns per evaluation of ρ(h) with its first and second derivative (the pieces the
    NLP's callbacks need), mapped over ``n`` altitudes 0–130 km, (interpreted SX,
    compiled as the NLP's interval functions are): the exponential, the NLP's fits of
    US76 and NRLMSIS, and exp of a CasADi B-spline interpolant of US76's log ρ with
    knots every 1 km (the fit's earlier form). Compiled: NaN without a compiler."""
    import casadi as ca
    import numpy as np

    from tradespace.model.atmosphere import _log_table
    from tradespace.ocp.codegen import compile_functions

    h = ca.SX.sym("h")
    x = np.linspace(0.0, 130e3, n)[None, :]
    exprs = {"exponential": 1.225 * ca.exp(-h / 8500.0),
             **{f"{name} fit": MODELS[name].density(h) for name in ("us76", "nrlmsis")}}
    z, lr = _log_table(MODELS["us76"], 1.0)
    fn = ca.interpolant("bspline_1km", "bspline", [z], lr, {"algorithm": "not_a_knot"})
    exprs["us76 bspline 1 km"] = ca.exp(fn(h / 1e3))
    out = {}
    for name, e in exprs.items():
        H, g = ca.hessian(e, h)
        f = ca.Function("rho_d2", [h], [e, g, H])
        comp = compile_functions("bench_rho_" + name.replace(" ", "_"), [f])
        out[name] = (_ns_per_eval(f.map(n), x, loops),
                     _ns_per_eval(comp[0].map(n), x, loops) if comp else float("nan"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    before = _load()
    res = measure(args.repeats)
    after = _load()
    base = res["exponential"]
    print(f"load average before: {before}; after: {after}; {args.repeats} repeats, medians")
    head = ["IPOPT ms/it", "ratio", "callbacks ms/it", "ratio", "cb proc ms/it", "iters",
            *(f"{cb} ms" for cb in CALLBACKS)]
    print(f"{'atmosphere':12s} " + " ".join(f"{h:>15s}" for h in head))
    for name, r in res.items():
        cells = [r["wall_ms_per_iter"], r["wall_ms_per_iter"] / base["wall_ms_per_iter"],
                 r["cb_wall_ms_per_iter"],
                 r["cb_wall_ms_per_iter"] / base["cb_wall_ms_per_iter"],
                 r["cb_proc_ms_per_iter"], r["iterations"],
                 *(r[f"{cb}_ms"] for cb in CALLBACKS)]
        print(f"{name:12s} " + " ".join(f"{c:15.3f}" for c in cells))
    print("callback ratios to exponential: " + "; ".join(
        f"{name}: " + ", ".join(f"{cb} {r[f'{cb}_ms'] / base[f'{cb}_ms']:.2f}"
                                for cb in CALLBACKS)
        for name, r in res.items() if name != "exponential"))
    ns = spline_call_ns()
    base = ns["exponential"]
    print("rho with gradient and Hessian, ns per evaluation (interpreted; compiled): " + ", ".join(
        f"{k} {v:.0f} ({v / base[0]:.2f}x); {c:.0f} ({c / base[1]:.2f}x)"
        for k, (v, c) in ns.items()))


if __name__ == "__main__":
    main()
