"""The quality rules (tradespace.pipeline.quality) on hand-made rows and stores.

The thresholds come from physics stated in the module: the propulsive plane change
2V sin(Δi/2) in a circular orbit (V = √(μ/r)) at the altitude the budget's burns are
made at (130 km for the interface budget, the parking orbit for the mission budget),
the chord through a spike's two grid neighbours, and the nesting of feasible sets
(rigid ⊂ free, a limit set ⊂ the limit unset). No solver runs here: the stores are
filled by the closed-form stand-in solver, with hand-made results where a rule must
fire.
"""

from __future__ import annotations

import math

import pandas as pd
import pyarrow.parquet as pq
import pytest

from tradespace.model.constants import EARTH
from tradespace.pipeline import quality as Q
from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.store import Store
from tradespace.study import loads_study

MU, R = EARTH.mu, EARTH.radius


def _plane_change(di_deg: float, alt_km: float) -> float:
    """2V sin(Δi/2) in the circular orbit at ``alt_km`` (Vallado eq. 6-27)."""
    return 2 * math.sqrt(MU / (R + alt_km * 1e3)) * math.sin(math.radians(di_deg) / 2)


def _row(**kw) -> dict:
    base = dict(key="k", status="ok", mode="free", objective="interface_sum",
                delta_i_target_deg=20.0, delta_i_deg=20.0, parking_alt_km=500.0,
                max_heat_rate_w_cm2=math.nan, max_arm_rate_deg_s=math.nan,
                dv_deorbit_mps=500.0, dv_recirc_mps=500.0, dv_total_mps=1000.0,
                dv_mission_mps=1500.0)
    base.update(kw)
    if "dv_total_mps" not in kw:
        base["dv_total_mps"] = base["dv_deorbit_mps"] + base["dv_recirc_mps"]
    return base


PARAMS = ["mode", "objective", "delta_i_target_deg", "parking_alt_km", "max_heat_rate_w_cm2",
          "max_arm_rate_deg_s"]


def _grade(rows, axes=None) -> list:
    df = pd.DataFrame(rows)
    return Q.grade(df, axes or {}, PARAMS).tolist()


def test_the_plane_change_at_130_km_is_the_published_one():
    """2717.9 m/s at Δi = 20° and 130 km (the propulsive alternative the paper's skip
    is compared with), from μ and R alone."""
    assert _plane_change(20.0, 130.0) == pytest.approx(2717.9, abs=0.05)


def test_a_skip_dearer_than_the_plane_change_it_replaces_is_suspect():
    """The interface budget against 130 km, the mission budget against the parking
    orbit: between the two plane changes (500 km's is the smaller), only the mission
    row is suspect; a row is ok just below its own reference."""
    pc130, pc500 = _plane_change(20.0, 130.0), _plane_change(20.0, 500.0)
    between = 0.5 * (pc130 + pc500)
    assert pc500 < between < pc130
    q = _grade([
        _row(key="a", dv_deorbit_mps=between / 2, dv_recirc_mps=between / 2),
        _row(key="b", objective="mission", dv_mission_mps=between),
        _row(key="c", dv_deorbit_mps=3367.35, dv_recirc_mps=3367.35),   # 6734.7 m/s
        _row(key="d", dv_deorbit_mps=pc130 / 2 - 0.01, dv_recirc_mps=pc130 / 2 - 0.01),
        _row(key="e", objective="mission", dv_mission_mps=pc500 - 0.01),
        _row(key="f", status="failed", dv_total_mps=math.nan),
    ])
    assert q[0] == "ok" and q[3] == "ok" and q[4] == "ok"
    assert q[1].startswith("suspect: costs more than the propulsive plane change")
    assert "at 500 km" in q[1]
    assert q[2].startswith("suspect: costs more") and "6734.7 > 2717.9 m/s at 130 km" in q[2]
    assert q[5] is None


