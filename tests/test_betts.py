"""Validation against the Betts benchmarks (docs/validation.md §B-C).

The published optima (Betts 2010, Example 6.1 and Table 10.3) are the expected values.
The acceptance targets of ``tradespace validate`` are θ_f within 0.02° and v_f within
0.05 %; the tests here are tighter: each bound is the error the method reaches at the
default N = 100 (measured, listed in MEASURED) times FACTOR = 1.5, so a change that
loses half of the accuracy fails. Our optimum sits *below* the published one because
our controls are piecewise constant (Betts': continuous), and the gap falls as 1/N²
(test_gap_falls_as_one_over_n_squared; the study is in benchmarks/bench_betts.py).

Re-integration bounds. The NLP integrates each 10-20 s interval with one RK4 step;
DOP853 at rtol 1e-10 re-flies the same controls. The worst per-interval defect (in the
NLP's scaled state units: altitude / 50 km, γ / 0.1 rad, ...) and the change of the
compared metric under the continuous re-integration are bounded by FACTOR × their
measured values: a larger value would mean the dynamics the NLP optimised are not ours.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from tradespace.betts import problems
from tradespace.betts.validate import UnknownCaseError, run_validation, validate_cmd
from tradespace.betts.vehicles import (
    BETTS_PLANE_CHANGE_PLANET,
    BETTS_SHUTTLE_PLANET,
    FT_M,
    SLUG_FT3_KG_M3,
    PlaneChangePolar,
    ShuttlePolar,
)
from tradespace.model.constants import DEG
from tradespace.model.dynamics import eom

expected = {  # Betts 2010, Example 6.1 (shuttle) / Table 10.3 (aeroassisted plane change)
    "shuttle_crossrange": {"theta_f_deg": 34.1412, "tf_s": 2008.59},
    "shuttle_crossrange_heating": {"theta_f_deg": 30.6255, "tf_s": 2198.67},
    "plane_change": {"v_f_ft_s": 22043.5079, "tf_s": 1005.8778},
}
TOL_THETA_DEG = 0.02  # the acceptance target of `tradespace validate`
TOL_V_REL = 5e-4  # idem, for v_f

#: Measured at the default N = 100, M = 1 (Linux x86-64, IPOPT 3.14 / MUMPS): the error
#: of the metric (ours − published, in its unit), of t_f (relative), the re-integrated
#: end-state error of the metric (° of θ_f or ft/s of v_f) and the worst scaled defect.
MEASURED = {
    "shuttle_crossrange": {"err": -0.000460, "tf_rel": -2.39e-6, "end": 1.63e-5,
                           "defect": 4.79e-4},
    "shuttle_crossrange_heating": {"err": -0.00882, "tf_rel": -6.27e-4, "end": 3.28e-4,
                                   "defect": 7.52e-4},
    "plane_change": {"err": -2.184, "tf_rel": -2.00e-3, "end": 0.2254, "defect": 4.27e-4},
}
#: Each tolerance below is FACTOR × the measured value (t_f: TF_FACTOR, as the final
#: time is flat near the optimum and so set less sharply by IPOPT's tolerance).
FACTOR = 1.5
TF_FACTOR = 2.0


# --------------------------------------------------------------------------------------
# Betts' equations, written independently in his units (ft, slug, s; ψ_B from north)


def betts_shuttle_eom_ft(h, lon, lat, v, gam, psi_b, alpha_deg, beta):
    """Betts (2010) eqs. (6.1)-(6.6) with the Example 6.1 polar and atmosphere."""
    mu, re = 0.14076539e17, 20902900.0
    rho = 0.002378 * math.exp(-h / 23800.0)
    cl = -0.20704 + 0.029244 * alpha_deg
    cd = 0.07854 - 0.61592e-2 * alpha_deg + 0.621408e-3 * alpha_deg**2
    return _point_mass_eom_ft(h, lat, v, gam, psi_b, beta, mu, re, rho, 203000.0 / 32.174,
                              2690.0, cl, cd)


def betts_plane_change_eom_ft(h, lon, lat, v, gam, psi_b, lam, beta):
    """The same point-mass equations with the plane-change polar and atmosphere."""
    mu, re = 1.40895e16, 2.092643e7
    rho = 3.3195e-5 * math.exp(-(h - 1e5) / 24138.8)
    cd0, k = 0.032, 1.4
    cl, cd = lam * math.sqrt(cd0 / k), cd0 * (1 + lam * lam)
    return _point_mass_eom_ft(h, lat, v, gam, psi_b, beta, mu, re, rho, 331.5, 125.84, cl, cd)


def _point_mass_eom_ft(h, lat, v, gam, psi_b, beta, mu, re, rho, m, S, cl, cd):
    """Betts' eqs. (6.1)-(6.6) (non-rotating, azimuth ψ_B from north), ft-slug-s."""
    q = 0.5 * rho * v * v * S
    L, D = q * cl, q * cd
    r = re + h
    g = mu / r**2
    return np.array([
        v * math.sin(gam),
        v / r * math.cos(gam) * math.sin(psi_b) / math.cos(lat),
        v / r * math.cos(gam) * math.cos(psi_b),
        -D / m - g * math.sin(gam),
        L / (m * v) * math.cos(beta) + math.cos(gam) * (v / r - g / v),
        L * math.sin(beta) / (m * v * math.cos(gam))
        + v / (r * math.cos(lat)) * math.cos(gam) * math.sin(psi_b) * math.sin(lat),
    ])


