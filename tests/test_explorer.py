"""``explorer.html`` as a person uses it, in a real headless Chromium: it loads offline
with no console errors, plots exactly the store's successful runs, a mouse drag along a
parallel-coordinates axis filters the table to exactly the matching rows, a click on a
run draws its stored trajectory, and the CSV download is the selection. Each browser
test has a tab of its own and waits for what it checks (no fixed sleeps). Plus the
encoding: trajectories survive the 16-bit quantisation within its stated resolution."""

from __future__ import annotations

import base64
import math
import re

import numpy as np
import pandas as pd
import pytest
from browser import launch_chromium, require_browser

from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.report import build_report
from tradespace.report import explorer as X
from tradespace.store import Store
from tradespace.store.schema import RESULT_FIELDS
from tradespace.study import loads_study

STUDY = """
name = "explorer_trade"
description = "A custom trade for the explorer tests"
[vehicle]
mass_kg = 1000.0
[solver]
n_intervals = 20
[grid]
delta_i_target_deg = [4, 8, 12]
arm_length_m = [3.5, 4.5, 5.5]
n_arms = [6, 8]
"""


def failing_at_12(params, warm=None, *, cache=None):
    """The stand-in solver, failing every Δi = 12° job of the 6-arm design."""
    out = closed_form_solve(params, warm, cache=cache)
    if params["delta_i_target_deg"] == 12.0 and params["n_arms"] == 6:
        out.run.update({k: math.nan for k in RESULT_FIELDS if k in out.run})
        out.run.update(status="failed", solver_status="Infeasible_Problem_Detected",
                       message="test: infeasible by construction; attempts: cold: "
                               "Infeasible_Problem_Detected, max_ld-seed/cold: no_iterate")
        out.trajectory = None
    return out


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("explorer")
    study = loads_study(STUDY)
    run_study(study, root / "store", executor="serial", solver=failing_at_12)
    build_report(study, root / "store", root / "out")
    runs = pd.read_parquet(root / "store" / study.name / "runs")
    traj = pd.read_parquet(root / "store" / study.name / "trajectories")
    return {"study": study, "out": root / "out", "runs": runs, "traj": traj,
            "store": root / "store"}


@pytest.fixture(scope="module")
def browser():
    require_browser()
    with launch_chromium() as b:
        yield b


@pytest.fixture
def page(report, browser):
    """A tab of its own on ``explorer.html``, once the explorer says it is ready, with
    its console errors, page errors and requests recorded."""
    pg = browser.new_page(viewport={"width": 1400, "height": 1600})
    errors = []
    pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda e: errors.append(str(e)))
    requests = []
    pg.on("request", lambda r: requests.append(r.url))
    pg.goto((report["out"] / "explorer.html").as_uri())
    pg.wait_for_function("window.tradespaceExplorer && tradespaceExplorer.state.ready",
                         timeout=60_000)
    pg.errors = errors
    pg.requests = requests
    yield pg
    pg.close()


def expect(target):
    """Playwright's auto-retrying assertions (imported once a browser test runs), given
    20 s, not 5, to hold on a loaded machine."""
    from playwright.sync_api import expect as playwright_expect

    playwright_expect.set_options(timeout=20_000)
    return playwright_expect(target)


# ---------------------------------------------------------------- no browser needed

def test_payload_is_offline_and_complete(report):
    html = (report["out"] / "explorer.html").read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]+src=", html)          # every script inline
    assert ".dirty" not in html         # no false positive for a dirty code version
    assert not re.search(r"<(link|img|iframe)[^>]+(src|href)=[\"']https?://", html)
    assert "explorer.html" in (report["out"] / "index.md").read_text(encoding="utf-8")
    payload = X.explorer_payload(report["study"], report["runs"], report["traj"])
    assert len(payload["runs"]["key"]) == len(report["runs"]) == 18
    swept = [d["column"] for d in payload["dimensions"] if d["kind"] == "parameter"]
    assert swept == ["delta_i_target_deg", "n_arms", "arm_length_m"]
    ok = report["runs"][report["runs"].status == "ok"]
    assert sorted(payload["trajectories"]["keys"]) == sorted(ok.key)


