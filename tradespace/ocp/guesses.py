"""Initial guesses for problem (28): constant-control skips flown forward from the
entry interface, the picks closest to the target, and a generic fallback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.constants import DEG, INTERFACE_ALT_M, Planet
from ..model.dynamics import eom
from ..model.orbit import interface_dv
from ..model.vehicle import AeroCoefficients, FixedCoefficients
from .skip import Target


@dataclass
class Guess:
    """A dynamically flown (or generic) start for the NLP, with what it achieves."""

    X: np.ndarray  # node states (N+1, 6)
    U: np.ndarray  # interval controls (N, nu), bank last
    tf: float
    delta_i_deg: float
    heading_f_deg: float
    dv_total: float
    label: str  # attempt label


def entry_speed(planet: Planet, alt_m: float) -> float:
    """Earth-relative speed of an east-bound equatorial circular orbit at alt_m."""
    r = planet.radius + alt_m
    return math.sqrt(planet.mu / r) - planet.omega * r


def simulate_guesses(
    vehicle, planet: Planet, bounds, n_intervals: int, *, gammas_deg=None, banks_deg=None,
    shape=None, dt=5.0, t_max=3000.0, alt0_m=None, speed_offsets=(0.0, 250.0, 500.0),
) -> list[Guess]:
    """Fly constant-control skips from the entry interface for a grid of entry
    flight-path angles, bank angles and entry speeds (vectorised RK4), keep those
    that exit the atmosphere, and resample each onto the N-interval grid.

    Entry speeds are the circular speed at the interface plus ``speed_offsets``:
    problem (28) leaves the entry speed free and its optimum is often
    super-circular (the de-orbit burn adds speed that the skip turns into a plane
    change), and with the bank held near 90° only such entries skip out.

    The shape and α are the middle of the control bounds' box (for ``max_ld`` that is
    the max-L/D shape), unless ``shape`` gives the aerodynamic controls.
    """
    aero_ctl = _aero_controls(vehicle, bounds, shape)
    G, S, DVo = _entry_grid(bounds, gammas_deg, banks_deg, speed_offsets)
    alt0 = bounds.x_lb[0][0] - planet.radius if alt0_m is None else alt0_m
    x0 = np.array([np.full(G.size, planet.radius + alt0), np.zeros(G.size),
                   np.zeros(G.size), entry_speed(planet, alt0) + DVo, G, np.zeros(G.size)])
    r_if = bounds.x_lb[-1][0]
    H, exited, t_exit = _fly(x0, S, _fixed_vehicle(vehicle, aero_ctl, G.size), planet, r_if,
                             dt, t_max)
    out = []
    for j in np.flatnonzero(exited):
        tf = t_exit[j]
        tt = np.arange(H.shape[0]) * dt
        tn = np.linspace(0.0, tf, n_intervals + 1)
        Xj = np.stack([np.interp(tn, tt, H[:, s, j]) for s in range(6)], axis=1)
        Xj[-1, 0] = max(Xj[-1, 0], r_if)
        Uj = np.tile(np.concatenate([aero_ctl, [S[j]]]), (n_intervals, 1))
        d = interface_dv(tuple(Xj[0]), 0.0, tuple(Xj[-1]), tf, planet)
        out.append(Guess(Xj, Uj, float(tf), float(d.delta_i) / DEG, float(Xj[-1, 5]) / DEG,
                         float(d.dv_total), f"sim(gamma0={G[j] / DEG:.2f},bank={S[j] / DEG:.0f},dv0={DVo[j]:.0f})"))
    return out


def _aero_controls(vehicle, bounds, shape) -> np.ndarray:
    """The aerodynamic controls flown: ``shape``, else the vehicle's default controls
    clipped to the first interval's box."""
    if shape is not None:
        return np.asarray(shape, float)
    u_lo = np.asarray(bounds.u_lb, float)[0]
    u_hi = np.asarray(bounds.u_ub, float)[0]
    return np.clip(tuple(vehicle.default_controls()), u_lo[:-1], u_hi[:-1])


