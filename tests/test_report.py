"""`tradespace report`: every file from a small stored study, Table 3 and comparison
numbers equal to the store, Pareto sets equal to a brute-force non-dominated set, a
clear message (no traceback) and the documented exit code for an empty or all-failed
study, a missing store and an ``--out`` that is no directory or cannot be written, one
tiny real study end to end, and the parameter labels the reports read from the
registry."""

from __future__ import annotations

import base64
import contextlib
import hashlib
import itertools
import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from tradespace.cli import app
from tradespace.pipeline.run import run_study
from tradespace.report import ReportError, build_report, load_study_data, non_dominated
from tradespace.report.data import axis_label, axis_name, short_label, value_text
from tradespace.report.pareto import PARETO_COSTS
from tradespace.report.style import plt
from tradespace.store import Store
from tradespace.study import load_study
from tradespace.study.parameters import PARAMS

STUDY_TOML = """
name = "mini_trade"
description = "A small synthetic design trade around the Table 2 vehicle"

[vehicle]
n_arms = 8
mass_kg = 1250.0

[mission]
mode = "max_ld"

[grid]
arm_length_m = [3.5, 4.52, 5.5]
nose_radius_m = [0.3, 0.5]
delta_i_target_deg = [5.0, 10.0]

[report]
compare = "paper"   # the paper's layout: Fig. 2-4, Table 3, the comparison
"""

SINGLE_TOML = """
name = "mini_single"

[grid]
delta_i_target_deg = [5.0, 10.0, 15.0]

[report]
compare = "paper"
"""


def _u(params, salt: str) -> float:
    """A deterministic pseudo-random number in [0, 1) from a job's parameters."""
    text = repr(sorted((k, v) for k, v in params.items() if k not in ("max_wall_s",))) + salt
    return int(hashlib.sha256(text.encode()).hexdigest()[:8], 16) / 16 ** 8


def fake_solve(params, warm=None, *, cache=None):
    """Synthetic results with the real solver's fields; values rounded coarsely so that
    some designs tie (the Pareto check must handle ties)."""
    di = float(params["delta_i_target_deg"])
    L, rn = float(params["arm_length_m"]), float(params["nose_radius_m"])
    dv = round(100.0 * di * (1.2 - 0.05 * L + 0.4 * rn) + 20 * _u(params, "dv"), -1)
    heat = round(10.0 * di / math.sqrt(rn) * (0.8 + 0.4 * _u(params, "q")), -1)
    g = round(0.1 * di * (0.5 + _u(params, "g")), 1)
    load = round(15 + 10 * _u(params, "Q"), 0)
    pc130 = 2 * 7840.0 * math.sin(math.radians(di) / 2)
    pcp = 2 * 7612.6 * math.sin(math.radians(di) / 2)
    run = {
        "status": "ok", "solver_status": "Solve_Succeeded", "message": "", "iterations": 9,
        "solve_s": 0.01, "build_s": 0.0, "delta_i_deg": di, "heading_f_deg": di,
        "dv_deorbit_mps": 0.6 * dv, "dv_recirc_mps": 0.4 * dv, "dv_total_mps": dv,
        "dv_plane_change_mps": pc130, "dv_plane_change_parking_mps": pcp,
        "savings_pct": 100 * (1 - dv / pc130), "savings_parking_pct": 100 * (1 - dv / pcp),
        "dv_mission_mps": dv + 300.0, "savings_mission_pct": 100 * (1 - (dv + 300) / pcp),
        "peak_dynamic_pressure_kpa": 0.2 * di * (1 + _u(params, "qq")), "peak_load_factor_g": g, "peak_heat_rate_w_cm2": heat,
        "heat_load_kj_cm2": load, "duration_s": 900.0 - 20 * di, "min_alt_km": 90.0 - di,
        "mid_alt_km": 95.0, "reint_max_defect": 1e-9, "reint_end_error": 1e-9,
    }
    n = 11
    t = np.linspace(0.0, run["duration_s"], n)
    s = np.sin(np.pi * t / t[-1])
    ctl = np.r_[np.full(n - 1, 1.0), np.nan]
    traj = {"node": np.arange(n), "t_s": t, "alt_km": 130.0 - 40.0 * s,
            "lon_deg": np.linspace(0, 40, n), "lat_deg": di / 4 * (1 - np.cos(np.pi * t / t[-1])),
            "speed_mps": 7800 - 800 * t / t[-1], "fpa_deg": -2 * np.cos(np.pi * t / t[-1]),
            "heading_deg": np.linspace(0, di, n), "alpha_deg": 9.5 * ctl,
            "bank_deg": 80 * ctl, "dynamic_pressure_kpa": run["peak_dynamic_pressure_kpa"] * s, "heat_rate_w_cm2": heat * s,
            "load_factor_g": g * s}
    for k in range(1, 9):
        traj[f"arm{k}_deg"] = (70.0 if k in (1, 5) else 18.0) * ctl
    return {"run": run, "trajectory": traj, "warm": None}


