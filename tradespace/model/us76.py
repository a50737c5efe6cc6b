"""The U.S. Standard Atmosphere, 1976 (NOAA-S/T 76-1562), from its defining equations.

Below 86 km the standard is defined in geopotential altitude by seven layers of linear
molecular-scale temperature (its Table 4) and the hydrostatic equation with the
sea-level values of its Table 2; 86–1000 km by the kinetic-temperature profile of its
Table 5 (isothermal, elliptical, linear and exponential segments) and the number
densities of N2, O, O2, Ar and He from the diffusion equations of its §1.3.5 (eqs.
32–38: molecular and eddy diffusion, thermal diffusion, the vertical flux terms of its
Table 7), with atomic hydrogen above 150 km from the flux equation (its eq. 39).

Everything here is numpy; altitudes are geometric in kilometres, as in the standard.
:func:`profile` is the model: temperature [K], pressure [Pa] and density [kg/m³] at
geometric altitudes 0–1000 km. The integration above 86 km runs once per process
(adaptive DOP853, rtol 1e-10) and is cached.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from scipy import integrate

# --- Table 2 / §1.2: the constants of the standard -----------------------------------
G0 = 9.80665  # m/s² (and m²/(s²·m') for geopotential)
R_STAR = 8.31432e3  # N·m/(kmol·K)
M0 = 28.9644  # kg/kmol, sea-level mean molecular weight
N_A = 6.022169e26  # 1/kmol
K_BOLTZMANN = 1.380622e-23  # N·m/K
R0_KM = 6356.766  # effective Earth radius of the geopotential [km]
P0 = 101325.0  # Pa
T0 = 288.15  # K

# --- Table 4: geopotential layer bases [km'] and molecular-scale temperature gradients [K/km']
H_BASE_KM = (0.0, 11.0, 20.0, 32.0, 47.0, 51.0, 71.0, 84.8520)
LAPSE_K_PER_KM = (-6.5, 0.0, 1.0, 2.8, 0.0, -2.8, -2.0)

# --- Table 5: kinetic temperature above 86 km (geometric km)
Z7, T7 = 86.0, 186.8673
Z8 = 91.0
TC, A_ELL, a_ELL = 263.1905, -76.3232, -19.9429
Z9, T9, LK9 = 110.0, 240.0, 12.0
Z10, T10 = 120.0, 360.0
T_INF = 1000.0
LAMBDA = LK9 / (T_INF - T10)  # 0.01875 /km
Z11, Z_TOP = 500.0, 1000.0

# --- Tables 6-9: species N2, O, O2, Ar, He (in this order), then H
SPECIES = ("N2", "O", "O2", "Ar", "He")
M_I = np.array([28.0134, 15.9994, 31.9988, 39.948, 4.0026])
M_H = 1.00797
N_86 = np.array([1.129794e20, 8.6e16, 3.030898e19, 1.3514e18, 7.5817e14])  # m^-3 at 86 km
ALPHA_I = np.array([0.0, 0.0, 0.0, 0.0, -0.40])
A_I = np.array([0.0, 6.986e20, 4.863e20, 4.487e20, 1.700e21])  # m^-1 s^-1
B_I = np.array([0.0, 0.750, 0.750, 0.870, 0.691])
Q_I = np.array([0.0, -5.809644e-4, 1.366212e-4, 9.434079e-5, -2.457369e-4])  # km^-3
U_I = np.array([0.0, 56.90311, 86.0, 86.0, 86.0])  # km
W_I = np.array([0.0, 2.706240e-5, 8.333333e-5, 8.333333e-5, 6.666667e-4])  # km^-3
Q_O_LOW, U_O_LOW, W_O_LOW = -3.416248e-3, 97.0, 5.008765e-4  # O below 97 km
K7, K10 = 1.2e2, 0.0  # eddy diffusion m²/s
Z_K_RISE, Z_K_ZERO = 95.0, 115.0
Z_MIXED = 100.0  # below: the background molecular weight is M0
ALPHA_H, A_H, B_H = -0.25, 3.305e21, 0.5
N_H_500, PHI_H = 8.0e10, 7.2e11  # m^-3 at 500 km; flux m^-2 s^-1
Z_H_LOW = 150.0

#: where the profile's pieces change (the integration's segment ends)
BREAKS_KM = (86.0, 91.0, 95.0, 97.0, 100.0, 110.0, 115.0, 120.0, 150.0, 500.0, 1000.0)


class Profile(NamedTuple):
    """Temperature [K], pressure [Pa] and density [kg/m³] (arrays like the altitudes)."""

    T: np.ndarray
    p: np.ndarray
    rho: np.ndarray


def geopotential_km(z_km):
    """Geopotential altitude H = r0 Z/(r0 + Z) [km'] of geometric Z [km] (eq. 18)."""
    return R0_KM * z_km / (R0_KM + z_km)


def _layer_bases():
    """(T_M, P) at the bases of the Table 4 layers, from eqs. (23)/(33a-b)."""
    tb, pb = [T0], [P0]
    for i, lapse in enumerate(LAPSE_K_PER_KM[:-1]):
        dh = H_BASE_KM[i + 1] - H_BASE_KM[i]
        t1 = tb[i] + lapse * dh
        pb.append(_layer_pressure(pb[i], tb[i], lapse, dh))
        tb.append(t1)
    return np.array(tb), np.array(pb)


def _layer_pressure(pb, tb, lapse, dh):
    gmr = G0 * M0 / R_STAR * 1e3  # K/km'
    if lapse == 0.0:
        return pb * np.exp(-gmr * dh / tb)
    return pb * (tb / (tb + lapse * dh)) ** (gmr / lapse)


def lower(z_km) -> Profile:
    """0–86 km: molecular-scale temperature and pressure in the layer of each altitude.
    Temperature is the molecular-scale T_M (equal to the kinetic one below 80 km; the
    standard's M/M0 correction of 80–86 km changes T by at most 0.04 %, not ρ)."""
    z = np.atleast_1d(np.asarray(z_km, dtype=float))
    h = geopotential_km(z)
    tb, pb = _layer_bases()
    i = np.clip(np.searchsorted(np.array(H_BASE_KM), h, side="right") - 1, 0, 6)
    lapse = np.array(LAPSE_K_PER_KM)[i]
    dh = h - np.array(H_BASE_KM)[i]
    T = tb[i] + lapse * dh
    gmr = G0 * M0 / R_STAR * 1e3
    with np.errstate(divide="ignore", invalid="ignore"):
        p_grad = pb[i] * (tb[i] / T) ** (gmr / np.where(lapse == 0.0, 1.0, lapse))
    p = np.where(lapse == 0.0, pb[i] * np.exp(-gmr * dh / tb[i]), p_grad)
    return Profile(T, p, p * M0 / (R_STAR * T))


def kinetic_temperature(z_km):
    """(T [K], dT/dZ [K/km]) above 86 km (Table 5, eqs. 25-31)."""
    z = np.asarray(z_km, dtype=float)
    x = np.clip((z - Z8) / a_ELL, -1.0, 1.0)
    root = np.sqrt(np.maximum(1.0 - x * x, 1e-300))
    xi = (z - Z10) * (R0_KM + Z10) / (R0_KM + z)
    e = np.exp(-LAMBDA * xi)
    T = np.select([z <= Z8, z < Z9, z <= Z10],
                  [np.full_like(z, T7), TC + A_ELL * root, T9 + LK9 * (z - Z9)],
                  T_INF - (T_INF - T10) * e)
    dT = np.select([z <= Z8, z < Z9, z <= Z10],
                   [np.zeros_like(z), -A_ELL / a_ELL * x / root, np.full_like(z, LK9)],
                   LAMBDA * (T_INF - T10) * ((R0_KM + Z10) / (R0_KM + z)) ** 2 * e)
    return T, dT


def gravity(z_km):
    """g(Z) = g0 (r0/(r0 + Z))² [m/s²] (eq. 17)."""
    return G0 * (R0_KM / (R0_KM + z_km)) ** 2


def eddy_diffusion(z_km: float) -> float:
    """K(Z) [m²/s] (eqs. 7a-c)."""
    if z_km < Z_K_RISE:
        return K7
    if z_km < Z_K_ZERO:
        return K7 * np.exp(1.0 - 400.0 / (400.0 - (z_km - Z_K_RISE) ** 2))
    return K10


def _flux_term(z_km: float) -> np.ndarray:
    """v_i/(D_i + K) [1/km] of O, O2, Ar, He (eq. 37, Table 7); 0 for N2."""
    d = z_km - U_I
    out = Q_I * d * d * np.exp(-W_I * d ** 3)
    if z_km < U_O_LOW:
        dl = U_O_LOW - z_km
        out[1] += Q_O_LOW * dl * dl * np.exp(-W_O_LOW * dl ** 3)
    return out


def _rhs(z_km: float, integral: np.ndarray) -> np.ndarray:
    """d/dZ of ∫ f_i dZ [1/km] for N2, O, O2, Ar, He (eqs. 32-36)."""
    T, dT = (float(v) for v in kinetic_temperature(z_km))
    n = N_86 * T7 / T * np.exp(-integral)
    g = gravity(z_km)
    K = eddy_diffusion(z_km)
    mixed = z_km < Z_MIXED
    # background gas of each species' diffusion: N2 for O and O2; N2 + O + O2 for Ar, He
    n_bg = np.array([n[0], n[0], n[0], n[:3].sum(), n[:3].sum()])
    m_bg = np.array([M0 if mixed else M_I[0]] * 3
                    + [M0 if mixed else float((n[:3] * M_I[:3]).sum() / n[:3].sum())] * 2)
    D = np.where(A_I > 0, A_I / n_bg * (T / 273.15) ** B_I, 1.0)
    gr = g / (R_STAR * T) * 1e3  # 1/(kg/kmol · km)
    thermal = ALPHA_I * R_STAR / g * dT * 1e-3  # α R dT/dZ / g in kg/kmol
    f = gr * D / (D + K) * (M_I + m_bg * K / D + thermal)
    f[0] = gr * (M0 if mixed else M_I[0])  # N2: hydrostatic in the mean weight, then its own
    return f + _flux_term(z_km)


@functools.lru_cache(maxsize=1)
def _upper_solution():
    """The dense solution of the diffusion equations, one per segment of BREAKS_KM."""
    pieces, y = [], np.zeros(5)
    for a, b in zip(BREAKS_KM[:-1], BREAKS_KM[1:], strict=True):
        sol = integrate.solve_ivp(_rhs, (a, b), y, method="DOP853", rtol=1e-10, atol=1e-12,
                                  dense_output=True)
        if not sol.success:  # pragma: no cover - the standard's equations are well posed
            raise RuntimeError(f"US76 diffusion integration failed on [{a}, {b}] km: "
                               f"{sol.message}")
        pieces.append((a, b, sol.sol))
        y = sol.y[:, -1]
    return tuple(pieces)


def number_densities(z_km) -> np.ndarray:
    """Number densities [m^-3] of N2, O, O2, Ar, He (columns) at 86–1000 km."""
    z = np.atleast_1d(np.asarray(z_km, dtype=float))
    out = np.empty((z.size, 5))
    for a, b, s in _upper_solution():
        m = (z >= a) & (z <= b)
        if m.any():
            out[m] = s(z[m]).T
    T, _ = kinetic_temperature(z)
    return N_86 * (T7 / T)[:, None] * np.exp(-out)


@functools.lru_cache(maxsize=1)
def _hydrogen_table():
    """(Z, n_H) on a 1 km grid, 150–1000 km (eq. 39: τ and the flux integral by the
    cumulative trapezoid on 10 m steps)."""
    z = np.linspace(Z_H_LOW, Z_TOP, int(round((Z_TOP - Z_H_LOW) * 100)) + 1)
    T, _ = kinetic_temperature(z)
    T11 = float(kinetic_temperature(Z11)[0])
    n_bg = number_densities(z).sum(axis=1)
    i11 = int(np.argmin(abs(z - Z11)))
    tau = integrate.cumulative_trapezoid(gravity(z) * M_H / (R_STAR * T) * 1e3, z, initial=0.0)
    tau -= tau[i11]
    D = A_H / n_bg * (T / 273.15) ** B_H
    flux = integrate.cumulative_trapezoid(PHI_H / D * 1e3 * (T / T11) ** (1 + ALPHA_H)
                                          * np.exp(tau), z, initial=0.0)
    flux -= flux[i11]
    n_h = (N_H_500 - flux) * (T11 / T) ** (1 + ALPHA_H) * np.exp(-tau)
    return z[::100], n_h[::100]


def hydrogen_density(z_km) -> np.ndarray:
    """Atomic-hydrogen number density [m^-3] (0 below 150 km), log-interpolated in the
    1 km table of :func:`_hydrogen_table`."""
    z = np.asarray(z_km, dtype=float)
    zt, nt = _hydrogen_table()
    return np.where(z >= Z_H_LOW, np.exp(np.interp(z, zt, np.log(nt))), 0.0)


def upper(z_km) -> Profile:
    """86–1000 km: p = Σn k T and ρ = Σ n_i M_i / N_A (eqs. 33-34)."""
    z = np.atleast_1d(np.asarray(z_km, dtype=float))
    n = number_densities(z)
    n_h = hydrogen_density(z)
    T, _ = kinetic_temperature(z)
    p = (n.sum(axis=1) + n_h) * K_BOLTZMANN * T
    rho = (n @ M_I + n_h * M_H) / N_A
    return Profile(T, p, rho)


def profile(z_km) -> Profile:
    """T [K], p [Pa], ρ [kg/m³] at geometric altitudes ``z_km`` in [0, 1000] km."""
    z = np.atleast_1d(np.asarray(z_km, dtype=float))
    if np.any(~np.isfinite(z)) or np.any(z < 0.0) or np.any(z > Z_TOP):
        raise ValueError(f"US76 altitude must be in [0, {Z_TOP:g}] km, got "
                         f"{z[~((z >= 0) & (z <= Z_TOP))][:3].tolist()}")
    lo = z < Z7
    T, p, rho = (np.empty_like(z) for _ in range(3))
    if lo.any():
        T[lo], p[lo], rho[lo] = lower(z[lo])
    if (~lo).any():
        T[~lo], p[~lo], rho[~lo] = upper(z[~lo])
    return Profile(T, p, rho)
