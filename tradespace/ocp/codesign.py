"""Control co-design: vehicle fields chosen by the optimizer with the trajectory, and
the gross-mass objective with the sized mass inside the NLP (docs/model.md §11).

A problem with ``design_bounds`` (or solved with the ``gross_mass`` objective) is solved
by a :class:`~tradespace.ocp.solve.SkipEntrySolver` built with those fields as design
variables (:mod:`tradespace.ocp.transcription`: static decision variables that enter
every interval like t_f): one NLP gives the best design for the problem's target,
limits and mode together with its trajectory. With the gross-mass objective the entry
mass is a design variable too, tied to the design and the heat load by the sizing
closure m = sizing(payload, N, L, r_n, ∫q̇ dt) (:func:`~tradespace.ocp.skip.sizing_closure`).

:func:`solve_design` runs the solve strategy from each start of
:func:`design_starts` (the box centre, then Halton points spread over the box) and keeps
the best; the solution is post-processed at its optimal design (the re-integration and
the metrics fly the vehicle the optimizer chose), and a sized one carries the mass
breakdown at the NLP's heat load, which is the mass it was flown with.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..model.dynamics import density
from ..model.heating import W_PER_M2_PER_W_PER_CM2, sutton_graves
from ..model.sizing import DEFAULT_COEFFICIENTS
from .problem import SkipProblem
from .skip import GROSS_MASS_PARAMS, vehicle_params
from .solution import SkipSolution, WarmStart, post_process
from .transcription import RawResult

#: largest entry mass the gross-mass NLP may choose [kg] (the registry's mass range)
MASS_MAX_KG = 1e5
#: prime bases of the Halton points of :func:`design_starts`, one per design variable
_PRIMES = (2, 3, 5, 7)


def _radical_inverse(k: int, base: int) -> float:
    """The van der Corput radical inverse of ``k`` in ``base``, in [0, 1)."""
    f, out = 1.0 / base, 0.0
    while k > 0:
        k, digit = divmod(k, base)
        out += digit * f
        f /= base
    return out


def design_starts(bounds: tuple[tuple[str, float, float], ...], n: int) -> list[dict]:
    """``n`` start designs in the box: its centre, then Halton points (bases 2, 3, …)
    k = 1 … n−1. One empty start when nothing is bounded."""
    if not bounds:
        return [{}]
    if n < 1:
        raise ValueError(f"design_multistart = {n!r} is not allowed: must be an integer >= 1")
    fracs = [[0.5] * len(bounds)] + [[_radical_inverse(k, _PRIMES[j]) for j in
                                      range(len(bounds))] for k in range(1, n)]
    return [{name: lo + f * (hi - lo) for (name, lo, hi), f in zip(bounds, fr, strict=True)}
            for fr in fracs]


def design_box(problem: SkipProblem, design: tuple[str, ...]) -> dict:
    """The bounds of the NLP's design variables ``design`` for ``problem``: the
    problem's ``design_bounds``; the entry mass of the gross-mass NLP in
    [payload, :data:`MASS_MAX_KG`]. A variable not bounded here is held at the
    vehicle's value by the transcription."""
    box = {name: (lo, hi) for name, lo, hi in problem.design_bounds}
    if "mass_kg" in design and problem.sized_mass is not None:
        box["mass_kg"] = (problem.sized_mass.payload_mass_kg, MASS_MAX_KG)
    return {k: v for k, v in box.items() if k in design}


def nlp_params(problem: SkipProblem, spec_params: dict) -> dict:
    """The NLP parameter values of a solve: the vehicle's fields, and for the gross-mass
    NLP (whose spec has :data:`~tradespace.ocp.skip.GROSS_MASS_PARAMS`) I_sp, the
    payload and k/k_paper."""
    out = vehicle_params(problem.vehicle)
    if "isp_s" in spec_params:
        out.update(isp_s=problem.isp_s, payload_mass_kg=problem.sized_mass.payload_mass_kg,
                   heat_scale=problem.heat_scale)
    return out


def check_design_problem(problem: SkipProblem, objective: str, design: tuple[str, ...]) -> None:
    """The problem fits the co-design NLP: the gross mass needs a sized mass with the
    default coefficients and an I_sp; every bounded field is a design variable of it."""
    if objective == "gross_mass":
        if problem.sized_mass is None or problem.isp_s is None:
            raise ValueError("objective = 'gross_mass' needs mass_model 'sized' "
                             "(payload_mass_kg) and isp_s")
        if problem.sized_mass.coefficients != DEFAULT_COEFFICIENTS:
            raise ValueError("objective = 'gross_mass' sizes with the default "
                             "SizingCoefficients only (they are part of the built NLP)")
    elif problem.sized_mass is not None:
        raise ValueError("a sized mass with design variables needs objective = 'gross_mass' "
                         "(the sizing closure is inside the NLP only there)")
    missing = {n for n, _, _ in problem.design_bounds} - set(design)
    if missing:
        raise ValueError(f"design variables {sorted(missing)} are not in the built NLP "
                         f"({list(design)})")


