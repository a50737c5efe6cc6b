"""Atmosphere models: the 1976 U.S. Standard against its published table, NRLMSIS through
our path against pymsis itself, the NLP spline's derivatives, solves re-integrated
independently, and the study keys' errors."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pymsis
import pytest

from tradespace.model import us76
from tradespace.model.atmosphere import (
    NRLMSIS,
    US76,
    _fit,
    atmosphere_model,
    fit_error,
    msis_density,
)
from tradespace.model.constants import EARTH
from tradespace.model.dynamics import density
from tradespace.model.validation import InputError
from tradespace.ocp.reintegrate import reintegrate
from tradespace.ocp.skip import STATE_SCALE
from tradespace.ocp.solve import SolveOptions, solve_skip
from tradespace.pipeline.config import JobConfig
from tradespace.pipeline.run import run_study
from tradespace.pipeline.status import plan_text
from tradespace.study import GridNeighbours, StudyError, loads_study
from tradespace.study.parameters import PARAMS

# U.S. Standard Atmosphere, 1976 (NOAA-S/T 76-1562), Table I (SI units), geometric
# altitude [km]: temperature [K] (None where not used here), pressure [Pa] and density
# [kg/m³] as printed. The model must meet them to the printed precision: the rounding of
# the last digit plus one unit of it (the standard's own integration above 86 km).
US76_TABLE = (
    (0.0, "288.150", "1.01325E+05", "1.2250E+00"),
    (11.0, "216.774", "2.2700E+04", "3.6480E-01"),
    (20.0, "216.650", "5.5293E+03", "8.8910E-02"),
    (32.0, "228.490", "8.8906E+02", "1.3555E-02"),
    (47.0, None, "1.1585E+02", "1.4965E-03"),
    (51.0, "270.650", "7.0458E+01", "9.0690E-04"),
    (71.0, None, "4.4796E+00", "7.1965E-05"),
    (86.0, "186.87", "3.7338E-01", "6.958E-06"),
    (100.0, "195.08", "3.2011E-02", "5.604E-07"),
    (130.0, "469.27", "1.2505E-03", "8.152E-09"),
    (200.0, "854.56", "8.4736E-05", "2.541E-10"),
    (500.0, "999.24", "3.0236E-07", "5.215E-13"),
)


def _unit_in_last_place(printed: str) -> float:
    mantissa, _, exponent = printed.upper().partition("E")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 10.0 ** (int(exponent or 0) - decimals)


@pytest.mark.parametrize("z_km, T, p, rho", US76_TABLE)
def test_us76_matches_the_published_table(z_km, T, p, rho):
    got = us76.profile(z_km)
    for name, printed, value in (("T", T, got.T[0]), ("p", p, got.p[0]),
                                 ("rho", rho, got.rho[0])):
        if printed is None:
            continue
        tol = 1.5 * _unit_in_last_place(printed)
        assert abs(value - float(printed)) <= tol, (name, z_km, value)


def test_us76_is_continuous_at_86_km():
    below, above = us76.lower(86.0 - 1e-9), us76.upper(86.0)
    assert above.p[0] == pytest.approx(below.p[0], rel=2e-5)
    assert above.rho[0] == pytest.approx(below.rho[0], rel=1e-3)  # M/M0 = 0.999579 at 86 km


def test_us76_through_the_planet_is_the_table_at_any_altitude():
    planet = EARTH.replace(atmosphere=US76())
    z = np.array([0.0, 33.3, 61.27, 86.0, 104.41, 130.0, 199.99])
    direct = us76.profile(z).rho
    assert density(z * 1e3, planet) == pytest.approx(direct, rel=1e-6)


MSIS_LOW = NRLMSIS(f107=70.0, f107a=70.0, ap=4.0, epoch="2009-06-01T00:00:00")
MSIS_HIGH = NRLMSIS(f107=250.0, f107a=250.0, ap=30.0, epoch="2001-12-01T12:00:00",
                    lat_deg=30.0, lon_deg=-80.0)


@pytest.mark.parametrize("model", [MSIS_LOW, MSIS_HIGH], ids=["low", "high"])
def test_nrlmsis_through_our_path_equals_pymsis(model):
    z = np.array([0.0, 21.37, 50.0, 75.55, 99.91, 130.0, 180.123, 400.0, 777.7])
    out = pymsis.calculate(np.datetime64(model.epoch), model.lon_deg, model.lat_deg, z,
                           f107s=[model.f107], f107as=[model.f107a], aps=[[model.ap] * 7])
    direct = np.asarray(out[..., pymsis.Variable.MASS_DENSITY]).ravel()
    planet = EARTH.replace(atmosphere=model)
    # the exact table (every 50 m) interpolated: within 1e-5 of the model anywhere
    assert density(z * 1e3, planet) == pytest.approx(direct, rel=1e-5)
    assert msis_density(model, z) == pytest.approx(direct, rel=1e-12)


def test_solar_activity_moves_the_thermosphere():
    z = np.array([130e3, 300e3, 400e3])
    low = density(z, EARTH.replace(atmosphere=MSIS_LOW))
    high = density(z, EARTH.replace(atmosphere=MSIS_HIGH))
    assert high[0] > low[0]
    assert np.all(high[1:] > 3.0 * low[1:])


@pytest.mark.parametrize("model", [US76(), MSIS_LOW], ids=["us76", "nrlmsis"])
def test_fit_error_below_one_percent_to_200_km(model):
    assert fit_error(model, 0.0, 200.0) < 0.01
    assert fit_error(model, 200.0, 1000.0) < 0.01


@pytest.mark.parametrize("model", [US76(), MSIS_HIGH], ids=["us76", "nrlmsis"])
def test_fit_is_twice_continuously_differentiable(model):
    # log ρ and its first two derivatives just left and right of every break of the fit
    # differ by no more than the next derivative allows over the 2ε between them
    # (Taylor), as in a C2 cubic spline; a jump of a C1 spline's second derivative would
    # be of the order of its size. At the table's ends, where log ρ goes on linearly
    # (second derivative 0 outside), it is C1.
    z = ca.SX.sym("z")
    d = [ca.log(model.density(1e3 * z))]
    for _ in range(3):
        d.append(ca.jacobian(d[-1], z))
    f = ca.Function("f", [z], d)
    eps = 1e-8
    for zb, order in [*((b, 3) for b in _fit(model)[0][1:]), (0.0, 2), (1000.0, 2)]:
        left, right = (np.array([float(v) for v in f(zb + s)]) for s in (-eps, eps))
        bound = 2 * eps * np.maximum(abs(left[1:]), abs(right[1:])) + 1e-10
        assert np.all(abs(right - left)[:order] <= bound[:order]), (zb, left, right)


@pytest.mark.parametrize("model", [US76(), MSIS_HIGH], ids=["us76", "nrlmsis"])
def test_spline_derivatives_match_finite_differences(model):
    h = ca.SX.sym("h")
    rho = model.density(h)
    f = ca.Function("f", [h], [rho, ca.jacobian(rho, h), ca.hessian(rho, h)[0]])
    for hk in (23.4e3, 57.77e3, 91.2e3, 123.4e3):
        step = 5.0
        r0, d1, d2 = (float(v) for v in f(hk))
        rp, rm = float(f(hk + step)[0]), float(f(hk - step)[0])
        assert d1 == pytest.approx((rp - rm) / (2 * step), rel=1e-6)
        assert d2 == pytest.approx((rp - 2 * r0 + rm) / step**2, rel=1e-3)
        assert d1 < 0.0 < r0


@pytest.mark.parametrize("model", [None, US76(), MSIS_HIGH], ids=["exp", "us76", "nrlmsis"])
def test_small_solve_reintegrates_with_an_independent_integrator(model):
    planet = EARTH if model is None else EARTH.replace(atmosphere=model)
    sol = solve_skip(8.0, planet=planet, options=SolveOptions(n_intervals=16))
    assert sol.success, sol.message
    assert sol.delta_i_deg == pytest.approx(8.0, abs=1e-6)
    ri = reintegrate(sol.X, sol.U, sol.tf, sol.vehicle, planet, STATE_SCALE, method="dop853")
    # RK4 on 16 intervals (the NLP's fit of ρ, the exact table here): scaled units
    assert ri.max_defect < 5e-3
    assert abs(ri.end_error[0]) < 200.0  # m of altitude after the whole skip
    loads = sol.node_loads()
    rho = loads["density_kg_m3"]
    assert loads["q_pa"] == pytest.approx(0.5 * rho * sol.X[:, 3] ** 2, rel=1e-12)


def test_study_keys_build_the_planet():
    base = {"delta_i_target_deg": 5.0}
    assert JobConfig.from_params(base).planet is EARTH
    cfg = JobConfig.from_params({**base, "atmosphere": "nrlmsis", "f107": 80.0, "ap": 7.0})
    assert cfg.planet.atmosphere == NRLMSIS(f107=80.0, f107a=80.0, ap=7.0)
    assert JobConfig.from_params({**base, "atmosphere": "us76"}).planet.atmosphere == US76()


def test_bad_inputs_name_the_field():
    with pytest.raises(InputError, match="atmosphere"):
        PARAMS["atmosphere"].check("mission.atmosphere", "jacchia")
    with pytest.raises(InputError, match="atmosphere"):
        atmosphere_model("jacchia")
    with pytest.raises(InputError, match="mission.f107"):
        PARAMS["f107"].check("mission.f107", 20.0)
    with pytest.raises(InputError, match="atmosphere.f107"):
        NRLMSIS(f107=1000.0)
    for bad in ("2024-13-01", "yesterday", "1900-01-01T00:00:00"):
        with pytest.raises(InputError, match="mission.epoch"):
            PARAMS["epoch"].check("mission.epoch", bad)
    assert PARAMS["epoch"].check("mission.epoch", "2024-03-20T12:00:00Z") == "2024-03-20T12:00:00"
    with pytest.raises(InputError, match="f107"):
        atmosphere_model("us76", f107=100.0)


# ------------------------------------------------- NRLMSIS inputs only where they apply

def _study(body: str):
    return loads_study(f'name = "a"\n[solver]\nn_intervals = 10\n{body}', "a.toml")


@pytest.mark.parametrize("body, field", [
    ("[mission]\ndelta_i_target_deg = 5\nf107 = 100\n", "mission.f107"),
    ('[mission]\ndelta_i_target_deg = 5\natmosphere = "us76"\nepoch = "2020-01-01"\n',
     "mission.epoch"),
    ('[mission]\natmosphere = "us76"\n[grid]\ndelta_i_target_deg = [5]\nap = [4, 9]\n',
     "grid.ap"),
    ('[mission]\ndelta_i_target_deg = 5\n[grid]\natmosphere = ["us76", "exponential"]\n'
     'entry_lat_deg = [0, 30]\n', "grid.entry_lat_deg"),
])
def test_nrlmsis_inputs_with_another_atmosphere_are_refused(body, field):
    with pytest.raises(StudyError, match=f'{field}.*applies only with atmosphere = "nrlmsis"'):
        _study(body)


def test_nrlmsis_inputs_crossed_with_atmospheres_are_solved_once(tmp_path):
    crossed = _study('[mission]\nap = 4\n[grid]\ndelta_i_target_deg = [5, 6]\n'
                     'atmosphere = ["exponential", "us76", "nrlmsis"]\nf107 = [70, 250]\n')
    # by hand: per Δi one exponential, one us76 and two nrlmsis problems
    assert crossed.grid_size == 12 and crossed.n_jobs == len(crossed.jobs) == 8
    assert len({j.key for j in crossed.jobs}) == 8
    plain = _study('[grid]\ndelta_i_target_deg = [5, 6]\natmosphere = ["exponential", "us76"]\n')
    msis = _study('[mission]\natmosphere = "nrlmsis"\nap = 4\n[grid]\n'
                  'delta_i_target_deg = [5, 6]\nf107 = [70, 250]\n')
    # the other atmospheres' jobs are those of a study that never names NRLMSIS inputs
    assert {j.key for j in crossed.jobs} == {j.key for j in plain.jobs + msis.jobs}
    for j in crossed.jobs:
        if j.params["atmosphere"] != "nrlmsis":
            assert all(j.params[k] is None for k in ("f107", "ap"))
    assert [crossed.job_at(i).key for i in range(8)] == [j.key for j in crossed.jobs]
    assert "8 jobs" in plan_text(crossed, tmp_path)
    summary = run_study(crossed, tmp_path, executor="serial",
                        solver="tradespace.pipeline.standin:closed_form_solve")
    assert summary.ok == 8 and summary.failed == 0
    graph = GridNeighbours(crossed)
    for k, near in graph.items():
        assert k not in near and len(set(near)) == len(near) and set(near) <= crossed.by_key.keys()