@pytest.mark.parametrize(
    "vehicle, planet, betts_eom, re_ft, control",
    [
        (ShuttlePolar(), BETTS_SHUTTLE_PLANET, betts_shuttle_eom_ft, 20902900.0,
         lambda rng: rng.uniform(-10, 45)),  # α [deg]
        (PlaneChangePolar(), BETTS_PLANE_CHANGE_PLANET, betts_plane_change_eom_ft, 2.092643e7,
         lambda rng: rng.uniform(0, 2)),  # λ [-]
    ],
    ids=["shuttle", "plane_change"],
)
def test_our_eom_reproduces_betts(vehicle, planet, betts_eom, re_ft, control):
    """ψ = 90° − ψ_B, σ = −β, SI ↔ ft-slug: the derivatives agree to round-off."""
    rng = np.random.default_rng(6)
    for _ in range(20):
        h = rng.uniform(80000, 365000)
        lon, lat = rng.uniform(-1, 1), rng.uniform(-1, 1)
        v = rng.uniform(2500, 26000)
        gam, psi_b = rng.uniform(-0.3, 0.3), rng.uniform(-3, 3)
        c, beta = control(rng), rng.uniform(-3, 3)
        ref = betts_eom(h, lon, lat, v, gam, psi_b, c, beta)
        c_ours = c * DEG if isinstance(vehicle, ShuttlePolar) else c
        x = ((re_ft + h) * FT_M, lon, lat, v * FT_M, gam, math.pi / 2 - psi_b)
        ours = np.array(eom(x, (c_ours,), -beta, vehicle, planet), float)
        mapped = np.array([ours[0] / FT_M, ours[1], ours[2], ours[3] / FT_M, ours[4], -ours[5]])
        np.testing.assert_allclose(mapped, ref, rtol=1e-10, atol=1e-14)


def test_heat_rates_match_betts_formulas():
    # shuttle: q_a(α̂) q_r, written here in ft-slug units
    h, v, a = 200000.0, 20000.0, 30.0
    rho = 0.002378 * math.exp(-h / 23800.0)
    qa = 1.0672181 - 0.19213774e-1 * a + 0.21286289e-3 * a**2 - 0.10117249e-5 * a**3
    ref = qa * 17700.0 * math.sqrt(rho) * (1e-4 * v) ** 3.07
    x = ((20902900.0 + h) * FT_M, 0, 0, v * FT_M, 0, 0)
    assert float(problems.shuttle_heat_rate(x, (a * DEG, 0.0))) == pytest.approx(ref, rel=1e-12)
    # plane change: 17600 at ρ = ρ_s and v = v_s
    p = BETTS_PLANE_CHANGE_PLANET
    x = (p.radius, 0, 0, math.sqrt(p.mu / p.radius), 0, 0)
    assert float(problems.plane_change_heat_rate(x, p)) == pytest.approx(17600.0, rel=1e-12)
    rho_s = 3.3195e-5 * math.exp(1e5 / 24138.8)
    assert p.rho_sl / SLUG_FT3_KG_M3 == pytest.approx(rho_s, rel=1e-12)


def test_bounds_follow_the_conventions():
    b = problems.shuttle_bounds(10)
    np.testing.assert_allclose(np.asarray(b.u_lb)[0] / DEG, [-90, -1])  # β ≤ 1° → σ ≥ −1°
    np.testing.assert_allclose(np.asarray(b.u_ub)[0] / DEG, [90, 89])  # β ≥ −89° → σ ≤ 89°
    assert np.asarray(b.x_lb)[0, 5] == np.asarray(b.x_ub)[0, 5] == 0.0  # ψ_B = 90° (east)
    p = problems.plane_change_bounds(10)
    np.testing.assert_allclose(np.asarray(p.u_ub)[0], [2.0, math.pi])
    assert p.end["cos_incl_f"] == pytest.approx((math.cos(18 * DEG),) * 2)


def test_unknown_case_is_a_clear_error():
    with pytest.raises(UnknownCaseError, match="valid cases: shuttle_crossrange"):
        run_validation(["shuttle"])
    runner = CliRunner()
    import typer

    app = typer.Typer()
    app.command()(validate_cmd)
    res = runner.invoke(app, ["--case", "nope"])
    assert res.exit_code == 2
    assert "plane_change" in res.output


# --------------------------------------------------------------------------------------
# the optimizer runs


