"""Skip-entry optimal control, problem (28): fast real solves of the paper's vehicle.

Bounds used below and why:
- Δi on target to 1e-6° : the Δi-target mode imposes cos i_f = cos Δi as an
  equality solved to IPOPT's tolerance (1e-8 in scaled units).
- re-integration defect < 1e-4 (scaled state units: 100 km, 7 km/s, 0.1 rad...):
  one RK4 step per ~10 s interval has a local error O(dt^5 f^(5)); measured ~2e-6.
  1e-4 is 10 m of altitude or 0.7 m/s of speed, far below anything the reports show.
"""

import dataclasses
import math

import numpy as np
import pytest

from tradespace.model.aero import MorphingAeroshell
from tradespace.model.constants import DEG, EARTH
from tradespace.model.orbit import plane_change_dv
from tradespace.ocp import (
    ControlBands,
    SkipBoxes,
    SkipEntrySolver,
    SkipProblem,
    SolveOptions,
    Target,
)
from tradespace.ocp.skip import make_bounds

BANDS = ControlBands(arm_deg=2.0, alpha_deg=1.0)


@pytest.fixture(scope="module")
def solver():
    return SkipEntrySolver(MorphingAeroshell())


@pytest.fixture(scope="module")
def sol10(solver):
    return solver.solve(Target("delta_i", 10.0), mode="max_ld", bands=BANDS)


def test_delta_i_target_reached_and_dynamics_obeyed(sol10):
    s = sol10
    assert s.success, s.message
    assert s.delta_i_deg == pytest.approx(10.0, abs=1e-6)
    # re-integration by DOP853 (independent of the NLP's RK4): see module docstring
    assert s.reint.max_defect < 1e-4
    assert abs(s.reint.end_error[0]) < 10.0  # m of altitude after the whole skip
    assert abs(s.reint.end_error[3]) < 1.0  # m/s
    # boundary conditions of (28)
    R = EARTH.radius
    assert s.X[0, 0] - R >= 130e3 - 0.01 and s.X[-1, 0] - R >= 130e3 - 0.01  # IPOPT bound tol
    assert s.X[0, 1] == pytest.approx(0) and s.X[0, 2] == pytest.approx(0)
    assert s.X[0, 5] == pytest.approx(0)
    assert -90 * DEG - 1e-9 <= s.X[0, 4] <= 1e-9 and s.X[-1, 4] >= -1e-9
    # max-L/D bands: side arms 68-70, others 18-20, alpha 8-10, bank 60-90 deg
    U = s.U / DEG
    assert np.all(U[:, [0, 4]] >= 68 - 1e-6) and np.all(U[:, [1, 2, 3, 5, 6, 7]] <= 20 + 1e-6)
    assert np.all((U[:, 8] >= 8 - 1e-6) & (U[:, 8] <= 10 + 1e-6))
    assert np.all((U[:, 9] >= 60 - 1e-6) & (U[:, 9] <= 90 + 1e-6))


def _eci(x, t, planet=EARTH):
    """Rotating-frame state (r, θ, φ, V, γ, ψ) at time t to inertial position and
    velocity, written here with numpy: the Earth-fixed frame turned by ω t, the
    relative velocity from its east/north/up components, plus ω × r."""
    r, th, ph, v, g, ps = x
    lon = th + planet.omega * t
    up = np.array([math.cos(ph) * math.cos(lon), math.cos(ph) * math.sin(lon), math.sin(ph)])
    east = np.array([-math.sin(lon), math.cos(lon), 0.0])
    north = np.cross(up, east)
    pos = r * up
    vel = v * (math.cos(g) * math.cos(ps) * east + math.cos(g) * math.sin(ps) * north
               + math.sin(g) * up) + np.cross([0.0, 0.0, planet.omega], pos)
    return pos, vel


def _dv_to_circular(pos, vel, mu=EARTH.mu):
    """|v − V_c ĉ|: ĉ horizontal, in the plane of (r, v), along the motion."""
    rhat = pos / np.linalg.norm(pos)
    horiz = vel - (vel @ rhat) * rhat
    return float(np.linalg.norm(vel - math.sqrt(mu / np.linalg.norm(pos))
                                * horiz / np.linalg.norm(horiz)))


