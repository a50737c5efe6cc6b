"""Closed-loop flight of dispersed cases (tradespace.ocp.guidance): open loop and
replanning against the nominal optimum, a +20 % density bias against an independent
estimate, an independent re-integration of a flown sample, the delivered ΔV against a
closed form, outcomes and input checks. Small real solves (24 intervals)."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from tradespace.model.aero import MorphingAeroshell
from tradespace.model.constants import DEG, EARTH
from tradespace.model.dispersions import PERTURBATION_GRID_KM, DispersedCase, Dispersions
from tradespace.model.dynamics import eom
from tradespace.model.orbit import dv_to_circular, inclination, state_to_eci
from tradespace.model.vehicle import FixedCoefficients
from tradespace.ocp import SkipEntrySolver, Target
from tradespace.ocp import guidance as guidance_module
from tradespace.ocp.guidance import (
    MIN_HORIZON_S,
    OUTCOMES,
    REPLAN_BACKOFF_AFTER,
    REPLAN_MAX_ITER,
    SAMPLE_COLUMNS,
    Guidance,
    fly,
    plane_fix_dv,
)
from tradespace.ocp.problem import SkipProblem
from tradespace.ocp.skip import Limits
from tradespace.ocp.solve import SolveOptions

N = 24
TARGET = Target("delta_i", 10.0)
DENSE_20 = dataclasses.replace(DispersedCase.nominal(), density_factor=1.2)


def _point(mode):
    vehicle = MorphingAeroshell()
    solver = SkipEntrySolver(vehicle, options=SolveOptions(n_intervals=N))
    problem = SkipProblem(TARGET, vehicle, mode=mode)
    sol = solver.solve_problem(problem)
    assert sol.success, sol.message
    return solver, problem, sol


@pytest.fixture(scope="module")
def rigid():
    return _point("rigid")


@pytest.fixture(scope="module")
def max_ld():
    return _point("max_ld")


def test_open_loop_without_dispersion_flies_the_optimum_to_integration_tolerance(rigid):
    solver, problem, sol = rigid
    s = fly(problem, sol, DispersedCase.nominal(), Guidance("open_loop"), solver=solver)
    assert s.outcome == "ok", s.message
    # the re-integration checks of a solve: the end state within 10 m, 1 m/s of the NLP's
    x_end = np.array([s.trajectory[k][-1] for k in ("r", "theta", "phi", "v", "gamma", "psi")])
    assert abs(x_end[0] - sol.X[-1, 0]) < 10.0 and abs(x_end[3] - sol.X[-1, 3]) < 1.0
    assert abs(s.delta_i_miss_deg) < 1e-3
    assert s.dv_total_mps == pytest.approx(sol.dv_total_mps, rel=1e-4)
    assert s.exit_time_s == pytest.approx(sol.tf, abs=5.0)
    assert s.peak_heat_rate_w_cm2 == pytest.approx(sol.metrics["peak_heat_rate_w_cm2"], rel=1e-3)
    assert s.heat_load_kj_cm2 == pytest.approx(sol.metrics["heat_load_kj_cm2"], rel=1e-3)
    assert s.replans == 0 and s.density_estimate == 1.0
    assert set(s.columns()) == set(SAMPLE_COLUMNS)


def test_open_loop_counts_the_mission_budget_with_the_mission_objective():
    # the parking-orbit objective: its optimum enters above the interface, coasts long
    # and leaves just climbing; the flown budget is the solution's mission ΔV
    vehicle = MorphingAeroshell()
    solver = SkipEntrySolver(vehicle, options=SolveOptions(n_intervals=N, objective="mission"))
    problem = SkipProblem(TARGET, vehicle, mode="rigid")
    sol = solver.solve_problem(problem)
    assert sol.success, sol.message
    s = fly(problem, sol, DispersedCase.nominal(), Guidance("open_loop"), solver=solver)
    assert s.outcome == "ok", s.message
    assert abs(s.delta_i_miss_deg) < 0.01
    assert s.dv_total_mps == pytest.approx(sol.dv_mission_mps, rel=1e-3)
    assert abs(s.dv_total_mps - sol.dv_total_mps) > 100.0  # not the interface budget


@pytest.mark.parametrize("point", ["rigid", "max_ld"])
def test_replan_without_dispersion_reproduces_the_optimum(point, request):
    solver, problem, sol = request.getfixturevalue(point)
    s = fly(problem, sol, DispersedCase.nominal(), Guidance("replan", replan_s=20.0),
            solver=solver)
    assert s.outcome == "ok", s.message
    assert abs(s.delta_i_miss_deg) < 0.01
    assert s.dv_total_mps == pytest.approx(sol.dv_total_mps, rel=1e-3)
    # replans at 0, 20, 40, ... while more than 30 s of the plan remain
    assert abs(s.replans - (1 + (sol.tf - 30.0) / 20.0)) <= 1.0
    assert s.replan_failures == 0 and s.replan_iterations > 0
    assert abs(s.dv_correction_mps) < 1e-3


def _lift_heading_change_rad(sol) -> float:
    """∫ L sin σ / (m V cos γ) dt along the nominal re-integration: the part of the heading
    change the lift makes (eq. 13's first term), by the trapezoid rule."""
    ri, v = sol.reint, sol.vehicle
    r, vel, gam = ri.x[:, 0], ri.x[:, 3], ri.x[:, 4]
    rho = 1.225 * np.exp(-(r - EARTH.radius) / 8500.0)
    CL, S = ri.coefficients[ri.u_index, 2], ri.coefficients[ri.u_index, 3]
    bank = sol.U[ri.u_index, -1]
    f = 0.5 * rho * vel**2 * S * CL * np.sin(bank) / (v.mass_kg * vel * np.cos(gam))
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(ri.t)))


