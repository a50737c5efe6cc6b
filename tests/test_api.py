"""The Python API (``tradespace.Study``, ``tradespace.solve``) and ``tradespace export`` on
a small real study (6 real solves of 10 intervals, one failed on purpose): its values
equal the CLI's ``query`` and pandas on the store, ``runs()`` keeps only the keys of
the study file, the xarray dataset has the store's row at every grid coordinate (NaN
exactly where a job failed or has not run), and a netCDF export reads back equal."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import xarray as xr
from typer.testing import CliRunner

import tradespace as ts
from tradespace.cli import app
from tradespace.pipeline.config import JobConfig
from tradespace.pipeline.jobsolve import solve_job
from tradespace.store.schema import RESULT_FIELDS

STUDY = """
name = "api_trade"
description = "A small real trade for the API tests"
[solver]
n_intervals = 10
max_wall_s = 30
[grid]
delta_i_target_deg = [6, 8, 10]
nose_radius_m = [0.4, 0.6]
"""
#: The same study name with a changed grid: Δi = 6° dropped, 12° added (not run).
CHANGED = STUDY.replace("[6, 8, 10]", "[8, 10, 12]")
FAILED_AT = (8.0, 0.6)


def failing_one(params, warm=None, *, cache=None):
    """The real job solver; the (Δi = 8°, r_n = 0.6 m) job is then marked failed."""
    out = solve_job(params, warm, cache=cache)
    if (params["delta_i_target_deg"], params["nose_radius_m"]) == FAILED_AT:
        out.run.update({k: math.nan for k in RESULT_FIELDS if k in out.run})
        out.run.update(status="failed", solver_status="Infeasible_Problem_Detected",
                       message="test: failed by construction")
        out.trajectory = None
    return out


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    root = tmp_path_factory.mktemp("api")
    (root / "study.toml").write_text(STUDY)
    (root / "changed.toml").write_text(CHANGED)
    study = ts.Study.load(root / "study.toml", store=root / "store")
    summary = study.run(executor="serial", solver=failing_one, progress=False)
    assert (summary.ok, summary.failed) == (5, 1)
    return {"root": root, "study": study, "store": root / "store",
            "parquet": pd.read_parquet(root / "store" / "api_trade" / "runs")}


def test_the_package_lists_its_api():
    assert {"Study", "solve", "load_study", "StudyError", "QueryError"} <= set(dir(ts))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        ts.nope  # noqa: B018


def test_runs_equal_pandas_on_the_store_and_carry_units(env):
    runs = env["study"].runs()
    assert runs.key.tolist() == env["study"].keys()          # grid order, all 6
    store = env["parquet"].set_index("key").loc[runs.key]
    for c in ("dv_total_mps", "savings_pct", "peak_heat_rate_w_cm2", "iterations"):
        assert np.array_equal(runs[c].to_numpy(float), store[c].to_numpy(float),
                              equal_nan=True), c
    assert runs.status.dtype == "category" == store.status.dtype
    assert runs.attrs["units"]["dv_total_mps"] == "m/s"
    assert runs.attrs["units"]["peak_heat_rate_w_cm2"] == "W/cm^2"
    assert "ΔV" in runs.attrs["descriptions"]["dv_total_mps"]
    ok = env["study"].runs(where="status = 'ok' AND delta_i_target_deg >= 8")
    want = store[(store.status == "ok") & (store.delta_i_target_deg >= 8)]
    assert ok.key.tolist() == want.index.tolist() and len(ok) == 3


def test_runs_equal_the_cli_query(env):
    csv = env["root"] / "query.csv"
    res = CliRunner().invoke(app, ["query", str(env["root"] / "study.toml"), "--store",
                                   str(env["store"]), "--where", "status = 'ok'",
                                   "--csv", str(csv)])
    assert res.exit_code == 0, res.output
    cli = pd.read_csv(csv, float_precision="round_trip")
    api = env["study"].runs(where="status = 'ok'")
    assert cli.key.tolist() == api.key.tolist() and len(api) == 5
    for c in ("dv_total_mps", "dv_deorbit_mps", "heat_load_kj_cm2", "solve_s"):
        assert np.array_equal(cli[c].to_numpy(float), api[c].to_numpy(float)), c


def test_a_refused_filter_names_the_problem(env):
    with pytest.raises(ts.QueryError, match="dv_total"):
        env["study"].runs(where="dv_total < 900")


def test_runs_keep_only_the_keys_of_the_study_file(env):
    changed = ts.Study.load(env["root"] / "changed.toml", store=env["store"])
    runs = changed.runs()
    stored = set(env["parquet"].key)
    assert set(runs.key) == stored & set(changed.keys())
    assert len(runs) == 4 and set(runs.delta_i_target_deg) == {8.0, 10.0}
    assert len(changed.runs(all_rows=True)) == len(stored) == 6      # what pandas sees
    assert changed.status().pending == 2


def _job_row(parquet, d, r):
    rows = parquet[(parquet.delta_i_target_deg == d) & (parquet.nose_radius_m == r)]
    return None if rows.empty else rows.iloc[0]


def test_to_xarray_holds_the_store_row_at_every_grid_coordinate(env):
    changed = ts.Study.load(env["root"] / "changed.toml", store=env["store"])
    ds = changed.to_xarray()
    assert ds.dv_total_mps.dims == ("delta_i_target_deg", "nose_radius_m")
    assert ds.sizes == {"delta_i_target_deg": 3, "nose_radius_m": 2}
    assert ds.dv_total_mps.attrs == {
        "units": "m s-1", "long_name": ds.dv_total_mps.attrs["long_name"]}
    assert ds.peak_heat_rate_w_cm2.attrs["units"] == "W cm-2"
    n_nan = 0
    for d in (8.0, 10.0, 12.0):
        for r in (0.4, 0.6):
            cell = ds.sel(delta_i_target_deg=d, nose_radius_m=r)
            row = _job_row(env["parquet"], d, r)
            if row is None:                                   # Δi = 12°: not run
                assert str(cell.status.values) == "pending" and str(cell.key.values) == ""
            else:
                assert str(cell.key.values) == row.key and str(cell.status.values) == row.status
            for c in ("dv_total_mps", "savings_pct", "peak_load_factor_g", "duration_s"):
                v = float(cell[c])
                if row is None or row.status != "ok":
                    assert math.isnan(v), (d, r, c)
                    n_nan += 1
                else:
                    assert v == row[c], (d, r, c)
    assert n_nan == 4 * 3        # the failed job and the two pending ones


def test_trajectories_and_the_netcdf_export_read_back_equal(env, tmp_path):
    study = env["study"]
    key = study.runs(where="status = 'ok'").key.iloc[0]
    nodes = study.trajectory(key[:8])
    assert len(nodes) == 11 and nodes.attrs["units"]["alt_km"] == "km"
    ds = study.to_xarray(trajectories=True)
    d, r = (float(x) for x in env["parquet"].set_index("key").loc[
        key, ["delta_i_target_deg", "nose_radius_m"]])
    cell = ds.sel(delta_i_target_deg=d, nose_radius_m=r)
    assert int(cell.trajectory_nodes) == 11
    assert np.array_equal(cell.trajectory_alt_km.values[:11], nodes.alt_km.to_numpy())
    failed = ds.sel(delta_i_target_deg=FAILED_AT[0], nose_radius_m=FAILED_AT[1])
    assert int(failed.trajectory_nodes) == 0 and np.isnan(failed.trajectory_alt_km).all()
    out = study.export(tmp_path / "api.nc")
    back = xr.open_dataset(out, engine="h5netcdf").load()
    assert back.identical(ds)
    with pytest.raises(ts.StudyError, match="force"):
        study.export(out)


def test_the_cli_export_writes_what_the_api_reads(env, tmp_path):
    out = tmp_path / "runs.csv"
    args = ["export", str(env["root"] / "study.toml"), "--store", str(env["store"])]
    res = CliRunner().invoke(app, [*args, "--format", "csv", "--out", str(out)])
    assert res.exit_code == 0, res.output
    got = pd.read_csv(out, float_precision="round_trip")
    api = env["study"].runs()
    assert got.key.tolist() == api.key.tolist()
    assert np.array_equal(got.dv_total_mps.to_numpy(float), api.dv_total_mps.to_numpy(float),
                          equal_nan=True)
    res = CliRunner().invoke(app, [*args, "--format", "zarr", "--out", str(tmp_path / "z.zarr")])
    assert res.exit_code == 0, res.output
    z = xr.open_zarr(tmp_path / "z.zarr").load()
    assert z.identical(env["study"].to_xarray(trajectories=True))
    res = CliRunner().invoke(app, [*args, "--format", "csv", "--out", str(out)])
    assert res.exit_code == 2 and "--force" in res.output
    res = CliRunner().invoke(app, [*args, "--format", "parquet", "--out", str(tmp_path / "r.pq")])
    assert res.exit_code == 0, res.output
    table = pq.read_table(tmp_path / "r.pq")
    assert table.schema.field("dv_total_mps").metadata[b"unit"] == b"m/s"
    assert table.column("key").to_pylist() == env["study"].keys()
    stored = pq.read_schema(next((env["store"] / "api_trade" / "runs").glob("*.parquet")))
    for c in ("status", "dv_total_mps", "iterations", "finished_at"):
        assert table.schema.field(c).type == stored.field(c).type, c
    res = CliRunner().invoke(app, [*args, "--format", "parquet", "--out",
                                   str(env["store"] / "x.parquet")])
    assert res.exit_code == 2 and "inside the store" in res.output


def test_one_point_re_solved_as_its_job(env):
    study = env["study"]
    runs = study.runs(where="status = 'ok'")
    cold = runs[runs.warm_start_from.isna()].iloc[0]         # the job solved cold
    params = study.params(cold.key)
    assert ts.api.point_job(**params).key == cold.key      # the same job, the same key
    sol = study.solve(cold.key)                            # cold again: the same optimum
    assert sol.success and sol.dv_total_mps == pytest.approx(cold.dv_total_mps, rel=1e-9)
    config = JobConfig.from_params(ts.api.point_job(**params).params)
    sol2 = ts.solve(config.problem, options=config.options)   # as a SkipProblem
    assert sol2.dv_total_mps == pytest.approx(sol.dv_total_mps, rel=1e-9)
    # a warm-started job, re-solved from its stored neighbour's trajectory as the run did
    warm = runs[runs.warm_start_from.notna()].iloc[-1]
    again = study.solve(warm.key, warm_from=warm.warm_start_from)
    assert again.dv_total_mps == pytest.approx(warm.dv_total_mps, rel=1e-6)


def test_bad_input_names_the_field(env):
    with pytest.raises(ts.StudyError, match="bogus"):
        ts.solve(bogus=1.0)
    with pytest.raises(ts.StudyError, match="n_arms"):
        ts.solve(n_arms=99)
    with pytest.raises(ts.StudyError, match="key"):
        env["study"].trajectory("zzzz")


SAMPLED = """
name = "api_sampled"
[solver]
n_intervals = 10
[mission]
delta_i_target_deg = 10.0
[design]
kind = "sobol"
n = 8
seed = 1
[design.bounds]
arm_length_m = [3.5, 5.5]
mass_kg = [800.0, 1700.0]
"""
BANDED = """
name = "api_banded"
[solver]
n_intervals = 10
[grid]
delta_i_target_deg = [5, 10]
mid_alt_band_km = [[50, 60], [55, 65]]
"""


@pytest.mark.parametrize("text", [SAMPLED, BANDED], ids=["sampled", "band-axis"])
def test_sampled_and_band_layouts_hold_the_store_rows(tmp_path, text):
    """The closed-form stand-in solver (no CasADi) fills the store: only the layout is
    under test here."""
    (tmp_path / "s.toml").write_text(text)
    study = ts.Study.load(tmp_path / "s.toml", store=tmp_path / "store")
    study.run(executor="serial", solver="tradespace.pipeline.standin:closed_form_solve",
              progress=False)
    ds = study.to_xarray()
    store = pd.read_parquet(tmp_path / "store" / study.name / "runs").set_index("key")
    if "design" in text:
        assert ds.dv_total_mps.dims == ("run",) and ds.sizes["run"] == 8
        keys = [str(k) for k in ds.key.values]
        assert keys == study.keys()
        assert np.array_equal(ds.arm_length_m.values, store.arm_length_m[keys].to_numpy())
        assert np.array_equal(ds.dv_total_mps.values, store.dv_total_mps[keys].to_numpy())
    else:
        assert ds.dv_total_mps.dims == ("delta_i_target_deg", "mid_alt_band_km")
        assert [str(v) for v in ds.mid_alt_band_km.values] == ["50-60", "55-65"]
        assert ds.mid_alt_min_km.values.tolist() == [50.0, 55.0]
        for key, row in store.iterrows():
            label = f"{row.mid_alt_min_km:g}-{row.mid_alt_max_km:g}"
            cell = ds.sel(delta_i_target_deg=row.delta_i_target_deg, mid_alt_band_km=label)
            assert str(cell.key.values) == key and float(cell.dv_total_mps) == row.dv_total_mps


def test_the_report_is_the_cli_reports_builder(env, tmp_path, monkeypatch):
    """``study.report`` hands the study file's jobs, its store and the directory to the
    builder ``tradespace report`` uses (the report itself: tests/test_report.py)."""
    import tradespace.report as report

    calls = []
    monkeypatch.setattr(report, "build_report", lambda *a: calls.append(a) or "built")
    assert env["study"].report(out=tmp_path / "rep") == "built"
    ((spec, store, out),) = calls
    assert spec is env["study"].spec and store is env["study"].store
    assert out == tmp_path / "rep" and out.is_dir()
