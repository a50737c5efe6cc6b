"""What one solve of problem (28) is: :class:`SkipProblem`.

A problem names everything that makes one solve: the target, the vehicle, the control
mode with its bands, the boxes, the design limits, the Sutton–Graves constant and the
mass model. It is a frozen value: a variant ("the same problem in mode rigid", "the
same problem with a heading target") is ``dataclasses.replace(problem, ...)``.

The discretisation and the solver's effort are not part of the problem: they are the
:class:`~tradespace.ocp.solve.SolveOptions` of the solver that solves it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..model import reference as REF
from ..model.constants import K_SUTTON_GRAVES_PAPER
from ..model.sizing import DEFAULT_COEFFICIENTS, MassBreakdown, SizingCoefficients, size_vehicle
from .skip import DESIGN_FIELDS, MODES, ControlBands, Limits, SkipBoxes, Target


@dataclass(frozen=True)
class SizedMass:
    """The sized-mass model (docs/model.md §9): the entry mass is the payload plus the
    arms, fabric, nose TPS and actuators of the design, the nose sized for the solve's
    own stagnation heat load (:mod:`tradespace.model.sizing`)."""

    payload_mass_kg: float
    coefficients: SizingCoefficients = DEFAULT_COEFFICIENTS

    def breakdown(self, vehicle, heat_load_kj_cm2: float, iterations: int = 0) -> MassBreakdown:
        """The masses of ``vehicle``'s design with the nose sized for ``heat_load_kj_cm2``;
        ``iterations`` is recorded as the fixed-point solves it took."""
        return size_vehicle(self.payload_mass_kg, vehicle.n_arms, vehicle.arm_length_m,
                            vehicle.nose_radius_m, heat_load_kj_cm2, self.coefficients,
                            iterations)


@dataclass(frozen=True)
class SkipProblem:
    """One solve of problem (28).

    target : what the skip must achieve (Δi or the final heading).
    vehicle : any :class:`~tradespace.model.vehicle.Vehicle`; its mass is the entry mass
        unless ``sized_mass`` is set.
    mode : control mode, one of :data:`~tradespace.ocp.skip.MODES`.
    mid_band_km : (min, max) altitude of the middle node [km], or None.
    bands, boxes : the max-L/D bands and the Table 2 bounds with the guards.
    limits : design limits in physical units, for the heat rate and load those of the
        heating constant ``k_heating``.
    k_heating : Sutton–Graves constant k [kg^0.5/m] of the heat rate, its limits and
        the solution's heat metrics.
    sized_mass : None (the vehicle's ``mass_kg`` is the entry mass) or the sized-mass
        model, solved as a fixed point (:func:`tradespace.ocp.solve.solve_sized`), or
        with the gross-mass objective as a closure inside the NLP.
    design_bounds : co-design: ``(name, lo, hi)`` of each vehicle field the optimizer
        chooses (:data:`~tradespace.ocp.skip.DESIGN_FIELDS`); the vehicle's value of it
        is the start (:mod:`tradespace.ocp.codesign`). Empty: the vehicle as given.
    isp_s : specific impulse of the mission burns [s] (the gross mass), or None.
    """

    target: Target
    vehicle: object
    mode: str = REF.MODE
    mid_band_km: tuple[float, float] | None = None
    bands: ControlBands = ControlBands()
    boxes: SkipBoxes = SkipBoxes()
    limits: Limits = Limits()
    k_heating: float = K_SUTTON_GRAVES_PAPER
    sized_mass: SizedMass | None = None
    design_bounds: tuple[tuple[str, float, float], ...] = ()
    isp_s: float | None = None

    def __post_init__(self):
        for name, lo, hi in self.design_bounds:
            if name not in DESIGN_FIELDS:
                raise ValueError(f"design variable {name!r} is not allowed: use one of "
                                 f"{list(DESIGN_FIELDS)}")
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise ValueError(f"design bounds of {name} = [{lo!r}, {hi!r}] are not "
                                 "allowed: need finite 0 < lo <= hi")
        if self.isp_s is not None and not (math.isfinite(self.isp_s) and self.isp_s > 0):
            raise ValueError(f"isp_s = {self.isp_s!r} is not allowed: must be a finite "
                             "number > 0 s")
        if self.mode not in MODES:
            raise ValueError(f"mode = {self.mode!r} is not allowed: use one of {list(MODES)}")
        if not (math.isfinite(self.k_heating) and self.k_heating > 0):
            raise ValueError(f"k_heating = {self.k_heating!r} is not allowed: must be a "
                             "finite number > 0")

    @property
    def heat_scale(self) -> float:
        """k / k_paper. The NLP evaluates the Sutton–Graves heat rate with the paper's
        k; q̇ and the heat load are exactly proportional to k."""
        return self.k_heating / K_SUTTON_GRAVES_PAPER

    def nlp_limits(self) -> Limits:
        """The design limits as the NLP sees them: the heat-rate and heat-load limits
        divided by :attr:`heat_scale` (the NLP's heat rate uses the paper's k)."""
        scale = self.heat_scale
        if scale == 1.0:
            return self.limits
        heat, load = self.limits.heat_rate_w_cm2, self.limits.heat_load_kj_cm2
        return dataclasses.replace(
            self.limits,
            heat_rate_w_cm2=None if heat is None else float(heat) / scale,
            heat_load_kj_cm2=None if load is None else float(load) / scale,
        )

    def at_mass(self, mass_kg: float) -> SkipProblem:
        """The same problem flown with the entry mass ``mass_kg``."""
        return dataclasses.replace(self, vehicle=dataclasses.replace(self.vehicle,
                                                                     mass_kg=mass_kg))


__all__ = ["SizedMass", "SkipProblem"]
