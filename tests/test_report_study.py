"""Reports that follow the study: a custom study (not the paper's) gets a figure of
every key result against each swept axis, interaction maps, a design limit drawn with
its feasibility edge, failures by reason, Pareto fronts that say where they sit in the
design space, and none of the paper's sections. Values are checked against pandas
group-bys of the store written in the tests."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.report import build_report, load_study_data
from tradespace.report import effects as E
from tradespace.store import Store
from tradespace.store.schema import RESULT_FIELDS
from tradespace.study import loads_study

NOSE_STUDY = """
name = "nose_trade"
description = "ΔV against nose radius at two Δi, and a heat-rate limit"
[grid]
nose_radius_m = [0.3, 0.5, 0.8]
delta_i_target_deg = [6.0, 12.0]
max_heat_rate_w_cm2 = [50.0, 80.0, 150.0]
"""


def limit_solver(params, warm=None, *, cache=None):
    """The closed-form stand-in with a physical-looking heat rate q̇ ∝ Δi/√r_n; a job
    whose limit is below it fails as infeasible (results null, like a failed row)."""
    out = closed_form_solve(params, warm, cache=cache)
    q = 10.0 * params["delta_i_target_deg"] / math.sqrt(params["nose_radius_m"])
    out.run.update(peak_heat_rate_w_cm2=q, dv_total_mps=out.run["dv_total_mps"]
                   * (1 + 0.2 * params["nose_radius_m"]))
    limit = params.get("max_heat_rate_w_cm2")
    if limit is not None and q > limit:
        out.run.update({k: math.nan for k in RESULT_FIELDS if k in out.run})
        out.run.update(status="failed", solver_status="Infeasible_Problem_Detected",
                       message=f"heat-rate limit {limit:g} W/cm2 not met; best iterate kept")
        out.trajectory = None
    return out


@pytest.fixture(scope="module")
def nose(tmp_path_factory):
    root = tmp_path_factory.mktemp("nose")
    study = loads_study(NOSE_STUDY)
    run_study(study, root / "store", executor="serial", solver=limit_solver)
    result = build_report(study, root / "store", root / "out")
    runs = Store(root / "store").read_runs(study.name)
    return study, root, result, runs


def test_custom_study_has_a_figure_per_swept_axis_and_no_paper_section(nose):
    study, root, result, runs = nose
    for axis in ("nose_radius_m", "delta_i_target_deg", "max_heat_rate_w_cm2"):
        assert f"effects_{axis}" in result.figures
        assert (root / "out" / "figures" / f"effects_{axis}.png").stat().st_size > 10_000
    assert "interactions" in result.figures
    md = (root / "out" / "index.md").read_text(encoding="utf-8")
    assert "## Results against each swept parameter" in md
    for paper_only in ("Table 3", "Comparison with the paper", "the paper's Fig",
                       "Brown & Chou", "Which modelling choices"):
        assert paper_only not in md, paper_only
    assert "dv_vs_di" not in result.figures            # Δi takes only 2 values
    assert "range from" not in md                       # no one-point "range" sentence
    res = pd.read_csv(root / "out" / "tables" / "results.csv")
    assert len(res) == int((runs.status == "ok").sum())


def test_main_effects_are_means_over_the_other_axes(nose):
    study, root, _, runs = nose
    data = load_study_data(study, root / "store")
    frame = E.main_effect_frame(data, "nose_radius_m")
    assert E.line_axis(data, "nose_radius_m") == "delta_i_target_deg"
    ok = runs[runs.status == "ok"]
    want = ok.groupby(["nose_radius_m", "delta_i_target_deg"]).dv_total_mps.mean()
    for _, r in frame.iterrows():
        key = (r["@nose_radius_m"], r["@delta_i_target_deg"])
        if key in want.index:
            assert r.dv_total_mps == pytest.approx(want[key], rel=1e-12)
        else:
            assert math.isnan(r.dv_total_mps) and r.n_failed == r.n_runs
    # the figure holds these numbers: the ΔV panel's lines are the frame's means
    fig = E.fig_main_effect(data, "nose_radius_m")
    ax = fig.axes[0]
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 3]
    assert len(lines) == 2
    for ln, di in zip(lines, (6.0, 12.0), strict=True):
        g = frame[frame["@delta_i_target_deg"] == di].sort_values("@nose_radius_m")
        np.testing.assert_allclose(ln.get_xdata(), [0.3, 0.5, 0.8])
        np.testing.assert_allclose(ln.get_ydata(), g.dv_total_mps, equal_nan=True)
    assert "ΔV total" in ax.get_title() and "nose radius" in fig.axes[-1].get_xlabel()


def test_limit_axis_marks_the_feasibility_edge(nose):
    study, root, _, runs = nose
    data = load_study_data(study, root / "store")
    fig = E.fig_main_effect(data, "max_heat_rate_w_cm2")
    # independently: per Δi line, the tightest limit with a successful run, when a
    # tighter one made every run at that limit fail
    edges = {}
    for di, g in runs.groupby("delta_i_target_deg"):
        met = g[g.status == "ok"].max_heat_rate_w_cm2
        dead = [lim for lim, h in g.groupby("max_heat_rate_w_cm2") if (h.status != "ok").all()]
        if dead and min(dead) < met.min():
            edges[di] = met.min()
    assert edges == {12.0: 150.0, 6.0: 80.0}    # q̇ = 10 Δi/√r_n: 67–110 / 134–219 W/cm²
    ax = fig.axes[0]
    vlines = sorted({ln.get_xdata()[0] for ln in ax.get_lines()
                     if len(set(ln.get_xdata())) == 1 and ln.get_linestyle() == "--"})
    assert vlines == sorted(edges.values())
    md = (root / "out" / "index.md").read_text(encoding="utf-8")
    assert "## Failed runs" in md and "heat-rate limit 50 W/cm2 not met" in md


def test_failures_grouped_by_reason(nose):
    _, _, _, runs = nose
    reasons = E.failure_reasons(runs)
    assert reasons.n.sum() == int((runs.status != "ok").sum()) > 0
    assert set(reasons.solver_status) == {"Infeasible_Problem_Detected"}
    assert all("not met" in r and "best iterate" not in r for r in reasons.reason)
    assert list(reasons.n) == sorted(reasons.n, reverse=True)


def test_interaction_map_is_the_pairwise_mean(nose):
    study, root, _, runs = nose
    data = load_study_data(study, root / "store")
    pairs = E.interaction_pairs(data)
    assert pairs[0] == ("nose_radius_m", "max_heat_rate_w_cm2")    # design pairs first
    m = E.interaction_frame(data, "nose_radius_m", "delta_i_target_deg")
    ok = runs[runs.status == "ok"]
    for r in (0.3, 0.5, 0.8):
        for di in (6.0, 12.0):
            sel = ok[(ok.nose_radius_m == r) & (ok.delta_i_target_deg == di)].dv_total_mps
            got = m.loc[f"{r:g}", f"{di:g}"]
            assert (math.isnan(got) and sel.empty) or got == pytest.approx(sel.mean())


def test_pareto_front_on_a_bound_is_flagged(tmp_path):
    """ΔV of the stand-in falls with arm length and a cost that rises with it makes a
    front; when the front's designs all take the largest length the report says so."""
    study = loads_study('name = "bounds"\n[mission]\ndelta_i_target_deg = 10\n[grid]\n'
                        "arm_length_m = [3.5, 4.5, 5.5]\nmass_kg = [800, 1250]\n")

    def solver(params, warm=None, *, cache=None):
        out = closed_form_solve(params, warm, cache=cache)
        L, m = params["arm_length_m"], params["mass_kg"]
        out.run.update(dv_total_mps=1000 - 100 * L + 0.1 * m, peak_heat_rate_w_cm2=50 + m / 100,
                       peak_load_factor_g=1.0 + m / 1000, heat_load_kj_cm2=10 + m / 100)
        return out

    run_study(study, tmp_path / "store", executor="serial", solver=solver)
    result = build_report(study, tmp_path / "store", tmp_path / "out")
    md = (tmp_path / "out" / "index.md").read_text(encoding="utf-8")
    assert "The front sits on bounds of the design space" in md
    assert "at the highest arm length L (5.5)" in md
    assert "pareto_di10" in result.figures


