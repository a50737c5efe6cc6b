"""Which design: the decision table (report section and ``tradespace best``) names, per
target value, the feasible design of least ΔV and the runner-up, and the designs that
are feasible nowhere, each checked against a pandas computation over the store."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from typer.testing import CliRunner

from tradespace.cli import app
from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import as_failure, closed_form_solve
from tradespace.report import build_report
from tradespace.report.decision import decision, design_columns
from tradespace.study import load_study

pytestmark = pytest.mark.end_to_end

STUDY = """name = "choose"
[mission]
max_heat_rate_w_cm2 = 90
[solver]
n_intervals = 10
[grid]
delta_i_target_deg = [8, 14]
arm_length_m = [3.5, 4.2, 4.9, 5.6]
n_arms = [6, 8]
"""


def fails(params) -> bool:
    """Short arms miss 14°; 6 arms of 3.5 m miss everything."""
    di, arm = params["delta_i_target_deg"], params["arm_length_m"]
    return (di > 10 and arm < 4.5) or (arm == 3.5 and params["n_arms"] == 6)


def picky_solve(params, warm=None, *, cache=None):
    out = closed_form_solve(params, warm, cache=cache)
    return as_failure(out, "target not reached") if fails(params) else out


@pytest.fixture(scope="module")
def study_store(tmp_path_factory):
    root = tmp_path_factory.mktemp("choose")
    (root / "choose.toml").write_text(STUDY)
    study = load_study(root / "choose.toml")
    run_study(study, root / "store", executor="serial", solver=picky_solve)
    return study, root


def _pandas_best(runs: pd.DataFrame) -> dict:
    """Per Δi target: the keys of the ok runs in increasing ΔV (pandas only)."""
    ok = runs[runs.status == "ok"]
    return {di: g.sort_values("dv_total_mps").key.tolist()
            for di, g in ok.groupby("delta_i_target_deg")}


def test_best_and_runner_up_equal_a_pandas_computation(study_store):
    study, root = study_store
    runs = pd.read_parquet(root / "store" / "choose" / "runs")
    table, nowhere = decision(study, runs)
    want = _pandas_best(runs)
    assert design_columns(study) == ["n_arms", "arm_length_m"]
    assert table.delta_i_target_deg.tolist() == [8.0, 14.0]
    for _, r in table.iterrows():
        keys = want[r.delta_i_target_deg]
        assert (r.best_key, r.runner_up_key) == tuple(keys[:2])
        assert r.feasible == len(keys) and r.designs == 8
        best = runs.set_index("key").loc[r.best_key]
        assert r.best_dv_total_mps == best.dv_total_mps
        assert r.best_margins == f"heat-rate {90 - best.peak_heat_rate_w_cm2:+.3g} W/cm²"
    # a design feasible nowhere: every one of its runs failed
    bad = runs.groupby(["n_arms", "arm_length_m"]).status.apply(lambda s: (s != "ok").all())
    assert [f"N={n}, L={a:g}" for n, a in bad[bad].index] == nowhere == ["N=6, L=3.5"]


def test_report_and_command_give_the_same_decision(study_store):
    study, root = study_store
    build_report(study, root / "store", root / "report")
    csv = pd.read_csv(root / "report" / "tables" / "decision.csv")
    runs = pd.read_parquet(root / "store" / "choose" / "runs")
    want = _pandas_best(runs)
    assert csv.best_key.tolist() == [want[8.0][0], want[14.0][0]]
    text = (root / "report" / "index.md").read_text(encoding="utf-8")
    assert "## Decision: the best feasible design" in text
    assert "Designs feasible nowhere (every run failed): N=6, L=3.5." in text
    # an incomplete grid: no ST bars promised, no interaction remainder given
    assert "ST is not drawn: some runs failed, so it is not defined" in text
    shares = pd.read_csv(root / "report" / "tables" / "variance_shares.csv")
    assert shares[shares.parameter == "interactions"].S1.isna().all()
    res = CliRunner().invoke(app, ["best", str(root / "choose.toml"), "--store",
                                   str(root / "store"), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert [r["best_key"] for r in out["best"]] == csv.best_key.tolist()
    assert out["feasible_nowhere"] == ["N=6, L=3.5"]
    res = CliRunner().invoke(app, ["best", str(root / "choose.toml"), "--store",
                                   str(root / "store")])
    assert f"delta_i_target_deg = 14 deg: {len(want[14.0])} of 8 designs feasible" \
        in res.output
    assert "feasible nowhere: N=6, L=3.5" in res.output


def test_best_refuses_an_unknown_objective(study_store):
    _, root = study_store
    res = CliRunner().invoke(app, ["best", str(root / "choose.toml"), "--store",
                                   str(root / "store"), "--objective", "dv"])
    assert res.exit_code == 2 and "--objective 'dv': not a result column" in res.output


def test_effect_point_over_fewer_runs_is_drawn_hollow_with_its_count(study_store):
    """Against arm length, one line per Δi: each point averages over the two arm
    counts; where one of the two failed the point is a hollow marker labelled 1/2."""
    from tradespace.report import effects as E
    from tradespace.report.data import load_study_data
    from tradespace.report.style import plt

    study, root = study_store
    runs = pd.read_parquet(root / "store" / "choose" / "runs")
    cells = runs.groupby(["delta_i_target_deg", "arm_length_m"]).status.agg(
        n="size", ok=lambda s: int((s == "ok").sum()))
    partial = cells[(cells.ok > 0) & (cells.ok < cells.n)]
    assert len(partial) == 1                       # L = 3.5 at 8°: the 8-arm run only
    fig = E.fig_main_effect(load_study_data(study, root / "store"), "arm_length_m")
    ax = fig.axes[0]
    marks = [c for c in ax.collections if c.get_gid() == E.PARTIAL_GID]
    xs = sorted(x for c in marks for x, _ in c.get_offsets())
    assert xs == sorted(partial.index.get_level_values("arm_length_m"))
    labels = [t.get_text() for t in ax.texts]
    assert labels == [f"{ok}/{n}" for n, ok in zip(partial.n, partial.ok, strict=True)]
    plt.close(fig)


def test_interaction_cells_over_fewer_runs_are_outlined(study_store):
    """Arm length × Δi: each cell averages over the two arm counts; the cells where
    only one of the two is ok are outlined, those where both failed carry ×."""
    from tradespace.report import effects as E
    from tradespace.report.data import load_study_data
    from tradespace.report.style import plt

    study, root = study_store
    runs = pd.read_parquet(root / "store" / "choose" / "runs")
    cells = runs.groupby(["arm_length_m", "delta_i_target_deg"]).status.agg(
        n="size", ok=lambda s: int((s == "ok").sum()))
    data = load_study_data(study, root / "store")
    fig = E.fig_interactions(data)
    pair = E.interaction_pairs(data).index(("delta_i_target_deg", "arm_length_m"))
    ax = fig.axes[pair]              # the heat maps first, their colour bars after
    lv_a, lv_b = (E.levels(data, a).values for a in ("delta_i_target_deg", "arm_length_m"))
    outlined = sorted((lv_b[round(p.get_x() + 0.5)], lv_a[round(p.get_y() + 0.5)])
                      for p in ax.patches if p.get_gid() == E.PARTIAL_GID)
    want = sorted(cells[(cells.ok > 0) & (cells.ok < cells.n)].index)
    assert outlined == want
    crosses = sum(t.get_text() == "×" for t in ax.texts)
    assert crosses == int((cells.ok == 0).sum())
    plt.close(fig)


def test_an_unset_level_reads_none_not_nan():
    """A limit axis with "none" is read from Parquet as NaN; tables, labels and the
    decision text show it as the study file writes it."""
    from tradespace.report.data import fmt_value

    assert fmt_value(float("nan")) == "none"
    assert fmt_value(None) == "none"
    assert fmt_value(90.0) == "90"
    assert fmt_value((50.0, 60.0)) == "50–60"


def test_a_gross_mass_study_is_ranked_by_its_gross_mass():
    """A study minimising the gross mass names the design of least gross_mass_kg (here
    not the one of least ΔV: the heavier aeroshell with long arms flies cheaper), the
    others the design of least ΔV; both checked against pandas on the same rows."""
    from pathlib import Path

    from tradespace.report.decision import study_objective

    root = Path(__file__).resolve().parents[1] / "studies"
    codesign, morphing = load_study(root / "codesign.toml"), load_study(root / "morphing_value.toml")
    assert study_objective(codesign) == "gross_mass_kg"
    assert study_objective(morphing) == "dv_total_mps"
    runs = pd.DataFrame({"key": ["a", "b", "c"], "status": ["ok", "ok", "ok"],
                         "delta_i_target_deg": [10.0] * 3, "arm_length_m": [3.0, 5.0, 7.0],
                         "dv_total_mps": [1000.0, 950.0, 940.0],
                         "gross_mass_kg": [1700.0, 1690.0, 1720.0]})
    for col in ("gross_mass_kg", "dv_total_mps"):
        table = best_designs_of(runs, col)
        assert table.best_key.iloc[0] == runs.loc[runs[col].idxmin(), "key"]
        second = runs.sort_values(col).key.iloc[1]
        assert table.runner_up_key.iloc[0] == second


def best_designs_of(runs: pd.DataFrame, objective: str) -> pd.DataFrame:
    from tradespace.report.decision import best_designs

    return best_designs(runs, ["arm_length_m"], ["delta_i_target_deg"], objective)