def failing_solve(params, warm=None, *, cache=None):
    run = {"status": "failed", "solver_status": "Infeasible_Problem_Detected",
           "message": "synthetic failure", "iterations": 3, "solve_s": 0.01, "build_s": 0.0}
    return {"run": run, "trajectory": None, "warm": None}


def _study(tmp_path, text, name="study.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return load_study(p)


@pytest.fixture(scope="module")
def trade(tmp_path_factory):
    """A 12-job synthetic design trade in a temporary store, and its report."""
    tmp = tmp_path_factory.mktemp("report")
    study = _study(tmp, STUDY_TOML)
    store = Store(tmp / "store")
    run_study(study, store, executor="serial", solver=fake_solve)
    out = tmp / "out"
    result = build_report(study, store, out)
    return study, store, out, result


def _csv(path):
    """A report CSV, parsed exactly (pandas' default float parser can be 1 ulp off)."""
    return pd.read_csv(path, float_precision="round_trip")


def _store_rows(study, store):
    runs = store.read_runs(study.name)
    return runs[runs.key.isin(study.by_key) & (runs.status == "ok")]


# ---------------------------------------------------------------- files

def test_report_writes_every_file(trade):
    study, _, out, result = trade
    figures = ["dv_vs_di", "trajectories", "heating", "loads", "controls", "pareto_di5",
               "pareto_di10"]
    for f in figures:
        for ext in ("png", "pdf"):
            p = out / "figures" / f"{f}.{ext}"
            assert p.is_file() and p.stat().st_size > 1000, p
    for t in ("table3", "dv", "comparison", "load_factor_check"):
        for ext in ("csv", "md", "tex"):
            assert (out / "tables" / f"{t}.{ext}").is_file(), (t, ext)
    for t in ("pareto.csv", "designs.csv", "all_designs.csv"):
        assert (out / "tables" / t).is_file()
    assert set(figures) <= set(result.figures)
    md = (out / "index.md").read_text(encoding="utf-8")
    html = (out / "index.html").read_text(encoding="utf-8")
    for f in result.figures:
        assert f"figures/{f}.png" in md and f"figures/{f}.pdf" in md
    # self-contained: every figure embedded, no external image
    imgs = re.findall(r"<img [^>]*src='([^']+)'", html)
    assert len(imgs) == len(result.figures)
    assert all(s.startswith("data:image/png;base64,") for s in imgs)
    assert base64.b64decode(imgs[0].split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    for heading in ("ΔV vs Δi", "Trajectories", "Heating", "Controls", "Table 3",
                    "Pareto fronts", "Comparison with the paper"):
        assert heading in md and heading in html
    tex = (out / "tables" / "table3.tex").read_text(encoding="utf-8")
    assert r"\begin{tabular}" in tex and r"\toprule" in tex and r"\bottomrule" in tex


def test_table3_equals_store(trade):
    study, store, out, _ = trade
    data = load_study_data(study, store)
    ref = data.reference
    table = _csv(out / "tables" / "table3.csv")
    cols = ["delta_i_target_deg", "peak_dynamic_pressure_kpa", "peak_load_factor_g", "peak_heat_rate_w_cm2",
            "heat_load_kj_cm2", "duration_s"]
    assert list(table.columns) == cols
    want = ref.sort_values("delta_i_target_deg")[cols].reset_index(drop=True)
    pd.testing.assert_frame_equal(table, want, check_exact=True)
    # the reference design is the Table 2 vehicle
    assert set(ref.arm_length_m) == {4.52} and set(ref.nose_radius_m) == {0.5}
    # the Markdown shows the same numbers, rounded
    md = (out / "tables" / "table3.md").read_text(encoding="utf-8").splitlines()
    body = [ln for ln in md if ln.startswith("| ") and not ln.startswith("| Δi")]
    assert len(body) == len(want)
    for line, (_, r) in zip(body, want.iterrows(), strict=True):
        cells = [float(c) for c in line.strip("| ").split(" | ")]
        for c, v, dec in zip(cells, r.to_numpy(), (6, 3, 3, 2, 2, 1), strict=True):
            assert c == pytest.approx(round(v, dec), abs=10 ** -dec / 2 + 1e-12)


#: Brown & Chou, §IV text (savings at Δi = 5° and 10°, case 1) and Table 3; typed here
#: from the paper (docs/validation.md §D), not taken from tradespace.report.paper.
PUBLISHED = {
    5.0: {"savings_pct": 24.0, "peak_dynamic_pressure_kpa": 0.685, "peak_load_factor_g": 0.157, "peak_heat_rate_w_cm2": 54.76,
          "heat_load_kj_cm2": 20.77, "duration_s": 802.0},
    10.0: {"savings_pct": 36.0, "peak_dynamic_pressure_kpa": 2.292, "peak_load_factor_g": 0.524, "peak_heat_rate_w_cm2": 101.76,
           "heat_load_kj_cm2": 22.31, "duration_s": 590.7},
}


def test_comparison_equals_store_and_paper(trade):
    study, store, out, _ = trade
    comp = _csv(out / "tables" / "comparison.csv")
    rows = _store_rows(study, store)
    ref = rows[(rows.arm_length_m == 4.52) & (rows.nose_radius_m == 0.5)]
    assert set(comp.delta_i_target_deg) == {5.0, 10.0}
    for _, c in comp.iterrows():
        r = ref[ref.delta_i_target_deg == c.delta_i_target_deg].iloc[0]
        assert c.key == r.key
        assert c.ours == r[c.quantity]                     # exactly the stored value
        p = PUBLISHED[c.delta_i_target_deg]
        expect = p["savings_pct"] if c.quantity.startswith("savings") else p[c.quantity]
        assert c.paper == expect
        assert c.difference_pct == pytest.approx(100 * (c.ours - c.paper) / c.paper)
    assert set(comp.quantity) == {"savings_parking_pct", "savings_pct", "peak_dynamic_pressure_kpa", "peak_load_factor_g",
                                  "peak_heat_rate_w_cm2", "heat_load_kj_cm2", "duration_s"}
    # the module's table carries the same published numbers
    from tradespace.report.paper import PAPER_POINTS

    for pp in PAPER_POINTS:
        if pp.delta_i_deg in PUBLISHED:
            assert pp.savings_pct == PUBLISHED[pp.delta_i_deg]["savings_pct"]
            for k, v in pp.table3.items():
                assert v == PUBLISHED[pp.delta_i_deg][k]


# ---------------------------------------------------------------- figure content

def _lines(ax) -> dict:
    return {ln.get_label(): ln for ln in ax.get_lines()}


def _units_in(label: str, unit: str) -> bool:
    return f"({unit})" in label


@pytest.fixture(scope="module")
def figdata(trade):
    study, store, _, _ = trade
    rows = _store_rows(study, store)
    ref = rows[(rows.arm_length_m == 4.52) & (rows.nose_radius_m == 0.5)]
    return load_study_data(study, store), ref.sort_values("delta_i_target_deg"), store


def test_dv_figure_plots_the_stored_values(figdata):
    """The ΔV figure's lines, read back from the Figure before it is saved, are the
    reference design's stored ΔV (km/s) and savings (%), and the plane-change curves are
    2 V sin(Δi/2) with the V the stored baselines were computed at."""
    from tradespace.report import figures as F

    data, ref, _ = figdata
    fig = F.fig_dv(data)
    ax, ax2 = fig.axes[:2]
    lines = _lines(ax)
    x = ref.delta_i_deg.to_numpy()
    for label, col in (("skip entry: total (de-orbit + re-circ.)", "dv_total_mps"),
                       ("skip entry: de-orbit part", "dv_deorbit_mps"),
                       ("skip entry: re-circularisation part", "dv_recirc_mps")):
        np.testing.assert_array_equal(lines[label].get_xdata(), x)
        np.testing.assert_allclose(lines[label].get_ydata(), ref[col] / 1e3, rtol=1e-15)
    pc = lines["pure plane change at 130 km"]
    v = ref.dv_plane_change_mps.iloc[0] / (2 * math.sin(math.radians(x[0]) / 2))
    np.testing.assert_allclose(pc.get_ydata(),
                               2 * v * np.sin(np.radians(pc.get_xdata()) / 2) / 1e3, rtol=1e-9)
    s = _lines(ax2)
    np.testing.assert_allclose(s["vs pure plane change at 130 km"].get_ydata(), ref.savings_pct)
    assert _units_in(ax.get_ylabel(), "km/s") and _units_in(ax2.get_ylabel(), "%")
    assert _units_in(ax2.get_xlabel(), "deg") and "Δi" in ax2.get_xlabel()
    plt.close(fig)


def test_trajectory_heating_and_load_figures_plot_the_stored_nodes(figdata):
    """Each plotted case's curves are its stored trajectory's nodes, in the units its
    axis label states."""
    from tradespace.report import figures as F

    data, ref, store = figdata
    stored = {r.delta_i_target_deg: store.read_trajectory(data.study.name, r.key)
              .sort_values("node") for _, r in ref.iterrows()}
    assert data.cases and set(data.cases) <= set(stored)

    def check(ax, xcol, ycol, scale, xunit, yunit):
        lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("Δi = ")]
        assert len(lines) == len(data.cases)
        for ln in lines:
            di = float(ln.get_label().split("=")[1].split("°")[0])
            t = stored[di]
            np.testing.assert_allclose(ln.get_xdata(), t[xcol], rtol=1e-15)
            np.testing.assert_allclose(ln.get_ydata(), t[ycol] / scale, rtol=1e-15)
        assert _units_in(ax.get_xlabel(), xunit), ax.get_xlabel()
        assert _units_in(ax.get_ylabel(), yunit), ax.get_ylabel()

    fig = F.fig_trajectories(data)
    a_alt, a_gt, a_v, a_fpa = fig.axes[:4]
    check(a_alt, "t_s", "alt_km", 1.0, "s", "km")
    check(a_gt, "lon_deg", "lat_deg", 1.0, "deg", "deg")
    check(a_v, "t_s", "speed_mps", 1e3, "s", "km/s")
    check(a_fpa, "t_s", "fpa_deg", 1.0, "s", "deg")
    plt.close(fig)
    fig = F.fig_heating(data)
    check(fig.axes[0], "t_s", "heat_rate_w_cm2", 1.0, "s", "W/cm²")
    plt.close(fig)
    fig = F.fig_loads(data)
    check(fig.axes[0], "t_s", "dynamic_pressure_kpa", 1.0, "s", "kPa")
    check(fig.axes[1], "t_s", "load_factor_g", 1.0, "s", "g")
    plt.close(fig)


# ---------------------------------------------------------------- Pareto

def _brute_force(points) -> np.ndarray:
    p = [tuple(x) for x in np.asarray(points, dtype=float)]
    keep = []
    for i, a in enumerate(p):
        if any(math.isnan(v) for v in a):
            keep.append(False)
            continue
        dominated = False
        for j, b in enumerate(p):
            if i == j or any(math.isnan(v) for v in b):
                continue
            if all(y <= x for x, y in zip(a, b, strict=True)) and any(
                    y < x for x, y in zip(a, b, strict=True)):
                dominated = True
                break
        keep.append(not dominated)
    return np.array(keep, dtype=bool)


@pytest.mark.parametrize("k", [2, 3])
@pytest.mark.parametrize("seed", range(12))
def test_non_dominated_equals_brute_force(seed, k):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 40))
    pts = rng.integers(0, 6, size=(n, k)).astype(float)  # coarse: many ties
    if n > 3:
        pts[rng.integers(0, n)] = np.nan
        pts[1] = pts[0]                                      # an exact duplicate
    np.testing.assert_array_equal(non_dominated(pts), _brute_force(pts))


