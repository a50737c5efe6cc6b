"""Reports and the explorer with a suspect row: marked in the tables, left out of the
headline range, the decision's best design and the fronts (read back from the
report's tables and its explorer data).

The stand-in solver flies 0.6 of the plane change; max_ld is made 2 % dearer than free,
and free at Δi = 10° 5 % dearer than free elsewhere, so there it is worse than max_ld,
whose feasible set is inside free's (a local optimum the check grades suspect; the
re-solve from max_ld's solution, by the same stand-in, does not mend it).
"""

from __future__ import annotations

import json
import math
import re

import pandas as pd
import pytest

from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.report import build_report
from tradespace.store import Store
from tradespace.study import loads_study

STUDY = ('name = "sus"\n[grid]\nmode = ["max_ld", "free"]\n'
         "delta_i_target_deg = [5, 10, 15]\n")


def _factor(params) -> float:
    if params["mode"] == "max_ld":
        return 1.02
    return 1.05 if params["delta_i_target_deg"] == 10.0 else 1.0


def _solver(params, warm=None, *, cache=None):
    out = closed_form_solve(params, warm, cache=cache)
    for k in ("dv_deorbit_mps", "dv_recirc_mps", "dv_total_mps"):
        out.run[k] *= _factor(params)
    return out


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("sus")
    study = loads_study(STUDY, "sus.toml")
    run_study(study, root / "store", executor="serial", solver=_solver)
    build_report(study, root / "store", root / "out")
    runs = Store(root / "store").read_runs("sus").set_index(["mode", "delta_i_target_deg"])
    return root / "out", runs


def test_the_suspect_row_is_in_the_tables_marked(report):
    out, runs = report
    key = runs.key[("free", 10.0)]
    assert runs.quality[("free", 10.0)].startswith(
        "suspect: worse than the nested problem with mode max_ld")
    res = pd.read_csv(out / "tables" / "results.csv").set_index("key")
    assert res.quality[key] == runs.quality[("free", 10.0)]
    assert (res.quality.drop(key) == "ok").all() and len(res) == 6
    sus = pd.read_csv(out / "tables" / "suspect.csv")
    assert sus.key.tolist() == [key]
    md = (out / "index.md").read_text(encoding="utf-8")
    assert "## Suspect results" in md and "1 of them suspect" in md
    modes = pd.read_csv(out / "tables" / "modes.csv").set_index("delta_i_target_deg")
    assert math.isnan(modes.dv_free_mps[10.0])
    assert modes.dv_free_suspect_mps[10.0] == pytest.approx(runs.dv_total_mps[("free", 10.0)])
    assert "suspect)" in md


def test_the_headline_range_leaves_it_out(report):
    """Free saves 1 − 1/1.02 = 1.96 % at 5° and 15°; with the suspect point the range
    would reach (1.02 − 1.05)/1.02 = −2.94 %."""
    out, _ = report
    md = (out / "index.md").read_text(encoding="utf-8")
    m = re.search(r"Free morphing saves ([-\d.]+) to ([-\d.]+) m/s \(([-\d.]+) to ([-\d.]+) %", md)
    assert m is not None
    lo, hi = float(m.group(3)), float(m.group(4))
    assert lo == hi == pytest.approx(100 * (1 - 1 / 1.02), abs=0.005)
    modes = pd.read_csv(out / "tables" / "modes.csv")
    assert (modes.saving_mps.dropna() > 0).all()
    assert "1 suspect result is (in brackets in the table) left out" in md


def test_the_decision_and_the_fronts_leave_it_out(report):
    out, runs = report
    key = runs.key[("free", 10.0)]
    dec = pd.read_csv(out / "tables" / "decision.csv").set_index("delta_i_target_deg")
    assert dec.best[10.0] == "mode=max_ld" and dec.best[5.0] == "mode=free"
    assert dec.suspect[10.0] == "mode=free" and dec.suspect.drop(10.0).isna().all()
    assert key not in set(pd.read_csv(out / "tables" / "pareto.csv").key)
    from tradespace.report.decision import format_decision
    text = format_decision(dec.reset_index(), [], ["delta_i_target_deg"])
    assert "  suspect    mode=free  (left out: `quality` column)" in text
    assert key not in set(pd.read_csv(out / "tables" / "all_designs.csv").key)


def test_the_explorer_carries_the_quality(report):
    out, runs = report
    page = (out / "explorer.html").read_text(encoding="utf-8")
    m = re.search(r'<script id="tradespace-data" type="application/json">(.*?)</script>',
                  page, re.S)
    data = json.loads(m.group(1))
    assert "quality" in data["columns"]
    q = dict(zip(data["runs"]["key"], data["runs"]["quality"], strict=True))
    assert q[runs.key[("free", 10.0)]].startswith("suspect: ")
    assert sum(v.startswith("suspect") for v in q.values()) == 1
