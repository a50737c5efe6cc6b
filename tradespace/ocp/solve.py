"""Solving problem (28): the solver object a sweep keeps, its options, and the
sized-mass fixed point.

Entry point: :func:`solve_skip` (or :class:`SkipEntrySolver` to keep a built NLP, and
:meth:`SkipEntrySolver.solve_problem` for a :class:`~tradespace.ocp.problem.SkipProblem`).
The order of starts tried is :mod:`tradespace.ocp.strategy`; initial guesses are
:mod:`tradespace.ocp.guesses`; the result is :class:`~tradespace.ocp.solution.SkipSolution`;
built NLPs are kept in a :class:`~tradespace.ocp.cache.BuildCache`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..model import reference as REF
from ..model.constants import EARTH, PARKING_ALT_M, Planet
from ..model.sizing import MASS_TOL
from .cache import BuildCache, as_build_cache, vehicle_key
from .codesign import design_box, nlp_params, solve_design
from .problem import SkipProblem
from .skip import ControlBands, Limits, SkipBoxes, Target, make_bounds
from .solution import SkipSolution, WarmStart, as_warm_start
from .spec import Bounds
from .stagewise import NLP_SOLVERS
from .strategy import SolveJob, as_extra_start, run_strategy

#: most solves of the sized-mass fixed point (mass ↔ heat load)
MAX_SIZING_SOLVES = 8


@dataclass
class SolveOptions:
    """Discretisation, IPOPT limits and strategy switches of a SkipEntrySolver."""

    n_intervals: int = REF.N_INTERVALS
    substeps: int = 1
    multistart: int = 1  # number of simulated guesses to try on a cold solve
    max_iter: int = REF.MAX_ITER
    max_wall_s: float | None = REF.MAX_WALL_S
    warm_duals: bool = False
    smoothing: float = 1e-6
    reintegrate: bool = True
    parking_alt_m: float = PARKING_ALT_M
    target_tol_deg: float = 1e-4  # accepted |Δi − target| on a "success"
    seed_free_from_max_ld: bool = True  # free mode: start from the max-L/D-banded optimum
    #: free mode: also start from the rigid optimum and keep the best (None: only with
    #: the total-ΔV objective "interface_sum", where free ≤ min(rigid, banded) is checked)
    seed_free_from_rigid: bool | None = None
    #: Δi target under a design limit: when a solve fails, find the largest Δi reachable
    #: under the limits (:mod:`tradespace.ocp.reach`) and stop when it is below the target
    prove_infeasible: bool = True
    #: a cold solve under a binding design limit (heat rate, dynamic pressure, load
    #: factor, heat load): solve without the limits, then tighten them in steps
    #: (:func:`tradespace.ocp.strategy.limit_continuation_step`)
    limit_continuation: bool = True
    objective: str = REF.OBJECTIVE  # one of reference.OBJECTIVES
    #: start cold solves, too, with the warm-start IPOPT set-up (zero multipliers), so a
    #: process builds one IPOPT instance; a failure is retried with the cold set-up
    one_solver: bool = False
    #: co-design: start designs tried over the box of the design variables
    #: (:func:`tradespace.ocp.codesign.design_starts`), the best kept
    design_multistart: int = 1
    #: the NLP solver: "ipopt" (the general sparse one) or "fatrop" (the stage-wise
    #: form of the same NLP, :mod:`tradespace.ocp.stagewise`; IPOPT where it fails)
    nlp_solver: str = "ipopt"

    def __post_init__(self):
        if self.nlp_solver not in NLP_SOLVERS:
            raise ValueError(f"nlp_solver = {self.nlp_solver!r} is not allowed: use one of "
                             f"{list(NLP_SOLVERS)}")


class SkipEntrySolver:
    """Problem (28) for one vehicle family, built once and solved many times."""

    def __init__(self, vehicle, planet: Planet = EARTH, options: SolveOptions | None = None,
                 limits: Limits = Limits(), cache: BuildCache | dict | None = None,
                 design: tuple[str, ...] = ()):
        """Build (or fetch from ``cache``, the module's default BuildCache if None) the
        NLP for this vehicle family, with the limit constraints ``limits`` names (their
        values are those :meth:`solve` imposes; a problem brings its own). A plain dict
        as ``cache`` is deprecated: a BuildCache is then kept inside it. ``design``: the
        vehicle fields that are decision variables (co-design, :mod:`.codesign`; with
        the gross-mass objective the entry mass is one too); such a solver does not run
        the reachable-set proof (``prove_infeasible`` off: it would prove a Δi out of
        reach for the start design only)."""
        self.vehicle = vehicle
        self.planet = planet
        self.options = options or SolveOptions()
        if design or self.options.objective == "gross_mass":
            self.options = dataclasses.replace(self.options, prove_infeasible=False)
        self.limits = limits
        o = self.options
        ipopt = {"ipopt.max_iter": o.max_iter}
        if o.max_wall_s is not None:
            ipopt["ipopt.max_wall_time"] = float(o.max_wall_s)
        self.ipopt_options = ipopt
        self.cache = as_build_cache(cache)
        self.ms = self.cache.transcription(vehicle, planet, o.n_intervals, o.substeps,
                                           limits.active(), o.smoothing, ipopt, o.objective,
                                           o.parking_alt_m, design=tuple(design),
                                           nlp_solver=o.nlp_solver)

    def bounds(self, problem: SkipProblem) -> Bounds:
        """The numeric bounds of ``problem`` on this solver's grid, with the heat limits
        as the NLP sees them (:meth:`~tradespace.ocp.problem.SkipProblem.nlp_limits`)."""
        b = make_bounds(problem.vehicle, self.options.n_intervals, problem.target,
                        problem.mode, problem.mid_band_km, problem.bands, problem.boxes,
                        self.planet, problem.nlp_limits())
        if self.ms.design:
            b.design = design_box(problem, self.ms.design)
        return b

    def solve(
        self, target: Target, *, vehicle=None, mode: str = REF.MODE,
        mid_band_km: tuple[float, float] | None = None, bands: ControlBands = ControlBands(),
        boxes: SkipBoxes = SkipBoxes(), warm: WarmStart | SkipSolution | dict | None = None,
        multistart: int | None = None,
    ) -> SkipSolution:
        """Solve for one target: :meth:`solve_problem` of the problem with this solver's
        vehicle (unless ``vehicle`` is given) and limits."""
        problem = SkipProblem(target, self.vehicle if vehicle is None else vehicle, mode,
                              mid_band_km, bands, boxes, self.limits)
        return self.solve_problem(problem, warm, multistart)

    def solve_problem(self, problem: SkipProblem,
                      warm: WarmStart | SkipSolution | dict | None = None,
                      multistart: int | None = None, extra_starts=()) -> SkipSolution:
        """Solve one problem (``warm``: a WarmStart, a SkipSolution or its dict form, or
        None for a cold start). Never raises for solver trouble: a failed solve returns
        a SkipSolution with ``success=False``, its status and the best iterate kept.
        A sized mass is solved as the fixed point of :func:`solve_sized`; a solver with
        design variables solves the co-design problem (:func:`.codesign.solve_design`,
        its own multistart over the design box: ``extra_starts`` are not used there).
        ``extra_starts``: more starts (same forms as ``warm``, or
        :class:`~tradespace.ocp.strategy.ExtraStart`), each always tried, the best
        answer kept (:func:`tradespace.ocp.strategy.extra_starts_step`)."""
        if self.ms.design:
            return solve_design(self, problem, as_warm_start(warm), multistart)
        extra = tuple(as_extra_start(e) for e in extra_starts)
        if problem.sized_mass is not None:
            return solve_sized(self, problem, as_warm_start(warm), multistart, extra)
        return self.solve_at_mass(problem, as_warm_start(warm), multistart, extra)

    def solve_at_mass(self, problem: SkipProblem, warm: WarmStart | None = None,
                      multistart: int | None = None, extra_starts=()) -> SkipSolution:
        """One run of the strategy (:mod:`tradespace.ocp.strategy`) with the vehicle's
        mass as the entry mass, ``sized_mass`` ignored."""
        if vehicle_key(problem.vehicle) != vehicle_key(self.vehicle):
            raise ValueError("vehicle differs from the built solver in a non-parametric field")
        missing = set(problem.limits.active()) - set(self.limits.active())
        if missing:
            raise ValueError(f"limits {sorted(missing)} are not in the built NLP")
        job = SolveJob(problem, self.bounds(problem), nlp_params(problem, self.ms.spec.params))
        return run_strategy(self, job, warm, multistart, extra_starts)


def solve_sized(solver: SkipEntrySolver, problem: SkipProblem, warm: WarmStart | None,
                multistart: int | None = None, extra_starts=()) -> SkipSolution:
    """The sized-mass fixed point of ``problem`` (docs/model.md §9).

    Solve with the mass sized for no heat load, size the nose for the heat load found,
    re-solve (warm-started; mass is an NLP parameter) until the entry mass changes by at
    most :data:`~tradespace.model.sizing.MASS_TOL` (0.1 %), at most
    :data:`MAX_SIZING_SOLVES` solves. The solution carries the breakdown (``sizing``)
    sized for its own heat load, whose sum differs from the mass it was flown with by
    at most that tolerance (a failed solve: the breakdown it was flown with);
    ``extra_starts`` are tried by the first solve;
    ``iterations`` and ``solve_s`` are summed over the solves."""
    sized = problem.sized_mass
    m = sized.breakdown(problem.vehicle, 0.0, 0)
    total_it, total_s = 0, 0.0
    for i in range(1, MAX_SIZING_SOLVES + 1):
        sol = solver.solve_at_mass(problem.at_mass(m.entry_mass_kg), warm, multistart,
                                   extra_starts if i == 1 else ())
        total_it += int(sol.iterations)
        total_s += float(sol.solve_s)
        heat = float(sol.metrics["heat_load_kj_cm2"])
        if not sol.success or math.isnan(heat):
            sol.sizing = m
            break
        sol.sizing = new = sized.breakdown(problem.vehicle, heat, i)
        if abs(new.entry_mass_kg - m.entry_mass_kg) <= MASS_TOL * new.entry_mass_kg:
            break
        m, warm = new, sol.warm
    else:
        sol.success = False
        sol.message = (f"sizing fixed point not converged to {MASS_TOL:g} in "
                       f"{MAX_SIZING_SOLVES} solves; " + sol.message)
    sol.iterations, sol.solve_s = total_it, total_s
    return sol


def solve_skip(target_deg: float, kind: str = "delta_i", vehicle=None, planet: Planet = EARTH,
               mode: str = REF.MODE, options: SolveOptions | None = None,
               **kw) -> SkipSolution:
    """One-call convenience: build (cached) and solve problem (28) for one target."""
    from ..model.aero import MorphingAeroshell

    vehicle = MorphingAeroshell() if vehicle is None else vehicle
    solver = SkipEntrySolver(vehicle, planet, options)
    return solver.solve(Target(kind, target_deg), mode=mode, **kw)


__all__ = ["MAX_SIZING_SOLVES", "NLP_SOLVERS", "SkipEntrySolver", "SolveOptions", "solve_sized", "solve_skip"]