def _axis_rows(values: dict, status=None) -> list:
    """Rows along Δi (achieved as targeted) with the given total ΔV."""
    status = status or {}
    return [_row(key=f"k{di:g}", delta_i_target_deg=di, delta_i_deg=di,
                 dv_deorbit_mps=dv / 2, dv_recirc_mps=dv / 2, status=status.get(di, "ok"))
            for di, dv in values.items()]


AXES = {"delta_i_target_deg": (5.0, 10.0, 15.0, 20.0)}


def test_a_curve_of_plane_change_shape_has_no_spike():
    """0.6 × 2V sin(Δi/2) at 130 km (a smooth physical curve): no point is flagged."""
    rows = _axis_rows({di: 0.6 * _plane_change(di, 130.0) for di in AXES["delta_i_target_deg"]})
    assert _grade(rows, AXES) == ["ok"] * 4


def test_a_spike_is_off_the_chord_by_more_than_a_quarter_of_the_rise():
    """Δi = 10° between 500 m/s at 5° and 1500 m/s at 15°: the chord gives 1000 m/s
    and the rise is 1000 m/s, so 1000 + 250 is the threshold (a quarter of the rise,
    above 2 % of the chord): 1249 is ok, 1251 a spike. 749 is as far below the chord:
    cheaper than the neighbours suggest, which a poor local optimum cannot be, so ok."""
    for dv10, spike in ((1249.0, False), (1251.0, True), (749.0, False)):
        rows = _axis_rows({5.0: 500.0, 10.0: dv10, 15.0: 1500.0, 20.0: 2000.0})
        q = _grade(rows, AXES)
        assert q[1].startswith("suspect: spike along delta_i_target_deg") is spike, (dv10, q)
        assert q[0] == "ok" and q[3] == "ok"


def test_a_flat_curve_uses_the_two_percent_floor():
    """Neighbours equal (no rise): above by 1.9 % is ok, by 2.1 % a spike; 2.1 % below
    is ok (a better answer than the neighbours suggest)."""
    for dv10, spike in ((1019.0, False), (1021.0, True), (979.0, False)):
        rows = _axis_rows({5.0: 1000.0, 10.0: dv10, 15.0: 1000.0})
        q = _grade(rows, {"delta_i_target_deg": (5.0, 10.0, 15.0)})
        assert q[1].startswith("suspect: spike") is spike


def test_no_spike_check_next_to_a_failed_point_or_on_two_levels():
    """1000 m/s at 10° is far off the chord of 300 (5°) and 900 (15°), but the 15° run
    failed, or there is no third level: no chord, no spike check."""
    rows = _axis_rows({5.0: 300.0, 10.0: 1000.0, 15.0: 900.0})
    assert _grade(rows, {"delta_i_target_deg": (5.0, 10.0, 15.0)})[1].startswith("suspect")
    rows = _axis_rows({5.0: 300.0, 10.0: 1000.0, 15.0: 900.0}, status={15.0: "failed"})
    assert _grade(rows, {"delta_i_target_deg": (5.0, 10.0, 15.0)})[1] == "ok"
    rows = _axis_rows({5.0: 300.0, 10.0: 1000.0})
    assert _grade(rows, {"delta_i_target_deg": (5.0, 10.0)}) == ["ok", "ok"]


def test_free_worse_than_rigid_at_the_same_point_is_suspect():
    """Δi = 5° under 100 W/cm²: free 515.52 against rigid 515.09 m/s (rigid's feasible
    set is inside free's) is a local optimum; free better than rigid is fine; rigid at
    another Δi or without the limit is not the same point... but rigid *with* the limit
    is nested in free *without* it."""
    rows = [
        _row(key="rigid", mode="rigid", max_heat_rate_w_cm2=100.0, dv_deorbit_mps=257.545,
             dv_recirc_mps=257.545, delta_i_target_deg=5.0, delta_i_deg=5.0),
        _row(key="free", mode="free", max_heat_rate_w_cm2=100.0, dv_deorbit_mps=257.76,
             dv_recirc_mps=257.76, delta_i_target_deg=5.0, delta_i_deg=5.0),
        _row(key="free_nolim", mode="free", dv_deorbit_mps=257.6, dv_recirc_mps=257.6,
             delta_i_target_deg=5.0, delta_i_deg=5.0),
        _row(key="free10", mode="free", max_heat_rate_w_cm2=100.0, dv_deorbit_mps=600.0,
             dv_recirc_mps=600.0, delta_i_target_deg=10.0, delta_i_deg=10.0),
    ]
    q = _grade(rows)
    assert q[0] == "ok" and q[3] == "ok"
    assert q[1] == ("suspect: worse than the nested problem with mode rigid "
                    "(total ΔV 515.52 vs 515.09 m/s)")
    assert q[2].startswith("suspect: worse than the nested problem with mode rigid, "
                           "max_heat_rate_w_cm2 = 100")


