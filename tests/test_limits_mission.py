"""Design limits as constraints and the mission-level objective (beyond the paper).

Tolerances:
- limits are imposed at the 51 nodes; between nodes the re-integrated heat rate can
  exceed the limit slightly (controls are constant on ~12 s intervals): measured
  +0.08% at 75 W/cm²; we allow 0.5%.
- the heat-load limit uses the trapezoid rule on the nodes; the dense re-integrated
  integral differs by the quadrature error, measured < 0.1%; we allow 1%.
- the dynamic-pressure limit (a function of the state only, like the heat rate):
  measured +0.60% between the nodes at 85% of the free peak; we allow 1%.
- the load-factor limit depends on the controls too: see
  test_load_factor_limit_respected_between_nodes (a gap of the node-only constraint).
"""

import numpy as np
import pytest

from tradespace.model.aero import MorphingAeroshell
from tradespace.model.constants import EARTH
from tradespace.ocp import ControlBands, Limits, SkipEntrySolver, SolveOptions, Target
from tradespace.ocp.skip import mission_cost_squared

BANDS = ControlBands(arm_deg=2.0, alpha_deg=1.0)
T10 = Target("delta_i", 10.0)


@pytest.fixture(scope="module")
def free_of_limits():
    return SkipEntrySolver(MorphingAeroshell()).solve(T10, mode="max_ld", bands=BANDS)


def test_heat_rate_limit_respected_and_costs_dv(free_of_limits):
    a = free_of_limits
    peak = a.metrics["peak_heat_rate_w_cm2"]
    limit = 0.85 * peak  # below the unconstrained peak: the limit must bind
    s = SkipEntrySolver(MorphingAeroshell(), limits=Limits(heat_rate_w_cm2=limit))
    b = s.solve(T10, mode="max_ld", bands=BANDS, warm=a)
    assert b.success, b.message
    assert b.delta_i_deg == pytest.approx(10.0, abs=1e-6)
    assert np.max(b.node_loads()["heat_rate_w_m2"]) / 1e4 <= limit * (1 + 1e-6)  # at the nodes
    assert b.metrics["peak_heat_rate_w_cm2"] <= limit * 1.005  # dense re-integration
    assert b.reint.max_defect < 1e-4
    # a binding constraint cannot lower the optimum of (28)'s cost
    assert b.objective > a.objective


def test_heat_load_limit_respected(free_of_limits):
    a = free_of_limits
    limit = 0.9 * a.metrics["heat_load_kj_cm2"]
    s = SkipEntrySolver(MorphingAeroshell(), limits=Limits(heat_load_kj_cm2=limit))
    b = s.solve(T10, mode="max_ld", bands=BANDS, warm=a)
    assert b.success, b.message
    assert b.metrics["heat_load_kj_cm2"] <= limit * 1.01
    assert b.objective > a.objective


@pytest.fixture(scope="module")
def q_limited(free_of_limits):
    limit = 0.85 * free_of_limits.metrics["peak_dynamic_pressure_kpa"]
    s = SkipEntrySolver(MorphingAeroshell(), limits=Limits(dynamic_pressure_kpa=limit))
    return limit, s.solve(T10, mode="max_ld", bands=BANDS, warm=free_of_limits)


@pytest.fixture(scope="module")
def n_limited(free_of_limits):
    limit = 0.85 * free_of_limits.metrics["peak_load_factor_g"]
    s = SkipEntrySolver(MorphingAeroshell(), limits=Limits(load_factor_g=limit))
    return limit, s.solve(T10, mode="max_ld", bands=BANDS, warm=free_of_limits)


def test_dynamic_pressure_limit_respected_on_the_dense_trajectory(free_of_limits, q_limited):
    """q ≤ limit at the nodes (IPOPT's tolerance) and, recomputed here as ½ρV² on the
    DOP853 re-integration, within 1 % between them; the binding limit costs ΔV."""
    limit, b = q_limited
    assert b.success, b.message
    assert b.delta_i_deg == pytest.approx(10.0, abs=1e-6)
    assert np.max(b.node_loads()["q_pa"]) / 1e3 <= limit * (1 + 1e-6)
    x = b.reint.x
    rho = EARTH.rho_sl * np.exp(-(x[:, 0] - EARTH.radius) / EARTH.scale_height)
    q_dense = 0.5 * rho * x[:, 3] ** 2 / 1e3
    assert q_dense.max() <= limit * 1.01
    assert b.metrics["peak_dynamic_pressure_kpa"] == pytest.approx(q_dense.max(), rel=1e-9)
    assert b.objective > free_of_limits.objective


