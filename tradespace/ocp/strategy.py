"""The solve strategy of problem (28): which starts are tried, in which order.

One solve call tries, in order, until one succeeds (each attempt is recorded with
a label, and the best iterate over all of them is kept, see
:func:`~tradespace.ocp.solution.better`):

1. :func:`warm_start_step` — the given warm start (primal, plus IPOPT's
   multipliers with ``warm_duals``), label ``"warm"``;
2. :func:`max_ld_seed_step` — free mode, morphing shell only: solve the
   max-L/D-banded problem (its attempts are recorded as ``"max_ld-seed/…"``) and
   start the free problem from its optimum, label ``"free<-max_ld"``;
   With the total-ΔV objective (``interface_sum``, option ``seed_free_from_rigid``)
   the free problem is also started from the rigid optimum (arms fixed at the
   max-L/D shape, label ``"free<-rigid"``), both seeds are always tried (after a
   warm start, too) and the best free iterate is kept: the banded and the rigid
   feasible sets lie inside the free one, so free ≤ min(rigid, banded);
3. :func:`simulated_guesses_step` — the ``multistart`` simulated constant-control
   skips closest to the target (or the generic fallback guess), and for each:
   :func:`guess_attempt`, then on failure :func:`cold_ipopt_retry` (with
   ``one_solver``: ``"…/cold-ipopt"``) and :func:`heading_continuation` (Δi
   target: reach the nearby heading, then impose Δi: ``"…+heading"``,
   ``"…+heading->delta_i"``). Every picked guess is tried.

A cold solve under a binding design limit starts with :func:`limit_continuation_step`
(the problem without its limits, then the limits tightened in steps) and stops there
when it succeeds. After the steps, every extra start (:func:`extra_starts_step`: the
solutions of nested problems the pipeline passes) is tried and the best kept.

:func:`run_strategy` composes the steps; a step is a function of the solver, the
:class:`SolveJob` (what is solved) and the :class:`Attempts` record.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..model.constants import DEG, Planet
from ..model.orbit import interface_dv
from . import reach as R
from .guesses import Guess, fallback_guess, pick_guesses, simulate_guesses
from .problem import SkipProblem
from .skip import Target
from .solution import SkipSolution, WarmStart, better, failure_message, no_iterate, post_process
from .spec import Bounds
from .transcription import MultipleShooting, RawResult


@dataclass(frozen=True)
class SolveJob:
    """What one run of the strategy solves: the problem at a fixed mass, its numeric
    bounds on the solver's grid and its NLP parameter values."""

    problem: SkipProblem
    bounds: Bounds
    params: dict


def on_target(raw: RawResult, target: Target, planet: Planet, tol_deg: float) -> bool:
    """Whether an iterate meets the target: the heading within ``tol_deg`` (at least
    1e-6°), or Δi within 10 ``tol_deg``."""
    if target.kind == "heading":
        return abs(raw.X[-1, 5] / DEG - target.value_deg) < max(tol_deg, 1e-6)
    d = interface_dv(tuple(raw.X[0]), 0.0, tuple(raw.X[-1]), raw.tf, planet)
    return abs(float(d.delta_i) / DEG - target.value_deg) < tol_deg * 10