def _check(row: dict, name: str):
    assert row["case"] == name
    assert row["status"] == "Solve_Succeeded", row["status"]
    exp, meas = expected[name], MEASURED[name]
    if "theta_f_deg" in exp:
        assert row["unit"] == "deg"
        err = row["ours"] - exp["theta_f_deg"]
        # re-integrated latitude at t_f against the NLP's (end_error is in rad)
        end = abs(row["end_error"][2]) / DEG
        assert abs(err) <= TOL_THETA_DEG
    else:
        assert row["unit"] == "ft/s"
        err = row["ours"] - exp["v_f_ft_s"]
        end = abs(row["end_error"][3]) / FT_M
        assert abs(err) / exp["v_f_ft_s"] <= TOL_V_REL
    # the discrete optimum (piecewise-constant controls) lies below the continuous one
    assert -FACTOR * abs(meas["err"]) <= err < 0.0, err
    assert end <= FACTOR * meas["end"], end
    assert row["passed"] is True
    assert row["max_defect"] <= FACTOR * meas["defect"], row["max_defect"]
    assert abs(row["tf"] / exp["tf_s"] - 1) <= TF_FACTOR * abs(meas["tf_rel"]), row["tf"]


def test_shuttle_crossrange_via_cli_json():
    """The fastest case, through the command as the lead registers it (JSON on stdout)."""
    import typer

    app = typer.Typer()
    app.command()(validate_cmd)
    res = CliRunner().invoke(app, ["--case", "shuttle_crossrange", "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert len(rows) == 1
    for key in ("case", "metric", "ours", "published", "rel_error", "solve_s"):
        assert key in rows[0]
    _check(rows[0], "shuttle_crossrange")


@pytest.mark.published
@pytest.mark.parametrize("name", ["shuttle_crossrange_heating", "plane_change"])
def test_betts_case(name):
    """The path-constrained cases (each ~2 s): the heating-limited shuttle's θ_f and the
    plane change's v_f against Betts' published optima."""
    (row,) = run_validation([name])
    _check(row, name)
    # the limit holds where it is imposed (IPOPT's constraint tolerance, 1e-6 relative)
    assert row["path_max"] <= row["path_limit"] * (1 + 1e-6)
    if name == "shuttle_crossrange_heating":
        # it is active, and between the midpoints the dense re-integration exceeds it
        # by the interpolation error of a ~22 s interval: measured 70.90 (1.3 %)
        assert row["path_max"] >= row["path_limit"] * (1 - 1e-6)
        assert row["path_max_dense"] <= row["path_limit"] * (1 + FACTOR * 0.0129)
    else:
        # not active at the optimum (Betts: neither); measured peak 771.7 BTU/ft²/s
        assert row["path_max_dense"] < row["path_limit"]


@pytest.mark.published
def test_heating_limit_midpoint_converges_faster_than_node():
    """Imposing q ≤ 70 at interval midpoints (default) beats imposing it at the nodes:
    at N = 100 the node form misses the target (measured −0.0295°), the midpoint form
    is −0.0088°."""
    node = problems.solve_betts("shuttle_crossrange_heating", heat_at="node", reint=False)
    mid = problems.solve_betts("shuttle_crossrange_heating", reint=False)
    assert node.success and mid.success
    assert abs(node.abs_error) > TOL_THETA_DEG   # the node form misses the target
    assert abs(mid.abs_error) < 0.5 * abs(node.abs_error)


def _order(ns, errors) -> float:
    """The convergence order p of |error| ∝ N^−p, least squares on log-log."""
    return -float(np.polyfit(np.log(ns), np.log(np.abs(errors)), 1)[0])


@pytest.mark.published
def test_gap_falls_as_one_over_n_squared():
    """The gap to Betts' continuous optimum is the control parameterisation's, O(1/N²).

    Plane change at N = 25 / 50 / 100: errors measured −28.51 / −9.341 / −2.184 ft/s,
    fitted order 1.85 (successive ratios 3.05 and 4.28). Heating-limited shuttle at
    N = 50 / 100 (at N = 25 its 88 s RK4 step does not converge: IPOPT stops with
    Invalid_Number_Detected): −0.0346° / −0.00882°, order 1.97. We require the order
    within 0.3 of 2 (a first-order method would give 1).
    """
    ns = (25, 50, 100)
    pc = [problems.solve_betts("plane_change", n_intervals=n, reint=False) for n in ns]
    assert all(r.success for r in pc)
    assert all(r.abs_error < 0 for r in pc)   # below the continuous optimum, every N
    errs = [r.abs_error for r in pc]
    assert abs(errs[0]) > abs(errs[1]) > abs(errs[2])
    assert _order(ns, errs) == pytest.approx(2.0, abs=0.3)
    sh = [problems.solve_betts("shuttle_crossrange_heating", n_intervals=n, reint=False)
          for n in (50, 100)]
    assert all(r.success for r in sh)
    assert _order((50, 100), [r.abs_error for r in sh]) == pytest.approx(2.0, abs=0.3)
