"""``compare`` leads with a summary: how many matched points became feasible or
infeasible, and the median and largest difference of each key result (percentages in
percentage points), each equal to a pandas computation over the two stores."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import as_failure, closed_form_solve
from tradespace.report.compare import compare_studies
from tradespace.store import Store
from tradespace.study import loads_study

pytestmark = pytest.mark.end_to_end

TEMPLATE = """name = "{name}"
[mission]
max_heat_rate_w_cm2 = {limit}
[solver]
n_intervals = 10
[grid]
nose_radius_m = [0.3, 0.5, 0.8]
delta_i_target_deg = [5.0, 10.0]
"""


def heat_solve(params, warm=None, *, cache=None):
    """Peak heat rate 100/√r_n W/cm²; a run over its limit fails; ΔV grows as the
    limit tightens."""
    out = closed_form_solve(params, warm, cache=cache)
    peak, lim = 100.0 / math.sqrt(params["nose_radius_m"]), params["max_heat_rate_w_cm2"]
    out.run["peak_heat_rate_w_cm2"] = peak
    out.run["dv_total_mps"] *= 1.0 + 10.0 / lim
    out.run["savings_parking_pct"] -= 1000.0 / lim
    return as_failure(out, "over the limit") if peak > lim else out


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    root = tmp_path_factory.mktemp("summary")
    studies = {}
    for tag, limit in (("a", 120), ("b", 150)):
        studies[tag] = loads_study(TEMPLATE.format(name=f"heat_{tag}", limit=limit),
                                   f"{tag}.toml")
        run_study(studies[tag], Store(root / tag), executor="serial", solver=heat_solve)
    compare_studies(studies["a"], studies["b"], root / "a", root / "b", root / "out")
    runs = {t: pd.read_parquet(root / t / f"heat_{t}" / "runs") for t in "ab"}
    both = runs["a"].merge(runs["b"], on=["nose_radius_m", "delta_i_target_deg"],
                           suffixes=("_a", "_b"))
    return root, both


def test_summary_counts_feasibility_changes(compared):
    root, both = compared
    ok_a, ok_b = both.status_a == "ok", both.status_b == "ok"
    text = (root / "out" / "index.md").read_text(encoding="utf-8")
    summary = text.split("## Summary", 1)[1].split("## ", 1)[0]
    assert f"Feasible in both: {(ok_a & ok_b).sum()}; infeasible in both: " \
        f"{(~ok_a & ~ok_b).sum()}." in summary
    assert f"Became feasible in B: {(~ok_a & ok_b).sum()}: " in summary
    assert f"Became infeasible in B: {(ok_a & ~ok_b).sum()}." in summary
    assert (~ok_a & ok_b).sum() == 2              # r_n = 0.5 at both targets
    assert text.index("## Summary") < text.index("## Key results overlaid")


def test_summary_differences_equal_pandas(compared):
    root, both = compared
    pairs = both[(both.status_a == "ok") & (both.status_b == "ok")]
    summ = pd.read_csv(root / "out" / "tables" / "summary.csv").set_index("quantity")
    for col in ("dv_total_mps", "savings_parking_pct"):
        d = pairs[f"{col}_b"] - pairs[f"{col}_a"]
        assert summ.loc[col, "median_diff"] == pytest.approx(d.median())
        assert summ.loc[col, "largest_diff"] == pytest.approx(d[d.abs().idxmax()])
    # a percentage is compared in percentage points, never relative to itself
    assert summ.loc["savings_parking_pct", "unit"] == "pp"
    assert summ.loc["dv_total_mps", "unit"] == "m/s"