def test_pareto_set_of_report_equals_brute_force(trade):
    study, store, out, _ = trade
    front = _csv(out / "tables" / "pareto.csv")
    rows = _store_rows(study, store)
    checked = 0
    for di, (cost, _, _) in itertools.product((5.0, 10.0), PARETO_COSTS):
        g = rows[rows.delta_i_target_deg == di]
        want = set(g.key[_brute_force(g[["dv_total_mps", cost]].to_numpy())])
        got = set(front[(front.case == di) & (front.cost == cost)].key)
        assert got == want, (di, cost)
        assert len(want) >= 1
        checked += 1
    assert checked == 6


# ---------------------------------------------------------------- sensitivity file

def test_stored_sensitivity_file_is_read(trade, tmp_path):
    study, store, _, _ = trade
    out = tmp_path / "rep"
    out.mkdir()
    rows = []
    for v, scale in (("baseline", 1.0), ("no_nose", 0.8)):
        for di in (5.0, 10.0):
            rows.append({"variant": v, "description": v, "delta_i_target_deg": di,
                         "dv_total_mps": 500 * di * scale, "savings_parking_pct": 20 / scale,
                         "peak_dynamic_pressure_kpa": di * scale, "peak_load_factor_g": 0.1 * di, "peak_heat_rate_w_cm2": 9 * di,
                         "heat_load_kj_cm2": 20.0, "duration_s": 800.0,
                         "created_at": "2025-01-01T00:00:00+00:00"})
    pd.DataFrame(rows).to_csv(out / "sensitivity.csv", index=False)
    result = build_report(study, store, out)
    assert result.sensitivity and "sensitivity" in result.figures
    summ = _csv(out / "tables" / "sensitivity_summary.csv")
    nn = summ[summ.variant == "no_nose"].iloc[0]
    assert nn.peak_dynamic_pressure_kpa == pytest.approx(-20.0)            # mean change vs baseline, %
    md = (out / "index.md").read_text(encoding="utf-8")
    assert "no_nose" in md
    # its baseline is not the stored result: the report says the file is out of date
    assert "sensitivity.csv` is out of date" in md


