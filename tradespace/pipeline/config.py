"""A job's typed configuration, built once from its canonical parameters.

:class:`JobConfig` maps the flat parameters of a study job (the registry of
:mod:`tradespace.study.parameters`) onto the objects of the optimal-control layer: the
vehicle, the target, the solve mode and its bands and boxes, the design limits and the
solver options. It is what the pipeline's solver adapter (:func:`tradespace.pipeline.jobsolve.solve_job`)
and the report's sensitivity re-solves both use, so a re-solve of a stored job is the
same problem as the one that produced the row.

A parameter missing from the mapping (or None) takes its registry default.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..model.aero import MorphingAeroshell
from ..model.constants import CP_MAX_NEWTONIAN, K_SUTTON_GRAVES_PAPER
from ..model.heating import SUTTON_GRAVES_K
from ..model.sizing import (
    DEFAULT_COEFFICIENTS,
    MASS_TOL,
    MassBreakdown,
    SizingCoefficients,
    size_vehicle,
)
from ..ocp import ControlBands, Limits, SkipBoxes, SolveOptions, Target
from ..study.parameters import PARAMS

#: A multistart job tries this many simulated initial guesses on a cold start.
MULTISTART_GUESSES = 3
#: most solves of the sized-mass fixed point (mass ↔ heat load)
MAX_SIZING_SOLVES = 8


def _value(params: Mapping[str, Any], name: str) -> Any:
    """The job's value of a (non-band) parameter, else the registry default."""
    v = params.get(name)
    return PARAMS[name].default if v is None else v


def vehicle_from_params(params: Mapping[str, Any]) -> MorphingAeroshell:
    """The morphing aeroshell of a job (reference vehicle for missing parameters), with
    the modelling options ``nose_drag``, ``cp_max`` and ``pressure_rule`` (unset: the
    default model, docs/model.md §8)."""
    nose, cp, rule = (params.get(k) for k in ("nose_drag", "cp_max", "pressure_rule"))
    return MorphingAeroshell(
        n_arms=int(_value(params, "n_arms")),
        arm_length_m=float(_value(params, "arm_length_m")),
        nose_radius_m=float(_value(params, "nose_radius_m")),
        mass_kg=float(_value(params, "mass_kg")),
        cp_max=CP_MAX_NEWTONIAN if cp is None else float(cp),
        pressure_rule="newtonian" if rule is None else str(rule),
        nose=True if nose is None else bool(nose),
    )


def heat_scale_from_params(params: Mapping[str, Any]) -> float:
    """k / k_paper for the job's ``heating_constant`` (1 when unset).

    The optimal-control layer evaluates the Sutton–Graves heat rate with the paper's k;
    q̇ and the heat load are exactly proportional to k, so another k is applied by
    scaling: the heat limits given to the NLP by 1/scale (:func:`limits_from_params`),
    the heat metrics and node heat rates of the solution by scale
    (:meth:`JobConfig.solve`, :func:`tradespace.pipeline.jobsolve.trajectory_columns`)."""
    name = params.get("heating_constant")
    return 1.0 if name is None else SUTTON_GRAVES_K[str(name)] / K_SUTTON_GRAVES_PAPER


def target_from_params(params: Mapping[str, Any]) -> Target:
    di, hd = params.get("delta_i_target_deg"), params.get("heading_target_deg")
    if (di is None) == (hd is None):
        raise ValueError("exactly one of delta_i_target_deg / heading_target_deg must be set")
    return Target("delta_i", float(di)) if di is not None else Target("heading", float(hd))


def options_from_params(params: Mapping[str, Any]) -> SolveOptions:
    wall = params.get("max_wall_s", PARAMS["max_wall_s"].default)
    return SolveOptions(
        n_intervals=int(_value(params, "n_intervals")),
        multistart=MULTISTART_GUESSES if _value(params, "multistart") else 1,
        max_iter=int(_value(params, "max_iter")),
        max_wall_s=None if wall is None else float(wall),
        parking_alt_m=float(_value(params, "parking_alt_km")) * 1e3,
        objective=str(_value(params, "objective")),
        # primal-dual warm starts from a neighbour: 7 vs 24 IPOPT iterations on a
        # case-1 point (benchmarks/bench_ocp.py)
        warm_duals=True,
        # one IPOPT instance per worker instead of two: halves the per-worker build
        one_solver=True,
    )