@dataclass
class Attempts:
    """The record of one solve call: every attempt (label, status, objective,
    iterations) and the best iterate so far. :meth:`run` makes one attempt."""

    ms: MultipleShooting
    job: SolveJob
    planet: Planet
    tol_deg: float
    default_use: str = "auto"  # IPOPT set-up when none is asked for ("warm": one_solver)
    records: list = field(default_factory=list)
    best: RawResult | None = None
    #: the max-Δi solve's answer (:mod:`tradespace.ocp.reach`) once it ran (None: not
    #: run, or no start converged); ``reach_ran`` says whether it ran
    reach: R.Reach | None = None
    reach_ran: bool = False

    def run(self, w0, label: str, lam=None, bounds: Bounds | None = None,
            use: str | None = None, candidate: bool = True) -> RawResult | None:
        """One NLP solve from the scaled point ``w0``; None if CasADi/IPOPT raised.
        ``success`` of the result is IPOPT's success *and* being on target.
        ``candidate=False``: an intermediate solve (a looser problem on a continuation
        path), recorded but never kept as the answer."""
        b = self.job.bounds if bounds is None else bounds
        try:
            raw = self.ms.solve(b, w0, self.job.params,
                                *(lam if lam is not None else (None, None)),
                                use=use or self.default_use)
        except Exception as exc:  # CasADi/IPOPT error: record, keep going
            self.records.append((label, f"error: {exc}", math.nan, 0))
            return None
        raw.success = raw.success and on_target(raw, self.job.problem.target, self.planet,
                                                self.tol_deg)
        self.records.append((label, raw.status, raw.objective, raw.iterations))
        if candidate and (self.best is None or better(raw, self.best)):
            self.best = raw
        return raw

    def extend(self, prefix: str, records) -> None:
        """Record the attempts of a nested solve under ``prefix``."""
        self.records.extend((prefix + a[0], *a[1:]) for a in records)


def _ok(raw: RawResult | None) -> bool:
    return raw is not None and raw.success


# --- the steps ------------------------------------------------------------------------


def warm_start_step(solver, rec: Attempts, warm: WarmStart) -> bool:
    """Start from a neighbour's solution (resampled to this N). True if it succeeded.
    A start over a binding design limit (:func:`warm_peaks`) first tightens the limits
    from it (:func:`tighten_step`, ``warm-limit@s1``, …), the plain warm start after
    that only if it failed. Its multipliers are used only for an NLP of the same size
    (a neighbour with other limits has other constraints)."""
    o = solver.options
    ws = warm.resampled(o.n_intervals)
    if wants_continuation(solver, rec.job) and np.all(np.isfinite(ws.X)):
        peaks = warm_peaks(rec, ws)
        if peaks and tighten_step(solver, rec, rec.ms.pack(ws.X, ws.U, ws.tf), peaks,
                                  "warm-limit"):
            return True
    lam = None
    if (o.warm_duals and ws.lam_x is not None and len(ws.lam_x) == rec.ms.nw
            and ws.lam_g is not None and len(ws.lam_g) == rec.ms.ng):
        lam = (ws.lam_x, ws.lam_g)
    return _ok(rec.run(rec.ms.pack(ws.X, ws.U, ws.tf), "warm", lam))


def wants_max_ld_seed(solver, job: SolveJob) -> bool:
    """Free mode on a morphing shell, with ``seed_free_from_max_ld`` on."""
    p = job.problem
    return p.mode == "free" and hasattr(p.vehicle, "n_arms") and solver.options.seed_free_from_max_ld


def wants_rigid_seed(solver, job: SolveJob) -> bool:
    """Free mode on a morphing shell, seeded from the rigid optimum too: option
    ``seed_free_from_rigid`` (None = only with the total-ΔV objective
    ``interface_sum``, where free ≤ min(rigid, banded) is the comparison reports make)."""
    flag = solver.options.seed_free_from_rigid
    if flag is None:
        flag = solver.options.objective == "interface_sum"
    return job.problem.mode == "free" and hasattr(job.problem.vehicle, "n_arms") and bool(flag)


def seed_step(solver, rec: Attempts, multistart: int | None, mode: str) -> bool:
    """Shape-family start: solve the problem in ``mode`` ("max_ld": banded, converges
    reliably; "rigid": the max-L/D shape held) and start the free solve from its
    optimum, which is feasible for the free box, so the free optimum found is not
    worse than it. True if the seeded free solve succeeded."""
    seed = solver.solve_at_mass(dataclasses.replace(rec.job.problem, mode=mode),
                                multistart=multistart)
    rec.extend(f"{mode}-seed/", seed.attempts)
    if not seed.success:
        return False
    lam = (seed.warm.lam_x, seed.warm.lam_g) if solver.options.warm_duals else None
    return _ok(rec.run(rec.ms.pack(seed.X, seed.U, seed.tf), f"free<-{mode}", lam))


def max_ld_seed_step(solver, rec: Attempts, multistart: int | None) -> bool:
    """:func:`seed_step` from the max-L/D-banded optimum."""
    return seed_step(solver, rec, multistart, "max_ld")