# ---------------------------------------------------------------- failures

def _cli(*args):
    return CliRunner().invoke(app, list(map(str, args)))


def _one_line_error(res, code, *needles):
    """The command failed with ``code`` and one line naming what is wrong."""
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    err = res.output.strip()
    assert err.startswith("error:") and err.count("\n") == 0, err
    for n in needles:
        assert n in err, err
    return err


def test_empty_study_gives_a_clear_message(tmp_path):
    (tmp_path / "s.toml").write_text(SINGLE_TOML, encoding="utf-8")
    (tmp_path / "nothing").mkdir()
    res = _cli("report", tmp_path / "s.toml", "--store", tmp_path / "nothing",
               "--out", tmp_path / "out")
    assert res.exit_code == 1
    assert "no results for study 'mini_single'" in res.output
    assert "tradespace run" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "out" / "index.md").exists()
    with pytest.raises(ReportError):
        load_study_data(load_study(tmp_path / "s.toml"), tmp_path / "nothing")


def test_all_failed_study_gives_a_clear_message(tmp_path):
    study = _study(tmp_path, SINGLE_TOML, "s.toml")
    run_study(study, Store(tmp_path / "store"), executor="serial", solver=failing_solve)
    res = _cli("report", tmp_path / "s.toml", "--store", tmp_path / "store",
               "--out", tmp_path / "out")
    assert res.exit_code == 1
    assert "no successful runs" in res.output and "all failed" in res.output
    assert "synthetic failure" in res.output and "--retry-failed" in res.output
    assert "Traceback" not in res.output


