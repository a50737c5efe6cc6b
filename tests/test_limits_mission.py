"""Design limits as constraints and the mission-level objective (beyond the paper).

Tolerances:
- limits are imposed at the 51 nodes; between nodes the re-integrated heat rate can
  exceed the limit slightly (controls are constant on ~12 s intervals): measured
  +0.08% at 75 W/cm²; we allow 0.5%.
- the heat-load limit uses the trapezoid rule on the nodes; the dense re-integrated
  integral differs by the quadrature error, measured < 0.1%; we allow 1%.
"""

import numpy as np
import pytest

from tradespace.aero import MorphingAeroshell
from tradespace.constants import EARTH
from tradespace.ocp import ControlBands, Limits, SkipEntrySolver, SolveOptions, Target
from tradespace.ocp.skip import mission_cost_squared
from tradespace.orbit import mission_dv

BANDS = ControlBands(arm_deg=2.0, alpha_deg=1.0)
T10 = Target("delta_i", 10.0)


@pytest.fixture(scope="module")
def free_of_limits():
    return SkipEntrySolver(MorphingAeroshell()).solve(T10, mode="max_ld", bands=BANDS)


def test_heat_rate_limit_respected_and_costs_dv(free_of_limits):
    a = free_of_limits
    peak = a.metrics["peak_heat_w_cm2"]
    limit = 0.85 * peak  # below the unconstrained peak: the limit must bind
    s = SkipEntrySolver(MorphingAeroshell(), limits=Limits(heat_rate_w_cm2=limit))
    b = s.solve(T10, mode="max_ld", bands=BANDS, warm=a)
    assert b.success, b.message
    assert b.delta_i_deg == pytest.approx(10.0, abs=1e-6)
    assert np.max(b.node_loads()["heat_rate_w_m2"]) / 1e4 <= limit * (1 + 1e-6)  # at the nodes
    assert b.metrics["peak_heat_w_cm2"] <= limit * 1.005  # dense re-integration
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


def test_limits_reject_bad_values():
    with pytest.raises(ValueError, match="heat_rate_w_cm2"):
        Limits(heat_rate_w_cm2=-5.0)
    with pytest.raises(ValueError, match="load_factor_g"):
        Limits(load_factor_g=float("nan"))


def test_mission_cost_is_the_mission_budget(free_of_limits):
    """The NLP's smooth mission cost equals the burns of orbit.mission_dv (computed by
    an independent branchy implementation) squared and summed."""
    a = free_of_limits
    m = mission_dv(tuple(a.X[0]), 0.0, tuple(a.X[-1]), a.tf, EARTH, 500e3)
    assert m.feasible
    c = float(mission_cost_squared(tuple(a.X[0]), tuple(a.X[-1]), a.tf, EARTH, 500e3))
    expected = m.dv_deorbit**2 + m.dv_exit_raise**2 + m.dv_circularize**2
    assert c == pytest.approx(expected, rel=1e-6)


def test_mission_objective_solves(free_of_limits):
    s = SkipEntrySolver(MorphingAeroshell(), options=SolveOptions(objective="mission"))
    b = s.solve(T10, mode="max_ld", bands=BANDS, warm=free_of_limits)
    assert b.success, b.message
    m = mission_dv(tuple(b.X[0]), 0.0, tuple(b.X[-1]), b.tf, EARTH, 500e3)
    ma = mission_dv(tuple(free_of_limits.X[0]), 0.0, tuple(free_of_limits.X[-1]),
                    free_of_limits.tf, EARTH, 500e3)
    sq = m.dv_deorbit**2 + m.dv_exit_raise**2 + m.dv_circularize**2
    sqa = ma.dv_deorbit**2 + ma.dv_exit_raise**2 + ma.dv_circularize**2
    # optimising the mission cost cannot do worse on it than the interface optimum
    assert sq <= sqa * (1 + 1e-6)
    assert b.dv_mission_mps == pytest.approx(m.dv_total, rel=1e-9)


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
