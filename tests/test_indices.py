"""Sobol indices from a given space-filling sample (GP surrogate) and grid variance
shares (tradespace.report.indices)."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from scipy.stats import qmc

from tradespace.report import indices as I

# Ishigami, a = 7, b = 0.1, x uniform on [-π, π]^3: analytic indices (Ishigami & Homma
# 1990; e.g. Saltelli et al. 2008, §4.8)
S1_ISHIGAMI = np.array([0.3139, 0.4424, 0.0])
ST_ISHIGAMI = np.array([0.5576, 0.4424, 0.2437])


def ishigami(X01, a=7.0, b=0.1):
    x = -np.pi + 2 * np.pi * np.asarray(X01)
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


@pytest.fixture(scope="module")
def ishigami_indices():
    X = qmc.Sobol(3, scramble=True, seed=1).random(1024)
    return I.sobol_from_sample(X, ishigami(X), seed=0)


def test_ishigami_against_analytic_values(ishigami_indices):
    """From 1024 scrambled-Sobol runs (not a Saltelli design). Tolerance 0.02: the
    Monte-Carlo error of the estimators on the surrogate at N_POINT = 4096 base points
    is ≤ 0.003 (measured on the exact function, 5 seeds) and the surrogate's own error
    at 1024 runs is ≤ 0.004 (seeds 0–2); 0.02 leaves room for BLAS/optimiser differences
    across machines while still separating every index from its neighbours (the
    smallest gap between distinct analytic values is 0.11)."""
    r = ishigami_indices
    assert np.abs(r.S1 - S1_ISHIGAMI).max() < 0.02
    assert np.abs(r.ST - ST_ISHIGAMI).max() < 0.02
    # x3 matters only through its interaction with x1
    assert abs(r.S1[2]) < 0.02 and r.ST[2] > 0.2


def test_ishigami_intervals_are_narrow_and_cover(ishigami_indices):
    """The 95 % half-widths are small at 1024 runs (≤ 0.03) but positive, and the
    analytic value lies within 3 half-widths + the Monte-Carlo error (0.003)."""
    r = ishigami_indices
    for est, conf, true in ((r.S1, r.S1_conf, S1_ISHIGAMI), (r.ST, r.ST_conf, ST_ISHIGAMI)):
        assert np.all(conf > 0) and np.all(conf < 0.03)
        assert np.all(np.abs(est - true) <= 3 * conf + 0.003)


def test_integer_levels_in_the_saltelli_design():
    A, B, AB = I.saltelli_points(2, 64, integer_levels={1: 4}, seed=3)
    assert set(np.round(A[:, 1] * 3, 12)) == {0.0, 1.0, 2.0, 3.0}
    assert np.all(AB[1][:, 1] == B[:, 1]) and np.all(AB[1][:, 0] == A[:, 0])
    assert np.all(AB[0][:, 1] == A[:, 1])


def test_sensitivity_table_columns_and_rows():
    """A linear function y = 4 x1 + x2 (x3 unused): S1 = ST = 16/17, 1/17, 0."""
    X = qmc.Sobol(3, scramble=True, seed=0).random(64)
    runs = pd.DataFrame({"arm_length_m": 3.5 + 2 * X[:, 0], "nose_radius_m": 0.3 + 0.5 * X[:, 1],
                         "mass_kg": 800 + 900 * X[:, 2]})
    runs["dv_total_mps"] = 4 * X[:, 0] + X[:, 1]
    runs["peak_heat_rate_w_cm2"] = 100.0  # constant: no indices
    t = I.sensitivity_table(runs, ["arm_length_m", "nose_radius_m", "mass_kg"],
                            ["dv_total_mps", "peak_heat_rate_w_cm2"])
    assert list(t.columns) == ["metric", "parameter", "S1", "S1_conf", "ST", "ST_conf"]
    assert set(t.metric) == {"dv_total_mps"}
    expect = np.array([16, 1, 0]) / 17
    assert np.abs(t.S1.to_numpy() - expect).max() < 0.02
    assert np.abs(t.ST.to_numpy() - expect).max() < 0.02


def _additive_grid():
    """y = f1(a) + f2(b) + f3(c) on a 4 × 3 × 5 grid: variance shares Var(f_i)/Σ Var(f_j)."""
    a, b, c = np.linspace(0, 1, 4), np.array([0.0, 2.0, 5.0]), np.linspace(-1, 1, 5)
    f1, f2, f3 = 3 * a, np.sqrt(b), c**2
    Y = f1[:, None, None] + f2[None, :, None] + f3[None, None, :]
    v = np.array([np.var(f1), np.var(f2), np.var(f3)])
    return Y, v / v.sum()


def test_grid_shares_additive_function():
    """Independent computation: for an additive function on a full grid the ANOVA
    shares are Var(f_i) / Σ_j Var(f_j) exactly, S1 = ST and no interaction remainder."""
    Y, shares = _additive_grid()
    s1, st = I.grid_shares(Y)
    np.testing.assert_allclose(s1, shares, atol=1e-12)
    np.testing.assert_allclose(st, shares, atol=1e-12)
    assert abs(1 - s1.sum()) < 1e-12


def test_grid_shares_product_has_interactions():
    """y = a·b on a symmetric 3 × 3 grid (levels −1, 0, 1): no main effects, all
    interaction: S1 = 0, ST = 1."""
    a = np.array([-1.0, 0.0, 1.0])
    s1, st = I.grid_shares(a[:, None] * a[None, :])
    np.testing.assert_allclose(s1, 0, atol=1e-12)
    np.testing.assert_allclose(st, 1, atol=1e-12)


def test_variance_shares_table_with_a_missing_cell():
    Y, shares = _additive_grid()
    axes = ("n_arms", "arm_length_m", "mass_kg")
    coords, rows = {}, []
    for i, j, k in itertools.product(*map(range, Y.shape)):
        key = f"k{i}{j}{k}"
        coords[key] = (i, j, k)
        rows.append({"key": key, "dv_total_mps": Y[i, j, k]})
    runs = pd.DataFrame(rows)
    t = I.variance_shares_table(runs, coords, axes, Y.shape, ["dv_total_mps"])
    assert list(t.columns) == list(I.COLUMNS)
    assert list(t.parameter) == [*axes, "interactions"]
    np.testing.assert_allclose(t.S1.iloc[:3], shares, atol=1e-12)
    np.testing.assert_allclose(t.ST.iloc[:3].astype(float), shares, atol=1e-12)
    assert abs(t.S1.iloc[3]) < 1e-12
    # one failed run: S1 still there (means of the cells present); ST and the
    # interaction remainder, defined on a complete grid only, null
    t2 = I.variance_shares_table(runs.iloc[1:], coords, axes, Y.shape, ["dv_total_mps"])
    assert t2.ST.isna().all() and t2.S1.iloc[:3].notna().all()
    assert t2.S1.iloc[3] is None or np.isnan(t2.S1.iloc[3])


def test_figure_draws(tmp_path):
    from tradespace.report.style import save, style

    t = pd.DataFrame({"metric": ["dv_total_mps"] * 2 + ["peak_load_factor_g"] * 2,
                      "parameter": ["arm_length_m", "mass_kg"] * 2,
                      "S1": [0.7, 0.2, 0.1, 0.8], "S1_conf": [0.05] * 4,
                      "ST": [0.75, 0.25, 0.2, 0.9], "ST_conf": [0.05] * 4})
    with style():
        png, _ = save(I.fig_indices(t), tmp_path, "indices")
    assert (tmp_path / png).stat().st_size > 1000


# ------------------------------------------------------------------ report section

def _geometry_solver(params, warm=None, *, cache=None):
    """The closed-form stand-in, with ΔV and peak heat depending on the geometry."""
    from tradespace.pipeline.standin import closed_form_solve

    out = closed_form_solve(params, warm, cache=cache)
    L, r, m = params["arm_length_m"], params["nose_radius_m"], params["mass_kg"]
    out.run.update(dv_total_mps=1000 + 80 * (L - 4.5) ** 2 + 30 * r,
                   peak_heat_rate_w_cm2=100 * (m / 1250) / np.sqrt(r))
    return out


def _report(tmp_path, text):
    from tradespace.pipeline.run import run_study
    from tradespace.study import loads_study

    study = loads_study(text)
    run_study(study, tmp_path / "store", executor="serial", solver=_geometry_solver)
    # only the section (fast), with the builder build_report uses (the whole report,
    # with this section, is built by tests/test_report_study.py)
    from tradespace.report.build import _Builder
    from tradespace.report.data import load_study_data
    from tradespace.report.document import to_markdown

    b = _Builder(load_study_data(study, tmp_path / "store"), tmp_path / "out")
    I.which_parameters_matter(b)
    return b.result, to_markdown(b.blocks)


def test_grid_report_has_variance_shares(tmp_path):
    res, md = _report(tmp_path, """