def test_budget_against_an_independent_computation_and_the_plane_change(sol10):
    """ΔV_deorbit + ΔV_recirc recomputed here from the entry and exit states (the
    vehicle leaves and rejoins circular orbits through the interface points, eqs.
    (25)-(27)), the Δi from the orbit normals, and the paper's claim that the skip
    beats the pure plane change 2 V_c sin(Δi/2) at 130 km."""
    s = sol10
    p0, v0 = _eci(s.X[0], 0.0)
    pf, vf = _eci(s.X[-1], s.tf)
    d0, df = _dv_to_circular(p0, v0), _dv_to_circular(pf, vf)
    assert s.dv_deorbit_mps == pytest.approx(d0, rel=1e-9)
    assert s.dv_recirc_mps == pytest.approx(df, rel=1e-9)
    assert s.dv_total_mps == pytest.approx(d0 + df, rel=1e-9)
    h0, hf = np.cross(p0, v0), np.cross(pf, vf)
    incl = [math.degrees(math.acos(h[2] / np.linalg.norm(h))) for h in (h0, hf)]
    assert abs(incl[1] - incl[0]) == pytest.approx(10.0, abs=1e-6)
    # (28)'s cost is ΔV_d² + ΔV_r² in (km/s)²
    assert s.objective == pytest.approx((d0**2 + df**2) / 1e6, rel=1e-6, abs=1e-9)
    pc = 2 * math.sqrt(EARTH.mu / (EARTH.radius + 130e3)) * math.sin(math.radians(10) / 2)
    assert s.dv_plane_change_130_mps == pytest.approx(pc, rel=1e-12)
    assert s.savings_pct == pytest.approx(100 * (1 - (d0 + df) / pc), rel=1e-9)
    assert s.dv_total_mps < pc   # the paper's claim: a skip that saves nothing is useless


def test_heading_and_delta_i_targets_agree(solver, sol10):
    """The paper's way (a heading target, Δi computed after) and ours (Δi imposed)
    agree: the heading that gives Δi = 10° is found by secant iteration on heading
    solves, and its cost matches the Δi-target optimum. The Δi-target problem is
    the heading problem with the heading freed, so its cost can only be lower."""
    h0, h1 = sol10.heading_f_deg - 0.3, sol10.heading_f_deg + 0.3
    s0 = solver.solve(Target("heading", h0), mode="max_ld", bands=BANDS, warm=sol10)
    s1 = solver.solve(Target("heading", h1), mode="max_ld", bands=BANDS, warm=sol10)
    for _ in range(6):
        assert s0.success and s1.success
        h2 = h1 + (10.0 - s1.delta_i_deg) * (h1 - h0) / (s1.delta_i_deg - s0.delta_i_deg)
        s0, s1, h0, h1 = s1, solver.solve(Target("heading", h2), mode="max_ld", bands=BANDS,
                                          warm=s1), h1, h2
        if abs(s1.delta_i_deg - 10.0) < 1e-4:
            break
    assert s1.delta_i_deg == pytest.approx(10.0, abs=1e-4)
    assert sol10.objective <= s1.objective + 1e-6
    # measured: 1053.4 vs 1037.1 m/s (1.6%): fixing the heading fixes where the exit
    # conic's node falls, which the Δi target leaves free. Agreement within 2.5%.
    assert s1.dv_total_mps == pytest.approx(sol10.dv_total_mps, rel=0.025)


def test_warm_start_from_neighbour(solver, sol10):
    w = solver.solve(Target("delta_i", 11.0), mode="max_ld", bands=BANDS, warm=sol10)
    assert w.success and w.attempts[0][0] == "warm"
    assert w.delta_i_deg == pytest.approx(11.0, abs=1e-6)
    # a larger plane change costs more
    assert w.dv_total_mps > sol10.dv_total_mps


