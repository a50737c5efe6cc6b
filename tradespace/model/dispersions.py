"""Dispersions of a Monte Carlo of the skip: one dispersed case, drawn reproducibly,
and the truth model it defines (docs/model.md, "Dispersions and closed-loop guidance").

:class:`Dispersions` is the study's ``[dispersions]`` section: the number of cases per
design, the seed and the standard deviations of what is dispersed. Case ``index`` is
drawn from ``numpy.random.default_rng([seed, index])`` and from nothing else, in a fixed
order of draws whatever the sigmas are, so a case is the same bit for bit whichever
worker draws it, in whichever order, and a resumed study draws the cases it has not
flown yet without drawing the others.

What a case disperses:

- the density: one factor over the whole skip, log-normal (log factor ~ N(0, σ_b²)),
  times an altitude-correlated perturbation exp(δ(h)), δ a first-order Gauss–Markov
  process in altitude with standard deviation σ_p and correlation length L
  (corr δ(h), δ(h + Δh) = exp(−|Δh|/L)), drawn on the fixed grid
  :data:`PERTURBATION_GRID_KM` and interpolated between its points by the not-a-knot
  cubic spline through them (smooth, so an adaptive integrator takes no extra steps at
  the grid points; held at its end values outside the grid). For small σ_p, δ is the
  relative perturbation;
- the entry flight-path angle and speed: offsets ~ N(0, σ²) added to the nominal plan's
  entry state;
- the lift and drag coefficients: factors 1 + N(0, σ²) on C_L and C_D.

Numeric evaluation here (floats, numpy arrays); the truth integration of
:mod:`tradespace.ocp.guidance` writes the same density in CasADi arithmetic (CasADi's
not-a-knot B-spline interpolant, the same spline).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import interpolate

from . import backend as B
from .atmosphere import Exponential
from .constants import DEG, Planet
from .validation import InputError, check_int, check_range

#: The altitudes [km] the density perturbation is drawn on: 0–200 km every 1 km (the
#: skip dips to 40–70 km and leaves at the 130 km interface).
PERTURBATION_GRID_KM = tuple(float(z) for z in np.arange(0.0, 201.0, 1.0))

#: Allowed ranges of the sigmas (a factor 1 + N(0, σ²) stays positive to 4σ at 0.25).
SIGMA_RANGES = {
    "density_bias_sigma": (0.0, 1.0),
    "density_perturbation_sigma": (0.0, 1.0),
    "entry_fpa_sigma_deg": (0.0, 5.0),
    "entry_speed_sigma_mps": (0.0, 500.0),
    "lift_sigma": (0.0, 0.25),
    "drag_sigma": (0.0, 0.25),
}
#: Allowed correlation length of the density perturbation [km].
CORRELATION_RANGE_KM = (0.1, 1000.0)


def gauss_markov(z: np.ndarray, step_km: float, sigma: float, correlation_km: float) -> np.ndarray:
    """A first-order Gauss–Markov sequence on an even grid of spacing ``step_km`` from the
    standard normal draws ``z``: δ_0 = σ z_0, δ_{j+1} = a δ_j + σ √(1 − a²) z_{j+1},
    a = exp(−step/L). Stationary: every δ_j has standard deviation σ."""
    a = math.exp(-step_km / correlation_km)
    b = math.sqrt(1.0 - a * a)
    out = np.empty(z.size)
    out[0] = z[0]
    for j in range(1, z.size):
        out[j] = a * out[j - 1] + b * z[j]
    return sigma * out


@functools.lru_cache(maxsize=64)
def _spline(grid_km: tuple, values: tuple):
    return interpolate.make_interp_spline(np.asarray(grid_km), np.asarray(values), k=3)


@dataclass(frozen=True)
class DispersedAtmosphere:
    """The nominal atmosphere (exponential or tabulated, evaluated on its exact table)
    times ``factor`` · exp(δ(h)), δ the not-a-knot cubic spline through ``perturbation``
    on ``grid_km``, held at its end values outside the grid."""

    nominal: object
    factor: float
    grid_km: tuple
    perturbation: tuple

    name = "dispersed"

    def density(self, h, exact: bool = True):
        if B.is_casadi(h):
            raise TypeError("the dispersed atmosphere is evaluated on floats only (the "
                            "truth model is not part of an NLP)")
        rho = self.nominal.density(h, exact=True)
        z = np.clip(np.asarray(h, float) / 1e3, self.grid_km[0], self.grid_km[-1])
        delta = _spline(self.grid_km, self.perturbation)(z)
        out = rho * self.factor * np.exp(delta)
        return float(out) if np.ndim(out) == 0 else out

    def params(self) -> dict:
        return {}


@dataclass(frozen=True)
class DispersedVehicle:
    """A vehicle whose C_L and C_D are those of ``vehicle`` times the two factors; every
    other attribute (mass, nose radius, controls) is the vehicle's own."""

    vehicle: object
    lift_factor: float
    drag_factor: float

    def __getattr__(self, name):
        if name in ("vehicle", "lift_factor", "drag_factor"):
            raise AttributeError(name)
        return getattr(self.vehicle, name)

    def coefficients(self, controls):
        c = self.vehicle.coefficients(controls)
        return c._replace(CL=c.CL * self.lift_factor, CD=c.CD * self.drag_factor)