def test_density_bias_open_loop_misses_as_the_lift_heading_change_predicts(rigid):
    solver, problem, sol = rigid
    s = fly(problem, sol, DENSE_20, Guidance("open_loop"), solver=solver)
    # lift ∝ ρ: +20 % density turns the heading by ≈ 0.2 × the lift's share of it more
    expected = 0.2 * _lift_heading_change_rad(sol) / DEG
    assert expected > 0.5
    assert 0.5 * expected < s.delta_i_miss_deg < 2.0 * expected
    assert s.outcome in OUTCOMES


def test_density_bias_replan_brings_the_miss_below_two_hundredths(rigid):
    solver, problem, sol = rigid
    s = fly(problem, sol, DENSE_20, Guidance("replan"), solver=solver)
    assert s.outcome == "ok", s.message
    assert abs(s.delta_i_miss_deg) < 0.02
    assert s.density_estimate == 1.0


def test_density_estimate_recovers_the_bias_and_the_banded_mode_reaches_the_target(max_ld):
    solver, problem, sol = max_ld
    s = fly(problem, sol, DENSE_20, Guidance("replan", estimate_density=True), solver=solver)
    assert s.outcome == "ok", s.message
    assert s.density_estimate == pytest.approx(1.2, rel=1e-3)
    assert abs(s.delta_i_miss_deg) < 0.02
    assert s.replan_failures == 0


def test_a_lift_deficit_is_flown_out_with_the_nearest_reachable_inclination(rigid):
    # 3 % less lift: the nominal controls top out below the exit interface; no plan
    # reaches Δi = 10° after the dip, so the replans fly the largest Δi they can reach
    # and the vehicle exits with a smaller miss than the open loop, corrected by a burn
    solver, problem, sol = rigid
    case = dataclasses.replace(DispersedCase.nominal(), lift_factor=0.97)
    blind = fly(problem, sol, case, Guidance("open_loop"), solver=solver)
    assert blind.outcome == "skip_out" and blind.delta_i_miss_deg < 0
    s = fly(problem, sol, case, Guidance("replan"), solver=solver)
    assert s.outcome == "ok", s.message
    assert blind.delta_i_miss_deg < s.delta_i_miss_deg < -0.01
    assert s.replan_failures > 0 and s.dv_correction_mps > 0


