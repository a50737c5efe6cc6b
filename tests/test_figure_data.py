"""What the report's figures draw, read back from the matplotlib objects and compared
with their inputs: the stored trajectory columns (controls), the stored rows with a
brute-force non-dominated set written here (Pareto fronts), pandas means of the stored
rows (main effects, interaction maps) and the table given (Sobol' index bars).

A synthetic design trade is stored with a deterministic solver whose every control
differs per node and per arm, so plotting one column in place of another shows, and
whose results trade ΔV against the costs, so each Pareto front has dominated designs.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.report import effects as E
from tradespace.report import figures as F
from tradespace.report import indices as I
from tradespace.report import load_study_data
from tradespace.report.pareto import PARETO_COSTS
from tradespace.report.style import plt
from tradespace.store import Store
from tradespace.study import loads_study

pytestmark = pytest.mark.end_to_end

STUDY = """
name = "figs"
[mission]
mode = "max_ld"
[grid]
arm_length_m = [3.5, 4.52, 5.5]
nose_radius_m = [0.3, 0.5]
delta_i_target_deg = [5.0, 10.0]
"""

#: the job that fails (its results null, as a failed row stores them)
FAILED = {"arm_length_m": 5.5, "nose_radius_m": 0.3, "delta_i_target_deg": 10.0}


def _controls(n: int, n_arms: int, di: float) -> dict:
    """Controls that differ per node, per arm and per case [deg] (null at the last node)."""
    k = np.arange(n, dtype=float)
    last = np.r_[np.ones(n - 1), np.nan]
    out = {f"arm{j}_deg": (18.0 + 5.0 * j + 0.3 * k + 0.1 * di) * last
           for j in range(1, n_arms + 1)}
    out["alpha_deg"] = (8.0 + 0.05 * k + 0.02 * di) * last
    out["bank_deg"] = (70.0 + 1.5 * k - 0.5 * di) * last
    return out


def trade_solve(params, warm=None, *, cache=None):
    """The stand-in, with ΔV falling with arm length and rising with nose radius, and
    the heat rate doing the opposite (a trade-off); one job fails."""
    out = closed_form_solve(params, warm, cache=cache)
    L, rn, di = params["arm_length_m"], params["nose_radius_m"], params["delta_i_target_deg"]
    if all(params[k] == v for k, v in FAILED.items()):
        out.run.update({k: math.nan for k, v in out.run.items() if isinstance(v, float)})
        out.run.update(status="failed", solver_status="Infeasible_Problem_Detected",
                       message="synthetic failure")
        out.trajectory = None
        return out
    dv = 100.0 * di * (1.3 - 0.06 * L + 0.5 * rn) + (7.0 if (L, rn) == (4.52, 0.3) else 0.0)
    out.run.update(dv_total_mps=dv, dv_deorbit_mps=0.6 * dv, dv_recirc_mps=0.4 * dv,
                   peak_heat_rate_w_cm2=10.0 * di * (1 + 0.05 * L) / math.sqrt(rn),
                   peak_load_factor_g=0.1 * di * (1 + 0.1 * L) * (1.2 - rn),
                   heat_load_kj_cm2=2.0 * di * (1 + 0.02 * L) / rn,
                   duration_s=900.0 - 20 * di - 10 * L)
    out.trajectory.update(_controls(len(out.trajectory["node"]), params["n_arms"], di))
    return out


@pytest.fixture(scope="module")
def trade(tmp_path_factory):
    root = tmp_path_factory.mktemp("figs")
    study = loads_study(STUDY, "figs.toml")
    store = Store(root)
    run_study(study, store, executor="serial", solver=trade_solve)
    runs = store.read_runs("figs")
    assert (runs.status == "failed").sum() == 1
    return study, store, load_study_data(study, store), runs


def _ok(runs: pd.DataFrame) -> pd.DataFrame:
    return runs[runs.status == "ok"]


def _held(t: pd.DataFrame, col: str) -> np.ndarray:
    """A stored control column with its null last node holding the last interval's value."""
    v = t[col].to_numpy(dtype=float).copy()
    v[-1] = v[-2]
    return v