def picked_guesses(solver, job: SolveJob, multistart: int | None) -> list[Guess]:
    """The simulated guesses closest to the target, or the fallback guess if no
    constant-control skip exits the atmosphere."""
    o, vehicle = solver.options, job.problem.vehicle
    guesses = simulate_guesses(vehicle, solver.planet, job.bounds, o.n_intervals)
    picked = pick_guesses(guesses, job.problem.target, multistart or o.multistart)
    return picked or [fallback_guess(vehicle, job.bounds, o.n_intervals, solver.planet)]


def guess_attempt(rec: Attempts, g: Guess) -> RawResult | None:
    """Solve from a guess with the solver's default IPOPT set-up."""
    return rec.run(rec.ms.pack(g.X, g.U, g.tf), g.label)


def cold_ipopt_retry(rec: Attempts, g: Guess) -> RawResult | None:
    """The same guess again with the cold IPOPT set-up (after a one-solver failure)."""
    return rec.run(rec.ms.pack(g.X, g.U, g.tf), g.label + "/cold-ipopt", use="cold")


def heading_continuation(solver, rec: Attempts, g: Guess) -> None:
    """Continuation for a Δi target: reach the heading ψ_f = Δi (clipped to
    [0.5°, 89°]) from the guess, then impose Δi from that point."""
    problem = rec.job.problem
    hd = Target("heading", float(np.clip(problem.target.value_deg, 0.5, 89.0)))
    bh = solver.bounds(dataclasses.replace(problem, target=hd))
    rh = rec.run(rec.ms.pack(g.X, g.U, g.tf), g.label + "+heading", bounds=bh)
    if rh is not None and np.all(np.isfinite(rh.w)):
        rec.run(rh.w, g.label + "+heading->delta_i")


def simulated_guesses_step(solver, rec: Attempts, multistart: int | None) -> None:
    """Cold starts: every picked guess, each with its retry and continuation."""
    for g in picked_guesses(solver, rec.job, multistart):
        raw = guess_attempt(rec, g)
        if not _ok(raw) and solver.options.one_solver:
            raw = cold_ipopt_retry(rec, g)
        if not _ok(raw) and rec.job.problem.target.kind == "delta_i":
            heading_continuation(solver, rec, g)


#: Design limit (a :class:`~tradespace.ocp.skip.Limits` field a solution can bind on) →
#: the solution's metric of it (physical units, dense re-integration).
LIMIT_METRICS = {"heat_rate_w_cm2": "peak_heat_rate_w_cm2",
                 "dynamic_pressure_kpa": "peak_dynamic_pressure_kpa",
                 "load_factor_g": "peak_load_factor_g",
                 "heat_load_kj_cm2": "heat_load_kj_cm2"}
#: Steps of a limit continuation: the limits tightened geometrically from the
#: unlimited optimum's peaks to their values in this many solves (the free solve at
#: Δi = 20° under 100 W/cm², benchmarks/bench_continuation.py: 1, 2, 3 steps took 133,
#: 146, 174 IPOPT iterations in all, the 1-step path of the paper's objective 207 vs
#: 154 with 2).
CONTINUATION_STEPS = 2


def wants_continuation(solver, job: SolveJob) -> bool:
    """A design limit a solution can bind on (heat rate, dynamic pressure, load factor,
    heat load) is set, and option ``limit_continuation`` is on."""
    lim = job.problem.limits
    return solver.options.limit_continuation and any(
        getattr(lim, k) is not None for k in LIMIT_METRICS)


def continuation_levels(limits, peaks: dict, steps: int | None = None) -> list:
    """The limits of each step of a continuation: every limit whose unlimited peak
    (``peaks``, metric name → value) exceeds it goes from that peak to its value
    geometrically in ``steps`` steps (the last step is ``limits`` itself); a limit the
    unlimited optimum meets, or whose peak is unknown, is held at its value. No limit
    over its value: one step, ``limits``. ``steps`` (None: :data:`CONTINUATION_STEPS`)."""
    steps = CONTINUATION_STEPS if steps is None else steps
    over = {}
    for name, metric in LIMIT_METRICS.items():
        lim, peak = getattr(limits, name), peaks.get(metric, math.nan)
        if lim is not None and math.isfinite(peak) and peak > lim:
            over[name] = (float(peak), float(lim))
    if not over:
        return [limits]
    out = [dataclasses.replace(limits, **{n: p * (lim / p) ** (k / steps)
                                          for n, (p, lim) in over.items()})
           for k in range(1, steps)]
    return [*out, limits]