def limits_from_params(params: Mapping[str, Any]) -> Limits:
    """The design limits, as the NLP sees them: with a ``heating_constant`` other than
    the paper's, the heat limits divided by :func:`heat_scale_from_params` (the NLP's
    heat rate uses the paper's k)."""
    scale = heat_scale_from_params(params)
    heat, load = params.get("max_heat_rate_w_cm2"), params.get("max_heat_load_kj_cm2")
    if scale != 1.0:
        heat = None if heat is None else float(heat) / scale
        load = None if load is None else float(load) / scale
    return Limits(
        heat_rate_w_cm2=heat,
        dynamic_pressure_kpa=params.get("max_dynamic_pressure_kpa"),
        load_factor_g=params.get("max_load_factor_g"),
        heat_load_kj_cm2=load,
        arm_rate_deg_s=params.get("max_arm_rate_deg_s"),
    )


def mass_model_from_params(params: Mapping[str, Any]) -> dict:
    """The mass-model fields of a job: ``mass_model`` (unset = "fixed") and, for
    "sized", the required ``payload_mass_kg``."""
    model = params.get("mass_model") or "fixed"
    payload = params.get("payload_mass_kg")
    if model == "sized" and payload is None:
        raise ValueError('mass_model = "sized" needs payload_mass_kg')
    return {"mass_model": str(model),
            "payload_mass_kg": None if payload is None else float(payload)}


def bands_from_params(params: Mapping[str, Any]) -> ControlBands:
    return ControlBands(arm_deg=float(_value(params, "arm_band_deg")),
                        alpha_deg=float(_value(params, "alpha_band_deg")),
                        bank_deg=float(_value(params, "bank_band_deg")))


def boxes_from_params(params: Mapping[str, Any]) -> SkipBoxes:
    hmax = params.get("interface_alt_max_km")
    return SkipBoxes() if hmax is None else SkipBoxes(interface_alt_max_m=float(hmax) * 1e3)


def mid_band_from_params(params: Mapping[str, Any]) -> tuple[float, float] | None:
    lo, hi = params.get("mid_alt_min_km"), params.get("mid_alt_max_km")
    return None if lo is None or hi is None else (float(lo), float(hi))