@dataclass(frozen=True)
class DispersedCase:
    """One dispersed case: the density factor and perturbation (on ``grid_km``), the
    entry offsets and the aerodynamic factors."""

    index: int
    density_factor: float
    density_perturbation: tuple
    entry_fpa_offset_deg: float
    entry_speed_offset_mps: float
    lift_factor: float
    drag_factor: float
    grid_km: tuple = field(default=PERTURBATION_GRID_KM, repr=False)

    @classmethod
    def nominal(cls, index: int = 0) -> DispersedCase:
        """No dispersion at all: factors 1, offsets 0."""
        return cls(index, 1.0, (0.0,) * len(PERTURBATION_GRID_KM), 0.0, 0.0, 1.0, 1.0)

    @property
    def is_nominal(self) -> bool:
        return (self.density_factor == 1.0 and not any(self.density_perturbation)
                and self.entry_fpa_offset_deg == 0.0 and self.entry_speed_offset_mps == 0.0
                and self.lift_factor == 1.0 and self.drag_factor == 1.0)

    def truth_planet(self, planet: Planet) -> Planet:
        """``planet`` with the dispersed atmosphere wrapping its own (eq. 15's
        exponential when it has none, else its model on the exact table)."""
        nominal = planet.atmosphere
        if nominal is None:
            nominal = Exponential(planet.rho_sl, planet.scale_height)
        return planet.replace(atmosphere=DispersedAtmosphere(
            nominal, float(self.density_factor), tuple(self.grid_km),
            tuple(self.density_perturbation)))

    def truth_vehicle(self, vehicle) -> DispersedVehicle:
        """``vehicle`` with C_L and C_D scaled by the case's factors."""
        return DispersedVehicle(vehicle, float(self.lift_factor), float(self.drag_factor))

    def entry_state(self, x0) -> np.ndarray:
        """The nominal entry state ``x0`` (r, θ, φ, V, γ, ψ) with the entry offsets."""
        x = np.array(x0, dtype=float)
        x[3] += self.entry_speed_offset_mps
        x[4] += self.entry_fpa_offset_deg * DEG
        return x


@dataclass(frozen=True)
class Dispersions:
    """The ``[dispersions]`` section of a study: ``n`` cases per design from ``seed``,
    and the sigmas of what is dispersed (module docstring). Validated on creation."""

    n: int = 200
    seed: int = 1
    density_bias_sigma: float = 0.0
    density_perturbation_sigma: float = 0.0
    density_correlation_km: float = 8.0
    entry_fpa_sigma_deg: float = 0.0
    entry_speed_sigma_mps: float = 0.0
    lift_sigma: float = 0.0
    drag_sigma: float = 0.0

    def __post_init__(self):
        check_int("dispersions.n", self.n, 1)
        check_int("dispersions.seed", self.seed, 0)
        for name, (lo, hi) in SIGMA_RANGES.items():
            check_range(f"dispersions.{name}", getattr(self, name), lo, hi)
        check_range("dispersions.density_correlation_km", self.density_correlation_km,
                    *CORRELATION_RANGE_KM, unit="km")

    def case(self, index: int) -> DispersedCase:
        """Case ``index`` (0 ≤ index < n), from ``default_rng([seed, index])`` only."""
        check_int("case index", index, 0)
        if index >= self.n:
            raise InputError("case index", index, f"must be an integer in [0, {self.n - 1}]")
        rng = np.random.default_rng([self.seed, index])
        grid = np.asarray(PERTURBATION_GRID_KM)
        # a fixed order of draws, whatever the sigmas
        z_bias, z_fpa, z_speed, z_lift, z_drag = rng.standard_normal(5)
        z_grid = rng.standard_normal(grid.size)
        delta = gauss_markov(z_grid, float(grid[1] - grid[0]), self.density_perturbation_sigma,
                             self.density_correlation_km)
        return DispersedCase(
            index=index,
            density_factor=float(math.exp(self.density_bias_sigma * z_bias)),
            density_perturbation=tuple(float(d) for d in delta),
            entry_fpa_offset_deg=float(self.entry_fpa_sigma_deg * z_fpa),
            entry_speed_offset_mps=float(self.entry_speed_sigma_mps * z_speed),
            lift_factor=float(1.0 + self.lift_sigma * z_lift),
            drag_factor=float(1.0 + self.drag_sigma * z_drag),
        )


__all__ = ["CORRELATION_RANGE_KM", "PERTURBATION_GRID_KM", "SIGMA_RANGES", "DispersedAtmosphere",
           "DispersedCase", "DispersedVehicle", "Dispersions", "gauss_markov"]