def tighten_step(solver, rec: Attempts, w, peaks: dict, label: str) -> bool:
    """From the scaled point ``w`` whose limit values are ``peaks`` (metric name →
    physical value), tighten the limits to the problem's in steps
    (:func:`continuation_levels`), each solve starting from the last (``LABEL@s1``, …;
    the intermediate solves are never kept as the answer) with the cold IPOPT set-up:
    the start violates the tightened limit, which the warm set-up's small barrier
    parameter handles badly (61–88 vs 19–36 iterations a step). True if the last step,
    the problem itself, succeeded."""
    problem = rec.job.problem
    levels = continuation_levels(problem.limits, peaks)
    for k, lim in enumerate(levels, start=1):
        last = k == len(levels)
        b = rec.job.bounds if last else solver.bounds(dataclasses.replace(problem, limits=lim))
        raw = rec.run(w, f"{label}@s{k}", bounds=b, use="cold", candidate=last)
        if not _ok(raw):
            return False
        w = raw.w
    return True


def limit_continuation_step(solver, rec: Attempts, multistart: int | None) -> bool:
    """Reach binding design limits by continuation instead of a cold start: solve the
    problem without them (the whole strategy, recorded as ``unlimited/…``), then
    :func:`tighten_step` from its optimum (``limit@s1``, …). True on success."""
    problem = rec.job.problem
    loose = dataclasses.replace(problem.limits, **{k: None for k in LIMIT_METRICS})
    free = solver.solve_at_mass(dataclasses.replace(problem, limits=loose),
                                multistart=multistart)
    rec.extend("unlimited/", free.attempts)
    if not free.success:
        return False
    return tighten_step(solver, rec, rec.ms.pack(free.X, free.U, free.tf), free.metrics,
                        "limit")


def warm_peaks(rec: Attempts, ws: WarmStart) -> dict:
    """The limit metrics (physical units) of a warm start that violates one of the
    problem's limits (its node values over the NLP's bounds, times the limit), or an
    empty dict when it meets them all."""
    lim = rec.job.problem.limits
    bounds = {**rec.job.bounds.path, **rec.job.bounds.integral}
    values = R.limit_values_at(rec.ms, rec.job, ws.X, ws.U, ws.tf)
    peaks = {}
    for name, metric in LIMIT_METRICS.items():
        if getattr(lim, name) is not None and name in values and name in bounds:
            peaks[metric] = getattr(lim, name) * values[name] / bounds[name][1]
    over = any(p > getattr(lim, n) * (1 + 1e-6) for n, m in LIMIT_METRICS.items()
               if (p := peaks.get(m)) is not None)
    return peaks if over else {}


def _run_reach(solver, rec: Attempts, warm: WarmStart | None) -> None:
    """The max-Δi solve (once per solve call), from the warm start and the best iterate
    so far: ``rec.reach``."""
    rec.reach_ran = True
    starts = []
    if warm is not None:
        ws = warm.resampled(solver.options.n_intervals)
        starts.append(("warm start", rec.ms.pack(ws.X, ws.U, ws.tf)))
    if rec.best is not None and np.all(np.isfinite(rec.best.w)):
        starts.append(("best iterate", rec.best.w))
    if starts:
        rec.reach, records = R.max_delta_i(solver, rec.job, starts)
        rec.records.extend(records)


def reach_first_step(solver, rec: Attempts, warm: WarmStart | None) -> bool:
    """Before any target solve: when the warm start (a neighbour's solution) falls short
    of the target while riding on a limit (:func:`tradespace.ocp.reach.rides_on_a_limit`),
    the max-Δi solve first. True when it proves the target unreachable (no target
    solve is then tried)."""
    if warm is None or rec.reach_ran or not R.applies(rec.job.problem, solver.options):
        return False
    if not R.rides_on_a_limit(rec.ms, rec.job, warm.resampled(solver.options.n_intervals),
                              solver.planet):
        return False
    _run_reach(solver, rec, warm)
    return _proven_unreachable(rec)