def test_an_extra_limit_is_nested_and_the_tolerance_is_relative():
    """Free without an arm-rate limit must not be worse than with one (0.5489 vs
    0.5401 in the paper's objective units): suspect; worse by 1e-7 relative is within
    the 1e-6 tolerance."""
    lim = _row(key="lim", max_arm_rate_deg_s=5.0, dv_deorbit_mps=300.0, dv_recirc_mps=400.0)
    for worse, suspect in ((1 + 1e-7, False), (1 + 1e-5, True)):
        free = _row(key="free", dv_deorbit_mps=300.0 * worse, dv_recirc_mps=400.0 * worse)
        q = _grade([lim, free])
        assert q[0] == "ok"
        assert q[1].startswith("suspect: worse than the nested problem with "
                               "max_arm_rate_deg_s = 5") is suspect


def test_the_nested_check_compares_the_objective_minimised():
    """Rigid 250 + 250 m/s against free 0 + 495 m/s: with the total (interface_sum) free
    is better (495 < 500); with the paper's sum of squares it is worse (495 > √2·250 =
    353.6): suspect under "interface" only."""
    for objective, suspect in (("interface_sum", False), ("interface", True)):
        rows = [_row(key="r", mode="rigid", objective=objective, dv_deorbit_mps=250.0,
                     dv_recirc_mps=250.0),
                _row(key="f", mode="free", objective=objective, dv_deorbit_mps=0.0,
                     dv_recirc_mps=495.0)]
        q = _grade(rows)
        assert q[1].startswith("suspect: worse") is suspect, objective
        if suspect:
            assert "(√(ΔV_deorbit² + ΔV_recirc²) 495.00 vs 353.55 m/s)" in q[1]


def test_max_ld_is_nested_in_free_but_not_rigid_in_max_ld():
    """The banded shape's feasible set is inside free's; rigid holds the arms but
    leaves α free, so it is not inside the banded box."""
    assert Q.nested_inside({"mode": "max_ld"}, {"mode": "free"})
    assert Q.nested_inside({"mode": "rigid"}, {"mode": "free"})
    assert not Q.nested_inside({"mode": "rigid"}, {"mode": "max_ld"})
    assert not Q.nested_inside({"mode": "free"}, {"mode": "free"})
    assert not Q.nested_inside({"mode": "free", "max_heat_rate_w_cm2": 120.0},
                               {"mode": "free", "max_heat_rate_w_cm2": 100.0})
    assert Q.nested_inside({"mode": "free", "max_heat_rate_w_cm2": 90.0},
                           {"mode": "free", "max_heat_rate_w_cm2": 100.0})


# ---------------------------------------------------------------- in a store

STUDY = """
name = "q"
[vehicle]
n_arms = 8
[mission]
objective = "interface_sum"
[solver]
n_intervals = 10
[grid]
mode = ["max_ld", "free"]
delta_i_target_deg = [5.0, 10.0, 15.0, 20.0]
"""


def _inflating(factor_of):
    """The stand-in solver with the total ΔV of some jobs scaled (burns alike)."""
    def solve(params, warm=None, *, cache=None):
        out = closed_form_solve(params, warm, cache=cache)
        f = factor_of(params)
        for k in ("dv_deorbit_mps", "dv_recirc_mps", "dv_total_mps"):
            out.run[k] *= f
        return out
    return solve


