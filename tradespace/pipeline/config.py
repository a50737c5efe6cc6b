"""A job's typed configuration, built once from its canonical parameters.

:class:`JobConfig` maps the flat parameters of a study job (the registry of
:mod:`tradespace.study.parameters`) onto the optimal-control layer: the problem it
solves (:class:`~tradespace.ocp.SkipProblem`: vehicle, target, mode, bands, boxes, design
limits, heating constant, mass model) and the solver options. It is what the
pipeline's solver adapter (:func:`tradespace.pipeline.jobsolve.solve_job`) and the
report's sensitivity re-solves both use, so a re-solve of a stored job is the same
problem as the one that produced the row.

A parameter missing from the mapping (or None) has its registry meaning, read in one
place (:func:`param_value`): the parameter's ``unset_value`` if it has one, else its
``default``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..model.aero import MorphingAeroshell
from ..model.atmosphere import MSIS_KEYS, atmosphere_model
from ..model.constants import EARTH, Planet
from ..model.heating import SUTTON_GRAVES_K
from ..ocp import (
    ControlBands,
    Limits,
    SizedMass,
    SkipBoxes,
    SkipEntrySolver,
    SkipProblem,
    SolveOptions,
    Target,
)
from ..ocp.reach import applies as proof_applies
from ..study.parameters import OPTIMIZABLE, PARAM_OF, optimize_bound_names

#: A multistart job tries this many simulated initial guesses on a cold start.
MULTISTART_GUESSES = 3

#: the Python type of a parameter's values, by its registry kind
_TYPES = {"float": float, "int": int, "bool": bool, "choice": str, "band": float,
          "datetime": str}


def param_value(params: Mapping[str, Any], name: str) -> Any:
    """The job's value of parameter (or band column) ``name``, as its kind's Python type.
    Unset (missing or None): the registry's ``unset_value`` of the parameter if it has
    one, else its ``default``; None if both are None."""
    p = PARAM_OF[name]
    v = params.get(name)
    if v is None:
        v = p.default if p.unset_value is None else p.unset_value
    return None if v is None else _TYPES[p.kind](v)


def vehicle_from_params(params: Mapping[str, Any]) -> MorphingAeroshell:
    """The morphing aeroshell of a job, with the modelling options ``nose_drag``,
    ``cp_max`` and ``pressure_rule`` (docs/model.md §8)."""
    return MorphingAeroshell(
        n_arms=param_value(params, "n_arms"),
        arm_length_m=param_value(params, "arm_length_m"),
        nose_radius_m=param_value(params, "nose_radius_m"),
        mass_kg=param_value(params, "mass_kg"),
        cp_max=param_value(params, "cp_max"),
        pressure_rule=param_value(params, "pressure_rule"),
        nose=param_value(params, "nose_drag"),
    )


def target_from_params(params: Mapping[str, Any]) -> Target:
    di = param_value(params, "delta_i_target_deg")
    hd = param_value(params, "heading_target_deg")
    if (di is None) == (hd is None):
        raise ValueError("exactly one of delta_i_target_deg / heading_target_deg must be set")
    return Target("delta_i", di) if di is not None else Target("heading", hd)


def limits_from_params(params: Mapping[str, Any]) -> Limits:
    """The design limits in physical units (the heat ones for the job's heating
    constant; :meth:`~tradespace.ocp.SkipProblem.nlp_limits` is what the NLP sees)."""
    return Limits(
        heat_rate_w_cm2=param_value(params, "max_heat_rate_w_cm2"),
        dynamic_pressure_kpa=param_value(params, "max_dynamic_pressure_kpa"),
        load_factor_g=param_value(params, "max_load_factor_g"),
        heat_load_kj_cm2=param_value(params, "max_heat_load_kj_cm2"),
        arm_rate_deg_s=param_value(params, "max_arm_rate_deg_s"),
    )


def sized_mass_from_params(params: Mapping[str, Any]) -> SizedMass | None:
    """The mass model: None for ``mass_model`` "fixed" (the vehicle's ``mass_kg``), the
    sized model with the required ``payload_mass_kg`` for "sized"."""
    if param_value(params, "mass_model") != "sized":
        return None
    payload = param_value(params, "payload_mass_kg")
    if payload is None:
        raise ValueError('mass_model = "sized" needs payload_mass_kg')
    return SizedMass(payload)


def bands_from_params(params: Mapping[str, Any]) -> ControlBands:
    return ControlBands(arm_deg=param_value(params, "arm_band_deg"),
                        alpha_deg=param_value(params, "alpha_band_deg"),
                        bank_deg=param_value(params, "bank_band_deg"))


def boxes_from_params(params: Mapping[str, Any]) -> SkipBoxes:
    hmax = param_value(params, "interface_alt_max_km")
    return SkipBoxes() if hmax is None else SkipBoxes(interface_alt_max_m=hmax * 1e3)


def mid_band_from_params(params: Mapping[str, Any]) -> tuple[float, float] | None:
    lo, hi = param_value(params, "mid_alt_min_km"), param_value(params, "mid_alt_max_km")
    return None if lo is None or hi is None else (lo, hi)


def planet_from_params(params: Mapping[str, Any]) -> Planet:
    """The paper's Earth with the job's ``atmosphere`` (unset: eq. 15, the planet itself);
    the NRLMSIS inputs go to an ``nrlmsis`` atmosphere (``f107a`` unset: ``f107``)."""
    name = param_value(params, "atmosphere")
    if name != "nrlmsis":
        return EARTH if name == "exponential" else EARTH.replace(atmosphere=atmosphere_model(name))
    msis = {k: param_value(params, k) for k in MSIS_KEYS}
    if msis["f107a"] is None:
        msis["f107a"] = msis["f107"]
    return EARTH.replace(atmosphere=atmosphere_model(name, **msis))


def design_bounds_from_params(params: Mapping[str, Any]) -> tuple[tuple[str, float, float], ...]:
    """The co-design variables of a job (its ``[optimize]`` bounds): ``(name, lo, hi)``
    of each optimised vehicle field, in registry order; empty without [optimize]."""
    out = []
    for name in OPTIMIZABLE:
        lo, hi = (param_value(params, c) for c in optimize_bound_names(name))
        if lo is not None and hi is not None:
            out.append((name, lo, hi))
    return tuple(out)


def problem_from_params(params: Mapping[str, Any]) -> SkipProblem:
    """The problem a job solves."""
    return SkipProblem(
        target=target_from_params(params),
        vehicle=vehicle_from_params(params),
        mode=param_value(params, "mode"),
        mid_band_km=mid_band_from_params(params),
        bands=bands_from_params(params),
        boxes=boxes_from_params(params),
        limits=limits_from_params(params),
        k_heating=SUTTON_GRAVES_K[param_value(params, "heating_constant")],
        sized_mass=sized_mass_from_params(params),
        design_bounds=design_bounds_from_params(params),
        isp_s=param_value(params, "isp_s"),
    )


def options_from_params(params: Mapping[str, Any]) -> SolveOptions:
    return SolveOptions(
        n_intervals=param_value(params, "n_intervals"),
        multistart=MULTISTART_GUESSES if param_value(params, "multistart") else 1,
        max_iter=param_value(params, "max_iter"),
        max_wall_s=param_value(params, "max_wall_s"),
        parking_alt_m=param_value(params, "parking_alt_km") * 1e3,
        objective=param_value(params, "objective"),
        # primal-dual warm starts from a neighbour: 7 vs 24 IPOPT iterations on a
        # case-1 point (benchmarks/bench_ocp.py)
        warm_duals=True,
        # one IPOPT instance per worker instead of two: halves the per-worker build
        one_solver=True,
        design_multistart=param_value(params, "optimize_multistart") or 1,
        nlp_solver=param_value(params, "nlp_solver") or "ipopt",
        # the reachable-set proof is for a fixed design (SkipEntrySolver turns it off
        # for design variables; recorded so in solver_options_json)
        prove_infeasible=not (design_bounds_from_params(params)
                              or param_value(params, "objective") == "gross_mass"),
    )


@dataclass(frozen=True)
class JobConfig:
    """One job, typed: the problem it solves and the options it is solved with."""

    problem: SkipProblem
    options: SolveOptions
    planet: Planet = EARTH

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> JobConfig:
        """The configuration of a job from its canonical parameters (``Job.params``)."""
        return cls(problem_from_params(params), options_from_params(params),
                   planet_from_params(params))

    def with_changes(self, *, vehicle: Mapping | None = None, options: Mapping | None = None,
                     bands: Mapping | None = None) -> JobConfig:
        """A variant: fields of the vehicle, the solve options or the bands replaced."""
        p = self.problem
        problem = dataclasses.replace(
            p, vehicle=dataclasses.replace(p.vehicle, **(vehicle or {})),
            bands=dataclasses.replace(p.bands, **(bands or {})))
        return JobConfig(problem, dataclasses.replace(self.options, **(options or {})),
                         self.planet)

    def solver(self, cache=None) -> SkipEntrySolver:
        """A :class:`~tradespace.ocp.SkipEntrySolver` for this job's vehicle family and
        limits, from ``cache`` (built NLPs are reused across jobs of one family)."""
        return SkipEntrySolver(self.problem.vehicle, self.planet, options=self.options,
                               limits=self.problem.limits, cache=cache,
                               design=tuple(n for n, _, _ in self.problem.design_bounds))

    def solve(self, solver: SkipEntrySolver, warm=None, extra_starts=()):
        """Solve this job's problem with a solver from :meth:`solver` (warm: a
        WarmStart, a SkipSolution or its dict form, or None for a cold start; more
        starts, each tried, in ``extra_starts``); a sized mass is solved as its fixed
        point (:meth:`~tradespace.ocp.SkipEntrySolver.solve_problem`)."""
        return solver.solve_problem(self.problem, warm, extra_starts=extra_starts)

    def solver_options(self) -> dict:
        """The solver options that shape the answer (the ``solver_options_json`` column):
        transcription, strategy, IPOPT options and re-integration tolerances."""
        import inspect

        from ..ocp.reintegrate import reintegrate
        from ..ocp.transcription import IPOPT_DEFAULTS

        o = self.options
        ipopt = {k.removeprefix("ipopt."): v for k, v in IPOPT_DEFAULTS.items()
                 if k.startswith("ipopt.") and k not in ("ipopt.print_level", "ipopt.sb")}
        ipopt["max_iter"] = int(o.max_iter)
        if o.max_wall_s is not None:
            ipopt["max_wall_time"] = float(o.max_wall_s)
        sig = inspect.signature(reintegrate).parameters
        # the reachable-set proof acts on Δi targets under a limit only: recorded there
        proof = ({"prove_infeasible": bool(o.prove_infeasible)}
                 if proof_applies(self.problem, dataclasses.replace(o, prove_infeasible=True))
                 else {})
        return {**proof,
            "n_intervals": int(o.n_intervals), "substeps": int(o.substeps),
            "smoothing": float(o.smoothing), "multistart": int(o.multistart),
            "target_tol_deg": float(o.target_tol_deg), "warm_duals": bool(o.warm_duals),
            "one_solver": bool(o.one_solver), "reintegrate": bool(o.reintegrate),
            **({"design_multistart": int(o.design_multistart)}
               if self.problem.design_bounds else {}),
            "ipopt": ipopt,
            **({"nlp_solver": o.nlp_solver} if o.nlp_solver != "ipopt" else {}),
            "reintegration": {k: sig[k].default for k in
                              ("rtol", "atol_scaled", "samples_per_interval") if k in sig},
        }