def reach_step(solver, rec: Attempts, warm: WarmStart | None) -> bool:
    """After a failed solve of a Δi target under a limit
    (:func:`tradespace.ocp.reach.applies`): the largest Δi reachable under the limits
    (:func:`_run_reach`, unless it ran). True when the solve is settled: the target is
    proven unreachable, or reached from the max-Δi trajectory (``reach->target``, tried
    once)."""
    if not R.applies(rec.job.problem, solver.options):
        return False
    if not rec.reach_ran:
        _run_reach(solver, rec, warm)
    if rec.reach is None:
        return False
    if _proven_unreachable(rec):
        return True
    if any(a[0] == "reach->target" for a in rec.records):
        return False
    return _ok(rec.run(rec.reach.raw.w, "reach->target"))


def _proven_unreachable(rec: Attempts) -> bool:
    return (rec.reach is not None and not _ok(rec.best)
            and rec.reach.proves_unreachable(rec.job.problem.target.value_deg))


# --- the driver -----------------------------------------------------------------------


@dataclass(frozen=True)
class ExtraStart:
    """A start besides the warm one: a nested problem's solution (feasible here).
    ``mode``: the mode it was solved in when it is this problem in that mode (so the
    strategy need not solve that mode again as a seed), else None. Without ``warm``:
    that mode's problem here failed (in a sweep, after its own retries), so its seed
    is not solved again either."""

    warm: WarmStart | None
    mode: str | None = None


def as_extra_start(start) -> ExtraStart:
    """An :class:`ExtraStart` from one, a WarmStart, a SkipSolution (its mode kept) or a
    warm dict (its ``"mode"`` entry kept, if any; a dict with only ``"mode"``: that
    mode failed here)."""
    if isinstance(start, ExtraStart):
        return start
    if isinstance(start, SkipSolution):
        return ExtraStart(start.warm if start.success else None, start.mode)
    if isinstance(start, dict):
        ws = WarmStart.from_dict(start) if "X" in start else None
        return ExtraStart(ws, start.get("mode"))
    return ExtraStart(start)


def extra_starts_step(solver, rec: Attempts, extra) -> None:
    """Every extra start (:class:`ExtraStart`) with a solution, labelled ``extra<-1``,
    …; the best iterate over all attempts is kept, so the answer is never worse than
    what an extra start converges to."""
    for k, e in enumerate(extra, start=1):
        if e.warm is None:
            continue
        ws = e.warm.resampled(solver.options.n_intervals)
        rec.run(rec.ms.pack(ws.X, ws.U, ws.tf), f"extra<-{k}")


def seeded_steps(solver, rec: Attempts, warm: WarmStart | None, multistart: int | None,
                 extra=()) -> None:
    """:func:`wants_rigid_seed`: the warm start (under a binding design limit also the
    continuation from the unlimited optimum, :func:`limit_continuation_step`), the
    extra starts, the banded and the rigid seeds (each unless an extra start is that
    mode's solution of this problem, or says it failed), all tried, the best kept; the
    simulated guesses and the reach proof only when none succeeded."""
    covered = {e.mode for e in extra}
    if warm is not None:
        warm_start_step(solver, rec, warm)
        if wants_continuation(solver, rec.job):   # the unlimited optimum, tightened
            limit_continuation_step(solver, rec, multistart)
    extra_starts_step(solver, rec, extra)
    ok = (wants_max_ld_seed(solver, rec.job) and "max_ld" not in covered
          and max_ld_seed_step(solver, rec, multistart))
    ok = ("rigid" not in covered and seed_step(solver, rec, multistart, "rigid")) or ok
    if not ok and not _ok(rec.best):
        simulated_guesses_step(solver, rec, multistart)
    if not _ok(rec.best):
        reach_step(solver, rec, warm)