def _dense_load_factor(sol):
    """|(C_A, C_T, C_N)| q S / (m g₀) on the re-integration, each sample with the controls
    of its interval, from the body-axis coefficients."""
    veh, x = sol.vehicle, sol.reint.x
    out = np.empty(len(x))
    for i, (xi, k) in enumerate(zip(x, sol.reint.u_index, strict=True)):
        c = veh.shell_coefficients(tuple(sol.U[k, :-1]))
        rho = EARTH.rho_sl * np.exp(-(xi[0] - EARTH.radius) / EARTH.scale_height)
        cr = np.sqrt(float(c.CA) ** 2 + float(c.CT) ** 2 + float(c.CN) ** 2)
        out[i] = 0.5 * rho * xi[3] ** 2 * float(c.S) * cr / (veh.mass_kg * EARTH.g_sl)
    return out


def test_load_factor_limit_respected_at_the_nodes(free_of_limits, n_limited):
    limit, b = n_limited
    assert b.success, b.message
    assert b.delta_i_deg == pytest.approx(10.0, abs=1e-6)
    assert np.max(b.node_loads()["load_factor_g"]) <= limit * (1 + 1e-6)
    assert b.objective > free_of_limits.objective
    # the stored peak: the dense samples (each interval's own controls) and, where the
    # controls switch, the node with the next interval's controls
    dense = _dense_load_factor(b)
    veh, ri = b.vehicle, b.reint
    switch = []
    for i in np.flatnonzero(np.diff(ri.u_index) != 0):
        c = veh.shell_coefficients(tuple(b.U[ri.u_index[i + 1], :-1]))
        xi = ri.x[i]
        rho = EARTH.rho_sl * np.exp(-(xi[0] - EARTH.radius) / EARTH.scale_height)
        cr = np.sqrt(float(c.CA) ** 2 + float(c.CT) ** 2 + float(c.CN) ** 2)
        switch.append(0.5 * rho * xi[3] ** 2 * float(c.S) * cr / (veh.mass_kg * EARTH.g_sl))
    assert b.metrics["peak_load_factor_g"] == pytest.approx(max(dense.max(), max(switch)), rel=1e-6)


def test_load_factor_limit_respected_between_nodes(n_limited):
    """The load factor depends on the controls, so its limit is imposed at both ends of
    every interval (node k+1 with interval k's control too, ``Constraint.both_ends``):
    the dense re-integrated peak then stays within 1 % of it. Measured before that
    (nodes with the starting interval's control only): 4.8 % above."""
    limit, b = n_limited
    assert np.max(b.node_loads()["load_factor_g"]) <= limit * (1 + 1e-6)
    assert _dense_load_factor(b).max() <= limit * 1.01


def test_limits_reject_bad_values():
    with pytest.raises(ValueError, match="heat_rate_w_cm2"):
        Limits(heat_rate_w_cm2=-5.0)
    with pytest.raises(ValueError, match="load_factor_g"):
        Limits(load_factor_g=float("nan"))


