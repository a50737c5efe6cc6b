"""`tradespace compare A.toml B.toml`: runs matched on the parameters swept in either
study and set in both, differences equal to the stores' values, overlaid figure, the
unmatched runs counted and listed, and one-line errors with the report's exit codes (a
missing store, an ``--out`` that is no directory)."""

from __future__ import annotations

import math

import pandas as pd
import pytest
from typer.testing import CliRunner

from tradespace.cli import app
from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.report import ReportError
from tradespace.report.compare import KEY_RESULTS, compare_studies, matching
from tradespace.store import Store
from tradespace.study import load_study

A_TOML = """
name = "cmp_rn05"
description = "Δi sweep, nose radius 0.5 m"
[vehicle]
nose_radius_m = 0.5
[solver]
n_intervals = 10
[grid]
delta_i_target_deg = [5.0, 10.0, 15.0]
"""

B_TOML = """
name = "cmp_rn03"
description = "Δi sweep, nose radius 0.3 m"
[vehicle]
nose_radius_m = 0.3
[solver]
n_intervals = 10
[grid]
delta_i_target_deg = [5.0, 10.0, 20.0]
"""

# A sweeps the arm count; B fixes it (8, the default) and sweeps a heat-rate limit that
# A does not set: matched on Δi and n_arms, each limited run paired with A's unlimited one
C_TOML = """
name = "cmp_arms"
[solver]
n_intervals = 10
[grid]
delta_i_target_deg = [5.0, 10.0]
n_arms = [6, 8]
"""

D_TOML = """
name = "cmp_limit"
[solver]
n_intervals = 10
[grid]
delta_i_target_deg = [5.0, 10.0]
max_heat_rate_w_cm2 = [60.0, 90.0]
"""


def nose_solve(params, warm=None, *, cache=None):
    """The stand-in solver with results that depend on the nose radius and heat limit."""
    out = closed_form_solve(params, warm, cache=cache)
    rn = params["nose_radius_m"]
    out.run["peak_heat_rate_w_cm2"] = 100.0 / math.sqrt(rn)
    out.run["dv_total_mps"] *= 1.0 + 0.1 * rn
    lim = params.get("max_heat_rate_w_cm2")
    if lim is not None:
        out.run["dv_total_mps"] *= 1.0 + 10.0 / lim
    return out


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    root = tmp_path_factory.mktemp("compare")
    files, studies = {}, {}
    for tag, text in (("a", A_TOML), ("b", B_TOML), ("c", C_TOML), ("d", D_TOML)):
        files[tag] = root / f"{tag}.toml"
        files[tag].write_text(text, encoding="utf-8")
        studies[tag] = load_study(files[tag])
        run_study(studies[tag], Store(root / f"store_{tag}"), executor="serial",
                  solver=nose_solve)
    return root, files, studies


def _stored(root, tag, study):
    runs = Store(root / f"store_{tag}").read_runs(study.name)
    return runs.set_index("key")


def test_matched_by_the_swept_axis_and_differences_equal_the_store(stores, tmp_path):
    root, _, st = stores
    res = compare_studies(st["a"], st["b"], root / "store_a", root / "store_b", tmp_path)
    m = res.matching
    assert m.on == ("delta_i_target_deg",)
    assert ("nose_radius_m", "0.5", "0.3") in m.differs
    assert sorted(res.pairs.delta_i_target_deg) == [5.0, 10.0]
    assert len(res.unmatched_a) == 1 and len(res.unmatched_b) == 1
    ra, rb = _stored(root, "a", st["a"]), _stored(root, "b", st["b"])
    diff = pd.read_csv(tmp_path / "tables" / "differences.csv", float_precision="round_trip")
    assert len(diff) == 2 * len(KEY_RESULTS)
    for _, r in diff.iterrows():
        a, b = ra.loc[r.key_a, r.quantity], rb.loc[r.key_b, r.quantity]
        assert ra.loc[r.key_a, "delta_i_target_deg"] == rb.loc[r.key_b, "delta_i_target_deg"]
        assert r.a == a and r.b == b and r["diff"] == b - a
        if r.quantity.endswith("_pct"):    # a percentage: in points, never relative
            assert math.isnan(r.diff_pct)
        else:
            assert r.diff_pct == pytest.approx(100 * (b - a) / a)
    dv = diff[diff.quantity == "dv_total_mps"]
    assert (dv.diff_pct < 0).all()        # the smaller nose radius lowers ΔV here
    for f in ("figures/overlay.png", "figures/overlay.pdf", "tables/differences.md",
              "tables/differences.tex", "tables/pairs.csv", "tables/unmatched.csv",
              "index.md", "index.html"):
        assert (tmp_path / f).is_file() and (tmp_path / f).stat().st_size > 50, f
    md = (tmp_path / "index.md").read_text(encoding="utf-8")
    assert "Matched on: **Δi (deg)**" in md and "`nose_radius_m` 0.5 vs 0.3" in md
    assert "1 ok runs of A and 1 of B without a partner" in md
    un = pd.read_csv(tmp_path / "tables" / "unmatched.csv")
    assert sorted(un.run) == ["delta_i_target_deg=15", "delta_i_target_deg=20"]
    pairs = pd.read_csv(tmp_path / "tables" / "pairs.csv", float_precision="round_trip")
    assert set(pairs.key_a) == set(diff.key_a) and "peak_heat_rate_w_cm2_b" in pairs


