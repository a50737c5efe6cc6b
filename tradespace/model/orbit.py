"""Frames, inclination and impulsive ΔV at the atmospheric interface (paper §III.C).

The entry and exit states of a skip are given in the planet-fixed, rotating
variables of the equations of motion, x = (r, θ, φ, V, γ, ψ) (see
:mod:`tradespace.model.dynamics`). This module converts them to the Earth-centred
inertial frame (eqs. (17)-(22)), computes the orbital inclination (eqs. (23)-(24))
and the impulsive ΔV budgets:

* the paper's *interface* budget (eqs. (25)-(27)): the ΔV between the state at the
  130 km interface and the circular velocity in the same plane at the same radius;
* a *mission* budget (docs/model.md §5, beyond the paper): de-orbit from, and return
  to, a circular parking orbit (default 500 km) along coasting conics;
* the propulsive baseline, a pure plane change ΔV = 2 V_c sin(Δi/2).

Vectors are tuples of three components and every function written with
:mod:`tradespace.model.backend` accepts floats, numpy arrays (vectorised over samples)
or CasADi symbols alike. The exceptions are :func:`mission_dv` and
:func:`mission_dv_eci`, which branch on the values and are for post-processing only.

Frames
------
ECF : x through (θ = 0, φ = 0), z along the spin axis (eq. (17)).
ENU : local east, north, up at (θ, φ) (eq. (18)); ψ is measured from east toward
    north, γ from the local horizontal, positive up.
ECI : ECF rotated about z by Θ = Θ_GMST + ω t with Θ_GMST = 0, so the frames
    coincide at t = 0 (eqs. (20)-(22)).
LVLH (RSW) : radial R̂ = r/|r|, cross-track Ŵ = h/|h|, along-track Ŝ = Ŵ × R̂
    (Vallado's RSW frame).

References
----------
.. [1] Brown, A. and Chou, G., "Design and Trajectory Optimization of a
   Shape-Morphing Aeroshell for Skip-Entry Orbital Inclination Change",
   eqs. (17)-(27).
.. [2] Vallado, D. A., *Fundamentals of Astrodynamics and Applications*, 4th ed.,
   Microcosm Press, 2013: §2.5 (r, v → orbital elements, i = acos(h_z/|h|)),
   §3.3 (ECEF/ECI and topocentric frames), §3.4 (RSW frame), §6.3 (Hohmann
   transfer), §6.4 (plane changes, ΔV = 2 V sin(Δi/2)).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from . import backend as B
from .constants import EARTH, PARKING_ALT_M, Planet

# --- frames (eqs. (17)-(22)) ----------------------------------------------------------


def ecf_position(r, theta, phi):
    """Planet-fixed position from spherical coordinates (paper eq. (17)).

    Parameters
    ----------
    r : numeric
        Radius [m].
    theta, phi : numeric
        Longitude and latitude [rad].

    Returns
    -------
    tuple of 3 numeric
        r_ECF = (r cφ cθ, r cφ sθ, r sφ) [m].
    """
    cp = B.cos(phi)
    return (r * cp * B.cos(theta), r * cp * B.sin(theta), r * B.sin(phi))


def enu_velocity(v, gamma, psi):
    """Earth-relative velocity in local east-north-up components (paper eq. (18)).

    Parameters
    ----------
    v : numeric
        Earth-relative speed V_R [m/s].
    gamma : numeric
        Flight-path angle [rad], positive up.
    psi : numeric
        Heading [rad], 0 = east, positive toward north.

    Returns
    -------
    tuple of 3 numeric
        (v cγ cψ, v cγ sψ, v sγ) [m/s].
    """
    cg = B.cos(gamma)
    return (v * cg * B.cos(psi), v * cg * B.sin(psi), v * B.sin(gamma))


def enu_to_ecf(v_enu, theta, phi):
    """Rotate an east-north-up vector at (θ, φ) into the planet-fixed frame (eq. (19)).

    The columns of the paper's matrix are the unit vectors ê = (−sθ, cθ, 0),
    n̂ = (−sφ cθ, −sφ sθ, cφ), û = (cφ cθ, cφ sθ, sφ) (Vallado §3.3, SEZ/ENU).
    """
    e, n, u = v_enu
    st, ct = B.sin(theta), B.cos(theta)
    sp, cp = B.sin(phi), B.cos(phi)
    return (
        -st * e - sp * ct * n + cp * ct * u,
        ct * e - sp * st * n + cp * st * u,
        cp * n + sp * u,
    )


def ecf_to_enu(v_ecf, theta, phi):
    """Inverse (transpose) of :func:`enu_to_ecf`."""
    x, y, z = v_ecf
    st, ct = B.sin(theta), B.cos(theta)
    sp, cp = B.sin(phi), B.cos(phi)
    return (
        -st * x + ct * y,
        -sp * ct * x - sp * st * y + cp * z,
        cp * ct * x + cp * st * y + sp * z,
    )


def rot_z(big_theta, vec):
    """R_z(Θ) · vec, a right-handed rotation by Θ [rad] about z (paper eq. (20))."""
    c, s = B.cos(big_theta), B.sin(big_theta)
    return (c * vec[0] - s * vec[1], s * vec[0] + c * vec[1], vec[2])


def earth_rotation_angle(t, planet: Planet = EARTH):
    """Θ = Θ_GMST + ω t with Θ_GMST = 0 (the paper's assumption), t [s] → [rad]."""
    return planet.omega * t


def state_to_eci(x, t, planet: Planet = EARTH):
    """Inertial position and velocity of a rotating-frame state (paper eqs. (17)-(22)).

    Parameters
    ----------
    x : sequence of 6 numeric
        (r [m], θ [rad], φ [rad], V_R [m/s], γ [rad], ψ [rad]), V_R Earth-relative.
    t : numeric
        Time since the ECF and ECI frames coincided (GMST = 0) [s]; the paper uses
        t = 0 at entry and t = T_elapsed at exit.
    planet : Planet
        Supplies ω.

    Returns
    -------
    (r_eci, v_eci) : two 3-tuples [m], [m/s]
        r_ECI = R_z(Θ) r_ECF and v_ECI = R_z(Θ)(v_ECF + ω × r_ECF), Θ = ω t.
    """
    r_ecf = ecf_position(x[0], x[1], x[2])
    v_ecf = enu_to_ecf(enu_velocity(x[3], x[4], x[5]), x[1], x[2])
    w = planet.omega
    # ω × r with ω = (0, 0, ω)
    v_in_ecf = (v_ecf[0] - w * r_ecf[1], v_ecf[1] + w * r_ecf[0], v_ecf[2])
    big_theta = earth_rotation_angle(t, planet)
    return rot_z(big_theta, r_ecf), rot_z(big_theta, v_in_ecf)


def eci_to_state(r_eci, v_eci, t, planet: Planet = EARTH):
    """Inverse of :func:`state_to_eci`: the rotating-frame state (r, θ, φ, V_R, γ, ψ).

    Angles come from atan2, so θ, ψ ∈ (−π, π] and φ, γ ∈ [−π/2, π/2].
    """
    big_theta = earth_rotation_angle(t, planet)
    r_ecf = rot_z(-big_theta, r_eci)
    v_in_ecf = rot_z(-big_theta, v_eci)
    w = planet.omega
    v_ecf = (v_in_ecf[0] + w * r_ecf[1], v_in_ecf[1] - w * r_ecf[0], v_in_ecf[2])
    rho_xy = B.sqrt(r_ecf[0] * r_ecf[0] + r_ecf[1] * r_ecf[1])
    r = B.norm(r_ecf)
    theta = B.arctan2(r_ecf[1], r_ecf[0])
    phi = B.arctan2(r_ecf[2], rho_xy)
    e, n, u = ecf_to_enu(v_ecf, theta, phi)
    v_h = B.sqrt(e * e + n * n)
    v = B.sqrt(v_h * v_h + u * u)
    return (r, theta, phi, v, B.arctan2(u, v_h), B.arctan2(n, e))


# --- inclination (eqs. (23)-(24)) -----------------------------------------------------


def angular_momentum(r_eci, v_eci):
    """Specific angular momentum h = r × v [m^2/s] (paper eq. (23))."""
    return B.cross(r_eci, v_eci)


def cos_inclination(r_eci, v_eci):
    """cos i = h_z / |h| [-] — the smooth form for the optimizer.

    The inclination itself has an infinite derivative at i = 0 (d acos(c)/dc → ∞ as
    c → 1; equivalently √(h_x² + h_y²) is not differentiable at h_x = h_y = 0), and
    the paper's entry state (equator, ψ = 0, east-bound) is exactly at i = 0. h_z/|h|
    is smooth wherever h ≠ 0, so an optimal-control layer that needs "Δi = target"
    with i_0 = 0 should impose ``cos_inclination(r_f, v_f) == cos(target)``. Its
    gradient vanishes as the target → 0 (or → 180°), where the constraint degenerates:
    for small targets prefer a heading target (the paper's way).
    """
    h = angular_momentum(r_eci, v_eci)
    return h[2] / B.norm(h)


def inclination(r_eci, v_eci):
    """Orbital inclination i ∈ [0, π] [rad] (paper eq. (24); Vallado §2.5).

    Evaluated as atan2(√(h_x² + h_y²), h_z), which equals eq. (24)'s
    acos(h_z/|h|) exactly but cannot return NaN when rounding makes |h_z|/|h|
    exceed 1 at i ≈ 0 or 180°. Both forms are non-differentiable at i = 0: inside
    an NLP use :func:`cos_inclination`.
    """
    h = angular_momentum(r_eci, v_eci)
    return B.arctan2(B.sqrt(h[0] * h[0] + h[1] * h[1]), h[2])


def inclination_acos(r_eci, v_eci):
    """Eq. (24) as printed, i = acos(h_z/|h|) [rad] (for comparison with the paper)."""
    return B.arccos(cos_inclination(r_eci, v_eci))


# --- circular reference and interface ΔV (eqs. (25)-(27)) ------------------------------


def circular_speed(radius, planet: Planet = EARTH):
    """Circular orbital speed √(μ/r) [m/s] at radius [m] (paper eq. (26))."""
    return B.sqrt(planet.mu / radius)


def circular_velocity_direction(r_eci, v_eci):
    """Unit vector of the circular velocity in the plane of (r, v) (paper eq. (25)).

    v̂_circ = (h × r)/|h × r|: horizontal, in the orbit plane, in the direction of
    motion (h × r = r² v − (r·v) r is the horizontal part of v scaled by r²).
    """
    h = angular_momentum(r_eci, v_eci)
    hxr = B.cross(h, r_eci)
    return B.scale(1.0 / B.norm(hxr), hxr)


def dv_to_circular_squared(r_eci, v_eci, planet: Planet = EARTH):
    """|v − V_c v̂_c|² [m^2/s^2]: eq. (27) squared, the smooth form the cost (28) uses."""
    vc = circular_speed(B.norm(r_eci), planet)
    d = B.sub(v_eci, B.scale(vc, circular_velocity_direction(r_eci, v_eci)))
    return B.dot(d, d)


def dv_to_circular(r_eci, v_eci, planet: Planet = EARTH):
    """Impulsive ΔV between (r, v) and the circular orbit through r in the same plane.

    ΔV = |v − V_c v̂_c| [m/s], V_c = √(μ/|r|) (paper eqs. (25)-(27)). This is
    ΔV_deorbit when applied to the entry state and ΔV_recirc for the exit state.
    The norm is not differentiable where ΔV = 0; optimise
    :func:`dv_to_circular_squared` instead.
    """
    return B.sqrt(dv_to_circular_squared(r_eci, v_eci, planet))


def dv_deorbit(r_eci, v_eci, planet: Planet = EARTH):
    """ΔV_deorbit of eq. (27) [m/s] for the inertial entry state (see :func:`dv_to_circular`)."""
    return dv_to_circular(r_eci, v_eci, planet)


def dv_recirc(r_eci, v_eci, planet: Planet = EARTH):
    """ΔV_recirc of eq. (27) [m/s] for the inertial exit state (see :func:`dv_to_circular`)."""
    return dv_to_circular(r_eci, v_eci, planet)


class InterfaceDV(NamedTuple):
    """The paper's interface budget (eqs. (21)-(27)); angles [rad], ΔV [m/s].

    ``if_`` is the final inclination (``if`` is a Python keyword).
    """

    i0: object
    if_: object
    delta_i: object
    dv_deorbit: object
    dv_recirc: object
    dv_total: object


def interface_dv(x0, t0, xf, tf, planet: Planet = EARTH) -> InterfaceDV:
    """Inclinations and ΔV at the entry and exit interface (paper §III.C).

    Parameters
    ----------
    x0, xf : sequence of 6 numeric
        Rotating-frame entry and exit states (r, θ, φ, V_R, γ, ψ).
    t0, tf : numeric
        Their times [s] measured from GMST = 0 (the paper: t0 = 0, tf = T_elapsed).
    planet : Planet

    Returns
    -------
    InterfaceDV
        i0, if_ (eq. (24)), Δi = |i_f − i_0|, ΔV_deorbit, ΔV_recirc (eq. (27)) and
        their sum. Δi uses abs() and i uses a square root, so this is for reporting;
        inside the NLP use :func:`cos_inclination` and :func:`dv_to_circular_squared`.
    """
    r0, v0 = state_to_eci(x0, t0, planet)
    rf, vf = state_to_eci(xf, tf, planet)
    i0 = inclination(r0, v0)
    i_f = inclination(rf, vf)
    d0 = dv_deorbit(r0, v0, planet)
    df = dv_recirc(rf, vf, planet)
    return InterfaceDV(i0, i_f, abs(i_f - i0), d0, df, d0 + df)


def plane_change_dv(delta_i, altitude=PARKING_ALT_M, planet: Planet = EARTH):
    """Single-impulse pure plane change in a circular orbit, 2 V_c sin(Δi/2) [m/s].

    Parameters
    ----------
    delta_i : numeric
        Plane-change angle [rad].
    altitude : numeric
        Altitude of the circular orbit above planet.radius [m]; always report it
        (the paper quotes 500 km; 130 km is the interface). Default 500 km.

    References: Vallado §6.4 (eq. 6-27 in the 4th ed.); paper §IV, "ΔV_i = 2V sin(Δi/2)".
    """
    return 2.0 * circular_speed(planet.radius + altitude, planet) * B.sin(0.5 * delta_i)


# --- mission-level budget (docs/model.md §5, beyond the paper) -------------------------


class MissionDV(NamedTuple):
    """Mission ΔV budget from and back to a circular parking orbit [m/s].

    ``feasible`` is False (and the ΔV fields NaN) when a coasting conic cannot
    connect the parking orbit and the interface state; ``reason`` says why.
    """

    dv_deorbit: float
    dv_exit_raise: float
    dv_circularize: float
    dv_total: float
    feasible: bool
    reason: str


def _conic(r_vec, v_vec, mu):
    """(energy ε [m²/s²], |h| [m²/s], radius [m], speed [m/s], apoapsis radius [m])."""
    r = math.sqrt(sum(c * c for c in r_vec))
    v2 = sum(c * c for c in v_vec)
    h = B.cross(r_vec, v_vec)
    h_mag = math.sqrt(sum(c * c for c in h))
    eps = 0.5 * v2 - mu / r
    if eps >= 0.0:
        r_apo = math.inf  # parabola or hyperbola: reaches every radius
    else:
        a = -mu / (2.0 * eps)
        e = math.sqrt(max(0.0, 1.0 + 2.0 * eps * h_mag * h_mag / (mu * mu)))
        r_apo = a * (1.0 + e)
    return eps, h_mag, r, math.sqrt(v2), r_apo


def _dv_circular_at(eps, h_mag, r_c, mu):
    """ΔV between a conic (ε, h) where it crosses radius r_c and the circular orbit there.

    The conic's velocity at r_c has horizontal part h/r_c and radial part
    ±√(v² − (h/r_c)²) with v² = 2(ε + μ/r_c); the circular velocity is √(μ/r_c),
    horizontal, in the same plane. NaN if the conic does not reach r_c.
    """
    v2 = 2.0 * (eps + mu / r_c)
    v_h = h_mag / r_c
    v_r2 = v2 - v_h * v_h
    if v_r2 < -1e-9 * v2:  # tolerance for a conic that just touches r_c
        return math.nan
    return math.sqrt((v_h - math.sqrt(mu / r_c)) ** 2 + max(v_r2, 0.0))


def mission_dv_eci(
    r_entry, v_entry, r_exit, v_exit, planet: Planet = EARTH, parking_alt_m=PARKING_ALT_M
) -> MissionDV:
    """Mission ΔV budget for inertial interface states (docs/model.md §5).

    The vehicle starts and ends in circular parking orbits of radius
    r_p = R + ``parking_alt_m``. Two-body conics with μ = planet.mu connect them to
    the atmospheric interface; burns are impulsive (Vallado §6.3).

    Entry (one burn, ``dv_deorbit``)
        The coasting conic through the entry state (its energy ε and angular
        momentum h, in its own plane) is followed backward to where it crosses r_p;
        the de-orbit burn there takes the vehicle from the circular velocity √(μ/r_p)
        to the conic's velocity: ΔV = √((h/r_p − √(μ/r_p))² + v_r²), v_r the
        conic's radial speed at r_p. The initial parking orbit is assumed coplanar
        with the entry conic (for the paper's equatorial entry, the equatorial
        orbit) and phased so that the burn happens at the right place.
        If the conic's apoapsis is below r_p no single coasting arc reaches the
        entry state: infeasible.
    Exit (``dv_exit_raise`` + ``dv_circularize``)
        If the exit conic's apoapsis r_a is below r_p, a prograde burn at the exit
        interface (where the paper puts its re-circularisation burn) raises the
        apoapsis to exactly r_p, keeping the flight-path angle:
        v'² = 2μ(1/r − 1/r_p) / (1 − (r cos γ_i / r_p)²); the vehicle coasts to
        apoapsis and circularises with ΔV = √(μ/r_p) − h'/r_p.
        If r_a ≥ r_p no raise is needed; the vehicle circularises where it first
        crosses r_p, with the same vector ΔV as the de-orbit burn. The final
        parking orbit is in the exit conic's plane.

    Every burn lies in the plane of its conic, so the budget contains no plane
    change: compare it with :func:`plane_change_dv` at ``parking_alt_m``.
    Numeric scalars only (branches on values); not for use inside the NLP.

    Returns
    -------
    MissionDV
    """
    r_p = planet.radius + float(parking_alt_m)
    dv_d, why = _deorbit_burn(tuple(float(c) for c in r_entry),
                              tuple(float(c) for c in v_entry), r_p, planet)
    if why:
        return _infeasible(why)
    dv_raise, dv_c, why = _return_burns(tuple(float(c) for c in r_exit),
                                        tuple(float(c) for c in v_exit), r_p, planet.mu)
    if why:
        return _infeasible(why)
    return MissionDV(dv_d, dv_raise, dv_c, dv_d + dv_raise + dv_c, True, "")


def _infeasible(reason: str) -> MissionDV:
    nan = math.nan
    return MissionDV(nan, nan, nan, nan, False, reason)


def _deorbit_burn(r_entry, v_entry, r_p, planet: Planet) -> tuple[float, str]:
    """(ΔV [m/s], "") of the de-orbit burn from the circular orbit of radius r_p [m] onto
    the coasting conic through the entry state, or (NaN, why) if no conic arc does it."""
    eps0, h0, _, _, r_apo0 = _conic(r_entry, v_entry, planet.mu)
    dv_d = _dv_circular_at(eps0, h0, r_p, planet.mu)
    if r_apo0 < r_p * (1.0 - 1e-12):
        return math.nan, (
            f"entry conic apoapsis {(r_apo0 - planet.radius) / 1e3:.1f} km is below the "
            f"parking orbit {(r_p - planet.radius) / 1e3:.1f} km: no coasting arc from it")
    if math.isnan(dv_d):
        return math.nan, "entry conic does not cross the parking radius (periapsis above it)"
    return dv_d, ""


def _return_burns(r_exit, v_exit, r_p, mu) -> tuple[float, float, str]:
    """(apoapsis raise, circularisation [m/s], "") from the exit state back to the
    circular orbit of radius r_p [m]; the raise is 0 when the exit conic reaches r_p.
    (NaN, NaN, why) if the conic cannot be circularised at r_p."""
    eps1, h1, r1, v1, r_apo1 = _conic(r_exit, v_exit, mu)
    if r_apo1 >= r_p:
        dv_c = _dv_circular_at(eps1, h1, r_p, mu)
        if math.isnan(dv_c):
            return (math.nan, math.nan,
                    "exit conic does not cross the parking radius (periapsis above it)")
        return 0.0, dv_c, ""
    cos_gam = h1 / (r1 * v1)  # inertial flight-path angle at the exit point
    v_new = math.sqrt(2.0 * mu * (1.0 / r1 - 1.0 / r_p) / (1.0 - (r1 * cos_gam / r_p) ** 2))
    return v_new - v1, math.sqrt(mu / r_p) - r1 * v_new * cos_gam / r_p, ""


def mission_dv(
    x0, t0, xf, tf, planet: Planet = EARTH, parking_alt_m=PARKING_ALT_M
) -> MissionDV:
    """:func:`mission_dv_eci` for rotating-frame entry/exit states x0 at t0, xf at tf."""
    r0, v0 = state_to_eci(x0, t0, planet)
    rf, vf = state_to_eci(xf, tf, planet)
    return mission_dv_eci(r0, v0, rf, vf, planet, parking_alt_m)


def hohmann_dv(r1, r2, mu):
    """The two burns of a Hohmann transfer from radius r1 to r2 [m] (Vallado §6.3).

    Returns (ΔV_a, ΔV_b) [m/s], signed: ΔV_a = √(μ/r1)(√(2r2/(r1+r2)) − 1) at r1,
    ΔV_b = √(μ/r2)(1 − √(2r1/(r1+r2))) at r2 (both > 0 when r2 > r1).
    """
    s = r1 + r2
    return (
        B.sqrt(mu / r1) * (B.sqrt(2.0 * r2 / s) - 1.0),
        B.sqrt(mu / r2) * (1.0 - B.sqrt(2.0 * r1 / s)),
    )


# --- LVLH (RSW) frame ------------------------------------------------------------------


def lvlh_basis(r_ref, v_ref):
    """Unit vectors (R̂, Ŝ, Ŵ) of the LVLH/RSW frame of a reference state (Vallado §3.4).

    R̂ = r/|r| (radial, up), Ŵ = h/|h| (cross-track, orbit normal), Ŝ = Ŵ × R̂
    (along-track: horizontal, in the orbit plane, toward the motion).
    """
    r_hat = B.scale(1.0 / B.norm(r_ref), r_ref)
    h = angular_momentum(r_ref, v_ref)
    w_hat = B.scale(1.0 / B.norm(h), h)
    return r_hat, B.cross(w_hat, r_hat), w_hat


def eci_to_lvlh(vec, r_ref, v_ref):
    """Components (radial, along-track, cross-track) of an ECI vector in the LVLH frame."""
    r_hat, s_hat, w_hat = lvlh_basis(r_ref, v_ref)
    return (B.dot(r_hat, vec), B.dot(s_hat, vec), B.dot(w_hat, vec))


def lvlh_to_eci(vec_lvlh, r_ref, v_ref):
    """ECI vector from its LVLH components (radial, along-track, cross-track)."""
    r_hat, s_hat, w_hat = lvlh_basis(r_ref, v_ref)
    a, b, c = vec_lvlh
    return B.add(B.add(B.scale(a, r_hat), B.scale(b, s_hat)), B.scale(c, w_hat))


def eci_state_to_lvlh(r, v, r_ref, v_ref):
    """Position and velocity of a state relative to a reference, in LVLH components.

    Returns (δr, δv) with δr = r − r_ref, δv = v − v_ref rotated into the reference's
    RSW axes (no transport term ω_LVLH × δr: a rotation of components, not of frames
    in motion).
    """
    return (
        eci_to_lvlh(B.sub(r, r_ref), r_ref, v_ref),
        eci_to_lvlh(B.sub(v, v_ref), r_ref, v_ref),
    )


def lvlh_state_to_eci(dr_lvlh, dv_lvlh, r_ref, v_ref):
    """Inverse of :func:`eci_state_to_lvlh`."""
    return (
        B.add(r_ref, lvlh_to_eci(dr_lvlh, r_ref, v_ref)),
        B.add(v_ref, lvlh_to_eci(dv_lvlh, r_ref, v_ref)),
    )