def _mission_by_propagation(x0, xf, tf, parking_alt_m=500e3):
    """The mission budget of docs/model.md §5 computed independently: the entry conic
    coasted back numerically to the parking radius r_p (the de-orbit burn there is the
    difference from the circular velocity), the exit conic coasted forward to r_p, or,
    if its apoapsis is below r_p, a prograde burn found by bisection that puts the
    apoapsis (integrated) at r_p, then the circularisation there."""
    from scipy.integrate import solve_ivp
    from test_orbit import _coast_to_radius, _two_body

    from tradespace.model.orbit import state_to_eci

    mu, rp = EARTH.mu, EARTH.radius + parking_alt_m

    def dv_circ(r, v):
        rhat = r / np.linalg.norm(r)
        horiz = v - (v @ rhat) * rhat
        return np.linalg.norm(v - np.sqrt(mu / np.linalg.norm(r)) * horiz /
                              np.linalg.norm(horiz))

    def apoapsis(r, v):   # of the two-body conic, from its energy and |h|
        eps = 0.5 * v @ v - mu / np.linalg.norm(r)
        h = np.linalg.norm(np.cross(r, v))
        a = -mu / (2 * eps)
        return a * (1 + np.sqrt(1 + 2 * eps * h * h / mu**2))

    r0, v0 = (np.array(c) for c in state_to_eci(x0, 0.0, EARTH))
    rf, vf = (np.array(c) for c in state_to_eci(xf, tf, EARTH))
    rb, vb = _coast_to_radius(r0, v0, rp, -1.0)
    dv_d = dv_circ(rb, vb)
    if apoapsis(rf, vf) >= rp:
        ra, va = _coast_to_radius(rf, vf, rp, +1.0)
        return dv_d, 0.0, dv_circ(ra, va)
    lo, hi = 1.0, 1.2   # speed factor of the prograde burn
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if apoapsis(rf, mid * vf) < rp else (lo, mid)
    v_new = 0.5 * (lo + hi) * vf

    def apo(t, y, mu):
        return y[:3] @ y[3:]
    apo.terminal, apo.direction = True, -1
    sol = solve_ivp(_two_body, (0.0, 2e4), np.r_[rf, v_new], args=(mu,), method="DOP853",
                    rtol=1e-12, atol=1e-6, events=apo)
    y = sol.y_events[0][0]
    assert np.linalg.norm(y[:3]) == pytest.approx(rp, abs=0.1)
    return dv_d, np.linalg.norm(v_new) - np.linalg.norm(vf), np.sqrt(mu / rp) - np.linalg.norm(
        y[3:])


def test_mission_cost_is_the_mission_budget(free_of_limits):
    """The NLP's smooth mission cost equals the burns computed by propagation (above)
    squared and summed; the solution's dv_mission_mps is their sum."""
    a = free_of_limits
    burns = _mission_by_propagation(tuple(a.X[0]), tuple(a.X[-1]), a.tf)
    c = float(mission_cost_squared(tuple(a.X[0]), tuple(a.X[-1]), a.tf, EARTH, 500e3))
    # propagation to 1e-12 relative over ~1000 s: ~1e-4 m/s on each burn
    assert c == pytest.approx(sum(b * b for b in burns), rel=1e-6)
    assert a.dv_mission_mps == pytest.approx(sum(burns), abs=1e-3)


def test_mission_objective_solves(free_of_limits):
    s = SkipEntrySolver(MorphingAeroshell(), options=SolveOptions(objective="mission"))
    b = s.solve(T10, mode="max_ld", bands=BANDS, warm=free_of_limits)
    assert b.success, b.message
    burns = _mission_by_propagation(tuple(b.X[0]), tuple(b.X[-1]), b.tf)
    burns_a = _mission_by_propagation(tuple(free_of_limits.X[0]), tuple(free_of_limits.X[-1]),
                                      free_of_limits.tf)
    # optimising the mission cost cannot do worse on it than the interface optimum
    assert sum(x * x for x in burns) <= sum(x * x for x in burns_a) * (1 + 1e-6)
    assert b.dv_mission_mps == pytest.approx(sum(burns), abs=1e-3)


def test_interface_sum_objective_lowers_the_total(free_of_limits):
    """(28) minimises ΔV_d² + ΔV_r², not the total the reports show; the option
    "interface_sum" minimises the total itself, started from (28)'s optimum, so its
    total can only be lower (measured 997.5 vs 1037.1 m/s at Δi = 10°)."""
    s = SkipEntrySolver(MorphingAeroshell(), options=SolveOptions(objective="interface_sum"))
    b = s.solve(T10, mode="max_ld", bands=BANDS, warm=free_of_limits)
    assert b.success, b.message
    assert b.dv_total_mps <= free_of_limits.dv_total_mps + 1e-6
    assert b.objective == pytest.approx(
        (np.hypot(b.dv_deorbit_mps, 1.0) + np.hypot(b.dv_recirc_mps, 1.0)) / 1e3, rel=1e-6)
