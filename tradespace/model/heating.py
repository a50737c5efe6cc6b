"""Stagnation-point heating, dynamic pressure, load factor and the Table 3 metrics.

(Paper §III.E and Table 3; docs/model.md §7.) :func:`sutton_graves`,
:func:`dynamic_pressure` and :func:`load_factor` accept floats, numpy arrays or
CasADi symbols (they are smooth and may be used as NLP path constraints).
:func:`tauber_sutton_radiative`, the heat-load integrals and
:func:`trajectory_metrics` are numpy post-processing.

Units: SI inputs; rates in W/m² unless the name says W/cm² (1 W/cm² = 1e4 W/m²);
heat loads in J/m² unless the name says kJ/cm² (1 kJ/cm² = 1e7 J/m²).

References
----------
.. [1] Brown, A. and Chou, G., "Design and Trajectory Optimization of a
   Shape-Morphing Aeroshell for Skip-Entry Orbital Inclination Change", eq. (29)
   and Table 3.
.. [2] Sutton, K. and Graves, R. A., Jr., "A General Stagnation-Point
   Convective-Heating Equation for Arbitrary Gas Mixtures", NASA TR R-376, 1971.
.. [3] Tauber, M. E. and Sutton, K., "Stagnation-Point Radiative Heating Relations
   for Earth and Mars Entries", Journal of Spacecraft and Rockets 28(1), 1991,
   pp. 40-42.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import integrate, interpolate

from . import backend as B
from .constants import EARTH, K_SUTTON_GRAVES_1971, K_SUTTON_GRAVES_PAPER

W_PER_M2_PER_W_PER_CM2 = 1.0e4
J_PER_M2_PER_KJ_PER_CM2 = 1.0e7

#: Named Sutton–Graves constants k [kg^0.5/m] (q̇ in W/m² with SI inputs).
SUTTON_GRAVES_K = {
    # Brown & Chou, eq. (29): the value the paper's Table 3 was computed with.
    "paper": K_SUTTON_GRAVES_PAPER,
    # Sutton & Graves (1971), NASA TR R-376, Earth air: 1.7415e-4.
    "sutton_graves_1971": K_SUTTON_GRAVES_1971,
}


# --- convective heating, loads --------------------------------------------------------


def sutton_graves(rho, v, nose_radius, k=K_SUTTON_GRAVES_PAPER):
    """Stagnation-point convective heat flux q̇ = k √(ρ/r_n) V³ [W/m²] (paper eq. (29)).

    Parameters
    ----------
    rho : numeric
        Free-stream density [kg/m^3].
    v : numeric
        Earth-relative (air-relative) speed [m/s].
    nose_radius : numeric
        Effective nose radius r_n [m].
    k : float or str
        Sutton–Graves constant [kg^0.5/m], or the name of one in
        :data:`SUTTON_GRAVES_K`: ``"paper"`` (1.83e-4, Brown & Chou eq. (29), the
        default) or ``"sutton_graves_1971"`` (1.7415e-4, Sutton & Graves 1971 for
        Earth air).
    """
    kk = SUTTON_GRAVES_K[k] if isinstance(k, str) else k
    return kk * B.sqrt(rho / nose_radius) * (v * v * v)


def dynamic_pressure(rho, v):
    """Dynamic pressure ½ρV² [Pa] for ρ [kg/m^3] and V [m/s]."""
    return 0.5 * rho * (v * v)


def load_factor(L, D, Y, mass, g_sl=EARTH.g_sl):
    """Aerodynamic load factor n = √(L² + D² + Y²)/(m g_SL) [g] (docs/model.md §7).

    L, D, Y [N]; mass [kg]; g_sl [m/s^2] (the paper's 9.798 by default).
    """
    return B.sqrt(L * L + D * D + Y * Y) / (mass * g_sl)


# --- radiative heating (Tauber & Sutton 1991) ------------------------------------------

#: Tauber & Sutton (1991) Table 1, Earth: velocity [m/s] and f(V) [-].
TAUBER_SUTTON_EARTH_V = np.array(
    [9000.0, 9250.0, 9500.0, 9750.0, 10000.0, 10250.0, 10500.0, 10750.0, 11000.0,
     11500.0, 12000.0, 12500.0, 13000.0, 13500.0, 14000.0, 14500.0, 15000.0, 15500.0,
     16000.0]
)
TAUBER_SUTTON_EARTH_F = np.array(
    [1.5, 4.3, 9.7, 19.5, 35.0, 55.0, 81.0, 115.0, 151.0, 238.0, 359.0, 495.0, 660.0,
     850.0, 1065.0, 1313.0, 1550.0, 1780.0, 2040.0]
)
#: Earth constants of Tauber & Sutton (1991): q_r = C r_n^a ρ^b f(V) [W/cm²].
TAUBER_SUTTON_EARTH_C = 4.736e4
TAUBER_SUTTON_EARTH_B = 1.22
#: Cap on the nose-radius exponent a by nose-radius band (Tauber & Sutton 1991):
#: (upper bound of r_n [m], a_max): a ≤ 1.0 for r_n ≤ 1 m, 0.6 for ≤ 2 m, 0.5 for ≤ 3 m.
TAUBER_SUTTON_EARTH_A_MAX = ((1.0, 1.0), (2.0, 0.6), (3.0, 0.5))


def tauber_sutton_radiative(rho, v, nose_radius):
    """Earth stagnation-point equilibrium radiative heat flux [W/m²] (Tauber & Sutton 1991).

    q_r = C r_n^a ρ^b f(V) in W/cm² with r_n [m], ρ [kg/m^3], V [m/s];
    C = 4.736e4, b = 1.22, a = 1.072e6 V^-1.88 ρ^-0.325 capped at 1.0 (r_n ≤ 1 m),
    0.6 (≤ 2 m) or 0.5 (≤ 3 m); f(V) linearly interpolated in the paper's Table 1
    (9 to 16 km/s). Returned in W/m² like :func:`sutton_graves`.

    Below 9 km/s the correlation gives 0 (the table starts at f = 1.5 at 9 km/s and
    radiation is negligible; LEO skips at ≈ 7.8 km/s are below it). Above 16 km/s,
    or for r_n > 3 m, it is outside its range: NaN. Numpy only (table lookup).
    """
    rho = np.asarray(rho, dtype=float)
    v = np.asarray(v, dtype=float)
    r_n = float(nose_radius)
    bands = [a for r_max, a in TAUBER_SUTTON_EARTH_A_MAX if r_n <= r_max]
    a_max = bands[0] if bands else np.nan
    in_range = (v >= TAUBER_SUTTON_EARTH_V[0]) & (v <= TAUBER_SUTTON_EARTH_V[-1])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        v_safe = np.where(in_range, v, TAUBER_SUTTON_EARTH_V[0])
        rho_safe = np.where(rho > 0.0, rho, 1.0)
        a = np.minimum(1.072e6 * v_safe**-1.88 * rho_safe**-0.325, a_max)
        f = np.interp(v_safe, TAUBER_SUTTON_EARTH_V, TAUBER_SUTTON_EARTH_F)
        q_w_cm2 = TAUBER_SUTTON_EARTH_C * r_n**a * rho_safe**TAUBER_SUTTON_EARTH_B * f
    q = np.where(in_range, q_w_cm2 * W_PER_M2_PER_W_PER_CM2, 0.0)
    q = np.where(v > TAUBER_SUTTON_EARTH_V[-1], np.nan, q)
    q = np.where(rho > 0.0, q, 0.0)
    return q if q.ndim else float(q)


# --- heat load ------------------------------------------------------------------------


def _trapezoid(t, q):
    return float(integrate.trapezoid(q, t))


def _simpson(t, q):
    return float(integrate.simpson(q, x=t))


def _spline(t, q):
    return float(interpolate.CubicSpline(t, q).integrate(t[0], t[-1]))


#: Quadrature rules for :func:`heat_load`, by name.
HEAT_LOAD_METHODS = {
    # composite trapezoid: second order, exact for piecewise-linear q̇, never overshoots
    "trapezoid": _trapezoid,
    # composite Simpson (scipy.integrate.simpson, uneven spacing allowed): fourth order
    "simpson": _simpson,
    # integral of the not-a-knot cubic spline through the samples: fourth order
    "spline": _spline,
}


def heat_load(t, qdot, method="trapezoid"):
    """Integrated heat load ∫ q̇ dt [J/m²] from samples q̇ [W/m²] at times t [s].

    ``method`` names a rule in :data:`HEAT_LOAD_METHODS`: "trapezoid" (default,
    robust on the sparse nodes of a multiple-shooting solution), "simpson" or
    "spline" (fourth order; use on dense, smooth re-integrated profiles).
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(qdot, dtype=float)
    return HEAT_LOAD_METHODS[method](t, q)


def cumulative_heat_load(t, qdot):
    """Running heat load ∫_t0^t q̇ dt [J/m²] at each sample (trapezoid), starting at 0."""
    return integrate.cumulative_trapezoid(np.asarray(qdot, float), np.asarray(t, float),
                                          initial=0.0)


# --- Table 3 metrics -----------------------------------------------------------------


class TrajectoryMetrics(NamedTuple):
    """The paper's Table 3 metrics for one trajectory (units in the names)."""

    peak_dynamic_pressure_kpa: float
    peak_load_factor_g: float
    peak_heat_rate_w_cm2: float
    heat_load_kj_cm2: float
    duration_s: float


def trajectory_metrics(
    t, rho, v, forces, mass, nose_radius, g_sl=EARTH.g_sl, k=K_SUTTON_GRAVES_PAPER,
    heat_load_method="trapezoid",
) -> TrajectoryMetrics:
    """Table 3 metrics from sampled histories.

    Parameters
    ----------
    t : array [s]
        Sample times (increasing).
    rho : array [kg/m^3]
        Density at each sample.
    v : array [m/s]
        Earth-relative speed at each sample.
    forces : sequence (L, D, Y, ...) of arrays [N]
        Lift, drag and side force at each sample (a :class:`tradespace.model.dynamics.Forces`
        works: extra fields are ignored).
    mass : float [kg]
    nose_radius : float [m]
    g_sl : float [m/s^2]
        Reference gravity of the load factor (paper: 9.798).
    k : float or str
        Sutton–Graves constant (see :func:`sutton_graves`).
    heat_load_method : str
        Quadrature for the heat load (see :func:`heat_load`).

    Returns
    -------
    TrajectoryMetrics
        max ½ρV² [kPa], max load factor [g], peak Sutton–Graves q̇ [W/cm²],
        ∫q̇ dt [kJ/cm²], t_f − t_0 [s]. The peaks are over the samples.
    """
    t = np.asarray(t, dtype=float)
    rho = np.asarray(rho, dtype=float)
    v = np.asarray(v, dtype=float)
    L, D, Y = (np.asarray(f, dtype=float) for f in tuple(forces)[:3])
    qdot = sutton_graves(rho, v, nose_radius, k)
    return TrajectoryMetrics(
        peak_dynamic_pressure_kpa=float(np.max(dynamic_pressure(rho, v))) / 1e3,
        peak_load_factor_g=float(np.max(load_factor(L, D, Y, mass, g_sl))),
        peak_heat_rate_w_cm2=float(np.max(qdot)) / W_PER_M2_PER_W_PER_CM2,
        heat_load_kj_cm2=heat_load(t, qdot, heat_load_method) / J_PER_M2_PER_KJ_PER_CM2,
        duration_s=float(t[-1] - t[0]),
    )


def peak_radiative_w_cm2(rho, v, nose_radius):
    """Peak Tauber–Sutton radiative flux over samples [W/cm²] (to show it is negligible)."""
    return float(np.max(tauber_sutton_radiative(rho, v, nose_radius))) / W_PER_M2_PER_W_PER_CM2