def test_midpoint_band_respected(solver, sol10):
    band = (70.0, 75.0)  # below the unconstrained middle node (~83 km): the band is active
    s = solver.solve(Target("delta_i", 10.0), mode="max_ld", bands=BANDS, mid_band_km=band,
                     warm=sol10)
    assert s.success, s.message
    mid = (s.X[s.U.shape[0] // 2, 0] - EARTH.radius) / 1e3
    assert band[0] - 1e-6 <= mid <= band[1] + 1e-6
    assert s.reint.max_defect < 1e-4
    # forcing the vehicle off its optimum cannot lower the cost
    assert s.objective >= sol10.objective - 1e-9


def test_unreachable_target_fails_without_raising():
    """A 1500 kg shell banded at max L/D cannot turn 85° in one skip from 130 km."""
    s = SkipEntrySolver(MorphingAeroshell(), options=SolveOptions(max_iter=60))
    sol = s.solve(Target("delta_i", 85.0), mode="max_ld", bands=BANDS)
    assert not sol.success
    assert sol.status != "Solve_Succeeded" or abs(sol.delta_i_deg - 85.0) > 1e-3
    assert "not reached" in sol.message
    assert sol.X.shape == (51, 6)  # the best iterate is kept


def test_bad_mode_and_target_are_clear_errors():
    v = MorphingAeroshell()
    with pytest.raises(ValueError, match="mode"):
        make_bounds(v, 10, Target("delta_i", 5.0), mode="fastest")
    with pytest.raises(ValueError, match=r"\(0, 90\]"):
        Target("delta_i", -3.0)
    with pytest.raises(ValueError, match="kind"):
        Target("inclination", 3.0)
    # 2 V_c sin(Δi/2) (Vallado §6.4), V_c = √(μ/r) at 130 km
    assert float(plane_change_dv(0.1, 130e3)) == pytest.approx(
        2 * math.sqrt(EARTH.mu / (EARTH.radius + 130e3)) * math.sin(0.05), rel=1e-14)


# --- solution object, build cache, strategy steps ------------------------------------


def test_node_loads_are_the_physics_at_every_node(sol10):
    """At each node, from the states and the aerodynamic coefficients alone: q = ½ρV²
    with ρ = ρ_SL exp(−h/H); Sutton-Graves q̇ = k √(ρ/r_n) V³ with the paper's k =
    1.83e-4 (eq. (29)); and the load invariant n m g₀ / q = S |C_R(u)|, C_R = (C_A, C_T,
    C_N) the body-axis force coefficients (a rotation to wind axes keeps the norm).
    The stored peak (dense re-integration) is at least every node's value."""
    s = sol10
    loads = s.node_loads()
    assert set(loads) == {"density_kg_m3", "q_pa", "heat_rate_w_m2", "load_factor_g"}
    N = s.U.shape[0]
    assert all(v.shape == (N + 1,) for v in loads.values())
    P, veh = EARTH, s.vehicle
    Uq = np.vstack([s.U, s.U[-1:]])   # node N takes the last interval's controls
    for k in range(N + 1):
        r, v = s.X[k, 0], s.X[k, 3]
        rho = P.rho_sl * math.exp(-(r - P.radius) / P.scale_height)
        q = 0.5 * rho * v * v
        assert loads["density_kg_m3"][k] == pytest.approx(rho, rel=1e-12)
        assert loads["q_pa"][k] == pytest.approx(q, rel=1e-12)
        assert loads["heat_rate_w_m2"][k] == pytest.approx(
            1.83e-4 * math.sqrt(rho / veh.nose_radius_m) * v**3, rel=1e-12)
        c = veh.shell_coefficients(tuple(Uq[k, :-1]))
        cr = math.sqrt(float(c.CA) ** 2 + float(c.CT) ** 2 + float(c.CN) ** 2)
        assert loads["load_factor_g"][k] * veh.mass_kg * P.g_sl / q == pytest.approx(
            float(c.S) * cr, rel=1e-12)
    m = s.metrics
    assert m["peak_heat_rate_w_cm2"] >= np.max(loads["heat_rate_w_m2"]) / 1e4 * (1 - 1e-6)
    assert m["peak_dynamic_pressure_kpa"] >= np.max(loads["q_pa"]) / 1e3 * (1 - 1e-6)
    # the stored peak is never below a node value (nodes take the control of the
    # interval starting there; the switch side of each node is in the peak)
    assert m["peak_load_factor_g"] >= np.max(loads["load_factor_g"]) * (1 - 1e-6)
    assert not hasattr(s, "summary") and not hasattr(s, "trajectory")


def test_build_cache_counts_build_time_and_accepts_a_dict():
    from tradespace.ocp import BuildCache
    from tradespace.ocp.cache import DICT_KEY

    c = BuildCache()
    assert len(c) == 0 and c.build_s == 0.0
    opts = SolveOptions(n_intervals=10)
    s1 = SkipEntrySolver(MorphingAeroshell(), options=opts, cache=c)
    assert len(c) == 1 and c.build_s == pytest.approx(s1.ms.build_s) and c.build_s > 0
    s2 = SkipEntrySolver(MorphingAeroshell(mass_kg=1800.0), options=opts, cache=c)
    assert s2.ms is s1.ms and len(c) == 1  # mass is an NLP parameter: same family
    s3 = SkipEntrySolver(MorphingAeroshell(n_arms=6), options=opts, cache=c)
    assert s3.ms is not s1.ms and len(c) == 2
    before = c.build_s
    _ = s1.ms.solver  # an IPOPT set-up built lazily is counted too
    assert c.build_s > before
    total = c.build_s
    c.clear()
    assert len(c) == 0 and c.build_s == pytest.approx(total)  # never decreases
    # a plain dict (deprecated): a BuildCache is kept inside it under a fixed key
    d = {"other": 1}
    with pytest.warns(DeprecationWarning):
        a = SkipEntrySolver(MorphingAeroshell(), options=opts, cache=d)
    with pytest.warns(DeprecationWarning):
        b = SkipEntrySolver(MorphingAeroshell(), options=opts, cache=d)
    assert a.ms is b.ms and isinstance(d[DICT_KEY], BuildCache) and d["other"] == 1
    assert a.cache is d[DICT_KEY] and len(a.cache) == 1
    with pytest.raises(TypeError, match="BuildCache"):
        SkipEntrySolver(MorphingAeroshell(), options=opts, cache=[])


def test_strategy_steps_alone(solver, sol10):
    from tradespace.ocp import strategy as S

    problem = SkipProblem(Target("delta_i", 11.0), solver.vehicle, "max_ld", None, BANDS,
                          SkipBoxes())
    b = solver.bounds(problem)
    job = S.SolveJob(problem, b, {})
    # the warm-start step alone: one attempt labelled "warm", on target
    rec = S.Attempts(solver.ms, job, EARTH, solver.options.target_tol_deg)
    assert S.warm_start_step(solver, rec, sol10.warm)
    assert [a[0] for a in rec.records] == ["warm"] and rec.best.success
    assert S.on_target(rec.best, job.problem.target, EARTH, 1e-4)
    assert not S.on_target(rec.best, Target("delta_i", 12.0), EARTH, 1e-4)
    # the max-L/D seed is wanted in free mode on the morphing shell only
    assert not S.wants_max_ld_seed(solver, job)
    free = S.SolveJob(dataclasses.replace(problem, mode="free"), b, {})
    assert S.wants_max_ld_seed(solver, free)
    # simulated guesses: the picks are dynamically flown skips with labels
    picked = S.picked_guesses(solver, job, 2)
    assert len(picked) == 2 and all(g.label.startswith("sim(") for g in picked)
    assert picked[0].X.shape == (solver.options.n_intervals + 1, 6)


def test_fallback_guess_inside_the_control_box():
    from tradespace.ocp.guesses import fallback_guess

    v = MorphingAeroshell()
    b = make_bounds(v, 20, Target("delta_i", 5.0), mode="max_ld", bands=BANDS)
    g = fallback_guess(v, b, 20, EARTH)
    assert g.X.shape == (21, 6) and g.U.shape == (20, 10) and g.label == "fallback"
    assert np.all(g.U >= np.asarray(b.u_lb) - 1e-15) and np.all(g.U <= np.asarray(b.u_ub) + 1e-15)


def test_free_mode_records_the_max_ld_seed(solver):
    s = solver.solve(Target("delta_i", 10.0), mode="free", bands=BANDS)
    labels = [a[0] for a in s.attempts]
    assert s.success, s.message
    assert labels[0].startswith("max_ld-seed/sim(") and labels[-1] == "free<-max_ld"
    assert s.iterations == sum(a[3] for a in s.attempts)


def test_limit_constraints_are_the_heating_functions():
    from tradespace.model.dynamics import aero_forces, density
    from tradespace.model.heating import dynamic_pressure, load_factor, sutton_graves
    from tradespace.ocp.skip import Limits, limit_constraints, vehicle_params

    v = MorphingAeroshell()
    path, integral = limit_constraints(v, EARTH, Limits.PATH + Limits.INTEGRAL)
    c = {k.name: k.fun for k in path + integral}
    x = (EARTH.radius + 70e3, 0.1, 0.02, 7600.0, -0.01, 0.1)
    u = tuple(v.default_controls()) + (1.2,)
    p = vehicle_params(v)
    rho = density(70e3, EARTH)
    f = aero_forces(x, u[:-1], v, EARTH)
    q_sg = sutton_graves(rho, x[3], v.nose_radius_m)
    assert float(c["heat_rate_w_cm2"](x, u, p)) == pytest.approx(q_sg / 1e4, rel=1e-14)
    assert float(c["heat_load_kj_cm2"](x, u, p)) == pytest.approx(q_sg / 1e7, rel=1e-14)
    assert float(c["dynamic_pressure_kpa"](x, u, p)) == pytest.approx(
        dynamic_pressure(rho, x[3]) / 1e3, rel=1e-14)
    assert float(c["load_factor_g"](x, u, p)) == pytest.approx(
        load_factor(f.L, f.D, f.Y, v.mass_kg, EARTH.g_sl), rel=1e-12)
