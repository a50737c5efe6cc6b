"""How failures read: ``status`` groups them by reason class (not by their full text,
which differs in every target and attempt list) and ``show`` prints a failed run's best
iterate, from a stand-in study whose failures are built here."""

from __future__ import annotations

import math

import pandas as pd
import pytest
from typer.testing import CliRunner

from tradespace.cli import app
from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import as_failure, closed_form_solve
from tradespace.pipeline.status import failure_class, study_status
from tradespace.study import loads_study

pytestmark = pytest.mark.end_to_end

#: Δi targets above this fail as a heat-limited solve would: target not reached.
REACH_DEG = 9.0
#: The best iterate's Δi of a failed job: its target less this shortfall per degree.
SHORTFALL = 0.25
TARGETS = (4.0, 8.0, 10.0, 12.0, 14.0)
STUDY = ('name = "fails"\n[mission]\nmax_heat_rate_w_cm2 = 90\n[solver]\nn_intervals = 10\n'
         "[grid]\ndelta_i_target_deg = [4, 8, 10, 12, 14]\narm_length_m = [3.5, 4.52]\n")


def best_iterate_di(target: float) -> float:
    return target - SHORTFALL * (target - REACH_DEG)


def heat_limited_solve(params, warm=None, *, cache=None):
    """The stand-in solver, failing every job whose Δi target exceeds
    :data:`REACH_DEG` with the message the real solver gives (the target, the shooting
    gap and the attempts differ from job to job), the best iterate's Δi short of it."""
    out = closed_form_solve(params, warm, cache=cache)
    di = params["delta_i_target_deg"]
    if di > REACH_DEG:
        gap = 1e-3 * di * params["arm_length_m"]
        as_failure(out, f"target delta_i = {di:g} deg not reached; best iterate kept "
                        f"(max shooting gap {gap:.2e}); attempts: sim(gamma0=-4.95,"
                        f"bank=60,dv0={50 * di:g}): Infeasible_Problem_Detected",
                   keep_trajectory=True, delta_i_deg=best_iterate_di(di),
                   peak_heat_rate_w_cm2=90.25)
    return out


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("fails")
    study = loads_study(STUDY, "fails.toml")
    run_study(study, root, executor="serial", solver=heat_limited_solve)
    return study, root


def test_failure_class_masks_numbers_and_keeps_the_first_clause():
    a = failure_class("Infeasible_Problem_Detected", "target delta_i = 14 deg not reached; "
                      "best iterate kept (max shooting gap 1.20e-03)")
    b = failure_class("Infeasible_Problem_Detected", "target delta_i = 8.5 deg not reached; x")
    assert a == b == "Infeasible_Problem_Detected: target delta_i = … deg not reached"
    assert failure_class("timeout", "") == "timeout"
    assert failure_class(None, "x") == "unknown: x"
    # a different status is a different class
    assert failure_class("Maximum_Iterations_Exceeded", "target delta_i = 14 deg not "
                         "reached") != a


def test_status_groups_failures_by_reason_class(store):
    study, root = store
    runs = pd.read_parquet(root / "fails" / "runs")
    failed = runs[runs.status != "ok"]
    # every failure's message is different...
    n_failed = sum(t > REACH_DEG for t in TARGETS) * 2
    assert len(failed) == failed.message.nunique() == n_failed
    st = study_status(study, root)
    text = st.format()
    # ...and they are one group
    assert f"{n_failed} × Infeasible_Problem_Detected: target delta_i = … deg not reached" \
        in text
    assert text.count(" × ") == 1 and "1 × " not in text
    assert {f["reason_class"] for f in st.to_dict()["failures"]} == {
        "Infeasible_Problem_Detected: target delta_i = … deg not reached"}


def test_show_prints_the_best_iterate_of_a_failed_run(store):
    _, root = store
    runs = pd.read_parquet(root / "fails" / "runs")
    row = runs[(runs.delta_i_target_deg == 14.0) & (runs.arm_length_m == 3.5)].iloc[0]
    assert math.isnan(row.delta_i_deg)                   # a failed row: results null
    res = CliRunner().invoke(app, ["show", row.key, "--store", str(root)])
    assert res.exit_code == 0, res.output
    assert "diagnostics: the failed solve's best iterate, the reachable Δi (not " \
        "results):" in res.output
    want = f"{best_iterate_di(14.0):.6g} deg"
    line = next(ln for ln in res.output.splitlines() if "best_iterate_delta_i_deg" in ln)
    assert line.split()[-2:] == want.split()
    assert "90.25 W/cm^2" in res.output
    assert "11 nodes (the best iterate of the failed solve)" in res.output
    ok = runs[runs.status == "ok"].iloc[0]
    res = CliRunner().invoke(app, ["show", ok.key, "--store", str(root)])
    assert "diagnostics" not in res.output and "trajectory: 11 nodes\n" in res.output + "\n"


def test_show_says_mass_kg_is_ignored_when_sized(tmp_path):
    from tradespace.store import format_run

    sized = format_run("s", {"key": "k", "status": "ok", "mass_model": "sized",
                             "mass_kg": 1250.0, "entry_mass_kg": 1188.0}, width=200)
    line = next(ln for ln in sized.splitlines() if ln.strip().startswith("mass_kg"))
    assert "ignored" in line and "entry_mass_kg" in line
    fixed = format_run("s", {"key": "k", "status": "ok", "mass_kg": 1250.0})
    assert "ignored" not in fixed


def test_time_estimate_counts_failures_at_their_own_cost(store):
    """New jobs cost the mean wall time of the stored runs (failures included), failed
    jobs run again the mean of the stored failures: from the store with pandas."""
    from tradespace.pipeline.status import timing_estimate

    study, root = store
    runs = pd.read_parquet(root / "fails" / "runs")
    mean_all = runs.wall_s.mean()
    mean_failed = runs.wall_s[runs.status != "ok"].mean()
    text = timing_estimate(root, study, 5, n_workers=1, n_retry=2)
    assert f"5 jobs: 3 × mean {mean_all:.3g} s + 2 failed again × mean " \
        f"{mean_failed:.3g} s per job over {len(runs)} stored runs, 6 failed:" in text