def test_rebuild_leaves_no_stale_files(nose):
    """A report rebuilt into the same directory holds only what this build wrote."""
    study, root, result, _ = nose
    stale = root / "out" / "tables" / "table3.csv"
    stale.write_text("a stale file of another layout\n", encoding="utf-8")
    (root / "out" / "figures" / "old_figure.png").write_bytes(b"x")
    again = build_report(study, root / "store", root / "out")
    assert not stale.exists() and not (root / "out" / "figures" / "old_figure.png").exists()
    assert sorted(again.figures) == sorted(result.figures)
    for name in again.figures:
        assert (root / "out" / "figures" / f"{name}.png").is_file()


def test_what_morphing_buys(tmp_path):
    """With `mode` swept, the report compares free morphing against the best fixed-shape
    mode at each point of the other axes, in m/s and %."""
    study = loads_study('name = "modes"\n[grid]\nmode = ["rigid", "max_ld", "free"]\n'
                        "delta_i_target_deg = [5, 10]\n")
    factor = {"rigid": 1.03, "max_ld": 1.02, "free": 1.0}

    def solver(params, warm=None, *, cache=None):
        out = closed_form_solve(params, warm, cache=cache)
        out.run["dv_total_mps"] *= factor[params["mode"]]
        if params["mode"] != "free" and params["delta_i_target_deg"] == 10.0:
            out.run.update(status="failed", message="infeasible in its bands")
        return out

    run_study(study, tmp_path / "store", executor="serial", solver=solver)
    build_report(study, tmp_path / "store", tmp_path / "out")
    runs = Store(tmp_path / "store").read_runs("modes")
    modes = pd.read_csv(tmp_path / "out" / "tables" / "modes.csv")
    at5 = modes[modes.delta_i_target_deg == 5.0].iloc[0]
    r5 = runs[(runs.delta_i_target_deg == 5.0)].set_index("mode").dv_total_mps
    assert at5.saving_mps == pytest.approx(r5["max_ld"] - r5["free"], rel=1e-12)
    assert at5.saving_pct == pytest.approx(100 * (1 - 1 / 1.02), rel=1e-9)
    at10 = modes[modes.delta_i_target_deg == 10.0].iloc[0]
    assert math.isnan(at10.best_fixed_mps) and not math.isnan(at10.dv_free_mps)
    md = (tmp_path / "out" / "index.md").read_text(encoding="utf-8")
    assert "### What morphing buys" in md
    assert "At 1 point only free morphing found a solution" in md