def _entry_grid(bounds, gammas_deg, banks_deg, speed_offsets):
    """Flattened grid (γ_0 [rad], σ [rad], speed offset [m/s]) of the simulated skips:
    by default 12 entry angles in [max(γ_lb, −6°), min(γ_ub, −0.2°)] and 10 banks in
    [max(σ_lb, 0), σ_ub]."""
    u_lo = np.asarray(bounds.u_lb, float)[0]
    u_hi = np.asarray(bounds.u_ub, float)[0]
    if banks_deg is None:
        b_lo, b_hi = u_lo[-1] / DEG, u_hi[-1] / DEG
        banks_deg = np.linspace(max(b_lo, 0.0), b_hi, 10)
    if gammas_deg is None:
        g_lo = max(bounds.x_lb[0][4] / DEG, -6.0)
        g_hi = min(bounds.x_ub[0][4] / DEG, -0.2)
        gammas_deg = np.linspace(g_hi, g_lo, 12)
    G, S, DVo = np.meshgrid(np.asarray(gammas_deg, float), np.asarray(banks_deg, float),
                            np.asarray(speed_offsets, float))
    return G.ravel() * DEG, S.ravel() * DEG, DVo.ravel()


def _fixed_vehicle(vehicle, aero_ctl, n: int) -> FixedCoefficients:
    """The vehicle with its coefficients at ``aero_ctl``, repeated for n skips."""
    c = vehicle.coefficients(tuple(float(v) for v in aero_ctl))
    return FixedCoefficients(
        AeroCoefficients(np.full(n, float(c.CD)), np.full(n, float(c.CY)), np.full(n, float(c.CL)),
                         np.full(n, float(c.S))),
        float(vehicle.mass_kg),
    )


def _fly(x, bank, veh, planet: Planet, r_if: float, dt: float, t_max: float):
    """RK4 with step dt [s] of n skips at once from the states x (6, n) with constant
    bank angles: (history (steps+1, 6, n), exited (n,), exit time (n,) [s]). A skip
    exits when it climbs back through r_if after dipping 5 km below it; it stops (dead)
    below 15 km altitude, under 500 m/s or on a non-finite radius."""
    n = x.shape[1]
    hist = [x.copy()]

    def f(x):
        return np.array(eom(tuple(x), None, bank, veh, planet))

    exited = np.zeros(n, bool)
    dead = np.zeros(n, bool)
    dipped = np.zeros(n, bool)
    t_exit = np.full(n, np.nan)
    for i in range(int(t_max / dt)):
        live = ~(exited | dead)
        if not live.any():
            break
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        xn = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x = np.where(live, xn, x)
        hist.append(x.copy())
        dipped |= x[0] < r_if - 5e3
        just_out = live & dipped & (x[0] >= r_if) & (x[4] > 0)
        t_exit[just_out] = (i + 1) * dt
        exited |= just_out
        dead |= live & ((x[0] < planet.radius + 15e3) | (x[3] < 500) | ~np.isfinite(x[0]))
    return np.array(hist), exited, t_exit


def pick_guesses(guesses: list[Guess], target: Target, k: int = 1) -> list[Guess]:
    """The k guesses closest to the target (ties broken by ΔV), distinct in bank."""
    if not guesses:
        return []

    def miss(g):
        v = g.delta_i_deg if target.kind == "delta_i" else g.heading_f_deg
        return abs(v - target.value_deg)

    ranked = sorted(guesses, key=lambda g: (round(miss(g), 0), g.dv_total))
    picked, banks = [], set()
    for g in ranked:
        b = round(float(g.U[0, -1]) / DEG / 10.0)
        if b in banks and len(ranked) > k:
            continue
        picked.append(g)
        banks.add(b)
        if len(picked) == k:
            break
    return picked


def fallback_guess(vehicle, bounds, n_intervals: int, planet: Planet) -> Guess:
    """A generic shallow skip (600 s, dip to 60 km, bank 60° clipped to the box), for
    when no constant-control simulation exits the atmosphere."""
    N = n_intervals
    R = planet.radius
    tf = 600.0
    t = np.linspace(0, 1, N + 1)
    alt = INTERFACE_ALT_M - 70e3 * np.sin(np.pi * t)
    v0 = entry_speed(planet, INTERFACE_ALT_M)
    X = np.stack([R + alt, v0 * tf * t / R, 0 * t, v0 - 500 * t, -0.02 * np.cos(np.pi * t),
                  0.2 * t], 1)
    u = np.clip(np.concatenate([vehicle.default_controls(), [60 * DEG]]),
                np.asarray(bounds.u_lb)[0], np.asarray(bounds.u_ub)[0])
    return Guess(X, np.tile(u, (N, 1)), tf, math.nan, math.nan, math.nan, "fallback")


__all__ = ["Guess", "entry_speed", "fallback_guess", "pick_guesses", "simulate_guesses"]