@dataclass(frozen=True)
class JobConfig:
    """Everything one solve of problem (28) needs, typed."""

    vehicle: MorphingAeroshell
    target: Target
    mode: str
    mid_band_km: tuple[float, float] | None
    bands: ControlBands
    boxes: SkipBoxes
    limits: Limits
    options: SolveOptions
    #: "fixed" (the vehicle's mass_kg is the entry mass) or "sized" (tradespace.model.sizing)
    mass_model: str = "fixed"
    payload_mass_kg: float | None = None
    sizing: SizingCoefficients = DEFAULT_COEFFICIENTS
    #: k / k_paper of the job's heating constant (:func:`heat_scale_from_params`)
    heat_scale: float = 1.0

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> JobConfig:
        """The configuration of a job from its canonical parameters (``Job.params``)."""
        return cls(
            vehicle=vehicle_from_params(params),
            target=target_from_params(params),
            mode=str(_value(params, "mode")),
            mid_band_km=mid_band_from_params(params),
            bands=bands_from_params(params),
            boxes=boxes_from_params(params),
            limits=limits_from_params(params),
            options=options_from_params(params),
            **mass_model_from_params(params),
            heat_scale=heat_scale_from_params(params),
        )

    def with_changes(self, *, vehicle: Mapping | None = None, options: Mapping | None = None,
                     bands: Mapping | None = None) -> JobConfig:
        """A variant: fields of the vehicle, the solve options or the bands replaced."""
        return dataclasses.replace(
            self,
            vehicle=dataclasses.replace(self.vehicle, **(vehicle or {})),
            options=dataclasses.replace(self.options, **(options or {})),
            bands=dataclasses.replace(self.bands, **(bands or {})),
        )

    def solver(self, cache=None):
        """A :class:`~tradespace.ocp.SkipEntrySolver` for this configuration's vehicle
        family, from ``cache`` (built NLPs are reused across jobs of one family)."""
        from ..ocp import SkipEntrySolver

        return SkipEntrySolver(self.vehicle, options=self.options, limits=self.limits,
                               cache=cache)

    def solve(self, solver, warm=None):
        """Solve this job with a solver from :meth:`solver` (warm: a WarmStart, a
        SkipSolution or its dict form, or None for a cold start).

        With ``mass_model = "sized"`` the entry mass follows from the design and the
        run's own heat load (:mod:`tradespace.model.sizing`): solve with the mass sized for
        no heat load, size the nose for the heat load found, re-solve (warm-started;
        mass is an NLP parameter) until the entry mass changes by at most
        :data:`~tradespace.model.sizing.MASS_TOL` (0.1 %). The solution carries the breakdown
        (``sol.sizing``) sized for its own heat load, whose sum differs from the mass
        it was flown with by at most that tolerance; ``iterations`` and ``solve_s`` are
        summed over the solves."""
        if self.mass_model != "sized":
            return self._solve_once(solver, self.vehicle, warm)
        v = self.vehicle
        m = self._breakdown(0.0, 0)
        total_it, total_s = 0, 0.0
        for i in range(1, MAX_SIZING_SOLVES + 1):
            vehicle = dataclasses.replace(v, mass_kg=m.entry_mass_kg)
            sol = self._solve_once(solver, vehicle, warm)
            total_it += int(sol.iterations)
            total_s += float(sol.solve_s)
            heat = float(sol.metrics.get("heat_load_kj_cm2", float("nan")))
            if not (sol.success and heat == heat):
                sol.sizing = m
                break
            new = self._breakdown(heat, i)
            sol.sizing = new
            if abs(new.entry_mass_kg - m.entry_mass_kg) <= MASS_TOL * new.entry_mass_kg:
                break
            m, warm = new, sol
        else:
            sol.success = False
            sol.message = (f"sizing fixed point not converged to {MASS_TOL:g} in "
                           f"{MAX_SIZING_SOLVES} solves; " + sol.message)
        sol.iterations, sol.solve_s = total_it, total_s
        return sol

    def _breakdown(self, heat_load_kj_cm2: float, iterations: int) -> MassBreakdown:
        v = self.vehicle
        return size_vehicle(self.payload_mass_kg, v.n_arms, v.arm_length_m, v.nose_radius_m,
                            heat_load_kj_cm2, self.sizing, iterations)

    def _solve_once(self, solver, vehicle, warm):
        sol = solver.solve(self.target, vehicle=vehicle, mode=self.mode,
                           mid_band_km=self.mid_band_km, bands=self.bands, boxes=self.boxes,
                           warm=warm)
        sol.heat_scale = self.heat_scale
        if self.heat_scale != 1.0:
            for k in ("peak_heat_w_cm2", "heat_load_kj_cm2"):
                if k in sol.metrics:
                    sol.metrics[k] = sol.metrics[k] * self.heat_scale
        return sol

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
        return {
            "n_intervals": int(o.n_intervals), "substeps": int(o.substeps),
            "smoothing": float(o.smoothing), "multistart": int(o.multistart),
            "target_tol_deg": float(o.target_tol_deg), "warm_duals": bool(o.warm_duals),
            "one_solver": bool(o.one_solver), "reintegrate": bool(o.reintegrate),
            "ipopt": ipopt,
            "reintegration": {k: sig[k].default for k in
                              ("rtol", "atol_scaled", "samples_per_interval") if k in sig},
        }
