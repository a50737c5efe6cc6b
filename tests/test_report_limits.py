"""The report of a study with a design limit names the limit, the mass model and the
solver tolerances in its first section, draws the limit on the figures whose axis it
bounds (read back from the figure objects), and writes the margins limit − peak,
checked against a pandas computation over the store."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.report import build_report
from tradespace.report import effects as E
from tradespace.report import figures as F
from tradespace.report import limits as LM
from tradespace.report.data import load_study_data
from tradespace.report.pareto import PARETO_COSTS
from tradespace.report.style import plt
from tradespace.study import loads_study

pytestmark = pytest.mark.end_to_end

#: The limit (W/cm²); the stand-in solver's peak heat rate is 100 W/cm² at every run.
LIMIT = 120.0
STUDY = f"""name = "limited"
[vehicle]
mass_model = "sized"
payload_mass_kg = 900
[mission]
max_heat_rate_w_cm2 = {LIMIT:g}
max_load_factor_g = 5
[solver]
n_intervals = 10
[grid]
delta_i_target_deg = [4, 8]
arm_length_m = [3.5, 4.52]
"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("limited")
    study = loads_study(STUDY, "limited.toml")
    run_study(study, root / "store", executor="serial", solver=closed_form_solve)
    build_report(study, root / "store", root / "report")
    return study, root


def _limit_lines(fig, param):
    return [ln for ax in fig.axes for ln in ax.get_lines()
            if ln.get_gid() == LM.GID_PREFIX + param]


def test_first_section_lists_limits_mass_model_and_tolerances(report):
    _, root = report
    text = (root / "report" / "index.md").read_text(encoding="utf-8")
    head = text.split("## ", 2)[1]             # the first section after the header
    assert head.startswith("Constraints and tolerances")
    assert f"heat-rate limit {LIMIT:g} W/cm² (`max_heat_rate_w_cm2`)" in head
    assert "load-factor limit 5 g (`max_load_factor_g`)" in head
    # the stand-in's peaks (100 W/cm², 2 g) are within both limits
    assert "every ok run's stored value is within it (largest 100)" in head
    assert "Mass model: sized" in head and "payload of 900 kg" in head
    # the stand-in solver records no solver options; the report says so
    assert "Solver tolerances: not recorded" in head


def test_tolerances_are_those_the_job_solver_records(report):
    from tradespace.ocp.transcription import IPOPT_DEFAULTS
    from tradespace.pipeline.config import JobConfig

    study, _ = report
    cfg = JobConfig.from_params(study.jobs[0].params)
    ok = pd.DataFrame({"solver_options_json": [json.dumps(cfg.solver_options())],
                       "mass_kg": [1250.0]})
    line = LM.constraint_lines(ok, ok)[-1]
    assert f"IPOPT tol {IPOPT_DEFAULTS['ipopt.tol']:g} (acceptable " \
        f"{IPOPT_DEFAULTS['ipopt.acceptable_tol']:g})" in line
    assert f"a Δi target met within {10 * cfg.options.target_tol_deg:g}°" in line
    assert "10 intervals (limits at the 11 nodes)" in line


def test_limits_are_drawn_on_the_figures_they_bound(report):
    study, root = report
    data = load_study_data(study, root / "store")
    heating = F.fig_heating(data)
    lines = _limit_lines(heating, "max_heat_rate_w_cm2")
    assert len(lines) == 1 and set(lines[0].get_ydata()) == {LIMIT}
    assert heating.axes[0].get_ylim()[1] > LIMIT                    # in view
    assert f"heat-rate limit {LIMIT:g} W/cm²" in [t.get_text() for t in
                                                   heating.axes[0].get_legend().get_texts()]
    loads = F.fig_loads(data)
    g_lines = _limit_lines(loads, "max_load_factor_g")
    assert len(g_lines) == 1 and set(g_lines[0].get_ydata()) == {5.0}
    assert g_lines[0].axes is loads.axes[1]                         # the load-factor panel
    assert not _limit_lines(loads, "max_dynamic_pressure_kpa")      # not set: not drawn
    pareto = E.fig_pareto_designs(data, 8.0, PARETO_COSTS)
    costs = [c for c, _, _ in PARETO_COSTS]
    q_lines = _limit_lines(pareto, "max_heat_rate_w_cm2")
    assert len(q_lines) == 1 and set(q_lines[0].get_xdata()) == {LIMIT}
    assert q_lines[0].axes is pareto.axes[costs.index("peak_heat_rate_w_cm2")]
    assert not _limit_lines(pareto, "max_heat_load_kj_cm2")
    plt.close("all")


def test_margins_equal_limit_minus_peak_from_the_store(report):
    study, root = report
    runs = pd.read_parquet(root / "store" / "limited" / "runs")
    ok = runs[runs.status == "ok"].set_index("key")
    res = pd.read_csv(root / "report" / "tables" / "results.csv").set_index("key")
    want = ok.max_heat_rate_w_cm2 - ok.peak_heat_rate_w_cm2
    assert res.margin_heat_rate_w_cm2.to_dict() == pytest.approx(want.to_dict())
    want_g = ok.max_load_factor_g - ok.peak_load_factor_g
    assert res.margin_load_factor_g.to_dict() == pytest.approx(want_g.to_dict())
    assert "margin_dynamic_pressure_kpa" not in res                 # no such limit
    # sized: the mass flown is a column (the stand-in reports none: null as in the store)
    assert res.entry_mass_kg.isna().equals(ok.entry_mass_kg.reindex(res.index).isna())


def test_overshoot_between_nodes_is_stated():
    runs = pd.DataFrame({"max_heat_rate_w_cm2": [90.0, 90.0, None],
                         "peak_heat_rate_w_cm2": [90.3, 80.0, 120.0],
                         "mass_kg": [1250.0] * 3})
    lines = LM.constraint_lines(runs, runs)
    assert lines[0].startswith("Design limit: heat-rate limit 90 W/cm²")
    assert "1 of 2 ok runs store a value above it, by at most 0.3 W/cm² (0.33 %)" in lines[0]
    assert lines[1] == "Mass model: fixed, m = 1250 kg."


def test_pareto_table_shows_the_mass_flown_and_the_margins(report):
    _, root = report
    text = (root / "report" / "index.md").read_text(encoding="utf-8")
    head = next(ln for ln in text.splitlines() if "non-dominated in ΔV vs" in ln)
    cells = [c.strip() for c in head.strip("|").split("|")]
    assert {"entry mass (kg)", "heat-rate margin (W/cm²)", "load-factor margin (g)"} \
        <= set(cells)
    row = text.splitlines()[text.splitlines().index(head) + 2]
    values = [c.strip() for c in row.strip("|").split("|")]
    # the stand-in's peaks: 100 W/cm² and 2 g against 120 W/cm² and 5 g
    assert values[cells.index("heat-rate margin (W/cm²)")] == f"{LIMIT - 100:.2f}"
    assert values[cells.index("load-factor margin (g)")] == "3.00"