def _full(lines, n: int):
    """The lines of an axes with n points (not the axhline bounds, nor legend handles)."""
    return [ln for ln in lines if len(ln.get_xdata()) == n]


# ---------------------------------------------------------------- controls

def test_controls_figure_plots_each_stored_control(trade):
    """Per plotted case: one line per arm with that arm's stored column, the angle of
    attack and the bank angle in their own rows; the last node repeats the last
    interval's value (piecewise-constant controls)."""
    study, store, data, _ = trade
    fig = F.fig_controls(data)
    axs = np.array(fig.axes[:3 * len(data.cases)]).reshape(3, len(data.cases))
    assert data.cases == [5.0, 10.0]
    for j, row in data.case_rows().iterrows():
        t = store.read_trajectory(study.name, row.key).sort_values("node")
        assert axs[0, j].get_title() == f"Δi = {row.case:g}°"

        arms = {ln.get_label().split(" (")[0]: ln for ln in _full(axs[0, j].lines, len(t))}
        assert sorted(arms) == sorted(f"arm {k}" for k in range(1, 9))
        for k in range(1, 9):
            np.testing.assert_array_equal(arms[f"arm {k}"].get_xdata(), t.t_s)
            np.testing.assert_allclose(arms[f"arm {k}"].get_ydata(), _held(t, f"arm{k}_deg"),
                                       rtol=1e-15)
        for r, col in ((1, "alpha_deg"), (2, "bank_deg")):
            (ln,) = _full(axs[r, j].lines, len(t))
            np.testing.assert_allclose(ln.get_ydata(), _held(t, col), rtol=1e-15)
    assert "α" in axs[1, 0].get_ylabel() and "σ" in axs[2, 0].get_ylabel()
    plt.close(fig)


# ---------------------------------------------------------------- Pareto fronts

def _non_dominated(points: np.ndarray) -> np.ndarray:
    """Brute force: a point is kept unless another is ≤ in both and < in one."""
    keep = []
    for i, a in enumerate(points):
        keep.append(not any(np.all(b <= a) and np.any(b < a)
                            for j, b in enumerate(points) if j != i))
    return np.array(keep)


def test_pareto_figure_scatters_the_stored_designs(trade):
    """Each panel: the dominated designs in grey and the front's designs as points at
    (cost, ΔV), the front's staircase through them in order of the cost."""
    study, _, data, runs = trade
    for case in (5.0, 10.0):
        fig = E.fig_pareto_designs(data, case, PARETO_COSTS)
        g = _ok(runs)[_ok(runs).delta_i_target_deg == case]
        for ax, (cost, _, _) in zip(fig.axes, PARETO_COSTS, strict=True):
            pts = g[[cost, "dv_total_mps"]].to_numpy(dtype=float)
            front = _non_dominated(pts)
            assert 0 < front.sum() < len(pts)
            cols = [c.get_offsets() for c in ax.collections if len(c.get_offsets())]
            grey, singles = cols[0], cols[1:]
            assert sorted(map(tuple, grey)) == sorted(map(tuple, pts[~front]))
            assert sorted(tuple(s[0]) for s in singles) == sorted(map(tuple, pts[front]))
            stair = pts[front][np.argsort(pts[front][:, 0], kind="stable")]
            (line,) = [ln for ln in ax.lines if len(ln.get_xdata()) == front.sum()]
            np.testing.assert_allclose(line.get_xdata(), stair[:, 0])
            np.testing.assert_allclose(line.get_ydata(), stair[:, 1])
        plt.close(fig)


# ---------------------------------------------------------------- Sobol' indices

