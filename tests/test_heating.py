"""Heating, loads and Table 3 metrics (tradespace.model.heating; paper eq. (29), Table 3).

Reference values are worked by hand in the comments; Tauber–Sutton values use the
Earth constants and Table 1 of Tauber & Sutton, J. Spacecraft Rockets 28(1), 1991.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from tradespace.model import heating as H
from tradespace.model.constants import EARTH, K_SUTTON_GRAVES_1971, K_SUTTON_GRAVES_PAPER


def test_sutton_graves_hand_value():
    # ρ = 1e-4 kg/m³, V = 7500 m/s, r_n = 0.5 m:
    # √(ρ/r_n) = √(2e-4) = 0.0141421 kg^0.5/m^2; V³ = 4.21875e11 m³/s³;
    # q̇ = 1.83e-4 · 0.0141421 · 4.21875e11 = 1.09182e6 W/m² = 109.18 W/cm².
    q = H.sutton_graves(1e-4, 7500.0, 0.5)
    assert q == pytest.approx(1.09182e6, rel=1e-5)  # 6 figures worked by hand
    assert q / 1e4 == pytest.approx(109.18, abs=0.005)
    # Sutton & Graves' own constant 1.7415e-4 scales it by 1.7415/1.83 → 103.90 W/cm²
    q71 = H.sutton_graves(1e-4, 7500.0, 0.5, k="sutton_graves_1971")
    assert q71 == pytest.approx(q * K_SUTTON_GRAVES_1971 / K_SUTTON_GRAVES_PAPER, rel=1e-15)
    assert q71 / 1e4 == pytest.approx(103.90, abs=0.005)
    assert H.sutton_graves(1e-4, 7500.0, 0.5, k="paper") == q
    assert H.sutton_graves(1e-4, 7500.0, 0.5, k=1.83e-4) == q


def test_sutton_graves_scaling_and_backends():
    # q̇ ∝ √ρ V³ / √r_n: exact power laws (floating-point exact to ~1e-15)
    q0 = H.sutton_graves(1e-4, 7000.0, 0.5)
    assert H.sutton_graves(4e-4, 7000.0, 0.5) == pytest.approx(2 * q0, rel=1e-14)
    assert H.sutton_graves(1e-4, 14000.0, 0.5) == pytest.approx(8 * q0, rel=1e-14)
    assert H.sutton_graves(1e-4, 7000.0, 2.0) == pytest.approx(0.5 * q0, rel=1e-14)
    rho = np.array([1e-6, 1e-5, 1e-4])
    v = np.array([7800.0, 7600.0, 7000.0])
    vec = H.sutton_graves(rho, v, 0.5)
    assert vec[2] == q0
    r, s = ca.SX.sym("rho"), ca.SX.sym("v")
    f = ca.Function("f", [r, s], [H.sutton_graves(r, s, 0.5), H.dynamic_pressure(r, s)])
    for k in range(3):
        qq, pp = f(rho[k], v[k])
        assert float(qq) == pytest.approx(vec[k], rel=1e-15)
        assert float(pp) == pytest.approx(0.5 * rho[k] * v[k] ** 2, rel=1e-15)


def test_dynamic_pressure_and_load_factor():
    # ½ · 1e-4 · 7500² = 2812.5 Pa
    assert H.dynamic_pressure(1e-4, 7500.0) == pytest.approx(2812.5, rel=1e-15)
    # |(3000, 4000, 12000)| = 13000 N (a 3-4-12-13 quadruple);
    # 13000 / (1250 · 9.798) = 13000 / 12247.5 = 1.061441 g
    n = H.load_factor(3000.0, 4000.0, 12000.0, 1250.0)
    assert n == pytest.approx(13000.0 / 12247.5, rel=1e-15)
    assert n == pytest.approx(1.061441, abs=1e-6)
    assert H.load_factor(3000.0, 4000.0, 12000.0, 1250.0, g_sl=9.80665) == pytest.approx(
        13000.0 / (1250.0 * 9.80665), rel=1e-15)


def test_tauber_sutton_zero_below_9_kms():
    v = np.array([5000.0, 7800.0, 8000.0, 8999.0])
    np.testing.assert_array_equal(H.tauber_sutton_radiative(1e-4, v, 0.5), np.zeros(4))
    assert H.tauber_sutton_radiative(1e-3, 7900.0, 0.5) == 0.0
    # a LEO skip (peak speed 7.9 km/s) has no radiative heating at all
    rho = np.geomspace(1e-7, 1e-3, 30)
    assert H.peak_radiative_w_cm2(rho, np.full(30, 7900.0), 0.5) == 0.0


def test_tauber_sutton_table_values():
    # At a table node, V = 10 km/s (f = 35), ρ = 1e-4 kg/m³, r_n = 0.5 m:
    # a = 1.072e6 · 10000^-1.88 · (1e-4)^-0.325 = 1.072e6 · 3.0200e-8 · 19.953 = 0.64594
    # r_n^a = 0.5^0.64594 = 0.63907, ρ^1.22 = 10^-4.88 = 1.31826e-5
    # q_r = 4.736e4 · 0.63907 · 1.31826e-5 · 35 = 13.965 W/cm²
    q = H.tauber_sutton_radiative(1e-4, 10000.0, 0.5)
    assert q / 1e4 == pytest.approx(13.965, abs=1e-3)  # hand arithmetic to 5 figures
    # Between nodes f is interpolated linearly: V = 10125 m/s → f = (35 + 55)/2 = 45;
    # a = 0.63103, 0.5^a = 0.64571 → q_r = 4.736e4 · 0.64571 · 1.31826e-5 · 45 = 18.141
    assert H.tauber_sutton_radiative(1e-4, 10125.0, 0.5) / 1e4 == pytest.approx(18.141, abs=1e-3)
    # Cap: ρ = 1e-6, V = 12 km/s gives a = 2.05 > 1, so a = 1 for r_n ≤ 1 m:
    # q_r = 4.736e4 · 0.5 · (1e-6)^1.22 · 359 (f at 12 km/s)
    ref = 4.736e4 * 0.5 * 1e-6**1.22 * 359.0
    assert H.tauber_sutton_radiative(1e-6, 12000.0, 0.5) / 1e4 == pytest.approx(ref, rel=1e-12)
    # outside the correlation's range: NaN
    assert math.isnan(H.tauber_sutton_radiative(1e-4, 16500.0, 0.5))
    assert math.isnan(H.tauber_sutton_radiative(1e-4, 11000.0, 4.0))


@pytest.mark.parametrize("n", [10, 50, 400])
def test_heat_load_of_a_sine_pulse(n):
    # q̇ = q0 sin(π t/T): ∫_0^T q̇ dt = 2 q0 T/π.
    q0, T = 1.5e6, 500.0
    t = np.linspace(0.0, T, n + 1)
    q = q0 * np.sin(np.pi * t / T)
    exact = 2 * q0 * T / np.pi
    # The composite trapezoid of this sine has the closed form
    # h Σ sin(kπ/n) = (T/n) cot(π/(2n)) q0, whose relative error is ≈ −(π/n)²/12:
    # the trapezoid test is exact to round-off, not a loose tolerance.
    trap = (T / n) / np.tan(np.pi / (2 * n)) * q0
    assert H.heat_load(t, q) == pytest.approx(trap, rel=1e-13)
    assert (trap - exact) / exact == pytest.approx(-((np.pi / n) ** 2) / 12, rel=0.05)
    # Simpson's error is (π/n)^4/180 relative, the spline's is of the same order;
    # allow 2x that bound (plus round-off).
    bound4 = 2 * (np.pi / n) ** 4 / 180 + 1e-14
    assert H.heat_load(t, q, method="simpson") == pytest.approx(exact, rel=bound4)
    assert H.heat_load(t, q, method="spline") == pytest.approx(exact, rel=max(bound4, 1e-12) * 5)
    cum = H.cumulative_heat_load(t, q)
    assert cum[0] == 0.0 and cum[-1] == pytest.approx(trap, rel=1e-13)


def test_unknown_heat_load_method_is_rejected():
    with pytest.raises(KeyError):
        H.heat_load([0.0, 1.0], [1.0, 1.0], method="euler")


def test_trajectory_metrics_on_synthetic_profile():
    # V = 7500 m/s constant, ρ(t) = ρ0 sin²(π t/T) so that √ρ ∝ sin and
    # q̇(t) = q̇0 sin(π t/T) with q̇0 = Sutton–Graves at ρ0. Known answers:
    # max ½ρV² = ½ ρ0 V², peak q̇ = q̇0 (sample at t = T/2), ∫q̇ = 2 q̇0 T/π,
    # duration T; forces L = q S C_L etc., so max g = ½ρ0V² S |C| / (m g_SL).
    rho0, v0, T, rn, m, S = 2e-4, 7500.0, 420.0, 0.5, 1250.0, 3.0
    cl, cd, cy = 0.35, 0.9, 0.05
    t = np.linspace(0.0, T, 2001)  # odd number of samples: t = T/2 is one of them
    rho = rho0 * np.sin(np.pi * t / T) ** 2
    v = np.full_like(t, v0)
    qd = 0.5 * rho * v**2
    forces = (qd * S * cl, qd * S * cd, qd * S * cy)
    res = H.trajectory_metrics(t, rho, v, forces, m, rn, heat_load_method="simpson")
    q_peak = K_SUTTON_GRAVES_PAPER * math.sqrt(rho0 / rn) * v0**3
    assert res.peak_dynamic_pressure_kpa == pytest.approx(0.5 * rho0 * v0**2 / 1e3, rel=1e-14)
    g = 0.5 * rho0 * v0**2 * S * math.sqrt(cl**2 + cd**2 + cy**2) / (m * EARTH.g_sl)
    assert res.peak_load_factor_g == pytest.approx(g, rel=1e-14)
    assert res.peak_heat_rate_w_cm2 == pytest.approx(q_peak / 1e4, rel=1e-14)
    # Simpson on 2000 intervals: (π/2000)^4/180 ≈ 3e-14 relative, so 1e-12 is loose
    # enough for round-off; 1 kJ/cm² = 1e7 J/m².
    assert res.heat_load_kj_cm2 == pytest.approx(2 * q_peak * T / math.pi / 1e7, rel=1e-12)
    assert res.duration_s == T
    # default (trapezoid): relative error (π/2000)²/12 = 2.1e-7
    res_t = H.trajectory_metrics(t, rho, v, forces, m, rn)
    assert res_t.heat_load_kj_cm2 == pytest.approx(res.heat_load_kj_cm2, rel=3e-7)
    # the Forces NamedTuple of tradespace.model.dynamics (L, D, Y, q) is accepted as is
    from tradespace.model.dynamics import Forces
    res_f = H.trajectory_metrics(t, rho, v, Forces(*forces, qd), m, rn)
    assert res_f == res_t