def test_replans_that_make_no_plan_back_off_and_the_last_plan_is_flown(rigid, monkeypatch):
    # every solve fails: replans at t = 0, 20, 40 s, then 2, 4, 8, … periods apart
    # while more than MIN_HORIZON_S of the nominal plan remains; the nominal plan is
    # flown throughout, which on the nominal case is the open loop
    solver, problem, sol = rigid
    blind = fly(problem, sol, DispersedCase.nominal(), Guidance("open_loop"), solver=solver)
    monkeypatch.setattr(guidance_module._Replanner, "_attempt", lambda *a, **k: None)
    s = fly(problem, sol, DispersedCase.nominal(), Guidance("replan"), solver=solver)
    times, t, gap = [], 0.0, 20.0
    while sol.tf - t > MIN_HORIZON_S:
        times.append(t)
        if len(times) >= REPLAN_BACKOFF_AFTER:
            gap = 20.0 * 2 ** (len(times) - REPLAN_BACKOFF_AFTER + 1)
        t += gap
    assert len(times) > REPLAN_BACKOFF_AFTER + 1
    assert s.replans == s.replan_failures == len(times)
    assert s.outcome == "guidance_failed"
    assert s.delta_i_deg == pytest.approx(blind.delta_i_deg, abs=1e-9)
    assert s.exit_time_s == pytest.approx(blind.exit_time_s, abs=1e-6)


def test_target_solves_have_the_full_iterations_until_one_converges(rigid, monkeypatch):
    # the first replan captures the dispersed state from the nominal plan (measured: up
    # to a few hundred iterations); once one replan converged on target, the rest are
    # warm with its multipliers and capped at REPLAN_MAX_ITER
    solver, problem, sol = rigid
    seen = []
    inner = guidance_module._Replanner._attempt

    def spy(self, ms, bounds, w0, params, lam):
        seen.append((ms._opts["ipopt.max_iter"], lam[0] is None))
        return inner(self, ms, bounds, w0, params, lam)

    monkeypatch.setattr(guidance_module._Replanner, "_attempt", spy)
    s = fly(problem, sol, DENSE_20, Guidance("replan"), solver=solver)
    assert s.outcome == "ok", s.message
    assert seen[0] == (solver.options.max_iter, True)
    assert solver.options.max_iter > REPLAN_MAX_ITER
    assert seen[1] == (REPLAN_MAX_ITER, False)
    assert all(m == REPLAN_MAX_ITER for m, _ in seen[1:])
    assert len(seen) >= s.replans > 1


def test_a_dive_steeper_than_the_path_box_is_a_crash(rigid):
    # lift pushed down (bank 180°) from a steep dive at 60 km: the flight ends where the
    # flight-path angle crosses −80° (the path box of problem 28), before the
    # equations of motion's singularity at −90°; a state already past it ends at once
    from tradespace.ocp.guidance import CRASH_FPA_DEG, _Truth, outcome_of

    _, problem, sol = rigid
    u = np.r_[sol.U[0, :-1], np.pi]
    x0 = np.array([EARTH.radius + 60e3, 0.0, 0.0, 2000.0, -79.9 * DEG, 0.1])

    def truth():
        t = _Truth(DispersedCase.nominal().truth_planet(EARTH), problem.vehicle,
                   problem.vehicle, EARTH.radius + 130e3, EARTH.radius + 20e3,
                   problem.boxes.speed_mps[0], 1000.0)
        t.start(x0)
        return t

    t = truth()
    x, going = t.fly(x0, 0.0, 100.0, u, -1)
    assert not going and t.event == "crash"
    assert x[4] / DEG == pytest.approx(CRASH_FPA_DEG, abs=1e-6)
    assert x[0] > EARTH.radius + 20e3
    t = truth()
    past = x0.copy()
    past[4] = -85.0 * DEG
    x, going = t.fly(past, 0.0, 100.0, u, -1)
    assert not going and t.event == "crash" and not t.ts
    np.testing.assert_array_equal(x, past)
    assert "steeper than -80°" in outcome_of("crash", {}, problem, True)[1]


