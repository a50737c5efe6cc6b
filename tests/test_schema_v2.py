"""Schema 2: failed rows without results, null reasons, provenance, one name per
quantity, dictionary-typed choices, and the migration of a store written by schema 1.

``tests/data/store_v1/`` was written by the schema-1 code (commit 9bd3ef4) with
``tradespace run tiny.toml --solver v1solver:solve`` (both files are next to it): two
ok rows, one failed row that kept its best iterate in the result columns (Δi = 6°,
``delta_i_deg`` 5.1), one row whose solver raised (Δi = 8°).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from tradespace.cli import app
from tradespace.ocp.cache import DICT_KEY, BuildCache
from tradespace.pipeline.config import JobConfig
from tradespace.pipeline.jobsolve import solve_job
from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.store import Store
from tradespace.store import schema as sch
from tradespace.study import job_key, load_study, loads_study

ROOT = Path(__file__).resolve().parent.parent
V1 = ROOT / "tests" / "data" / "store_v1"


def _v1(kind: str) -> pa.Table:
    (path,) = (V1 / "tiny_v1" / kind).glob("*.parquet")
    table = pq.read_table(path)
    assert table.schema.metadata[b"tradespace.schema_version"] == b"1"
    return table


# ---------------------------------------------------------------- migration

def test_migrating_the_schema_1_runs_gives_schema_2_with_the_right_values():
    old = _v1("runs").to_pandas().set_index("delta_i_target_deg")
    new_t = sch.migrate(_v1("runs"), "runs", "1")
    assert new_t.schema.equals(sch.runs_schema(), check_metadata=False)
    assert new_t.schema.metadata[b"tradespace.schema_version"] == b"2"
    for name in ("status", "solver_status", "mode", "objective", "mass_model"):
        assert pa.types.is_dictionary(new_t.schema.field(name).type)
    new = new_t.to_pandas().set_index("delta_i_target_deg")
    assert list(new.key) == list(old.key)
    ok = [2.0, 4.0]
    for was, now in sch.RENAMES["runs"].items():
        np.testing.assert_array_equal(new.loc[ok, now], old.loc[ok, was])
    np.testing.assert_array_equal(new.loc[ok, "dv_total_mps"], old.loc[ok, "dv_total_mps"])
    assert new.loc[ok, "best_iterate_dv_total_mps"].isna().all()
    # the failed row: results nulled, the best iterate kept as a diagnostic
    failed = new.loc[6.0]
    assert failed.status == "failed" and old.loc[6.0, "delta_i_deg"] == 5.1
    assert all(pd.isna(failed[c]) for c in sch.RESULT_FIELDS)
    assert failed.best_iterate_delta_i_deg == 5.1
    assert failed.best_iterate_dv_total_mps == old.loc[6.0, "dv_total_mps"]
    assert failed.best_iterate_peak_load_factor_g == old.loc[6.0, "max_g"]
    assert failed.null_reason == ("all results: job failed (Maximum_Iterations_Exceeded): "
                                  "IPOPT: Maximum_Iterations_Exceeded")
    crashed = new.loc[8.0]
    assert crashed.null_reason.startswith("all results: job failed (exception): RuntimeError")
    assert pd.isna(crashed.best_iterate_delta_i_deg)
    # an ok row: every null result has its reason
    reason = new.loc[2.0, "null_reason"]
    assert "mass_arms_kg" in reason and "mass_model is fixed (not sized)" in reason
    assert "entry_mass_kg: not recorded (row written by schema 1)" in reason
    # columns new in schema 2 are null
    for c in ("versions_json", "solver_options_json", "study_hash", "nose_drag", "cp_max",
              "pressure_rule", "heating_constant"):
        assert new[c].isna().all(), c


def test_migrating_the_schema_1_trajectories_renames_and_converts_altitude():
    old = _v1("trajectories").to_pandas()
    new_t = sch.migrate(_v1("trajectories"), "trajectories", "1")
    assert new_t.schema.equals(sch.trajectory_schema(4), check_metadata=False)
    new = new_t.to_pandas()
    np.testing.assert_allclose(new.alt_km, old.alt_m / 1000, rtol=1e-15)
    for was, now in sch.RENAMES["trajectories"].items():
        if was != "alt_m":
            np.testing.assert_array_equal(new[now], old[was])
    assert "alt_m" not in new and "g_load" not in new


def test_migrate_refuses_newer_versions_and_unknown_columns():
    runs = _v1("runs")
    with pytest.raises(sch.SchemaError, match="newer than this code"):
        sch.migrate(runs, "runs", "3")
    with pytest.raises(sch.SchemaError, match="not one this code knows"):
        sch.migrate(runs, "runs", "x")
    extra = runs.append_column("from_the_future", pa.array([1.0] * runs.num_rows))
    with pytest.raises(sch.SchemaError, match="from_the_future"):
        sch.migrate(extra, "runs", "1")
    current = sch.migrate(runs, "runs", "1")
    with pytest.raises(sch.SchemaError, match="from_the_future"):
        sch.migrate(current.append_column("from_the_future", pa.nulls(4, pa.float64())),
                    "runs", sch.SCHEMA_VERSION)
    with pytest.raises(ValueError, match="kind"):
        sch.migrate(runs, "nodes", "1")
    # a table of the current version comes back unchanged
    assert sch.migrate(current, "runs", "2").equals(current)
    # history tables have the runs layout
    assert sch.migrate(runs, "history", "1").equals(current)


# ---------------------------------------------------------------- failed rows, reasons

def failing_solve(params, warm=None, *, cache=None):
    """Closed-form results; Δi 6 fails with a best iterate, Δi 8 raises."""
    out = closed_form_solve(params, warm, cache=cache)
    if params["delta_i_target_deg"] == 6:
        out.run.update(status="failed", solver_status="Maximum_Iterations_Exceeded",
                       message="no convergence", delta_i_deg=5.1)
        out.warm = None
    if params["delta_i_target_deg"] == 8:
        raise RuntimeError("stand-in crash")
    return out


failing_solve.warm_from_trajectory = closed_form_solve.warm_from_trajectory


def _tiny(tmp_path, grid="[2, 4, 6, 8]"):
    path = tmp_path / "tiny.toml"
    path.write_text(f'name = "tiny"\n[vehicle]\nn_arms = 4\n[solver]\nn_intervals = 10\n'
                    f"[grid]\ndelta_i_target_deg = {grid}\n", encoding="utf-8")
    return load_study(path)


def test_failed_rows_have_null_results_a_reason_and_the_best_iterate(tmp_path):
    study = _tiny(tmp_path)
    run_study(study, tmp_path / "store", executor="serial", solver=failing_solve)
    runs = Store(tmp_path / "store").read_runs("tiny").set_index("delta_i_target_deg")
    assert (runs.status == "failed").sum() == 2
    for di in (6.0, 8.0):
        assert runs.loc[di, list(sch.RESULT_FIELDS)].isna().all(), di
        assert runs.loc[di, "null_reason"].startswith("all results: job failed (")
    assert runs.loc[6.0, "best_iterate_delta_i_deg"] == 5.1
    assert runs.loc[6.0, "best_iterate_peak_heat_rate_w_cm2"] == 100.0
    assert math.isnan(runs.loc[8.0, "best_iterate_delta_i_deg"])
    assert "RuntimeError: stand-in crash" in runs.loc[8.0, "null_reason"]
    ok = runs[runs.status == "ok"]
    assert ok[[c for c in sch.BEST_ITERATE]].isna().all().all()
    # every null result of every row is named in its reason
    for _, row in runs.iterrows():
        nulls = [c for c in sch.RESULT_FIELDS if pd.isna(row[c])]
        if row.status == "ok":
            assert all(c in row.null_reason for c in nulls)
    # provenance
    assert (runs.study_hash == hashlib.sha256((tmp_path / "tiny.toml").read_bytes())
            .hexdigest()).all()
    versions = json.loads(runs.versions_json.iloc[0])
    assert set(versions) >= {"tradespace", "casadi", "ipopt", "numpy"}
    assert versions["ipopt"][0].isdigit()


def test_null_reason_names_each_cause():
    row = {"status": "ok", **{c: 1.0 for c in sch.RESULT_FIELDS}}
    assert sch.null_reason(row) is None
    row.update(dv_mission_mps=math.nan, savings_mission_pct=None, mass_arms_kg=None)
    text = sch.null_reason(row, {"dv_mission_mps": "conic", "savings_mission_pct": "conic"})
    assert text == ("dv_mission_mps, savings_mission_pct: conic; mass_arms_kg: mass_model is "
                    "fixed (not sized)")
    assert "not reported by the solver" in sch.null_reason(dict(row, mass_model="sized"))


def test_choice_columns_are_dictionaries_and_queries_still_compare_strings(tmp_path):
    study = _tiny(tmp_path, "[2, 4]")
    run_study(study, tmp_path / "store", executor="serial", solver=closed_form_solve)
    (path,) = (tmp_path / "store" / "tiny" / "runs").glob("*.parquet")
    schema = pq.read_schema(path)
    assert schema.metadata[b"tradespace.schema_version"] == b"2"
    for name in ("status", "solver_status", "mode", "objective"):
        assert schema.field(name).type == pa.dictionary(pa.int32(), pa.string()), name
    runs = pd.read_parquet(tmp_path / "store" / "tiny" / "runs")
    assert isinstance(runs.status.dtype, pd.CategoricalDtype)
    assert (runs.status == "ok").all()
    res = CliRunner().invoke(app, ["query", str(tmp_path / "tiny.toml"), "--store",
                                   str(tmp_path / "store"), "--where", "status = 'ok'"])
    assert res.exit_code == 0 and res.output.count(" ok ") == 2, res.output


@pytest.mark.parametrize("option, value, old, new", [
    ("--where", "max_g > 1", "max_g", "peak_load_factor_g"),
    ("--sort", "peak_heat_w_cm2 DESC", "peak_heat_w_cm2", "peak_heat_rate_w_cm2"),
    ("--columns", "key,max_q_kpa", "max_q_kpa", "peak_dynamic_pressure_kpa"),
])
def test_old_column_names_in_query_are_an_error_naming_the_new_one(tmp_path, option, value,
                                                                   old, new):
    study = _tiny(tmp_path, "[2]")
    res = CliRunner().invoke(app, ["query", str(tmp_path / "tiny.toml"), "--store",
                                   str(tmp_path), option, value])
    assert study.name == "tiny" and res.exit_code == 2
    assert f"'{old}' is now '{new}'" in res.output
    # a quoted string literal is not a column
    assert sch.renamed_columns_in("message = 'max_g'") == []


# ---------------------------------------------------------------- modelling options

def test_modelling_options_at_their_defaults_change_no_key():
    base = "name = 's'\n[mission]\ndelta_i_target_deg = 10\n[vehicle]\n"
    plain = loads_study(base).jobs[0]
    explicit = loads_study(base + 'nose_drag = true\ncp_max = 2.0\npressure_rule = '
                           '"newtonian"\nheating_constant = "paper"\n').jobs[0]
    assert explicit.key == plain.key == job_key(plain.params)
    other = loads_study(base + "nose_drag = false\ncp_max = 1.83937\npressure_rule = "
                        '"paper_literal"\nheating_constant = "sutton_graves_1971"\n').jobs[0]
    assert other.key != plain.key
    v = JobConfig.from_params(other.params).problem
    assert (v.vehicle.nose, v.vehicle.cp_max, v.vehicle.pressure_rule) == (
        False, 1.83937, "paper_literal")
    assert v.heat_scale == pytest.approx(1.7415 / 1.83, rel=1e-12)
    limited = JobConfig.from_params(dict(other.params, max_heat_rate_w_cm2=100.0)).problem
    assert limited.nlp_limits().heat_rate_w_cm2 == pytest.approx(100.0 / v.heat_scale,
                                                                  rel=1e-15)
    d = JobConfig.from_params(plain.params).problem
    assert (d.vehicle.nose, d.vehicle.cp_max, d.vehicle.pressure_rule, d.heat_scale) == (
        True, 2.0, "newtonian", 1.0)


def test_a_study_built_from_text_has_the_hash_of_its_parsed_table():
    a = loads_study("name = 's'\n[mission]\ndelta_i_target_deg = 10\n")
    b = loads_study("name='s'\n\n[mission]\ndelta_i_target_deg=10   # same table\n")
    assert len(a.source_hash) == 64 and a.source_hash == b.source_hash


# ---------------------------------------------------------------- real solves

@pytest.fixture(scope="module")
def scratch():
    return {DICT_KEY: BuildCache()}


def test_case2_stored_peaks_are_never_below_a_stored_node(scratch):
    """Case 2 at Δi = 28.5° (studies/paper_case2.toml, single start), through the job
    solver: every stored peak ≥ the largest stored node value of its quantity."""
    params = dict(load_study(ROOT / "studies" / "paper_case2.toml").jobs[0].params)
    assert params["delta_i_target_deg"] == 28.5
    out = solve_job(dict(params, multistart=False), cache=scratch)
    assert out.run["status"] == "ok", out.run["message"]
    for peak, node in (("peak_load_factor_g", "load_factor_g"),
                       ("peak_heat_rate_w_cm2", "heat_rate_w_cm2"),
                       ("peak_dynamic_pressure_kpa", "dynamic_pressure_kpa")):
        assert out.run[peak] >= np.nanmax(out.trajectory[node]), peak


def test_an_undefined_mission_budget_says_why(tmp_path, scratch):
    """Case 1 at Δi = 1°: the entry conic's apoapsis is below the 500 km parking orbit,
    so the mission budget is null, and null_reason says so."""
    s = loads_study('name = "m"\n[mission]\nmode = "max_ld"\ndelta_i_target_deg = 1\n'
                    "[solver]\nmax_wall_s = 60\n", "m.toml")

    def solver(params, warm=None, *, cache=None):
        return solve_job(params, warm, cache=scratch)

    assert run_study(s, tmp_path, executor="serial", solver=solver).ok == 1
    row = Store(tmp_path).read_runs("m").iloc[0]
    assert pd.isna(row.dv_mission_mps) and pd.isna(row.savings_mission_pct)
    assert ("dv_mission_mps, savings_mission_pct: entry conic apoapsis" in row.null_reason
            and "below the parking orbit 500.0 km" in row.null_reason)
    options = json.loads(row.solver_options_json)
    assert options["n_intervals"] == 50 and options["ipopt"]["tol"] == 1e-8
    assert options["ipopt"]["max_iter"] == 1000 and options["substeps"] == 1


def test_a_schema_1_store_is_migrated_when_opened_for_writing(tmp_path):
    """The store written by schema 1 (plain part files) is read migrated, and a run on it
    converts it: plain pandas then reads schema-2 files with the v1 values renamed."""
    import shutil

    store_dir = tmp_path / "store"
    shutil.copytree(V1, store_dir)
    store = Store(store_dir)
    before = store.read_runs("tiny_v1").set_index("key")
    assert len(before) == 4 and "peak_load_factor_g" in before and "max_g" not in before
    old = _v1("runs").to_pandas().set_index("key")
    study = load_study(V1 / "tiny.toml")
    summary = run_study(study, store, executor="serial", solver=closed_form_solve,
                        retry_failed=True)
    assert (summary.already_ok, summary.retried_failed, summary.ok) == (2, 2, 2)
    runs = pd.read_parquet(store_dir / "tiny_v1" / "runs").set_index("key")
    assert runs.index.is_unique and len(runs) == 4 and "max_g" not in runs
    for f in (store_dir / "tiny_v1" / "runs").glob("*.parquet"):
        assert pq.read_schema(f).metadata[b"tradespace.schema_version"] == b"2"
    kept = old[old.status == "ok"].index
    np.testing.assert_array_equal(runs.loc[kept, "peak_load_factor_g"],
                                  old.loc[kept, "max_g"])
    traj = pd.read_parquet(store_dir / "tiny_v1" / "trajectories")
    old_traj = _v1("trajectories").to_pandas()
    k = kept[0]
    np.testing.assert_allclose(
        traj[traj.key == k].sort_values("node").alt_km.to_numpy(),
        old_traj[old_traj.key == k].sort_values("node").alt_m.to_numpy() / 1000.0)
    # the failed rows moved to history keep their schema-1 values, migrated
    h = pd.read_parquet(store_dir / "tiny_v1" / "history")
    assert set(h.key) == set(old[old.status == "failed"].index)
    assert h.best_iterate_delta_i_deg.max() == 5.1
