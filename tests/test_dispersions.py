"""Dispersed cases: reproducible draws, their statistics against the sigmas, the truth
planet and vehicle, and input checks (no solves: fast)."""

import math
import re

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from tradespace.model.aero import MorphingAeroshell
from tradespace.model.atmosphere import US76
from tradespace.model.constants import EARTH
from tradespace.model.dispersions import PERTURBATION_GRID_KM, DispersedCase, Dispersions

SPREAD = Dispersions(n=2000, seed=7, density_bias_sigma=0.1, density_perturbation_sigma=0.05,
                     density_correlation_km=8.0, entry_fpa_sigma_deg=0.1,
                     entry_speed_sigma_mps=10.0, lift_sigma=0.03, drag_sigma=0.04)


@pytest.fixture(scope="module")
def cases():
    return [SPREAD.case(i) for i in range(SPREAD.n)]


def test_same_seed_and_index_give_the_same_case_bit_for_bit():
    a, b = SPREAD.case(11), Dispersions(**{**SPREAD.__dict__}).case(11)
    assert a == b
    assert a.density_perturbation == b.density_perturbation


def test_different_index_or_seed_gives_a_different_case():
    a = SPREAD.case(11)
    assert SPREAD.case(12) != a
    other = Dispersions(**{**SPREAD.__dict__, "seed": 8}).case(11)
    assert other.density_factor != a.density_factor


def test_draws_do_not_depend_on_the_order_they_are_made_in():
    forward = [SPREAD.case(i) for i in (3, 9, 27)]
    backward = [SPREAD.case(i) for i in (27, 9, 3)][::-1]
    assert forward == backward


def test_a_zero_sigma_disperses_nothing_whatever_the_others():
    c = Dispersions(seed=3, lift_sigma=0.1).case(5)
    assert c.density_factor == 1.0 and not any(c.density_perturbation)
    assert c.entry_fpa_offset_deg == 0.0 and c.entry_speed_offset_mps == 0.0
    assert c.drag_factor == 1.0 and c.lift_factor != 1.0
    # the lift draw is the same as with every sigma on: a fixed order of draws
    assert c.lift_factor - 1.0 == pytest.approx(
        Dispersions(seed=3, lift_sigma=0.1, drag_sigma=0.2).case(5).lift_factor - 1.0)


def _within_sampling_error_of_sigma(x, sigma):
    """Sample std within 4 standard errors (σ/√(2n)) of σ, mean within 4 σ/√n of 0."""
    n = len(x)
    assert abs(np.std(x, ddof=1) - sigma) < 4.0 * sigma / math.sqrt(2 * n)
    assert abs(np.mean(x)) < 4.0 * sigma / math.sqrt(n)


def test_draw_statistics_match_the_sigmas(cases):
    _within_sampling_error_of_sigma([math.log(c.density_factor) for c in cases], 0.1)
    _within_sampling_error_of_sigma([c.entry_fpa_offset_deg for c in cases], 0.1)
    _within_sampling_error_of_sigma([c.entry_speed_offset_mps for c in cases], 10.0)
    _within_sampling_error_of_sigma([c.lift_factor - 1.0 for c in cases], 0.03)
    _within_sampling_error_of_sigma([c.drag_factor - 1.0 for c in cases], 0.04)


def test_gauss_markov_perturbation_is_stationary_with_correlation_e_minus_one_at_one_length(cases):
    d = np.array([c.density_perturbation for c in cases])  # (n, grid)
    grid = np.asarray(PERTURBATION_GRID_KM)
    i0 = int(np.searchsorted(grid, 60.0))
    i1 = int(np.searchsorted(grid, 68.0))  # one correlation length (8 km) above
    n = d.shape[0]
    for i in (0, i0, d.shape[1] - 1):  # the same σ at the bottom, inside and at the top
        assert abs(np.std(d[:, i], ddof=1) - 0.05) < 4.0 * 0.05 / math.sqrt(2 * n)
    rho = np.corrcoef(d[:, i0], d[:, i1])[0, 1]
    se = (1.0 - math.exp(-2.0)) / math.sqrt(n)  # standard error of a correlation
    assert abs(rho - math.exp(-1.0)) < 4.0 * se
    # two lengths apart: e^-2
    i2 = int(np.searchsorted(grid, 76.0))
    assert abs(np.corrcoef(d[:, i0], d[:, i2])[0, 1] - math.exp(-2.0)) < 4.0 * se