def test_axis_swept_in_one_study_only(stores, tmp_path):
    root, _, st = stores
    m = matching(st["c"], st["d"])
    assert m.on == ("delta_i_target_deg", "n_arms")
    assert m.only_a == () and m.only_b == ("max_heat_rate_w_cm2",)
    res = compare_studies(st["c"], st["d"], root / "store_c", root / "store_d", tmp_path)
    # every B run (2 Δi × 2 limits) pairs with A's 8-arm run at its Δi; A's 6-arm runs
    # have no partner
    assert len(res.pairs) == 4 and len(res.unmatched_a) == 2 and res.unmatched_b.empty
    assert set(res.pairs["n_arms"]) == {8}
    assert sorted(res.pairs["max_heat_rate_w_cm2 (B)"]) == [60.0, 60.0, 90.0, 90.0]
    assert res.pairs.key_a.nunique() == 2
    md = (tmp_path / "index.md").read_text(encoding="utf-8")
    assert "Swept in one study only" in md and "max_heat_rate_w_cm2" in md


def test_compare_cli(stores, tmp_path):
    root, f, st = stores
    out = tmp_path / "cmp"
    res = CliRunner().invoke(app, ["compare", str(f["a"]), str(f["b"]), "--store-a",
                                   str(root / "store_a"), "--store-b", str(root / "store_b"),
                                   "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "2 matched pairs on delta_i_target_deg" in res.output
    assert (out / "index.html").is_file()
    html = (out / "index.html").read_text(encoding="utf-8")
    assert "tables/differences.csv" in html and "figures/overlay.pdf" in html


def _one_line_error(res, code, *needles):
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    err = res.output.strip()
    assert err.startswith("error:") and err.count("\n") == 0, err
    for n in needles:
        assert n in err, err


def test_compare_errors(stores, tmp_path):
    root, f, st = stores
    runner = CliRunner()

    def invoke(a, b, sa, sb):
        return runner.invoke(app, ["compare", str(a), str(b), "--store-a", str(sa),
                                   "--store-b", str(sb), "--out", str(tmp_path / "o")])

    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[grid]\ndelta_i_target_deg = [5]\nn_armz = [6]\n')
    _one_line_error(invoke(f["a"], bad, root / "store_a", root / "store_b"), 2, "n_armz")
    _one_line_error(invoke(f["a"], tmp_path / "missing.toml", root / "store_a",
                           root / "store_b"), 2, "missing.toml")
    # no run of A at Δi 30
    other = tmp_path / "far.toml"
    other.write_text(B_TOML.replace("[5.0, 10.0, 20.0]", "[30.0]").replace("cmp_rn03", "far"))
    run_study(load_study(other), Store(tmp_path / "sf"), executor="serial", solver=nose_solve)
    _one_line_error(invoke(f["a"], other, root / "store_a", tmp_path / "sf"), 1,
                    "no matching successful runs")
    # nothing stored for B in A's store
    _one_line_error(invoke(f["a"], f["b"], root / "store_a", root / "store_a"), 1,
                    "no successful runs of study 'cmp_rn03'")
    # a missing store, or a file given as one, is a store fault (exit 3)
    _one_line_error(invoke(f["a"], f["b"], tmp_path / "nowhere", root / "store_b"), 3,
                    str(tmp_path / "nowhere"), "does not exist")
    _one_line_error(invoke(f["a"], f["b"], root / "store_a", bad), 3, str(bad),
                    "is not a directory")
    # a damaged store file is named (exit 3)
    broken = tmp_path / "broken"
    import shutil

    shutil.copytree(root / "store_b", broken)
    part = sorted((broken / st["b"].name / "runs").glob("*.parquet"))[0]
    part.write_text("not parquet at all\n")
    _one_line_error(invoke(f["a"], f["b"], root / "store_a", broken), 3, part.name)
    with pytest.raises(ReportError):
        compare_studies(st["a"], load_study(other), root / "store_a", tmp_path / "sf",
                        tmp_path / "o2")


def test_compare_out_that_is_no_directory_is_bad_input(stores, tmp_path):
    """``--out`` onto a file is refused (exit 2) and the file is left as it was."""
    root, f, _ = stores
    taken = tmp_path / "taken.txt"
    taken.write_text("keep me\n", encoding="utf-8")
    for out in (taken, taken / "cmp"):
        res = CliRunner().invoke(app, ["compare", str(f["a"]), str(f["b"]), "--store-a",
                                       str(root / "store_a"), "--store-b",
                                       str(root / "store_b"), "--out", str(out)])
        _one_line_error(res, 2, f"--out {out}", "not a directory")
    assert taken.read_text(encoding="utf-8") == "keep me\n"


def test_overlay_figure_readable(stores, tmp_path, monkeypatch):
    """The overlay figure obeys the report figures' rule: no text under 8 pt at an
    880 px page, legends inside the figure."""
    import matplotlib.figure
    from test_report_readability import MIN_PT, _capture, _inside, _shown_pt

    root, _, st = stores
    saved = {}
    original = matplotlib.figure.Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        result = original(self, fname, *args, **kwargs)
        if str(fname).endswith(".png"):
            saved[str(fname)] = _capture(self, fname, kwargs)
        return result

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    compare_studies(st["c"], st["d"], root / "store_c", root / "store_d", tmp_path)
    (s,) = saved.values()
    assert min(_shown_pt(s, f) for f, _, _ in s.texts) >= MIN_PT
    assert s.legends and all(_inside(b, s.fig_box) for b in s.legends)
    assert all(_inside(b, s.fig_box) for _, _, b in s.texts)