def test_a_run_grades_every_row_in_the_store(tmp_path):
    """Free at Δi = 15° made 3 × dearer: above the plane change at 130 km (the stand-in
    flies 0.6 of it), a spike between 10° and 20°, and worse than max_ld there. The
    other rows are ok; the grades are stored."""
    s = loads_study(STUDY, "q.toml")
    solver = _inflating(lambda p: 3.0 if (p["mode"] == "free"
                                          and p["delta_i_target_deg"] == 15.0) else 1.0)
    summary = run_study(s, tmp_path, executor="serial", solver=solver)
    assert "1 suspect" in summary.format()
    runs = Store(tmp_path).read_runs("q").set_index(["mode", "delta_i_target_deg"])
    q = runs.quality
    bad = q.loc[("free", 15.0)]
    assert bad.startswith("suspect: costs more than the propulsive plane change")
    assert "spike along delta_i_target_deg" in bad
    assert "worse than the nested problem with mode max_ld" in bad
    assert (q.drop(("free", 15.0)) == "ok").all()
    # the re-solve from max_ld's solution was tried and (same stand-in) did not help
    assert runs.loc[("free", 15.0), "dv_total_mps"] == pytest.approx(
        3 * 0.6 * _plane_change(15.0, 130.0))


def test_a_store_without_the_column_reads_quality_null(tmp_path):
    """A runs file written before the column existed (schema 2 without ``quality``)
    reads as not graded (null), and its other values are unchanged."""
    s = loads_study(STUDY, "q.toml")
    run_study(s, tmp_path, executor="serial", solver=closed_form_solve)
    store = Store(tmp_path)
    before = store.read_runs("q")
    files = sorted(((tmp_path / "q" / "current").resolve() / "runs").glob("*.parquet"))
    assert files
    for p in files:   # rewritten as a new file (the versions share it as a hard link)
        t = pq.read_table(p)
        t = t.drop(["quality"]).replace_schema_metadata(t.schema.metadata)
        p.unlink()
        pq.write_table(t, p)
    after = Store(tmp_path).read_runs("q")
    assert after.quality.isna().all()
    pd.testing.assert_series_equal(after.dv_total_mps, before.dv_total_mps)


def test_a_failed_row_is_re_solved_from_a_nested_solution(tmp_path):
    """Free at Δi = 10° fails from its neighbours' and cold starts but converges from
    max_ld's stored solution (feasible for free): the check after the sweep re-solves
    it from there and keeps the ok answer, and the summary counts it ok."""
    def solver(params, warm=None, *, cache=None):
        out = closed_form_solve(params, warm, cache=cache)
        if (params["mode"] == "free" and params["delta_i_target_deg"] == 10.0
                and not (warm or {}).get("stored")):
            out.run.update(status="failed", solver_status="Infeasible_Problem_Detected",
                           message="no start converged")
        return out
    solver.warm_from_trajectory = lambda df: {"stored": True}

    s = loads_study(STUDY, "q.toml")
    summary = run_study(s, tmp_path, executor="serial", solver=solver)
    assert (summary.ok, summary.failed, summary.failures) == (8, 0, [])
    runs = Store(tmp_path).read_runs("q").set_index(["mode", "delta_i_target_deg"])
    row = runs.loc[("free", 10.0)]
    assert row.status == "ok" and row.quality == "ok"
    assert row.warm_start_from == runs.key[("max_ld", 10.0)]
    assert row.retry_reason.startswith("safeguard: re-solved from the nested problem")
    # the stand-in flies 0.6 of the plane change at 130 km (Table 2 vehicle)
    dv = 0.6 * _plane_change(10.0, 130.0)
    assert row.retry_reason.endswith("(mode max_ld), whose stored solution is feasible "
                                     f"here and better (total ΔV {dv:.2f} m/s vs this job "
                                     "failed)")
