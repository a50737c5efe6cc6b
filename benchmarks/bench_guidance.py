"""Benchmark: warm-started replan solves of closed-loop guidance against cold solves of
the same problems, in one process (ratios only, no thresholds).

The paper's case-1 point (paper vehicle, max-L/D bands, 50 intervals, Δi = 10°) is
solved, then one dispersed case (density and entry dispersions, :data:`SPREAD`) is flown under
``replan`` guidance (:func:`tradespace.ocp.guidance.fly`). Every replan NLP of that flight (its
bounds, warm start, parameters and multipliers) is recorded and solved again
``--repeats`` times each way, the two taking turns:

- warm: as the guidance solves it — the previous plan rolled out from the current
  state, the previous replan's multipliers, IPOPT's warm-start set-up (every replan
  after the first; the first, the capture of the dispersed state with the full iteration
  budget, is timed apart);
- cold: the same problem from the same primal point with IPOPT's cold set-up and no
  multipliers.

Reported: the median wall time and iterations of each (over replans and repeats, and
over the converged warm solves alone), their ratio, and the load average before and after. Last, the same case flown with replans on
a 25-interval NLP (the plan of the 50-interval nominal resampled), to compare the miss,
the ΔV and the replan cost of fewer intervals. With ``--spread K``, K cases of
:data:`WIDE` (every dispersion on) flown open loop and replanning in rigid and max-L/D
modes on 24 intervals: outcome counts, misses, ΔV.

    .venv/bin/python benchmarks/bench_guidance.py [--repeats 3] [--index 0] [--spread 10]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from tradespace.model.aero import MorphingAeroshell
from tradespace.model.dispersions import Dispersions
from tradespace.ocp import ControlBands, SkipEntrySolver, SolveOptions, Target
from tradespace.ocp.guidance import Guidance, fly, replan_solver
from tradespace.ocp.problem import SkipProblem

#: atmosphere and entry dispersions only: the max-L/D bands leave the guidance little
#: authority, and aerodynamic dispersions put most replans of this point off target
SPREAD = Dispersions(density_bias_sigma=0.05, density_perturbation_sigma=0.02,
                     entry_fpa_sigma_deg=0.02, entry_speed_sigma_mps=2.0)
GUIDANCE = Guidance("replan", replan_s=20.0)
#: every dispersion on, for the spread of outcomes (``--spread``)
WIDE = Dispersions(density_bias_sigma=0.05, density_perturbation_sigma=0.02,
                   entry_fpa_sigma_deg=0.05, entry_speed_sigma_mps=5.0, lift_sigma=0.02,
                   drag_sigma=0.02)


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


class _Recorder:
    """Records the arguments of every solve of a transcription (the replans)."""

    def __init__(self, ms):
        self.calls = []
        self.ms = ms
        self.inner = ms.solve

        def solve(bounds, guess_w, params=None, lam_x=None, lam_g=None, use="auto"):
            self.calls.append((bounds, guess_w.copy(), dict(params),
                               None if lam_x is None else lam_x.copy(),
                               None if lam_g is None else lam_g.copy()))
            return self.inner(bounds, guess_w, params, lam_x, lam_g, use=use)

        ms.solve = solve

    def restore(self):
        self.ms.solve = self.inner


def _point(n_intervals: int):
    vehicle = MorphingAeroshell()
    solver = SkipEntrySolver(vehicle, options=SolveOptions(n_intervals=n_intervals))
    problem = SkipProblem(Target("delta_i", 10.0), vehicle, mode="max_ld",
                          bands=ControlBands(arm_deg=2.0, alpha_deg=1.0))
    return solver, problem


def _time_replans(ms, calls, repeats: int):
    """(warm, cold) lists of (wall s, iterations) over the recorded calls and repeats."""
    warm, cold = [], []
    for _ in range(repeats):
        for bounds, w0, params, lx, lg in calls:
            for use, out in (("warm", warm), ("cold", cold)):
                lam = (lx, lg) if use == "warm" else (None, None)
                t0 = time.perf_counter()
                raw = ms.solve(bounds, w0, params, *lam, use=use)
                out.append((time.perf_counter() - t0, raw.iterations, raw.success))
    return warm, cold


def _summary(label: str, runs) -> float:
    if not runs:
        print(f"{label:22s} no solves")
        return float("nan")
    wall = statistics.median(r[0] for r in runs)
    its = statistics.median(r[1] for r in runs)
    ok = sum(r[2] for r in runs)
    print(f"{label:22s} median {1e3 * wall:7.1f} ms, {its:5.1f} iterations, "
          f"{ok}/{len(runs)} converged")
    return wall


def _spread_summary(n_cases: int, mode: str) -> None:
    """``n_cases`` cases of :data:`WIDE` at Δi = 10° in ``mode`` (24 intervals), open loop
    and replanning: outcomes, the Δi miss and the total ΔV of those that exit."""
    vehicle = MorphingAeroshell()
    solver = SkipEntrySolver(vehicle, options=SolveOptions(n_intervals=24))
    problem = SkipProblem(Target("delta_i", 10.0), vehicle, mode=mode)
    nominal = solver.solve_problem(problem)
    print(f"{n_cases} cases of {WIDE}, {mode}, N = 24, nominal ΔV {nominal.dv_total_mps:.2f} m/s:")
    for guidance in (Guidance("open_loop"), GUIDANCE, Guidance("replan", estimate_density=True)):
        t0 = time.perf_counter()
        flown = [fly(problem, nominal, WIDE.case(i), guidance, solver=solver)
                 for i in range(n_cases)]
        wall = time.perf_counter() - t0
        counts = {o: sum(s.outcome == o for s in flown) for o in sorted({s.outcome for s in flown})}
        miss = [abs(s.delta_i_miss_deg) for s in flown if s.outcome == "ok"]
        dv = [s.dv_total_mps for s in flown if s.outcome == "ok"]
        stats = (f"|miss| median {statistics.median(miss):.4f}°, max {max(miss):.4f}°; ΔV median "
                 f"{statistics.median(dv):.1f}, max {max(dv):.1f} m/s" if miss else "no exits")
        print(f"  {guidance.kind:9s} estimate_density={guidance.estimate_density!s:5s} {counts}; "
              f"{stats}; {wall / n_cases:.2f} s per case")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--index", type=int, default=0, help="the dispersed case")
    ap.add_argument("--spread", type=int, default=0,
                    help="also fly this many cases of WIDE in rigid and max_ld modes")
    args = ap.parse_args()
    before = _load()
    solver, problem = _point(50)
    nominal = solver.solve_problem(problem)
    case = SPREAD.case(args.index)
    # the first replan (the capture) solves on the solver's NLP, the others on the same
    # NLP with IPOPT's iterations capped (replan_solver): the warm replans are those
    capped = replan_solver(solver).ms
    first, rec = _Recorder(solver.ms), _Recorder(capped)
    s50 = fly(problem, nominal, case, GUIDANCE, solver=solver)
    first.restore()
    rec.restore()
    warm, cold = _time_replans(capped, rec.calls, args.repeats)
    capture, _ = _time_replans(solver.ms, first.calls, args.repeats)
    print(f"case-1 point (Δi 10°, max_ld, N = 50): nominal ΔV {nominal.dv_total_mps:.2f} m/s; "
          f"case {args.index}: {s50.outcome}, miss {s50.delta_i_miss_deg:+.4f}°, ΔV "
          f"{s50.dv_total_mps:.2f} m/s, {s50.replans} replans ({s50.replan_failures} failed), "
          f"density estimate {s50.density_estimate:.4f}")
    print(f"{len(rec.calls)} replan NLPs x {args.repeats} repeats, warm and cold in turn:")
    w = _summary("warm", warm)
    c = _summary("cold", cold)
    _summary("warm, converged only", [r for r in warm if r[2]])
    _summary(f"capture ({len(first.calls)} solves)", capture)
    print(f"cold / warm wall time: {c / w:.2f}")
    solver25, _ = _point(25)
    t0 = time.perf_counter()
    s25 = fly(problem, nominal, case, GUIDANCE, solver=solver25)
    wall25 = time.perf_counter() - t0
    for n, s, wall in ((50, s50, None), (25, s25, wall25)):
        per = s.solve_s / max(s.replans, 1)
        extra = "" if wall is None else f", flight {wall:.2f} s"
        print(f"replans on N = {n}: {s.outcome}, miss {s.delta_i_miss_deg:+.5f}°, ΔV "
              f"{s.dv_total_mps:.2f} m/s, peak q̇ {s.peak_heat_rate_w_cm2:.2f} W/cm², "
              f"{1e3 * per:.1f} ms and {s.replan_iterations / max(s.replans, 1):.1f} "
              f"iterations per replan{extra}")
    for mode in ("rigid", "max_ld") if args.spread else ():
        _spread_summary(args.spread, mode)
    print(f"load average before: {before}; after: {_load()}")


if __name__ == "__main__":
    main()