def start_problem(problem: SkipProblem, start: dict) -> SkipProblem:
    """The problem with the vehicle at a start design; a sized vehicle's mass starts
    at its sizing for no heat load."""
    vehicle = dataclasses.replace(problem.vehicle, **start)
    if problem.sized_mass is not None:
        vehicle = dataclasses.replace(
            vehicle, mass_kg=problem.sized_mass.breakdown(vehicle, 0.0).entry_mass_kg)
    return dataclasses.replace(problem, vehicle=vehicle)


def nlp_heat_load_kj_cm2(X: np.ndarray, tf: float, problem: SkipProblem, planet) -> float:
    """The stagnation heat load ∫q̇ dt as the NLP computes it: the Sutton–Graves heat
    rate (the problem's k, the vehicle's r_n) at the nodes, trapezoid rule [kJ/cm²]."""
    rho = density(X[:, 0] - planet.radius, planet)
    q = sutton_graves(rho, X[:, 3], problem.vehicle.nose_radius_m, problem.k_heating)
    return float(np.trapezoid(q / W_PER_M2_PER_W_PER_CM2 / 1e3,
                              np.linspace(0.0, tf, X.shape[0])))


def at_design(solver, problem: SkipProblem, sol: SkipSolution) -> SkipSolution:
    """``sol`` post-processed again with the vehicle at its optimal design (the
    re-integration and metrics fly it); a sized one carries the breakdown at the
    NLP's heat load (its sum is the mass flown, to the closure's tolerance)."""
    design = {k: v for k, v in sol.design.items() if math.isfinite(v)}
    if len(design) != len(sol.design):
        return sol  # no finite iterate: nothing to fly
    p = dataclasses.replace(problem, vehicle=dataclasses.replace(problem.vehicle, **design))
    warm = sol.warm or WarmStart(sol.X, sol.U, sol.tf)
    raw = RawResult(X=sol.X, U=sol.U, tf=sol.tf, objective=sol.objective, success=sol.success,
                    status=sol.status, iterations=sol.iterations, solve_s=sol.solve_s,
                    w=np.array([]), lam_x=warm.lam_x, lam_g=warm.lam_g, max_gap=sol.max_gap,
                    design=dict(sol.design))
    o = solver.options
    out = post_process(raw, p, solver.planet, solver.ms, o.parking_alt_m, sol.attempts,
                       reint=o.reintegrate and bool(np.all(np.isfinite(sol.X))),
                       message=sol.message)
    out.reach_delta_i_deg = sol.reach_delta_i_deg
    if p.sized_mass is not None:
        out.sizing = p.sized_mass.breakdown(p.vehicle, nlp_heat_load_kj_cm2(
            sol.X, sol.tf, p, solver.planet), 0)
    return out


def _better(a: SkipSolution, b: SkipSolution) -> bool:
    """Success first, then the lower objective (among failures: the smaller gap)."""
    if a.success != b.success:
        return a.success
    if a.success:
        return a.objective < b.objective
    return bool(a.max_gap < b.max_gap)


def solve_design(solver, problem: SkipProblem, warm: WarmStart | None,
                 multistart: int | None = None) -> SkipSolution:
    """The co-design solve of ``problem`` with a solver built with design variables:
    the strategy from each start design (:func:`design_starts`, ``design_multistart``
    of the solver's options; the warm start's trajectory with each), the best kept and
    post-processed at its design (:func:`at_design`); ``iterations`` and ``solve_s``
    summed over the starts."""
    check_design_problem(problem, solver.options.objective, solver.ms.design)
    best, total_s, total_it = None, 0.0, 0
    for start in design_starts(problem.design_bounds, solver.options.design_multistart):
        p0 = start_problem(problem, start)
        sol = at_design(solver, p0, solver.solve_at_mass(p0, warm, multistart))
        total_s += float(sol.solve_s)
        total_it += int(sol.iterations)
        if best is None or _better(sol, best):
            best = sol
    best.solve_s, best.iterations = total_s, total_it
    return best


__all__ = ["GROSS_MASS_PARAMS", "MASS_MAX_KG", "at_design", "check_design_problem",
           "design_box", "design_starts", "nlp_heat_load_kj_cm2", "nlp_params",
           "solve_design", "start_problem"]