def _decode(payload, key, channel):
    t = payload["trajectories"]
    j = t["keys"].index(key)
    c = t["channels"][channel]
    q = np.frombuffer(base64.b64decode(c["b64"]), dtype="<u2").astype(float)
    q = q[t["offsets"][j]:t["offsets"][j + 1]]
    return np.where(q == 65535, np.nan, c["lo"] + q / 65534 * c["span"]), c["span"]


def test_trajectory_quantisation_within_resolution(report):
    payload = X.explorer_payload(report["study"], report["runs"], report["traj"])
    key = payload["trajectories"]["keys"][3]
    nodes = report["traj"][report["traj"].key == key].sort_values("node")
    for ch in ("alt_km", "speed_mps", "alpha_deg", "arm1_deg"):
        got, span = _decode(payload, key, ch)
        want = nodes[ch].to_numpy(float)
        assert np.array_equal(np.isnan(got), np.isnan(want))       # nulls stay null
        ok = ~np.isnan(want)
        assert np.max(np.abs(got[ok] - want[ok]), initial=0.0) <= span / 65534 / 2 * 1.0001


def test_trajectory_stride_keeps_first_and_last_nodes(report, monkeypatch):
    monkeypatch.setattr(X, "TRAJECTORY_BUDGET_BYTES", 4_000)
    payload = X.explorer_payload(report["study"], report["runs"], report["traj"])
    t = payload["trajectories"]
    assert t["stride"] > 1
    key = t["keys"][0]
    got, _ = _decode(payload, key, "t_s")
    nodes = report["traj"][report["traj"].key == key].sort_values("node")
    want = nodes.t_s.to_numpy()[(nodes.node % t["stride"] == 0) | (nodes.node == nodes.node.max())]
    assert len(got) == len(want) < len(nodes)
    assert got[0] == pytest.approx(want[0], abs=1e-6) and got[-1] == pytest.approx(want[-1], rel=1e-4)


# ---------------------------------------------------------------- in Chromium

def test_loads_without_errors_and_plots_every_successful_run(page, report):
    assert page.errors == []
    # offline: the page asks for nothing but itself (and its own blob/data URLs)
    assert [u for u in page.requests if not u.startswith(("file:", "data:", "blob:"))] == []
    runs = report["runs"]
    assert page.evaluate("tradespaceExplorer.plotted()") == int((runs.status == "ok").sum()) == 15
    assert page.evaluate("tradespaceExplorer.nRuns") == len(runs)
    # the parallel coordinates and the scatter hold exactly those runs
    assert page.evaluate("tradespaceExplorer.parcoords.lines()") == 15
    axes = page.eval_on_selector_all("#parcoords .pc-axis", "gs => gs.map(g => g.dataset.col)")
    assert axes == page.evaluate("tradespaceExplorer.data.dimensions.map(d => d.column)")
    n_scatter = page.evaluate("document.getElementById('scatter').data"
                              ".reduce((s, t) => s + t.x.length, 0)")
    assert n_scatter == 15
    assert page.locator("#runs tbody tr").count() == len(runs)
    assert page.locator("#runs tbody tr.failed").count() == 3
    assert "18 of 18 runs" in page.inner_text("#count")


def _drag_axis(page, col, frac0, frac1):
    """A mouse drag along an axis, from ``frac0`` to ``frac1`` of its height; returns
    once the explorer holds a range on that axis."""
    box = page.locator(f"#parcoords .pc-axis[data-col='{col}'] .pc-hit").bounding_box()
    x, y, w, h = box["x"], box["y"], box["width"], box["height"]
    page.mouse.move(x + w / 2, y + frac0 * h)
    page.mouse.down()
    page.mouse.move(x + w / 2, y + (frac0 + frac1) / 2 * h, steps=6)
    page.mouse.move(x + w / 2, y + frac1 * h, steps=6)
    page.mouse.up()
    page.wait_for_function("c => c in tradespaceExplorer.state.brush", arg=col)


def _shown_keys(page) -> set[str]:
    return set(page.eval_on_selector_all("#runs tbody tr", "rs => rs.map(r => r.dataset.key)"))