TABLE = pd.DataFrame({
    "metric": ["dv_total_mps"] * 3 + ["peak_heat_rate_w_cm2"] * 3,
    "parameter": ["arm_length_m", "nose_radius_m", "mass_kg"] * 2,
    "S1": [0.61, 0.22, 0.05, 0.12, 0.71, 0.02],
    "S1_conf": [0.03] * 6,
    "ST": [0.68, 0.30, 0.09, 0.19, 0.80, 0.06],
    "ST_conf": [0.04] * 6,
})


@pytest.mark.parametrize("total", [True, False])
def test_indices_figure_bars_are_the_table_s_values(total):
    """One panel per metric; per parameter an S1 bar (and with ``total`` an ST bar
    beside it) as tall as the table says, at the parameter's tick."""
    fig = I.fig_indices(TABLE, total=total)
    for ax, metric in zip(fig.axes, ("dv_total_mps", "peak_heat_rate_w_cm2"), strict=False):
        t = TABLE[TABLE.metric == metric]
        bars = ax.patches
        assert len(bars) == (6 if total else 3)
        s1, st = bars[:3], bars[3:]
        np.testing.assert_allclose([b.get_height() for b in s1], t.S1)
        centres = [b.get_x() + b.get_width() / 2 for b in s1]
        if total:
            np.testing.assert_allclose([b.get_height() for b in st], t.ST)
            st_centres = [b.get_x() + b.get_width() / 2 for b in st]
            np.testing.assert_allclose(np.add(centres, st_centres) / 2, [0, 1, 2])
            assert all(a < b for a, b in zip(centres, st_centres, strict=True))
        else:
            np.testing.assert_allclose(centres, [0, 1, 2])
        assert [tk.get_text() for tk in ax.get_xticklabels()] == ["L", "r_n", "m"]
    plt.close(fig)


# ---------------------------------------------------------------- main effects

def test_every_main_effect_panel_is_the_mean_of_the_ok_runs(trade):
    """Against arm length, one line per Δi in each panel: the mean of that panel's
    result over the ok runs at each arm length (over the nose radii), along increasing
    arm length, NaN where every run failed."""
    study, _, data, runs = trade
    fig = E.fig_main_effect(data, "arm_length_m")
    ok = _ok(runs)
    titles = dict((lab, col) for col, lab in E.KEY_RESULTS)
    panels = [ax for ax in fig.axes if ax.get_visible() and ax.get_title() in titles]
    assert len(panels) == len(E.KEY_RESULTS)
    for ax in panels:
        col = titles[ax.get_title()]
        lines = [ln for ln in _full(ax.lines, 3) if ln.get_marker() == "o"]
        assert len(lines) == 2
        for ln in lines:
            di = float(ln.get_label().rsplit("= ", 1)[1])
            want = ok[ok.delta_i_target_deg == di].groupby("arm_length_m")[col].mean() \
                .reindex([3.5, 4.52, 5.5])
            np.testing.assert_array_equal(ln.get_xdata(), [3.5, 4.52, 5.5])
            np.testing.assert_allclose(ln.get_ydata(), want.to_numpy(), rtol=1e-12)
    plt.close(fig)


def test_interaction_map_is_the_mean_over_the_other_axes(trade):
    """The (arm length, nose radius) map of ΔV: each cell the mean over Δi of the ok
    runs, rows by increasing arm length, columns by increasing nose radius."""
    study, _, data, runs = trade
    fig = E.fig_interactions(data)
    ax = next(a for a in fig.axes if a.images)
    assert "arm length" in ax.get_ylabel() and "nose radius" in ax.get_xlabel()
    ok = _ok(runs)
    want = ok.groupby(["arm_length_m", "nose_radius_m"]).dv_total_mps.mean().unstack() \
        .reindex(index=[3.5, 4.52, 5.5], columns=[0.3, 0.5])
    np.testing.assert_allclose(np.asarray(ax.images[0].get_array()), want.to_numpy(),
                               rtol=1e-12)
    plt.close(fig)