def test_missing_store_is_a_store_fault(tmp_path):
    (tmp_path / "s.toml").write_text(SINGLE_TOML, encoding="utf-8")
    (tmp_path / "a_file").write_text("not a store\n")
    for store, what in ((tmp_path / "missing", "does not exist"),
                        (tmp_path / "a_file", "is not a directory")):
        res = _cli("report", tmp_path / "s.toml", "--store", store, "--out", tmp_path / "out")
        _one_line_error(res, 3, str(store), what)
    assert not (tmp_path / "out").exists()


@pytest.fixture
def stored_single(tmp_path):
    """SINGLE_TOML's study file and a store holding its three successful runs."""
    study = _study(tmp_path, SINGLE_TOML, "s.toml")
    run_study(study, Store(tmp_path / "store"), executor="serial", solver=fake_solve)
    return tmp_path / "s.toml", tmp_path / "store"


@pytest.mark.parametrize("where", ["a regular file", "/dev/null", "under a regular file"])
def test_out_that_is_no_directory_is_bad_input(stored_single, tmp_path, where):
    f, store = stored_single
    taken = tmp_path / "taken.txt"
    taken.write_text("keep me\n", encoding="utf-8")
    out = {"a regular file": taken, "/dev/null": Path("/dev/null"),
           "under a regular file": taken / "report"}[where]
    res = _cli("report", f, "--store", store, "--out", out)
    _one_line_error(res, 2, f"--out {out}", "not a directory")
    assert taken.read_text(encoding="utf-8") == "keep me\n"
    assert Path("/dev/null").is_char_device()


def _can_mount() -> bool:
    return (hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("mount")
            is not None)


@contextlib.contextmanager
def _read_only_directory(path: Path):
    """``path`` as a directory nobody may write to: a read-only tmpfs when run as root
    (root writes through permission bits), else a directory without write permission."""
    path.mkdir()
    if not _can_mount():
        if hasattr(os, "geteuid") and os.geteuid() == 0:
            pytest.skip("as root a read-only directory needs mount (tmpfs)")
        path.chmod(0o555)
        try:
            yield path
        finally:
            path.chmod(0o755)
        return
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k,ro", "tmpfs", str(path)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a read-only tmpfs")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], check=False)