def test_brushing_filters_the_table_to_exactly_the_matching_rows(page, report):
    _drag_axis(page, "dv_total_mps", 0.25, 0.65)     # a real mouse drag along the ΔV axis
    ((lo, hi),) = page.evaluate("tradespaceExplorer.state.brush")["dv_total_mps"]
    expect(page.locator("#parcoords .pc-brush")).to_have_count(1)
    runs = report["runs"]
    expected = set(runs.key[(runs.status == "ok") & runs.dv_total_mps.between(lo, hi)])
    assert 0 < len(expected) < 15
    expect(page.locator("#runs tbody tr")).to_have_count(len(expected))
    assert _shown_keys(page) == expected
    assert set(page.evaluate("tradespaceExplorer.filteredKeys()")) == expected
    # the download is the selection: header plus one line per row, keys equal
    csv = page.evaluate("tradespaceExplorer.csv()").strip().splitlines()
    header = csv[0].split(",")
    assert header[0] == "key" and len(csv) == len(expected) + 1
    assert {line.split(",")[0] for line in csv[1:]} == expected
    # a click on the axis (no drag) clears its range
    box = page.locator("#parcoords .pc-axis[data-col='dv_total_mps'] .pc-hit").bounding_box()
    page.mouse.click(box["x"] + box["width"] / 2, box["y"] + 0.5 * box["height"])
    page.wait_for_function("Object.keys(tradespaceExplorer.state.brush).length === 0")
    expect(page.locator("#parcoords .pc-brush")).to_have_count(0)
    expect(page.locator("#runs tbody tr")).to_have_count(len(runs))


def test_two_brushes_combine(page, report):
    _drag_axis(page, "arm_length_m", 0.0, 0.6)       # the upper part: L = 4.5 and 5.5
    _drag_axis(page, "n_arms", 0.4, 1.0)             # the lower part: N = 6
    b = page.evaluate("tradespaceExplorer.state.brush")
    runs = report["runs"]
    (l_lo, l_hi), (n_lo, n_hi) = b["arm_length_m"][0], b["n_arms"][0]
    assert n_hi < 8 and l_lo > 3.5 and l_hi >= 5.5       # N = 6 only; L = 4.5 and 5.5
    # brushes on parameter axes keep failed runs of those parameters in the table too
    expected = set(runs.key[runs.arm_length_m.between(l_lo, l_hi)
                            & runs.n_arms.between(n_lo, n_hi)])
    assert len(expected) == 6 and int((runs.status[runs.key.isin(expected)] != "ok").sum()) == 2
    expect(page.locator("#runs tbody tr")).to_have_count(len(expected))
    assert _shown_keys(page) == expected
    assert set(page.evaluate("tradespaceExplorer.filteredKeys()")) == expected
    page.click("#clear")
    expect(page.locator("#parcoords .pc-brush")).to_have_count(0)
    expect(page.locator("#runs tbody tr")).to_have_count(len(runs))
    assert page.evaluate("tradespaceExplorer.state.brush") == {}


def test_text_filter_by_column(page, report):
    runs = report["runs"]
    expected = set(runs.key[(runs.n_arms == 8) & (runs.arm_length_m >= 4.5)])
    assert len(expected) == 6
    page.fill("#filter", "n_arms = 8, arm_length_m >= 4.5")
    expect(page.locator("#runs tbody tr")).to_have_count(len(expected))
    assert _shown_keys(page) == expected
    assert set(page.evaluate("tradespaceExplorer.filteredKeys()")) == expected
    page.click("#clear")
    expect(page.locator("#runs tbody tr")).to_have_count(len(runs))
    expect(page.locator("#filter")).to_have_value("")


def _show_run(page, key):
    """Click a run's row; returns once the explorer shows that run."""
    page.click(f"#runs tbody tr[data-key='{key}']")
    page.wait_for_function("k => tradespaceExplorer.state.selected === k", arg=key)
    expect(page.locator("#run-title")).to_contain_text(key)


def test_clicking_a_run_draws_its_trajectory(page, report):
    runs = report["runs"]
    row = runs[(runs.status == "ok") & (runs.n_arms == 6)].iloc[0]
    _show_run(page, row.key)
    nodes = report["traj"][report["traj"].key == row.key].sort_values("node")
    assert page.evaluate("tradespaceExplorer.state.trajectoryPoints") == len(nodes) == 21
    alt = page.evaluate("document.getElementById('trajectory').data[0].y")
    span = nodes.alt_km.max() - nodes.alt_km.min()   # ≤ the channel's span over all runs
    assert np.allclose(np.array(alt), nodes.alt_km, atol=max(span, 1e-3) / 65534 + 1e-9)
    # the controls panel has one line per arm of this 6-arm design, plus α and σ
    names = page.evaluate("document.getElementById('controls').data.map(t => t.name)")
    assert names == [f"arm{j}" for j in range(1, 7)] + ["α", "σ"]