def test_unset_levels_on_an_axis(tmp_path):
    """A limit axis with an unset level ("none") and a mode axis: every figure and the
    morphing table are drawn (pandas turns the unset level into NaN on the way)."""
    study = loads_study('name = "unset"\n[grid]\nmode = ["max_ld", "free"]\n'
                        'delta_i_target_deg = [5, 10]\nmax_heat_rate_w_cm2 = ["none", 100]\n')
    run_study(study, tmp_path / "store", executor="serial", solver=limit_solver)
    result = build_report(study, tmp_path / "store", tmp_path / "out")
    assert {"effects_mode", "effects_max_heat_rate_w_cm2", "interactions"} <= set(result.figures)
    modes = pd.read_csv(tmp_path / "out" / "tables" / "modes.csv")
    assert len(modes) == 4 and modes.max_heat_rate_w_cm2.isna().sum() == 2


def test_an_unset_limit_level_gets_its_own_line(tmp_path):
    """A limit axis with an unset level ("none") as the line axis of the Δi panels: the
    "none" line is drawn, through the pandas means of the unlimited runs."""
    study = loads_study("""
name = "none_line"
[grid]
delta_i_target_deg = [6.0, 12.0, 18.0]
max_heat_rate_w_cm2 = ["none", 150.0]
""")
    run_study(study, tmp_path / "store", executor="serial", solver=limit_solver)
    runs = Store(tmp_path / "store").read_runs(study.name)
    fig = E.fig_main_effect(load_study_data(study, tmp_path / "store"), "delta_i_target_deg")
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()
             if not ln.get_label().startswith("_")}
    none = [ln for label, ln in lines.items() if label.endswith("= none")]
    assert len(none) == 1, list(lines)
    free = runs[runs.max_heat_rate_w_cm2.isna() & (runs.status == "ok")]
    expect = free.groupby("delta_i_target_deg").dv_total_mps.mean()
    np.testing.assert_allclose(none[0].get_xdata(), expect.index.to_numpy())
    np.testing.assert_allclose(none[0].get_ydata(), expect.to_numpy())
