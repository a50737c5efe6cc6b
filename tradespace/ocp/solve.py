"""Solving problem (28): the solver object a sweep keeps, and its options.

Entry point: :func:`solve_skip` (or :class:`SkipEntrySolver` to keep a built NLP).
The order of starts tried is :mod:`tradespace.ocp.strategy`; initial guesses are
:mod:`tradespace.ocp.guesses`; the result is :class:`~tradespace.ocp.solution.SkipSolution`;
built NLPs are kept in a :class:`~tradespace.ocp.cache.BuildCache`.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..model import reference as REF
from ..model.constants import EARTH, PARKING_ALT_M, Planet
from .cache import BuildCache, as_build_cache, vehicle_key
from .skip import ControlBands, Limits, SkipBoxes, Target, make_bounds, vehicle_params
from .solution import SkipSolution, WarmStart
from .strategy import SolveJob, solve_problem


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
    objective: str = REF.OBJECTIVE  # one of reference.OBJECTIVES
    #: start cold solves, too, with the warm-start IPOPT set-up (zero multipliers), so a
    #: process builds one IPOPT instance; a failure is retried with the cold set-up
    one_solver: bool = False


class SkipEntrySolver:
    """Problem (28) for one vehicle family, built once and solved many times."""

    def __init__(self, vehicle, planet: Planet = EARTH, options: SolveOptions | None = None,
                 limits: Limits = Limits(), cache: BuildCache | dict | None = None):
        """Build (or fetch from ``cache``, the module's default BuildCache if None) the
        NLP for this vehicle family. A plain dict as ``cache`` is deprecated: a
        BuildCache is then kept inside it."""
        self.vehicle = vehicle
        self.planet = planet
        self.options = options or SolveOptions()
        self.limits = limits
        o = self.options
        ipopt = {"ipopt.max_iter": o.max_iter}
        if o.max_wall_s is not None:
            ipopt["ipopt.max_wall_time"] = float(o.max_wall_s)
        self.cache = as_build_cache(cache)
        self.ms = self.cache.transcription(vehicle, planet, o.n_intervals, o.substeps,
                                           limits.active(), o.smoothing, ipopt, o.objective,
                                           o.parking_alt_m)

    def bounds(self, target, mode, mid_band_km, bands, boxes, vehicle):
        return make_bounds(vehicle, self.options.n_intervals, target, mode, mid_band_km, bands,
                           boxes, self.planet, self.limits)

    def solve(
        self, target: Target, *, vehicle=None, mode: str = REF.MODE,
        mid_band_km: tuple[float, float] | None = None, bands: ControlBands = ControlBands(),
        boxes: SkipBoxes = SkipBoxes(), warm: WarmStart | SkipSolution | dict | None = None,
        multistart: int | None = None,
    ) -> SkipSolution:
        """Solve for one target. Never raises for solver trouble: a failed solve returns
        a SkipSolution with ``success=False``, its status and the best iterate kept.
        The starts tried are those of :mod:`tradespace.ocp.strategy`."""
        vehicle = self.vehicle if vehicle is None else vehicle
        if vehicle_key(vehicle) != vehicle_key(self.vehicle):
            raise ValueError("vehicle differs from the built solver in a non-parametric field")
        if isinstance(warm, SkipSolution):
            warm = warm.warm
        elif isinstance(warm, dict):
            warm = WarmStart.from_dict(warm)
        b = self.bounds(target, mode, mid_band_km, bands, boxes, vehicle)
        job = SolveJob(target, mode, vehicle, mid_band_km, bands, boxes, b,
                       vehicle_params(vehicle))
        return solve_problem(self, job, warm, multistart)


def solve_skip(target_deg: float, kind: str = "delta_i", vehicle=None, planet: Planet = EARTH,
               mode: str = REF.MODE, options: SolveOptions | None = None,
               **kw) -> SkipSolution:
    """One-call convenience: build (cached) and solve problem (28) for one target."""
    from ..model.aero import MorphingAeroshell

    vehicle = MorphingAeroshell() if vehicle is None else vehicle
    solver = SkipEntrySolver(vehicle, planet, options)
    return solver.solve(Target(kind, target_deg), mode=mode, **kw)