def test_out_on_a_read_only_directory_is_a_file_system_fault(stored_single, tmp_path,
                                                             monkeypatch):
    """Exit 3 naming the directory, also before (not after) the re-solves of
    ``--sensitivity``."""
    from tradespace.report import sensitivity

    f, store = stored_single
    solved = []
    monkeypatch.setattr(sensitivity, "measure_sensitivity", lambda *a, **k: solved.append(a))
    with _read_only_directory(tmp_path / "ro") as ro:
        for out, extra in ((ro, ()), (ro / "report", ()), (ro, ("--sensitivity",))):
            res = _cli("report", f, "--store", store, "--out", out, *extra)
            err = _one_line_error(res, 3, str(ro))
            assert "Read-only file system" in err or "Permission denied" in err, err
            assert list(ro.iterdir()) == []
    assert solved == []


def test_missing_study_file_is_a_usage_error(tmp_path):
    res = _cli("report", tmp_path / "nope.toml", "--store", tmp_path)
    assert res.exit_code == 2 and "Traceback" not in res.output


def test_failed_jobs_are_listed_and_left_out(tmp_path):
    study = _study(tmp_path, SINGLE_TOML, "s.toml")
    first = study.jobs[0].key

    def some_fail(params, warm=None, *, cache=None):
        return (failing_solve if params["delta_i_target_deg"] == 5.0 else fake_solve)(
            params, warm, cache=cache)

    store = Store(tmp_path / "store")
    run_study(study, store, executor="serial", solver=some_fail)
    build_report(study, store, tmp_path / "out")
    t3 = _csv(tmp_path / "out" / "tables" / "table3.csv")
    assert list(t3.delta_i_target_deg) == [10.0, 15.0]
    md = (tmp_path / "out" / "index.md").read_text(encoding="utf-8")
    assert "## Failed runs" in md and first in md
    assert "Pareto" not in md          # no design axes: no Pareto section


# ---------------------------------------------------------------- a real study

def test_tiny_real_study_end_to_end(tmp_path):
    """Two real solves through `tradespace run`, then `tradespace report`."""
    (tmp_path / "r.toml").write_text(
        'name = "tiny_real"\n[solver]\nn_intervals = 20\n'
        '[grid]\ndelta_i_target_deg = [5.0, 6.0]\n[report]\ncompare = "paper"\n',
        encoding="utf-8")
    res = _cli("run", tmp_path / "r.toml", "--store", tmp_path / "store", "--jobs", "1",
               "--executor", "serial", "--no-progress")
    assert res.exit_code == 0, res.output
    res = _cli("report", tmp_path / "r.toml", "--store", tmp_path / "store",
               "--out", tmp_path / "out")
    assert res.exit_code == 0, res.output
    runs = Store(tmp_path / "store").read_runs("tiny_real")
    assert (runs.status == "ok").all()
    t3 = _csv(tmp_path / "out" / "tables" / "table3.csv")
    want = runs.sort_values("delta_i_target_deg")
    np.testing.assert_array_equal(t3.peak_heat_rate_w_cm2.to_numpy(),
                                  want.peak_heat_rate_w_cm2.to_numpy())
    comp = _csv(tmp_path / "out" / "tables" / "comparison.csv")
    assert set(comp.delta_i_target_deg) == {5.0}
    for f in ("dv_vs_di", "trajectories", "heating", "controls"):
        assert (tmp_path / "out" / "figures" / f"{f}.png").is_file()


def test_parameter_labels_carry_the_registry_unit():
    for p in PARAMS.values():
        unit = p.unit.replace("^2", "²")
        for text in (p.label, p.short_label):
            if text:
                assert text.endswith(f" ({unit})") if unit else "(" not in text, (p.name, text)
    assert axis_label("arm_length_m") == "arm length L (m)"
    assert axis_name("arm_length_m") == "arm length L"
    assert axis_label("max_wall_s") == "max_wall_s (s)"        # no label: name and unit
    assert short_label("max_heat_rate_w_cm2") == "max_heat_rate_w_cm2"   # no short: name
    assert axis_label("interactions") == axis_name("interactions") == "interactions"
    assert value_text("arm_length_m", 4.52) == "L = 4.52 m"
    assert value_text("mode", "free") == "mode = free"