def _reintegrate_truth(traj, case, vehicle):
    """DOP853 of eqs. (8)-(13) with the case's density (written out here: SciPy's
    not-a-knot CubicSpline of the perturbation) and scaled
    coefficients, over each run of constant controls of the flown trajectory."""
    names = tuple(vehicle.control_names) + ("bank",)
    U = np.column_stack([traj[n] for n in names])
    t = traj["t"]
    grid = np.asarray(PERTURBATION_GRID_KM)
    delta = CubicSpline(grid, case.density_perturbation, bc_type="not-a-knot")

    class Air:
        def density(self, h, exact=True):
            z = np.clip(h / 1e3, grid[0], grid[-1])
            return 1.225 * np.exp(-h / 8500.0) * case.density_factor * np.exp(delta(z))

    planet = EARTH.replace(atmosphere=Air())
    x = np.array([traj[k][0] for k in ("r", "theta", "phi", "v", "gamma", "psi")])
    i = 1
    while i < t.size:
        j = i
        while j + 1 < t.size and np.array_equal(U[j + 1], U[i]):
            j += 1
        c = vehicle.coefficients(tuple(U[i, :-1]))
        fixed = FixedCoefficients((float(c.CD) * case.drag_factor, float(c.CY),
                                   float(c.CL) * case.lift_factor, float(c.S)), vehicle.mass_kg)
        sol = solve_ivp(lambda _t, y, f=fixed, b=U[i, -1]: eom(y, None, b, f, planet),
                        (t[i - 1], t[j]), x, method="DOP853", rtol=1e-11, atol=1e-6)
        x = sol.y[:, -1]
        i = j + 1
    return x


def test_a_dispersed_sample_re_integrates_independently(rigid):
    solver, problem, sol = rigid
    case = Dispersions(density_bias_sigma=0.1, density_perturbation_sigma=0.05,
                       entry_fpa_sigma_deg=0.05, entry_speed_sigma_mps=5.0, lift_sigma=0.02,
                       drag_sigma=0.02).case(1)
    s = fly(problem, sol, case, Guidance("replan", replan_s=40.0), solver=solver)
    x_flown = np.array([s.trajectory[k][-1] for k in ("r", "theta", "phi", "v", "gamma", "psi")])
    x_indep = _reintegrate_truth(s.trajectory, case, problem.vehicle)
    assert abs(x_indep[0] - x_flown[0]) < 10.0  # m, as the re-integration checks of a solve
    assert abs(x_indep[3] - x_flown[3]) < 1.0  # m/s
    assert np.max(np.abs(x_indep[[1, 2, 4, 5]] - x_flown[[1, 2, 4, 5]])) < 1e-5  # rad
    if s.outcome == "ok":
        r, v = state_to_eci(tuple(x_indep), s.exit_time_s, EARTH)
        assert float(inclination(r, v)) / DEG == pytest.approx(s.delta_i_deg, abs=1e-4)
    assert set(np.unique(s.trajectory["replan"])) <= set(range(-1, s.replans))