def test_truth_planet_wraps_the_exponential_atmosphere():
    c = SPREAD.case(4)
    truth = c.truth_planet(EARTH)
    h = 50e3  # on a grid point: δ(50 km) is the drawn value
    expected = 1.225 * math.exp(-h / 8500.0) * c.density_factor * math.exp(
        c.density_perturbation[PERTURBATION_GRID_KM.index(50.0)])
    assert truth.atmosphere.density(h) == pytest.approx(expected, rel=1e-12)
    # between grid points: the not-a-knot cubic through the grid values (SciPy's
    # CubicSpline, another implementation than the model's B-spline)
    spline = CubicSpline(PERTURBATION_GRID_KM, c.density_perturbation, bc_type="not-a-knot")
    for z in (50.5, 73.25, 129.9):
        assert truth.atmosphere.density(z * 1e3) == pytest.approx(
            1.225 * math.exp(-z * 1e3 / 8500.0) * c.density_factor * math.exp(spline(z)),
            rel=1e-12)
    # outside the grid δ holds its end values
    top = 1.225 * math.exp(-250e3 / 8500.0) * c.density_factor * math.exp(
        c.density_perturbation[-1])
    assert truth.atmosphere.density(250e3) == pytest.approx(top, rel=1e-12)
    assert truth.radius == EARTH.radius and truth.mu == EARTH.mu


def test_truth_planet_wraps_a_tabulated_atmosphere_on_its_exact_table():
    planet = EARTH.replace(atmosphere=US76())
    c = DispersedCase(0, 1.3, (0.0,) * len(PERTURBATION_GRID_KM), 0.0, 0.0, 1.0, 1.0)
    h = np.array([40e3, 70.025e3, 110e3])
    nominal = US76().density(h, exact=True)
    assert np.allclose(c.truth_planet(planet).atmosphere.density(h), 1.3 * nominal, rtol=1e-12)


def test_truth_vehicle_scales_lift_and_drag_only():
    v = MorphingAeroshell()
    c = DispersedCase(0, 1.0, (0.0,) * len(PERTURBATION_GRID_KM), 0.0, 0.0, 1.1, 0.95)
    u = v.default_controls()
    a, b = v.coefficients(u), c.truth_vehicle(v).coefficients(u)
    assert float(b.CL) == pytest.approx(1.1 * float(a.CL), rel=1e-14)
    assert float(b.CD) == pytest.approx(0.95 * float(a.CD), rel=1e-14)
    assert float(b.CY) == float(a.CY) and float(b.S) == float(a.S)
    tv = c.truth_vehicle(v)
    assert tv.mass_kg == v.mass_kg and tv.nose_radius_m == v.nose_radius_m
    assert tv.control_names == v.control_names


def test_nominal_case_and_entry_offsets():
    n = DispersedCase.nominal(3)
    assert n.index == 3 and n.is_nominal
    x0 = np.array([EARTH.radius + 130e3, 0.0, 0.0, 7800.0, -0.04, 0.0])
    assert np.array_equal(n.entry_state(x0), x0)
    c = DispersedCase(0, 1.0, n.density_perturbation, -0.2, 15.0, 1.0, 1.0)
    x = c.entry_state(x0)
    assert x[3] == 7815.0 and x[4] == pytest.approx(-0.04 - 0.2 * math.pi / 180, rel=1e-14)
    assert not c.is_nominal


@pytest.mark.parametrize(("field", "value", "allowed"), [
    ("n", 0, ">= 1"),
    ("seed", -1, ">= 0"),
    ("density_bias_sigma", -0.1, "[0, 1]"),
    ("density_perturbation_sigma", float("nan"), "finite"),
    ("entry_fpa_sigma_deg", 6.0, "[0, 5]"),
    ("entry_speed_sigma_mps", -1.0, "[0, 500]"),
    ("lift_sigma", 0.5, "[0, 0.25]"),
    ("drag_sigma", -0.01, "[0, 0.25]"),
    ("density_correlation_km", 0.0, "[0.1 km, 1000 km]"),
])
def test_bad_dispersions_name_the_field_and_the_range(field, value, allowed):
    with pytest.raises(ValueError, match=rf"dispersions\.{field} = .*{re.escape(allowed)}"):
        Dispersions(**{field: value})


def test_case_index_outside_n_is_refused():
    with pytest.raises(ValueError, match=r"case index = 5 .*\[0, 4\]"):
        Dispersions(n=5).case(5)
