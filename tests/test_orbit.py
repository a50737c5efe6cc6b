"""Frames, inclination and ΔV budgets (tradespace.model.orbit; paper eqs. (17)-(27)).

Benchmarks (independent of the code under test):
- Hohmann transfer burns, Vallado, Fundamentals of Astrodynamics, §6.3:
  ΔV_a = √(μ/r1)(√(2r2/(r1+r2)) − 1), ΔV_b = √(μ/r2)(1 − √(2r1/(r1+r2))).
- Plane change ΔV = 2 V sin(Δi/2), Vallado §6.4.
- Brown & Chou §IV, case 2: pure plane change at 500 km, 3.73 km/s (quoted for
  Δi = 28.4° / 28.5°) and 6.08 km/s (Δi = 47.1°).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from tradespace.model import orbit
from tradespace.model.constants import DEG, EARTH, INTERFACE_ALT_M, PARKING_ALT_M

R = EARTH.radius
MU = EARTH.mu
W = EARTH.omega
R_IF = R + INTERFACE_ALT_M
R_P = R + PARKING_ALT_M
NONROT = EARTH.replace(omega=0.0)

# Round-off floor: components are O(1e7 m) and O(1e4 m/s), so 1e-12 relative is a
# few ulps of double precision after a handful of trig/rotation operations.
RTOL_FP = 1e-12

expected_results = {
    # paper §IV (case 2), km/s, given to 3 significant figures
    "plane_change_500km_kms": {28.4: 3.73, 47.1: 6.08},
}


def _inclination_numpy(r, v):
    """Independent inclination: numpy cross product and acos, no tradespace code."""
    h = np.cross(np.asarray(r, float), np.asarray(v, float))
    return math.acos(np.clip(h[2] / np.linalg.norm(h), -1.0, 1.0))


def _eci_by_hand(x, t, omega):
    """Independent ECF/ENU → ECI conversion written with numpy matrices (eqs. 17-22)."""
    r, th, ph, v, g, p = x
    r_ecf = r * np.array([math.cos(ph) * math.cos(th), math.cos(ph) * math.sin(th), math.sin(ph)])
    east = np.array([-math.sin(th), math.cos(th), 0.0])
    north = np.array([-math.sin(ph) * math.cos(th), -math.sin(ph) * math.sin(th), math.cos(ph)])
    up = r_ecf / r
    v_ecf = v * (math.cos(g) * math.cos(p) * east + math.cos(g) * math.sin(p) * north
                 + math.sin(g) * up)
    v_in = v_ecf + np.cross([0.0, 0.0, omega], r_ecf)
    c, s = math.cos(omega * t), math.sin(omega * t)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return Rz @ r_ecf, Rz @ v_in


# --- frames ----------------------------------------------------------------------------


@pytest.mark.parametrize("x,t", [
    ((R_IF, 0.3, 0.2, 7400.0, -0.02, 0.7), 0.0),
    ((R_IF + 5e3, -1.0, -0.6, 7000.0, 0.05, -2.0), 400.0),
    ((R + 60e3, 2.5, 1.1, 6000.0, 0.0, 3.0), 1234.5),
])
def test_state_to_eci_matches_matrix_form(x, t):
    r, v = orbit.state_to_eci(x, t, EARTH)
    r_ref, v_ref = _eci_by_hand(x, t, W)
    np.testing.assert_allclose(r, r_ref, rtol=RTOL_FP, atol=1e-6)  # 1e-6 m of 6.5e6 m
    np.testing.assert_allclose(v, v_ref, rtol=RTOL_FP, atol=1e-9)


@pytest.mark.parametrize("v,gamma,t", [(7800.0, 0.0, 0.0), (7400.0, -0.05, 0.0),
                                       (7700.0, 0.03, 350.0)])
def test_equatorial_eastbound_state_has_zero_inclination(v, gamma, t):
    # On the equator heading east, r, v_ECF and ω × r all lie in the equatorial plane:
    # h is along +z and i = 0 exactly, with or without rotation.
    x = (R_IF, 0.4, 0.0, v, gamma, 0.0)
    for planet in (EARTH, NONROT):
        r, vv = orbit.state_to_eci(x, t, planet)
        assert orbit.inclination(r, vv) == pytest.approx(0.0, abs=1e-15)
        assert orbit.cos_inclination(r, vv) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("psi_deg", [5.0, 10.0, 28.5, 47.1, 89.0, 120.0, -30.0])
def test_heading_at_equator_is_inclination_without_rotation(psi_deg):
    # Non-rotating planet, equator, horizontal: the orbit crosses the equator at
    # angle ψ, so i = |ψ| (ψ from east toward north; Vallado §2.5).
    x = (R_IF, 0.0, 0.0, 7800.0, 0.0, psi_deg * DEG)
    r, v = orbit.state_to_eci(x, 0.0, NONROT)
    assert orbit.inclination(r, v) == pytest.approx(abs(psi_deg) * DEG, abs=1e-14)


@pytest.mark.parametrize("psi_deg,phi_deg,t", [(10.0, 0.0, 0.0), (25.0, 0.0, 600.0),
                                               (40.0, 12.0, 300.0), (-15.0, -20.0, 50.0)])
def test_inclination_with_rotation_matches_numpy(psi_deg, phi_deg, t):
    # With ω ≠ 0 the inertial velocity is v_ECF + ω × r, which has a larger eastward
    # component than v_ECF, so i < ψ at the equator. Independent numpy computation.
    x = (R_IF, 0.2, phi_deg * DEG, 7400.0, 0.01, psi_deg * DEG)
    r, v = orbit.state_to_eci(x, t, EARTH)
    r_ref, v_ref = _eci_by_hand(x, t, W)
    i_ref = _inclination_numpy(r_ref, v_ref)
    assert orbit.inclination(r, v) == pytest.approx(i_ref, abs=1e-13)
    assert orbit.inclination_acos(r, v) == pytest.approx(i_ref, abs=1e-7)  # acos near 1 loses digits
    if phi_deg == 0.0:
        assert orbit.inclination(r, v) < abs(psi_deg) * DEG


def test_cos_inclination_is_smooth_at_zero_inclination():
    # The entry state is equatorial and east-bound (i = 0): CasADi's derivative of i
    # (either form) is NaN there (d√s/ds = ∞ at s = h_x² + h_y² = 0), while that of
    # cos i is finite; at i = 0 it is 0 because cos i has its maximum there.
    xs = ca.SX.sym("x", 6)
    r, v = orbit.state_to_eci([xs[k] for k in range(6)], 0.0, EARTH)
    jac_i = ca.Function("ji", [xs], [ca.jacobian(orbit.inclination(r, v), xs)])
    jac_c = ca.Function("jc", [xs], [ca.jacobian(orbit.cos_inclination(r, v), xs)])
    x_eq = [R_IF, 0.0, 0.0, 7400.0, -0.02, 0.0]
    assert not np.all(np.isfinite(np.array(jac_i(x_eq))))
    np.testing.assert_array_equal(np.array(jac_c(x_eq)).ravel(), np.zeros(6))
    # Away from i = 0 (an exit state at ψ = 15°) the AD gradient of cos i matches
    # central differences; steps ~1e-6 relative give O(h²) truncation ≈ 1e-12 and
    # round-off ≈ ε/h = 1e-16/1e-6 = 1e-10 (absolute, cos i ~ 1): rtol 1e-6 with
    # atol 1e-9 sits above both (∂cos i/∂θ is exactly 0: only round-off remains).
    # Sensitivities are compared per nominal change of each state (1000 km, 1 rad,
    # 1 km/s) so that atol means the same thing for every component.
    x_f = np.array([R_IF, 0.4, 0.05, 7400.0, 0.02, 15.0 * DEG])
    jc = np.array(jac_c(x_f)).ravel()
    steps = np.array([10.0, 1e-6, 1e-6, 1e-3, 1e-6, 1e-6])

    def cos_i(x):
        return orbit.cos_inclination(*orbit.state_to_eci(tuple(x), 0.0, EARTH))

    fd = np.array([(cos_i(x_f + steps[k] * np.eye(6)[k]) - cos_i(x_f - steps[k] * np.eye(6)[k]))
                   / (2 * steps[k]) for k in range(6)])
    nominal = np.array([1e6, 1.0, 1.0, 1e3, 1.0, 1.0])
    np.testing.assert_allclose(jc * nominal, fd * nominal, rtol=1e-6, atol=1e-9)


# --- interface ΔV (eqs. (25)-(27)) -----------------------------------------------------


@pytest.mark.parametrize("phi_deg,psi_deg,t", [(0.0, 0.0, 0.0), (0.0, 30.0, 100.0),
                                               (15.0, 60.0, 500.0), (-30.0, -120.0, 0.0)])
def test_circular_state_needs_no_deorbit(phi_deg, psi_deg, t):
    # Horizontal state whose *inertial* speed is √(μ/r). ω × r is horizontal and
    # eastward with magnitude ω r cos φ, so V_R solves
    # |V_R (cψ, sψ) + (ω r cφ, 0)| = √(μ/r).
    phi, psi = phi_deg * DEG, psi_deg * DEG
    u = W * R_IF * math.cos(phi)
    vc = math.sqrt(MU / R_IF)
    v_r = -u * math.cos(psi) + math.sqrt((u * math.cos(psi)) ** 2 - u * u + vc * vc)
    x = (R_IF, 0.1, phi, v_r, 0.0, psi)
    r, v = orbit.state_to_eci(x, t, EARTH)
    assert float(np.linalg.norm(v)) == pytest.approx(vc, rel=RTOL_FP)
    # cancellation of two 7.8 km/s vectors: 1e-8 m/s is ~1e-12 relative
    assert orbit.dv_deorbit(r, v, EARTH) == pytest.approx(0.0, abs=1e-8)


def test_interface_dv_hand_values():
    # Entry: 130 km, equator, east, γ = 0, inertial speed v_p = 7933.4 m/s (periapsis
    # of the 130 x 500 km ellipse). Eq. (27): ΔV = v_p − √(μ/r) since v̂_circ ∥ v.
    # Exit on a non-rotating Earth at ψ_f = 20°, inertial speed 7700 m/s, γ_f = 2°:
    # ΔV_recirc = |v − V_c v̂_c| = √((v cγ − V_c)² + (v sγ)²); i_f = 20°.
    vp = math.sqrt(2 * MU / R_IF - 2 * MU / (R_IF + R_P))
    vc = math.sqrt(MU / R_IF)
    x0 = (R_IF, 0.0, 0.0, vp, 0.0, 0.0)
    g = 2.0 * DEG
    xf = (R_IF, 0.3, 0.0, 7700.0, g, 20.0 * DEG)
    res = orbit.interface_dv(x0, 0.0, xf, 600.0, NONROT)
    assert res.i0 == pytest.approx(0.0, abs=1e-15)
    assert res.if_ == pytest.approx(20.0 * DEG, abs=1e-13)
    assert res.delta_i == pytest.approx(20.0 * DEG, abs=1e-13)
    assert res.dv_deorbit == pytest.approx(vp - vc, rel=1e-10)  # difference of 7.8 km/s numbers
    ref_f = math.hypot(7700.0 * math.cos(g) - vc, 7700.0 * math.sin(g))
    assert res.dv_recirc == pytest.approx(ref_f, rel=1e-10)
    assert res.dv_total == pytest.approx(vp - vc + ref_f, rel=1e-10)


def _dv_to_circular_numpy(r, v, mu=MU) -> float:
    """Independent |v − V_c ĉ|: V_c = √(μ/|r|), ĉ the unit of h × r (h = r × v), the
    prograde circular direction in the plane of (r, v); numpy only."""
    r, v = np.asarray(r, float), np.asarray(v, float)
    c = np.cross(np.cross(r, v), r)
    return float(np.linalg.norm(v - math.sqrt(mu / np.linalg.norm(r)) * c / np.linalg.norm(c)))


@pytest.mark.parametrize("incl, raan", [(0.0, 0.0), (51.6 * DEG, 20 * DEG), (97 * DEG, -30 * DEG)])
def test_dv_to_circular_by_hand(incl, raan):
    """At r = r_IF on the x axis with v = (−150, 7700, 0) m/s: h is along +z, so the
    circular direction is +y and V_c = √(3.986e14 / 6 508 137 m) = 7826.008 m/s; the burn
    is (150, 7826.008 − 7700) = (150, 126.008) m/s, |ΔV|² = 22 500 + 15 878.09 =
    38 378.09 m²/s², |ΔV| = 195.903 m/s; the same in any plane (the state rotated)."""
    rot = _rotation(incl, raan)
    r, v = rot @ np.array([R_IF, 0.0, 0.0]), rot @ np.array([-150.0, 7700.0, 0.0])
    assert math.sqrt(MU / R_IF) == pytest.approx(7826.008, abs=1e-3)
    assert orbit.dv_to_circular_squared(tuple(r), tuple(v)) == pytest.approx(38378.09,
                                                                             abs=1e-2)
    assert orbit.dv_to_circular(tuple(r), tuple(v)) == pytest.approx(195.9033, abs=1e-4)
    assert _dv_to_circular_numpy(r, v) == pytest.approx(195.9033, abs=1e-4)


# --- plane change ----------------------------------------------------------------------


def test_plane_change_10deg_at_500km_hand_value():
    # V_c = √(3.986e14 / 6.878137e6) = √(5.79516e7) = 7612.60 m/s;
    # 2 · 7612.60 · sin 5° = 2 · 7612.60 · 0.0871557 = 1326.96 m/s.
    vc = math.sqrt(3.986e14 / 6.878137e6)
    assert vc == pytest.approx(7612.60, abs=0.01)
    assert orbit.plane_change_dv(10.0 * DEG, 500e3) == pytest.approx(
        2 * vc * math.sin(5.0 * DEG), rel=1e-14)
    assert orbit.plane_change_dv(10.0 * DEG, 500e3) == pytest.approx(1326.96, abs=0.01)


def test_plane_change_paper_case2():
    # Paper §IV: 3.73 km/s "at 500 km" (text gives Δi = 28.4° and 28.5°) and 6.08 km/s
    # for 47.1°. The formula gives 3.735 km/s at 28.4° and 3.748 km/s at 28.5°, so the
    # paper's 3.73 matches 28.4° (to its 3 significant figures); 28.5° is 0.5% higher.
    # Tolerance 0.005 km/s = half a unit in the paper's last digit.
    for di, ref in expected_results["plane_change_500km_kms"].items():
        assert orbit.plane_change_dv(di * DEG, PARKING_ALT_M) / 1e3 == pytest.approx(ref, abs=0.005)
    assert orbit.plane_change_dv(28.5 * DEG) / 1e3 == pytest.approx(3.7477, abs=1e-4)
    assert orbit.plane_change_dv(47.1 * DEG) / 1e3 == pytest.approx(6.0832, abs=1e-4)
    # the interface altitude gives a different (larger) baseline: always say which
    assert orbit.plane_change_dv(47.1 * DEG, INTERFACE_ALT_M) > orbit.plane_change_dv(47.1 * DEG)


# --- mission budget --------------------------------------------------------------------


def _hohmann_hand(r1, r2, mu):
    a = math.sqrt(mu / r1) * (math.sqrt(2 * r2 / (r1 + r2)) - 1.0)
    b = math.sqrt(mu / r2) * (1.0 - math.sqrt(2 * r1 / (r1 + r2)))
    return a, b


@pytest.mark.parametrize("planet", [EARTH, NONROT], ids=["rotating", "nonrotating"])
def test_mission_dv_hohmann(planet):
    # Entry state = periapsis of the Hohmann ellipse r_p → 130 km (γ = 0): the only
    # burn is the de-orbit at apoapsis, ΔV_b of the transfer 130 km → 500 km.
    # Exit state = circular at 130 km: apoapsis raise at the interface is the Hohmann
    # periapsis burn ΔV_a and the circularisation at r_p is ΔV_b.
    # Rotating case: V_R = v_inertial − ω r (equator, east: ω × r is along v).
    dva, dvb = _hohmann_hand(R_IF, R_P, MU)
    vp = math.sqrt(2 * MU / R_IF - 2 * MU / (R_IF + R_P))
    vc = math.sqrt(MU / R_IF)
    u = planet.omega * R_IF
    x0 = (R_IF, 0.0, 0.0, vp - u, 0.0, 0.0)
    xf = (R_IF, 0.0, 0.0, vc - u, 0.0, 0.0)
    m = orbit.mission_dv(x0, 0.0, xf, 0.0, planet, PARKING_ALT_M)
    assert m.feasible and m.reason == ""
    # 1e-7 m/s: ΔV of ~100 m/s obtained from differences of ~8 km/s speeds (1e-11 rel)
    assert m.dv_deorbit == pytest.approx(dvb, abs=1e-7)
    assert m.dv_exit_raise == pytest.approx(dva, abs=1e-7)
    assert m.dv_circularize == pytest.approx(dvb, abs=1e-7)
    assert m.dv_total == pytest.approx(dva + 2 * dvb, abs=3e-7)
    assert (dva, dvb) == pytest.approx(orbit.hohmann_dv(R_IF, R_P, MU), abs=1e-9)
    # exit on the Hohmann periapsis: no raise, circularise at apoapsis
    m2 = orbit.mission_dv(x0, 0.0, x0, 0.0, planet)
    assert m2.dv_exit_raise == pytest.approx(0.0, abs=1e-6)
    assert m2.dv_total == pytest.approx(2 * dvb, abs=1e-6)


def _two_body(t, y, mu):
    r = y[:3]
    return np.concatenate([y[3:], -mu * r / np.linalg.norm(r) ** 3])


def _coast_to_radius(r0, v0, r_target, direction):
    """Propagate a two-body arc (forward or backward in time) until |r| = r_target."""
    def ev(t, y, mu):
        return np.linalg.norm(y[:3]) - r_target
    ev.terminal = True
    sol = solve_ivp(_two_body, (0.0, direction * 2e4), np.r_[r0, v0], args=(MU,),
                    method="DOP853", rtol=1e-12, atol=1e-6, events=ev)
    y = sol.y_events[0][0]
    return y[:3], y[3:]


def test_mission_dv_matches_numerical_coast_to_parking_radius():
    # Independent check of the one-burn de-orbit and the r_a ≥ r_p circularisation:
    # propagate the conic numerically to |r| = r_p and take |v − V_c v̂_c| there.
    x0 = (R_IF, 0.0, 0.0, 7600.0, -2.0 * DEG, 0.0)
    xf = (R_IF, 0.5, 0.1, 7780.0, 2.5 * DEG, 20.0 * DEG)  # apoapsis above 500 km
    r0, v0 = orbit.state_to_eci(x0, 0.0, EARTH)
    rf, vf = orbit.state_to_eci(xf, 500.0, EARTH)
    m = orbit.mission_dv(x0, 0.0, xf, 500.0, EARTH)
    assert m.feasible and m.dv_exit_raise == 0.0
    rb, vb = _coast_to_radius(np.array(r0), np.array(v0), R_P, -1.0)
    ra, va = _coast_to_radius(np.array(rf), np.array(vf), R_P, +1.0)
    ref_d = _dv_to_circular_numpy(rb, vb)
    ref_c = _dv_to_circular_numpy(ra, va)
    # integrator tolerance 1e-12 over ~1000 s: ~1e-5 m/s on the crossing velocity
    assert m.dv_deorbit == pytest.approx(ref_d, abs=1e-4)
    assert m.dv_circularize == pytest.approx(ref_c, abs=1e-4)


def test_mission_dv_raise_burn_reaches_parking_radius():
    # Exit with apoapsis below 500 km, γ_i ≠ 0: after the prograde burn the coast's
    # apoapsis (radial velocity = 0) must be at r_p, and the circularisation there
    # is √(μ/r_p) minus the apoapsis speed. Integrated independently.
    xf = (R_IF, 0.0, 0.0, 7400.0, 1.5 * DEG, 10.0 * DEG)
    rf, vf = orbit.state_to_eci(xf, 0.0, EARTH)
    x0 = (R_IF, 0.0, 0.0, 7700.0, -1.0 * DEG, 0.0)  # a feasible entry (apoapsis > 500 km)
    m = orbit.mission_dv(x0, 0.0, xf, 0.0, EARTH)
    assert m.feasible and m.dv_exit_raise > 0.0
    vf = np.array(vf)
    v_new = vf * (1.0 + m.dv_exit_raise / np.linalg.norm(vf))

    def apo(t, y, mu):
        return np.dot(y[:3], y[3:])
    apo.terminal, apo.direction = True, -1
    sol = solve_ivp(_two_body, (0.0, 2e4), np.r_[rf, v_new], args=(MU,), method="DOP853",
                    rtol=1e-12, atol=1e-6, events=apo)
    y = sol.y_events[0][0]
    assert np.linalg.norm(y[:3]) == pytest.approx(R_P, abs=1e-2)  # cm on 6.9e6 m
    assert m.dv_circularize == pytest.approx(math.sqrt(MU / R_P) - np.linalg.norm(y[3:]),
                                             abs=1e-5)


def test_mission_dv_infeasible_entry_is_nan_with_reason():
    # A circular 130 km entry state: its conic never reaches 500 km.
    x = (R_IF, 0.0, 0.0, math.sqrt(MU / R_IF), 0.0, 0.0)
    m = orbit.mission_dv(x, 0.0, x, 0.0, NONROT)
    assert not m.feasible
    assert math.isnan(m.dv_total) and "apoapsis" in m.reason


# --- round trips (hypothesis) ----------------------------------------------------------

states = st.tuples(
    st.floats(R + 20e3, R + 2000e3),           # r
    st.floats(-3.1, 3.1),                      # θ
    st.floats(-1.4, 1.4),                      # φ (away from the poles)
    st.floats(3000.0, 11000.0),                # V_R
    st.floats(-1.2, 1.2),                      # γ
    st.floats(-3.1, 3.1),                      # ψ
)


@settings(max_examples=60, deadline=None)
@given(x=states, t=st.floats(0.0, 5000.0))
def test_state_eci_round_trip(x, t):
    r, v = orbit.state_to_eci(x, t, EARTH)
    back = orbit.eci_to_state(r, v, t, EARTH)
    # angles from atan2 of O(1) ratios: 1e-10 rad; r to 1e-6 m; V to 1e-8 m/s
    assert back[0] == pytest.approx(x[0], abs=1e-6)
    assert back[3] == pytest.approx(x[3], abs=1e-8)
    for k in (1, 2, 4, 5):
        d = (back[k] - x[k] + math.pi) % (2 * math.pi) - math.pi
        assert abs(d) < 1e-10


vec3 = st.tuples(*[st.floats(-1e4, 1e4)] * 3)


@settings(max_examples=60, deadline=None)
@given(x=states, w=vec3)
def test_lvlh_round_trip_and_axes(x, w):
    r, v = orbit.state_to_eci(x, 0.0, EARTH)
    back = orbit.lvlh_to_eci(orbit.eci_to_lvlh(w, r, v), r, v)
    np.testing.assert_allclose(back, w, atol=1e-8)  # 1e-12 relative of 1e4
    # the reference position is purely radial; its velocity has no cross-track part
    # and its along-track part is |h|/|r| (Vallado §3.4)
    rl = orbit.eci_to_lvlh(r, r, v)
    np.testing.assert_allclose(rl, (np.linalg.norm(r), 0.0, 0.0), atol=1e-6)
    vl = orbit.eci_to_lvlh(v, r, v)
    h = np.linalg.norm(np.cross(r, v))
    np.testing.assert_allclose(vl, (np.dot(r, v) / np.linalg.norm(r), h / np.linalg.norm(r), 0.0),
                               atol=1e-8)


@settings(max_examples=30, deadline=None)
@given(x=states, dr=vec3, dv=vec3)
def test_lvlh_state_round_trip(x, dr, dv):
    r, v = orbit.state_to_eci(x, 0.0, EARTH)
    r2 = np.add(r, dr)
    v2 = np.add(v, dv)
    a, b = orbit.eci_state_to_lvlh(tuple(r2), tuple(v2), r, v)
    rb, vb = orbit.lvlh_state_to_eci(a, b, r, v)
    np.testing.assert_allclose(rb, r2, atol=1e-6)
    np.testing.assert_allclose(vb, v2, atol=1e-8)


# --- backends --------------------------------------------------------------------------


def test_float_numpy_casadi_agree():
    xs = [(R_IF, 0.1, 0.05, 7500.0, -0.02, 0.1), (R_IF + 1e3, -0.2, 0.3, 7700.0, 0.03, 0.4),
          (R + 90e3, 1.0, -0.2, 7000.0, 0.0, -0.5)]
    ts = [0.0, 300.0, 700.0]

    def outputs(x, t):
        r, v = orbit.state_to_eci(x, t, EARTH)
        return [orbit.inclination(r, v), orbit.cos_inclination(r, v),
                orbit.dv_to_circular(r, v), *r, *v, *orbit.eci_to_lvlh(v, r, v)]

    ref = np.array([[float(o) for o in outputs(x, t)] for x, t in zip(xs, ts, strict=True)])
    # numpy: vectorised over the three samples at once
    xa = tuple(np.array([x[k] for x in xs]) for k in range(6))
    vec = np.array([np.asarray(o) for o in outputs(xa, np.array(ts))]).T
    np.testing.assert_allclose(vec, ref, rtol=1e-14, atol=1e-9)
    # CasADi SX
    xsym, tsym = ca.SX.sym("x", 6), ca.SX.sym("t")
    f = ca.Function("f", [xsym, tsym], [ca.vertcat(*outputs([xsym[k] for k in range(6)], tsym))])
    cas = np.array([np.array(f(x, t)).ravel() for x, t in zip(xs, ts, strict=True)])
    np.testing.assert_allclose(cas, ref, rtol=1e-13, atol=1e-9)
    # interface budget with symbols too
    x0, xf = ca.SX.sym("x0", 6), ca.SX.sym("xf", 6)
    res = orbit.interface_dv([x0[k] for k in range(6)], 0.0, [xf[k] for k in range(6)], tsym)
    g = ca.Function("g", [x0, xf, tsym], [ca.vertcat(*res)])
    num = orbit.interface_dv(xs[0], 0.0, xs[1], 300.0)
    np.testing.assert_allclose(np.array(g(xs[0], xs[1], 300.0)).ravel(),
                               [float(a) for a in num], rtol=1e-13, atol=1e-12)


def _rotation(incl, raan):
    """R_z(Ω) R_x(i): takes the equatorial plane to a plane of inclination i, node Ω."""
    ci, si, co, so = math.cos(incl), math.sin(incl), math.cos(raan), math.sin(raan)
    rx = np.array([[1, 0, 0], [0, ci, -si], [0, si, ci]])
    rz = np.array([[co, -so, 0], [so, co, 0], [0, 0, 1]])
    return rz @ rx


@pytest.mark.parametrize("incl, raan", [(0.0, 0.0), (40 * DEG, 70 * DEG), (97 * DEG, -30 * DEG)])
def test_mission_dv_eci_hohmann_in_any_plane(incl, raan):
    """mission_dv_eci on inertial vectors: the interface states are on the Hohmann
    ellipse between r_IF and r_p (Vallado §6.3), at a point with γ = ∓3° (entry going
    down, exit coming up, in an inclined plane). The de-orbit burn and the
    circularisation are the Hohmann burn at r_p, √(μ/r_p)(1 − √(2 r_IF/(r_IF + r_p))),
    whatever the plane, and no raise burn is needed."""
    a = 0.5 * (R_IF + R_P)
    e = (R_P - R_IF) / (R_P + R_IF)
    p = a * (1 - e * e)
    h = math.sqrt(MU * p)
    # the point of the ellipse at radius r where the flight-path angle is 3°
    nu = math.acos((p / (R_IF + 20e3) - 1) / e)   # true anomaly at r_IF + 20 km

    def state(sign):   # sign −1: before periapsis (descending), +1: after
        r = p / (1 + e * math.cos(nu))
        vr, vt = sign * MU / h * e * math.sin(nu), h / r
        ang = sign * nu
        pos = r * np.array([math.cos(ang), math.sin(ang), 0.0])
        vel = vr * pos / r + vt * np.array([-math.sin(ang), math.cos(ang), 0.0])
        rot = _rotation(incl, raan)
        return rot @ pos, rot @ vel

    r0, v0 = state(-1)
    rf, vf = state(+1)
    m = orbit.mission_dv_eci(r0, v0, rf, vf, EARTH, R_P - EARTH.radius)
    hohmann_b = math.sqrt(MU / R_P) * (1 - math.sqrt(2 * R_IF / (R_IF + R_P)))
    assert m.feasible and m.reason == ""
    assert m.dv_deorbit == pytest.approx(hohmann_b, rel=1e-9)
    assert m.dv_circularize == pytest.approx(hohmann_b, rel=1e-6)
    assert m.dv_exit_raise == pytest.approx(0.0, abs=1e-6)
    assert m.dv_total == pytest.approx(2 * hohmann_b, rel=1e-6)


def test_mission_dv_eci_raise_burn_in_an_inclined_plane():
    """An exit whose conic's apoapsis is below r_p (here a circular 130 km orbit, in an
    inclined plane): the raise burn is the first Hohmann burn to r_p and the
    circularisation the second, √(μ/r)(√(2 r_p/(r + r_p)) − 1) and
    √(μ/r_p)(1 − √(2 r/(r + r_p)))."""
    rot = _rotation(51.6 * DEG, 20 * DEG)
    vc = math.sqrt(MU / R_IF)
    rf, vf = rot @ np.array([R_IF, 0, 0]), rot @ np.array([0, vc, 0])
    # a feasible entry: periapsis of the Hohmann ellipse (horizontal at r_IF)
    vp = math.sqrt(2 * MU / R_IF - 2 * MU / (R_IF + R_P))
    r0, v0 = rot @ np.array([0, R_IF, 0]), rot @ np.array([-vp, 0, 0])
    m = orbit.mission_dv_eci(r0, v0, rf, vf, EARTH, R_P - EARTH.radius)
    s = R_IF + R_P
    assert m.feasible
    assert m.dv_exit_raise == pytest.approx(vc * (math.sqrt(2 * R_P / s) - 1), rel=1e-9)
    assert m.dv_circularize == pytest.approx(
        math.sqrt(MU / R_P) * (1 - math.sqrt(2 * R_IF / s)), rel=1e-9)
    # the entry is the periapsis of that same Hohmann ellipse: the de-orbit burn is its
    # second burn again, taken at r_p off the circular parking orbit
    assert m.dv_deorbit == pytest.approx(
        math.sqrt(MU / R_P) * (1 - math.sqrt(2 * R_IF / s)), rel=1e-9)
    assert m.dv_total == pytest.approx(
        vc * (math.sqrt(2 * R_P / s) - 1) + 2 * math.sqrt(MU / R_P) * (1 - math.sqrt(2 * R_IF / s)),
        rel=1e-9)