def test_replans_from_t0_zero_see_the_same_inclination_and_burn_as_at_the_true_time(rigid):
    # a replan's NLP puts its start at t = 0; the Earth-rotation angle is a rotation about
    # z, which leaves the inclination and the exit burn as they are at the true time
    solver, problem, sol = rigid
    x = tuple(sol.X[len(sol.X) // 2])
    r0, v0 = state_to_eci(x, 0.0, EARTH)
    r1, v1 = state_to_eci(x, 300.0, EARTH)
    assert not np.allclose(r0, r1)
    assert float(inclination(r0, v0)) == pytest.approx(float(inclination(r1, v1)), abs=1e-14)
    assert float(dv_to_circular(r0, v0)) == pytest.approx(float(dv_to_circular(r1, v1)),
                                                          rel=1e-13)


def test_plane_fix_of_a_burnless_exit_is_the_pure_plane_change():
    # on the equator at circular speed in a plane inclined 10.5°; the target 10°:
    # the correction is the pure plane change 2 v sin(Δi/2)
    r = np.array([EARTH.radius + 130e3, 0.0, 0.0])
    vc = math.sqrt(EARTH.mu / r[0])
    i0 = 10.5 * DEG
    v = vc * np.array([0.0, math.cos(i0), math.sin(i0)])
    dv = plane_fix_dv(r, v, v, math.cos(10.0 * DEG))
    assert dv == pytest.approx(2.0 * vc * math.sin(0.25 * DEG), rel=1e-9)
    # a burn of 300 m/s along-track: turned 0.5° it is, by the law of cosines,
    # √(300² + 4 v (v + 300) sin²(0.25°))
    vt = v * (1.0 + 300.0 / vc)
    fixed = math.sqrt(300.0**2 + 4.0 * vc * (vc + 300.0) * math.sin(0.25 * DEG) ** 2)
    assert plane_fix_dv(r, v, vt, math.cos(10.0 * DEG)) == pytest.approx(fixed - 300.0, rel=1e-9)


def test_free_mode_under_a_binding_heat_rate_limit_needs_the_density_estimate():
    vehicle = MorphingAeroshell()
    limits = Limits(heat_rate_w_cm2=80.0)  # binds: the free optimum without it peaks ≈ 84
    solver = SkipEntrySolver(vehicle, options=SolveOptions(n_intervals=N), limits=limits)
    problem = SkipProblem(TARGET, vehicle, mode="free", limits=limits)
    sol = solver.solve_problem(problem)
    assert sol.success, sol.message
    case = dataclasses.replace(DispersedCase.nominal(), density_factor=1.1)
    # q̇ ∝ √ρ: replanning with the nominal density runs ≈ √1.1 − 1 ≈ 5 % hot where the
    # limit binds, until the replans see it
    blind = fly(problem, sol, case, Guidance("replan"), solver=solver)
    assert blind.outcome == "limit_violated" and blind.peak_heat_rate_w_cm2 > 80.0 * 1.01
    s = fly(problem, sol, case, Guidance("replan", estimate_density=True), solver=solver)
    assert s.outcome == "ok", s.message
    assert s.peak_heat_rate_w_cm2 <= 80.0 * 1.01
    assert abs(s.delta_i_miss_deg) < 0.02
    assert s.density_estimate == pytest.approx(1.1, rel=1e-3)


def test_a_limit_exceeded_along_the_truth_is_limit_violated(rigid):
    solver, problem, sol = rigid
    peak = sol.metrics["peak_heat_rate_w_cm2"]
    limited = dataclasses.replace(problem, limits=Limits(heat_rate_w_cm2=0.9 * peak))
    s = fly(limited, sol, DispersedCase.nominal(), Guidance("open_loop"), solver=solver)
    assert s.outcome == "limit_violated" and "heat_rate_w_cm2" in s.message
    loose = dataclasses.replace(problem, limits=Limits(heat_rate_w_cm2=1.005 * peak))
    assert fly(loose, sol, DispersedCase.nominal(), Guidance("open_loop")).outcome == "ok"


def test_a_much_denser_atmosphere_open_loop_does_not_reach_the_exit(rigid):
    solver, problem, sol = rigid
    case = dataclasses.replace(DispersedCase.nominal(), density_factor=2.0)
    s = fly(problem, sol, case, Guidance("open_loop"), solver=solver)
    assert s.outcome in ("skip_out", "crash")
    assert math.isnan(s.dv_total_mps) and math.isnan(s.dv_correction_mps)


@pytest.mark.parametrize(("kw", "field", "allowed"), [
    ({"kind": "closed_loop"}, "guidance.kind", "one of"),
    ({"replan_s": 0.0}, "guidance.replan_s", "> 0"),
    ({"replan_s": -5.0}, "guidance.replan_s", "> 0"),
    ({"replan_s": float("inf")}, "guidance.replan_s", "> 0"),
    ({"estimate_density": "yes"}, "guidance.estimate_density", "true or false"),
])
def test_bad_guidance_names_the_field_and_the_range(kw, field, allowed):
    with pytest.raises(ValueError, match=rf"{field} = .*{allowed}"):
        Guidance(**kw)
