r"""The Betts benchmark vehicles and planets: fixed drag polars, ft-slug-s units.

:class:`DragPolar` is the base of fixed lift/drag polars with one control (they
implement the :class:`~tradespace.model.vehicle.Vehicle` interface, like the morphing
aeroshell); :class:`ShuttlePolar` (Betts Example 6.1, docs/validation.md §B) and
:class:`PlaneChangePolar` (the aeroassisted plane change, docs/validation.md §C)
are Betts' vehicles in SI, and :data:`BETTS_SHUTTLE_PLANET` /
:data:`BETTS_PLANE_CHANGE_PLANET` his non-rotating, inverse-square, exponential-
atmosphere Earths.

References
----------
.. [1] Betts, J. T., *Practical Methods for Optimal Control and Estimation Using
   Nonlinear Programming*, 2nd ed., SIAM, 2010, Example 6.1 (Space Shuttle
   maximum crossrange) and the aeroassisted plane change problem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# the aeroshell's input checks, shared so both vehicle families report alike
from ..model.aero import _bounds, _components, _nonnegative, _positive
from ..model.constants import DEG, Planet
from ..model.validation import check_finite
from ..model.vehicle import AeroCoefficients

__all__ = [
    "BETTS_NOSE_RADIUS_M", "BETTS_PLANE_CHANGE_PLANET", "BETTS_SHUTTLE_PLANET", "FT_M",
    "G0_FT_S2", "LBF_N", "SLUG_FT3_KG_M3", "SLUG_KG", "DragPolar", "PlaneChangePolar",
    "ShuttlePolar", "betts_planet",
]


class DragPolar:
    r"""Base of fixed lift/drag polars with one control x: C_L(x), C_D(x), C_Y = 0.

    Subclasses are frozen dataclasses with fields ``mass_kg``, ``reference_area_m2``,
    ``nose_radius_m`` and ``control_bounds_1`` (the one control's (low, high)), and
    implement :meth:`lift_drag` and the class attributes ``CONTROL_NAME``,
    ``CONTROL_SCALE`` and ``NAME``.
    """

    CONTROL_NAME = "x"
    CONTROL_SCALE = 1.0
    NAME = "drag polar"

    def _validate_common(self):
        set_ = object.__setattr__
        set_(self, "mass_kg", _positive("mass_kg", self.mass_kg, "kg"))
        set_(
            self,
            "reference_area_m2",
            _positive("reference_area_m2", self.reference_area_m2, "m^2"),
        )
        set_(self, "nose_radius_m", _nonnegative("nose_radius_m", self.nose_radius_m, "m"))

    def lift_drag(self, x):
        """(C_L, C_D) at control x."""
        raise NotImplementedError

    @property
    def name(self) -> str:
        return self.NAME

    @property
    def control_names(self) -> tuple[str, ...]:
        return (self.CONTROL_NAME,)

    @property
    def control_bounds(self) -> tuple[tuple[float, float], ...]:
        return (tuple(self.control_bounds_1),)

    @property
    def control_scale(self) -> tuple[float, ...]:
        return (self.CONTROL_SCALE,)

    def coefficients(self, controls) -> AeroCoefficients:
        """(C_D, C_Y = 0, C_L, S [m²]) for the one-element control tuple."""
        (x,) = _components(controls, 1, type(self).__name__)
        cl, cd = self.lift_drag(x)
        return AeroCoefficients(cd, 0.0 * x, cl, self.reference_area_m2)

    def lift_to_drag(self, x):
        cl, cd = self.lift_drag(x)
        return cl / cd


# --- units (exact definitions) --------------------------------------------------------
FT_M = 0.3048
SLUG_KG = 14.593902937
LBF_N = 4.4482216152605
SLUG_FT3_KG_M3 = SLUG_KG / FT_M**3
#: Standard gravity in ft/s², used by Betts to turn weight [lb] into mass [slug].
G0_FT_S2 = 32.174

# --- Betts Example 6.1 (Space Shuttle max crossrange), ft-slug-s (docs/validation.md §B) ---
SHUTTLE_WEIGHT_LB = 203000.0
SHUTTLE_MASS_SLUG = SHUTTLE_WEIGHT_LB / G0_FT_S2
SHUTTLE_S_FT2 = 2690.0
SHUTTLE_MU_FT3_S2 = 0.14076539e17
SHUTTLE_RE_FT = 20902900.0
SHUTTLE_RHO0_SLUG_FT3 = 0.002378
SHUTTLE_HR_FT = 23800.0

# --- Betts aeroassisted plane change (docs/validation.md §C) -------------------------------
PLANE_CHANGE_MASS_SLUG = 331.5
PLANE_CHANGE_S_FT2 = 125.84
PLANE_CHANGE_MU_FT3_S2 = 1.40895e16
PLANE_CHANGE_RE_FT = 2.092643e7
PLANE_CHANGE_RHO_100K_SLUG_FT3 = 3.3195e-5  # density at h = 1e5 ft
PLANE_CHANGE_H_FT = 24138.8
#: ρ(h) = 3.3195e-5 exp(−(h − 1e5)/24138.8) = ρ_SL exp(−h/H) with this ρ_SL [slug/ft³].
PLANE_CHANGE_RHO_SL_SLUG_FT3 = PLANE_CHANGE_RHO_100K_SLUG_FT3 * math.exp(1e5 / PLANE_CHANGE_H_FT)

#: Nominal nose radius for the Betts vehicles: 1 ft, the reference-sphere radius of the
#: Chapman-type heat-rate correlations in Betts' heating limits. Betts' problems do not
#: use it; it only enters our own Sutton-Graves metrics [m].
BETTS_NOSE_RADIUS_M = 1.0 * FT_M


@dataclass(frozen=True)
class ShuttlePolar(DragPolar):
    r"""Space Shuttle hypersonic polar of Betts Example 6.1, in SI (docs/validation.md §B).

    C_L = a0 + a1 α̂, C_D = b0 + b1 α̂ + b2 α̂², α̂ = α in degrees; control α [rad].

    Parameters
    ----------
    a0, a1, b0, b1, b2 : float
        Betts' coefficients (per degree) [-].
    mass_kg : float
        203000 lb / 32.174 ft/s² = 6309.44 slug = 92 079 kg.
    reference_area_m2 : float
        2690 ft² = 249.91 m².
    nose_radius_m : float
        Nominal 1 ft (:data:`BETTS_NOSE_RADIUS_M`); not part of Betts' problem.
    control_bounds_1 : (float, float)
        α bounds [rad], Betts: ±90°.
    """

    a0: float = -0.20704
    a1: float = 0.029244
    b0: float = 0.07854
    b1: float = -0.61592e-2
    b2: float = 0.621408e-3
    mass_kg: float = SHUTTLE_MASS_SLUG * SLUG_KG
    reference_area_m2: float = SHUTTLE_S_FT2 * FT_M**2
    nose_radius_m: float = BETTS_NOSE_RADIUS_M
    control_bounds_1: tuple[float, float] = (-90.0 * DEG, 90.0 * DEG)

    CONTROL_NAME = "alpha"
    CONTROL_SCALE = 0.3  # [rad], about the max-L/D α of 17.4°
    NAME = "Space Shuttle polar (Betts Ex. 6.1)"

    def __post_init__(self):
        self._validate_common()
        for f in ("a0", "a1", "b0", "b1", "b2"):
            object.__setattr__(self, f, check_finite(f, getattr(self, f)))
        object.__setattr__(
            self,
            "control_bounds_1",
            _bounds("control_bounds_1", self.control_bounds_1, -0.5 * math.pi, 0.5 * math.pi, "rad"),
        )

    def lift_drag(self, alpha):
        """(C_L, C_D) at α [rad] (Betts' polar in α̂ = α [deg])."""
        a = alpha / DEG
        return self.a0 + self.a1 * a, self.b0 + (self.b1 + self.b2 * a) * a

    def alpha_max_lift_to_drag(self) -> float:
        """α [rad] of maximum L/D: the root of a1 b2 α̂² + 2 a0 b2 α̂ − (a1 b0 − a0 b1) = 0."""
        qa = self.a1 * self.b2
        qb = 2.0 * self.a0 * self.b2
        qc = -(self.a1 * self.b0 - self.a0 * self.b1)
        a_hat = (-qb + math.sqrt(qb * qb - 4.0 * qa * qc)) / (2.0 * qa)
        return a_hat * DEG

    def default_controls(self) -> tuple[float, ...]:
        """α at maximum L/D (17.39°, L/D = 1.892)."""
        return (self.alpha_max_lift_to_drag(),)


@dataclass(frozen=True)
class PlaneChangePolar(DragPolar):
    r"""Betts' aeroassisted plane change vehicle, in SI (docs/validation.md §C).

    C_D = C_D0 (1 + λ²), C_L = λ √(C_D0/k), control λ (normalised lift) [-] ∈ [0, 2];
    (L/D)max = 1/(2√(k C_D0)) = 2.3623 at λ = 1.

    Parameters
    ----------
    cd0 : float
        Zero-lift drag coefficient C_D0 [-], 0.032.
    k : float
        Induced-drag factor [-], 1.4 (C_D = C_D0 + k C_L²).
    mass_kg : float
        331.5 slug = 4837.9 kg.
    reference_area_m2 : float
        125.84 ft² = 11.691 m².
    nose_radius_m : float
        Nominal 1 ft (:data:`BETTS_NOSE_RADIUS_M`): Betts' heat-rate limit
        17600 √(ρ/ρ_s)(v/v_s)^3.15 is Chapman's formula for a 1 ft sphere.
    control_bounds_1 : (float, float)
        λ bounds [-], Betts: [0, 2].
    """

    cd0: float = 0.032
    k: float = 1.4
    mass_kg: float = PLANE_CHANGE_MASS_SLUG * SLUG_KG
    reference_area_m2: float = PLANE_CHANGE_S_FT2 * FT_M**2
    nose_radius_m: float = BETTS_NOSE_RADIUS_M
    control_bounds_1: tuple[float, float] = (0.0, 2.0)

    CONTROL_NAME = "lift"
    CONTROL_SCALE = 1.0
    NAME = "aeroassisted plane change polar (Betts)"

    def __post_init__(self):
        self._validate_common()
        object.__setattr__(self, "cd0", _positive("cd0", self.cd0, "-"))
        object.__setattr__(self, "k", _positive("k", self.k, "-"))
        object.__setattr__(
            self,
            "control_bounds_1",
            _bounds("control_bounds_1", self.control_bounds_1, -10.0, 10.0, "-"),
        )

    def lift_drag(self, lam):
        """(C_L, C_D) at normalised lift λ [-]."""
        return lam * math.sqrt(self.cd0 / self.k), self.cd0 * (1.0 + lam * lam)

    def max_lift_to_drag(self) -> float:
        """(L/D)max = 1/(2√(k C_D0)), at λ = 1."""
        return 0.5 / math.sqrt(self.k * self.cd0)

    def default_controls(self) -> tuple[float, ...]:
        """λ = 1 (maximum L/D)."""
        return (1.0,)


# --------------------------------------------------------------------------------------
# Betts planets (non-rotating, inverse-square gravity μ/r²)
# --------------------------------------------------------------------------------------


def betts_planet(mu_ft3_s2, re_ft, rho_sl_slug_ft3, h_ft, name) -> Planet:
    """A Betts Earth from his ft-slug-s constants: ω = 0, g_sl = μ/R² (so gravity is
    μ/r²), ρ = ρ_SL exp(−h/H)."""
    mu = mu_ft3_s2 * FT_M**3
    radius = re_ft * FT_M
    return Planet(
        radius=radius,
        mu=mu,
        omega=0.0,
        rho_sl=rho_sl_slug_ft3 * SLUG_FT3_KG_M3,
        g_sl=mu / radius**2,  # so that g_sl (R/r)² = μ/r², Betts' gravity
        scale_height=h_ft * FT_M,
        name=name,
    )


#: Betts Example 6.1 Earth: μ = 0.14076539e17 ft³/s², Re = 20902900 ft,
#: ρ = 0.002378 exp(−h/23800 ft) slug/ft³, ω = 0.
BETTS_SHUTTLE_PLANET = betts_planet(
    SHUTTLE_MU_FT3_S2, SHUTTLE_RE_FT, SHUTTLE_RHO0_SLUG_FT3, SHUTTLE_HR_FT,
    "Earth (Betts Ex. 6.1, shuttle crossrange)",
)
#: Betts plane-change Earth: μ = 1.40895e16 ft³/s², Re = 2.092643e7 ft,
#: ρ = 3.3195e-5 exp(−(h − 1e5)/24138.8) slug/ft³, ω = 0.
BETTS_PLANE_CHANGE_PLANET = betts_planet(
    PLANE_CHANGE_MU_FT3_S2, PLANE_CHANGE_RE_FT, PLANE_CHANGE_RHO_SL_SLUG_FT3,
    PLANE_CHANGE_H_FT, "Earth (Betts aeroassisted plane change)",
)