def test_clicking_a_failed_run_says_why_and_draws_nothing(page, report):
    runs = report["runs"]
    failed = runs[runs.status == "failed"].iloc[0]
    _show_run(page, failed.key)
    expect(page.locator("#run-title")).to_contain_text("infeasible by construction")
    assert "attempts" not in page.inner_text("#run-title")     # the reason, not the log
    assert page.evaluate("tradespaceExplorer.state.trajectoryPoints") == 0
    assert page.evaluate("document.getElementById('trajectory').data.length") == 0


def test_sorting_by_a_column(page, report):
    page.click("#runs thead th[data-col='dv_total_mps']")
    page.wait_for_function("tradespaceExplorer.state.sortCol === 'dv_total_mps'")
    keys = page.eval_on_selector_all("#runs tbody tr", "rs => rs.map(r => r.dataset.key)")
    runs = report["runs"].set_index("key")
    dv = [runs.dv_total_mps[k] for k in keys]
    finite = [v for v in dv if not math.isnan(v)]
    assert finite == sorted(finite) and len(finite) == 15
    assert all(math.isnan(v) for v in dv[15:])              # failed runs (no ΔV) last


def test_index_html_loads_without_errors(report, browser):
    pg = browser.new_page()
    errors = []
    pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda e: errors.append(str(e)))
    try:
        pg.goto((report["out"] / "index.html").as_uri())
        pg.wait_for_load_state("load")
        assert errors == []
        assert pg.locator("img").count() >= 1
        assert pg.locator("a[href='explorer.html']").count() == 1
    finally:
        pg.close()


def test_store_rows_equal_the_study(report):
    """Sanity of the fixture itself: the store holds the 18 grid points, 3 failed."""
    runs = Store(report["store"]).read_runs(report["study"].name)
    assert len(runs) == 18 and int((runs.status == "failed").sum()) == 3


# ---------------------------------------------------------------- from the users' side

def test_a_filter_that_does_not_parse_says_so(page, report):
    n = len(report["runs"])
    page.fill("#filter", "dv_total < 900")              # no such column
    expect(page.locator("#filter-error")).to_be_visible()
    expect(page.locator("#filter-error")).to_contain_text("unknown column")
    expect(page.locator("#filter-error")).to_contain_text("dv_total")
    expect(page.locator("#runs tbody tr")).to_have_count(n)   # not applied: not 0 rows
    page.fill("#filter", "dv_total_mps < lots")
    expect(page.locator("#filter-error")).to_contain_text("is not a number")
    page.fill("#filter", "< 900")
    expect(page.locator("#filter-error")).to_contain_text("column op value")
    runs = report["runs"]
    page.fill("#filter", "dv_total_mps < 900")          # a good filter: no message
    expect(page.locator("#filter-error")).to_be_hidden()
    expected = set(runs.key[runs.dv_total_mps < 900])
    assert 0 < len(expected) < n
    expect(page.locator("#runs tbody tr")).to_have_count(len(expected))


def test_the_downloaded_csv_equals_the_store_to_full_precision(page, report):
    with page.expect_download() as info:
        page.click("#download")
    got = pd.read_csv(info.value.path(), float_precision="round_trip")   # exact parse
    store = report["runs"].set_index("key").loc[got.key]
    assert len(got) == len(store) == 18
    for c in got.columns:
        if c == "key" or not pd.api.types.is_numeric_dtype(store[c]):
            continue
        want = store[c].to_numpy(dtype=float)
        have = got[c].to_numpy(dtype=float)
        assert np.array_equal(np.isnan(want), np.isnan(have)), c
        assert np.array_equal(want[~np.isnan(want)], have[~np.isnan(have)]), c   # bit for bit


def test_colour_by_a_column_colours_the_markers_by_it(page, report):
    marker = "document.getElementById('scatter').data[1].marker"
    assert page.evaluate(marker + ".color") == "#1f77b4"      # one colour to start
    page.select_option("#scatter-color", "dv_total_mps")
    page.wait_for_function(f"Array.isArray({marker}.color)")
    colors = page.evaluate(marker + ".color")
    keys = page.evaluate("document.getElementById('scatter').data[1].customdata"
                         ".map(i => tradespaceExplorer.data.runs.key[i])")
    want = report["runs"].set_index("key").dv_total_mps[keys].to_numpy()
    assert np.array_equal(np.array(colors, dtype=float), want) and len(set(colors)) > 5
    assert "(m/s)" in page.evaluate(marker + ".colorbar.title.text")
    page.select_option("#scatter-color", "status")     # a text column: by its values
    page.wait_for_function(f"{marker}.colorbar.ticktext !== undefined")
    assert page.evaluate(marker + ".colorbar.ticktext") == ["failed", "ok"]