def first_success_steps(solver, rec: Attempts, warm: WarmStart | None,
                        multistart: int | None) -> None:
    """Warm start → max-L/D seed → simulated guesses, stopping at the first success
    (the reach proof first where the warm start rides on a limit, and after a
    failure)."""
    if reach_first_step(solver, rec, warm):
        return
    if warm is not None and warm_start_step(solver, rec, warm):
        return
    if warm is not None and reach_step(solver, rec, warm):
        return
    if wants_max_ld_seed(solver, rec.job) and max_ld_seed_step(solver, rec, multistart):
        return
    simulated_guesses_step(solver, rec, multistart)
    if not _ok(rec.best):
        reach_step(solver, rec, None)


def run_steps(solver, rec: Attempts, warm: WarmStart | None, multistart: int | None,
              extra=()) -> None:
    """:func:`first_success_steps`, or with :func:`wants_rigid_seed`
    :func:`seeded_steps`; the extra starts are always tried. A cold solve under a
    binding design limit starts with :func:`limit_continuation_step` and stops there
    (bar the extra starts) when it succeeds: the nested modes under the limit are then
    not solved as seeds (in a sweep they are rows of their own, passed as extra starts
    and compared after it, :mod:`tradespace.pipeline.safeguards`)."""
    if warm is None and wants_continuation(solver, rec.job) \
            and limit_continuation_step(solver, rec, multistart):
        extra_starts_step(solver, rec, extra)
        return
    if wants_rigid_seed(solver, rec.job):
        seeded_steps(solver, rec, warm, multistart, extra)
        return
    first_success_steps(solver, rec, warm, multistart)
    extra_starts_step(solver, rec, extra)


def run_strategy(solver, job: SolveJob, warm: WarmStart | None,
                 multistart: int | None, extra_starts=()) -> SkipSolution:
    """Run the strategy for one job (``extra_starts``: more starts, each tried,
    :func:`as_extra_start`) and post-process the best iterate.

    ``solve_s`` is the wall time of the whole strategy without IPOPT set-ups built
    lazily during it; ``iterations`` the sum over all attempts.
    """
    o, ms = solver.options, solver.ms
    t_start = time.perf_counter()
    build0 = ms.build_s
    rec = Attempts(ms, job, solver.planet, o.target_tol_deg,
                   default_use="warm" if o.one_solver else "auto")
    run_steps(solver, rec, warm, multistart, tuple(as_extra_start(e) for e in extra_starts))
    wall = time.perf_counter() - t_start - (ms.build_s - build0)
    if rec.best is None and _proven_unreachable(rec):
        # proven before any target solve: the max-Δi optimum is the iterate kept
        rec.best = dataclasses.replace(rec.reach.raw, success=False)
    best = rec.best if rec.best is not None else no_iterate(o.n_intervals, ms.nu, ms.nw, wall)
    target = job.problem.target
    message = "" if best.success else failure_message(best, target, rec.records)
    if _proven_unreachable(rec):
        message = f"{R.infeasible_message(job.problem, rec.reach)}; {message}"
    if best.note:  # e.g. the FATROP solve that IPOPT took over
        message = f"{message}; {best.note}".strip("; ")
    sol = post_process(best, job.problem, solver.planet, ms, o.parking_alt_m, rec.records,
                       reint=o.reintegrate and np.all(np.isfinite(best.X)), message=message)
    sol.reach_delta_i_deg = rec.reach.delta_i_deg if rec.reach is not None else math.nan
    sol.solve_s = wall
    sol.iterations = sum(a[3] for a in rec.records)
    return sol


__all__ = [
    "CONTINUATION_STEPS", "LIMIT_METRICS", "Attempts", "SolveJob", "cold_ipopt_retry",
    "ExtraStart", "as_extra_start", "continuation_levels", "extra_starts_step",
    "first_success_steps", "limit_continuation_step", "seeded_steps", "tighten_step",
    "wants_continuation", "warm_peaks", "guess_attempt", "heading_continuation",
    "max_ld_seed_step", "on_target", "picked_guesses", "reach_first_step", "reach_step",
    "run_steps", "run_strategy",
    "seed_step", "simulated_guesses_step", "wants_max_ld_seed", "wants_rigid_seed",
    "warm_start_step",
]