name = "shares"
[grid]
arm_length_m = [3.5, 4.5, 5.5]
nose_radius_m = [0.3, 0.8]
delta_i_target_deg = [10.0]
""")
    assert "## Which parameters matter" in md and "variance_shares" in res.figures
    t = pd.read_csv(tmp_path / "out" / "tables" / "variance_shares.csv")
    assert list(t.columns) == list(I.COLUMNS)
    heat = t[t.metric == "peak_heat_rate_w_cm2"].set_index("parameter")
    # peak heat depends on the nose radius only
    assert heat.S1["nose_radius_m"] == pytest.approx(1.0) and abs(heat.S1["arm_length_m"]) < 1e-12
    assert not (tmp_path / "out" / "tables" / "sensitivity_indices.csv").exists()


def test_sampled_report_has_sobol_indices(tmp_path):
    res, md = _report(tmp_path, """
name = "sampled"
[mission]
delta_i_target_deg = 10.0
[design]
kind = "sobol"
n = 32
seed = 3
[design.bounds]
arm_length_m = [3.5, 5.5]
nose_radius_m = [0.3, 0.8]
mass_kg = [800.0, 1700.0]
""")
    assert "## Which parameters matter" in md and "sensitivity_indices" in res.figures
    t = pd.read_csv(tmp_path / "out" / "tables" / "sensitivity_indices.csv")
    assert list(t.columns) == list(I.COLUMNS)
    heat = t[t.metric == "peak_heat_rate_w_cm2"].set_index("parameter")
    assert heat.ST["arm_length_m"] < 0.05 < heat.ST["mass_kg"]
    dv = t[t.metric == "dv_total_mps"].set_index("parameter")
    assert dv.ST["mass_kg"] < 0.05 and dv.ST["arm_length_m"] > 0.5


def test_an_interval_too_narrow_to_estimate_is_shown_as_na():
    # a surrogate that interpolates its runs has no posterior spread: "± 0.000" would
    # claim a confidence the sample does not give
    conf = pd.Series([0.05, 4e-4, 0.0, np.nan, 5e-4])
    assert I.conf_display(conf).tolist() == [0.05, "n/a", "n/a", "n/a", 5e-4]
    t = pd.DataFrame({"metric": ["dv_total_mps"] * 2, "parameter": ["arm_length_m", "mass_kg"],
                      "S1": [0.7, 0.0001], "S1_conf": [0.0, 0.031],
                      "ST": [0.75, 0.2], "ST_conf": [0.0002, 0.05]})
    shown = I._display(t, I._cols((), True))
    assert "0.000" not in shown.iloc[0, 3] and shown.iloc[0, 3] == "n/a"
    assert shown.iloc[1, 3] == "0.031" and shown.iloc[1, 2] == "0.000"   # S1 itself: 0
    assert shown.iloc[0, 5] == "n/a" and shown.iloc[1, 5] == "0.050"
