"""Planet constants and the reference vehicle of the paper (Brown & Chou, Table 2).

All constants live here, in SI units; nothing in the equations of motion is
hard-coded. ``EARTH`` is the paper's Earth; ``EARTH.replace(omega=0.0)`` gives the
non-rotating Earth the Betts benchmarks need.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .validation import check_finite, check_positive, check_range


@dataclass(frozen=True)
class Planet:
    """A spherical, exponentially-stratified planet (paper eqs. (14)-(15)).

    Attributes
    ----------
    radius : float
        Equatorial radius R [m].
    mu : float
        Gravitational parameter μ [m^3/s^2].
    omega : float
        Rotation rate ω [rad/s]; 0 gives a non-rotating planet.
    rho_sl : float
        Density at the surface ρ_SL [kg/m^3].
    g_sl : float
        Gravity at the surface g_SL [m/s^2] (eq. 14: g = g_SL (R/r)^2).
    scale_height : float
        Density scale height H [m] (eq. 15: ρ = ρ_SL exp(-h/H)).
    name : str
        Label used in reports.
    atmosphere : model or None
        None: the exponential atmosphere of eq. (15) from ``rho_sl`` and
        ``scale_height``; else a model of :mod:`tradespace.model.atmosphere`
        (``US76()``, ``NRLMSIS(...)``) that gives the density instead.

    Note
    ----
    The paper's g_SL = 9.798 m/s² and μ = 3.986e14 m³/s² are not exactly
    consistent (μ/R² = 9.798 02); eq. (14) uses g_SL for gravity in the
    dynamics and μ only for circular speeds (eq. 26). We keep both as given.
    """

    radius: float = 6.378137e6
    mu: float = 3.986e14
    omega: float = 7.292e-5
    rho_sl: float = 1.225
    g_sl: float = 9.798
    scale_height: float = 8500.0
    name: str = "Earth (Brown & Chou Table 2)"
    atmosphere: object = None

    def __post_init__(self):
        for f in ("radius", "mu", "rho_sl", "g_sl", "scale_height"):
            check_positive(f"planet.{f}", getattr(self, f))
        check_finite("planet.omega", self.omega)
        check_range("planet.omega", self.omega, -1e-2, 1e-2)

    def replace(self, **changes) -> Planet:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


EARTH = Planet()

#: Entry and exit interface altitude of the paper [m].
INTERFACE_ALT_M = 130e3
#: Default parking-orbit altitude for the mission-level budget and the plane-change baseline [m].
PARKING_ALT_M = 500e3

#: Sutton-Graves constant used by the paper, eq. (29) [kg^0.5/m] (SI: q in W/m^2).
K_SUTTON_GRAVES_PAPER = 1.83e-4
#: Sutton & Graves (1971) own Earth-air constant [kg^0.5/m].
K_SUTTON_GRAVES_1971 = 1.7415e-4

#: Newtonian stagnation pressure coefficient (classical Newtonian).
CP_MAX_NEWTONIAN = 2.0


def cp_max_modified_newtonian(gamma: float = 1.4) -> float:
    """Stagnation-point C_p behind a normal shock for M → ∞ (modified Newtonian).

    From the Rayleigh pitot formula, p_02/p_∞ → [(γ+1)²/(4γ)]^(γ/(γ-1)) · 2γM²/(γ+1),
    so C_p,max = (p_02/p_∞ − 1)/(γM²/2) → [(γ+1)²/(4γ)]^(γ/(γ-1)) · 4/(γ+1).
    γ = 1.4 gives 1.83937 (Anderson, Hypersonic and High-Temperature Gas Dynamics,
    2nd ed., §3.3, eq. 3.16).
    """
    check_range("gamma", gamma, 1.0 + 1e-9, 5.0 / 3.0 + 1e-9)
    return ((gamma + 1.0) ** 2 / (4.0 * gamma)) ** (gamma / (gamma - 1.0)) * 4.0 / (gamma + 1.0)


CP_MAX_MODIFIED_GAMMA_1_4 = cp_max_modified_newtonian(1.4)

DEG = 0.017453292519943295  # π/180