def test_every_axis_names_its_unit(page, report):
    units = page.evaluate("tradespaceExplorer.data.units")
    labels = page.eval_on_selector_all(
        "#parcoords .pc-axis", "gs => gs.map(g => [g.dataset.col, "
        "g.querySelector('text[font-size=\"12\"]').textContent])")
    with_units = [(c, t) for c, t in labels if X.column_unit(c)]
    assert len(with_units) >= 8
    for col, text in with_units:
        assert text.endswith(f"({X.column_unit(col)})"), (col, text)
    for axis in ("xaxis", "yaxis"):
        title = page.evaluate(f"document.getElementById('scatter').layout.{axis}.title.text")
        assert title.endswith(")"), title
    assert units["dv_total_mps"] == "m/s"


def test_failure_reason_is_the_first_line_without_the_attempts():
    assert X.failure_reason("target delta_i = 40 deg not reached; best iterate kept "
                            "(max shooting gap 1.2e-03); attempts: cold: Infeasible\nmore") \
        == "target delta_i = 40 deg not reached; best iterate kept (max shooting gap 1.2e-03)"
    assert X.failure_reason(None) == "no message"


SECOND = """
name = "explorer_second"
[solver]
n_intervals = 12
[grid]
delta_i_target_deg = [5, 9]
nose_radius_m = [0.4, 0.6]
"""


