"""Skip-entry equations of motion over a rotating spherical planet (paper §III.B).

State x = (r, θ, φ, V, γ, ψ): radius [m], longitude θ [rad], latitude φ [rad],
Earth-relative speed V [m/s], flight-path angle γ [rad], heading ψ [rad]
(0 = east, positive toward north). Controls: the vehicle's aerodynamic controls
(see :mod:`tradespace.model.vehicle`) and the bank angle σ [rad].

All functions accept floats, numpy arrays or CasADi symbols (component-wise).

References
----------
.. [1] Brown, A. and Chou, G., "Design and Trajectory Optimization of a
   Shape-Morphing Aeroshell for Skip-Entry Orbital Inclination Change", eqs. (8)-(16).
.. [2] Vinh, N. X., Busemann, A. and Culp, R. D., *Hypersonic and Planetary Entry
   Flight Mechanics*, Univ. of Michigan Press, 1980, ch. 2 (the equations the paper
   extends with a side force).
"""

from __future__ import annotations

from typing import NamedTuple

from . import backend as B
from .constants import EARTH, Planet
from .vehicle import Vehicle

STATE_NAMES = ("r", "theta", "phi", "v", "gamma", "psi")
STATE_UNITS = ("m", "rad", "rad", "m/s", "rad", "rad")


def gravity(r, planet: Planet = EARTH):
    """Inverse-square gravity g(r) = g_SL (R/r)^2 [m/s^2] (paper eq. (14))."""
    return planet.g_sl * (planet.radius / r) ** 2


def density(h, planet: Planet = EARTH):
    """Density ρ(h) [kg/m^3] at altitude h [m]: the exponential atmosphere
    ρ_SL exp(-h/H) of eq. (15), or the planet's atmosphere model if it has one
    (:mod:`tradespace.model.atmosphere`)."""
    if planet.atmosphere is not None:
        return planet.atmosphere.density(h)
    return planet.rho_sl * B.exp(-h / planet.scale_height)


class Forces(NamedTuple):
    """Aerodynamic forces [N] and the dynamic pressure [Pa] they come from."""

    L: object
    D: object
    Y: object
    q: object


def aero_forces(x, controls, vehicle: Vehicle, planet: Planet = EARTH) -> Forces:
    """Lift, drag and side force L, D, Y = ½ρV² S C_(L,D,Y) (paper eq. (16))."""
    r, v = x[0], x[3]
    rho = density(r - planet.radius, planet)
    q = 0.5 * rho * v * v
    c = vehicle.coefficients(controls)
    qS = q * c.S
    return Forces(qS * c.CL, qS * c.CD, qS * c.CY, q)


def eom(x, controls, bank, vehicle: Vehicle, planet: Planet = EARTH):
    """Right-hand side dx/dt of paper eqs. (8)-(13), as a 6-tuple.

    Parameters
    ----------
    x : sequence of 6 scalars
        (r [m], θ [rad], φ [rad], V [m/s], γ [rad], ψ [rad]).
    controls : sequence
        The vehicle's aerodynamic controls (``vehicle.control_names``).
    bank : scalar
        Bank angle σ [rad]; positive σ turns the lift toward +ψ (north for ψ = 0).
    vehicle, planet
        Vehicle model and planet constants (ω may be 0).
    """
    r, _theta, phi, v, gam, psi = x
    w = planet.omega
    F = aero_forces(x, controls, vehicle, planet)
    m = vehicle.mass_kg
    g = gravity(r, planet)
    sg, cg = B.sin(gam), B.cos(gam)
    sp, cp = B.sin(phi), B.cos(phi)
    ss, cs = B.sin(psi), B.cos(psi)
    sb, cb = B.sin(bank), B.cos(bank)
    tp = sp / cp
    tg = sg / cg

    r_dot = v * sg  # (8)
    theta_dot = v * cg * cs / (r * cp)  # (9)
    phi_dot = v * cg * ss / r  # (10)
    v_dot = -F.D / m - g * sg + r * w * w * cp * (cp * sg - sp * ss * cg)  # (11)
    gamma_dot = (
        F.L / m * cb
        + F.Y / m * sb
        - g * cg
        + v * v / r * cg
        + 2.0 * v * w * cp * cs
        + r * w * w * cp * (cp * cg + sp * ss * sg)
    ) / v  # (12)
    psi_dot = (
        F.L / m * sb / cg
        - F.Y / m * cb / cg
        - v * v / r * cg * cs * tp
        + 2.0 * v * w * (ss * cp * tg - sp)
        - r * w * w * sp * cp * cs / cg
    ) / v  # (13)
    return (r_dot, theta_dot, phi_dot, v_dot, gamma_dot, psi_dot)