def test_several_studies_in_one_explorer(report, browser, tmp_path):
    from typer.testing import CliRunner

    from tradespace.cli import app

    second = loads_study(SECOND)
    run_study(second, report["store"], executor="serial", solver=closed_form_solve)
    files = [tmp_path / "first.toml", tmp_path / "second.toml"]
    files[0].write_text(STUDY)
    files[1].write_text(SECOND)
    out = tmp_path / "both.html"
    args = ["explore", *map(str, files), "--store", str(report["store"]), "--out", str(out)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0 and "22 runs of explorer_trade, explorer_second" in res.output
    res = CliRunner().invoke(app, ["explore", str(files[0]), str(files[0])])
    assert res.exit_code == 2 and "given twice" in res.output
    pg = browser.new_page(viewport={"width": 1400, "height": 1600})
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    try:
        pg.goto(out.as_uri())
        pg.wait_for_function("window.tradespaceExplorer && tradespaceExplorer.state.ready")
        assert errors == []
        assert pg.evaluate("tradespaceExplorer.nRuns") == 22
        cols = pg.evaluate("tradespaceExplorer.data.dimensions.map(d => d.column)")
        assert cols[0] == "study" and "nose_radius_m" in cols and "n_arms" in cols
        pg.fill("#filter", "study = explorer_second")
        expect(pg.locator("#runs tbody tr")).to_have_count(4)
        key = pg.eval_on_selector_all("#runs tbody tr", "rs => rs[0].dataset.key")
        pg.click(f"#runs tbody tr[data-key='{key}']")
        pg.wait_for_function("tradespaceExplorer.state.trajectoryPoints > 0")
        nodes = Store(report["store"]).read_trajectory(second.name, key)
        assert pg.evaluate("tradespaceExplorer.state.trajectoryPoints") == len(nodes) == 13
    finally:
        pg.close()


# ---------------------------------------------------------------- limits and best iterates

LIMITED = """
name = "explorer_limited"
[mission]
max_heat_rate_w_cm2 = 90
[solver]
n_intervals = 10
[grid]
delta_i_target_deg = [8, 12]
arm_length_m = [3.5, 4.5, 5.5]
"""


def heat_limited(params, warm=None, *, cache=None):
    """The stand-in with a peak heat rate of 60 + 2.5 Δi + 3 (5.5 − L) W/cm²: over the
    90 W/cm² limit the solve fails and keeps its best iterate's trajectory."""
    from tradespace.pipeline.standin import as_failure

    out = closed_form_solve(params, warm, cache=cache)
    peak = 60 + 2.5 * params["delta_i_target_deg"] + 3 * (5.5 - params["arm_length_m"])
    out.run["peak_heat_rate_w_cm2"] = peak
    out.trajectory["heat_rate_w_cm2"] = np.full(len(out.trajectory["t_s"]), peak)
    if peak > 90:
        return as_failure(out, "infeasible: the 90 W/cm² heat-rate limit binds",
                          keep_trajectory=True, delta_i_deg=11.0)
    return out


@pytest.fixture(scope="module")
def limited(tmp_path_factory):
    root = tmp_path_factory.mktemp("limited")
    study = loads_study(LIMITED)
    run_study(study, root / "store", executor="serial", solver=heat_limited)
    out = root / "limited.html"
    X.write_explorer_of([study], Store(root / "store"), out)
    runs = pd.read_parquet(root / "store" / study.name / "runs")
    traj = pd.read_parquet(root / "store" / study.name / "trajectories")
    return {"study": study, "out": out, "runs": runs, "traj": traj}


def test_margins_limits_and_best_iterates_in_the_payload(limited):
    runs, traj = limited["runs"], limited["traj"]
    payload = X.explorer_payload(limited["study"], runs, traj)
    got = pd.Series(payload["runs"]["margin_heat_rate_w_cm2"], index=payload["runs"]["key"],
                    dtype=float)
    want = (90.0 - runs.set_index("key").peak_heat_rate_w_cm2)   # pandas: limit − peak
    pd.testing.assert_series_equal(got.sort_index(), want.sort_index(), check_names=False)
    assert {"margin_heat_rate_w_cm2"} <= {d["column"] for d in payload["dimensions"]}
    assert {"column": "peak_heat_rate_w_cm2", "values": [90.0],
            "labels": ["heat-rate limit 90 W/cm²"]} in payload["limits"]
    # a failed run's stored best iterate is embedded like a solution
    failed = runs.key[runs.status == "failed"]
    assert len(failed) == 2
    assert set(payload["trajectories"]["keys"]) == set(traj.key) >= set(failed)


def test_scatter_draws_the_limit_and_a_failed_run_its_best_iterate(limited, browser):
    runs, traj = limited["runs"], limited["traj"]
    pg = browser.new_page(viewport={"width": 1400, "height": 1600})
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    try:
        pg.goto(limited["out"].as_uri())
        pg.wait_for_function("window.tradespaceExplorer && tradespaceExplorer.state.ready")
        pg.select_option("#scatter-y", "peak_heat_rate_w_cm2")
        assert pg.evaluate("tradespaceExplorer.limitLines()") == [
            {"name": "limit:peak_heat_rate_w_cm2", "axis": "y", "value": 90}]
        pg.select_option("#scatter-x", "margin_heat_rate_w_cm2")
        lines = pg.evaluate("tradespaceExplorer.limitLines()")
        assert {"name": "limit:margin_heat_rate_w_cm2", "axis": "x", "value": 0} in lines
        pg.select_option("#scatter-y", "dv_total_mps")
        assert pg.evaluate("tradespaceExplorer.limitLines()") == [
            {"name": "limit:margin_heat_rate_w_cm2", "axis": "x", "value": 0}]
        key = runs.key[runs.status == "failed"].iloc[0]
        _show_run(pg, key)
        expect(pg.locator("#run-title")).to_contain_text("best iterate (failed)")
        assert pg.evaluate("tradespaceExplorer.state.trajectoryKind") == \
            "best iterate (failed)"
        nodes = traj[traj.key == key]
        assert pg.evaluate("tradespaceExplorer.state.trajectoryPoints") == len(nodes) == 11
        q = pg.evaluate("document.getElementById('trajectory').data[3].y")
        assert np.allclose(q, nodes.sort_values("node").heat_rate_w_cm2, atol=1e-3)
        shapes = pg.evaluate("document.getElementById('trajectory').layout.shapes")
        assert [(s["name"], s["y0"]) for s in shapes] == [("limit:heat_rate_w_cm2", 90)]
        ok_key = runs.key[runs.status == "ok"].iloc[0]
        _show_run(pg, ok_key)
        assert pg.evaluate("tradespaceExplorer.state.trajectoryKind") == "solution"
        assert "best iterate" not in pg.inner_text("#run-title")
        assert errors == []
    finally:
        pg.close()
