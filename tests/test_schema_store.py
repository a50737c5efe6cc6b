"""Schema registry, generated docs, and the Parquet store's guarantees: atomic files,
one row per key (also after simulated crashes), orphan trajectories, direct reads by
pandas and DuckDB, and read speed."""

from __future__ import annotations

import datetime as dt
import json
import os
import time

import duckdb
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tradespace.store import (
    QueryError,
    Store,
    StoreLocked,
    format_run,
    part_name,
    query_runs,
    rows_to_table,
    write_parquet_atomic,
)
from tradespace.store import schema as sch

UNIT_SUFFIXES = {"_deg": "deg", "_m": "m", "_km": "km", "_kg": "kg", "_mps": "m/s", "_s": "s",
                 "_kpa": "kPa", "_w_cm2": "W/cm^2", "_kj_cm2": "kJ/cm^2", "_pct": "%",
                 "_g": "g", "_deg_s": "deg/s", "_kg_m3": "kg/m^3"}
NO_SUFFIX_WITH_UNIT = {"load_factor_g"}  # the contract's name for the load factor [g]


# ---------------------------------------------------------------- registry

@pytest.mark.parametrize("columns", [sch.RUNS_COLUMNS, sch.trajectory_columns(12)],
                         ids=["runs", "trajectories"])
def test_registry_names_carry_units(columns):
    names = [c.name for c in columns]
    assert len(names) == len(set(names))
    for c in columns:
        assert c.description and c.group in sch.GROUPS
        suffix = next((s for s in sorted(UNIT_SUFFIXES, key=len, reverse=True)
                       if c.name.endswith(s)), None)
        if suffix and c.type == pa.float64():
            assert c.unit == UNIT_SUFFIXES[suffix], c.name
        elif c.unit:
            assert c.name in NO_SUFFIX_WITH_UNIT, f"{c.name} has a unit but no unit suffix"


def test_contract_columns_present():
    runs = {c.name for c in sch.RUNS_COLUMNS}
    design = {"delta_i_target_deg", "heading_target_deg", "n_arms", "arm_length_m",
              "nose_radius_m", "mass_kg", "mid_alt_min_km", "mid_alt_max_km", "mode", "key",
              "status", "solver_status", "iterations", "solve_s", "warm_start_from",
              "delta_i_deg", "dv_deorbit_mps", "dv_recirc_mps", "dv_total_mps",
              "dv_plane_change_mps", "plane_change_alt_km", "savings_pct", "dv_mission_mps",
              "peak_dynamic_pressure_kpa", "peak_load_factor_g", "peak_heat_rate_w_cm2", "heat_load_kj_cm2", "duration_s",
              "min_alt_km", "code_version", "model_version", "started_at", "finished_at"}
    assert design <= runs
    traj = sch.trajectory_schema(8).names
    assert traj[:11] == ["key", "node", "t_s", "alt_km", "lon_deg", "lat_deg", "speed_mps",
                         "fpa_deg", "heading_deg", "alpha_deg", "bank_deg"]
    assert traj[11:19] == [f"arm{j}_deg" for j in range(1, 9)]
    assert traj[19:] == ["dynamic_pressure_kpa", "heat_rate_w_cm2", "load_factor_g",
                         "density_kg_m3"]


def test_field_metadata():
    f = sch.runs_schema().field("peak_heat_rate_w_cm2")
    assert f.metadata[b"unit"] == b"W/cm^2" and b"Sutton" in f.metadata[b"description"]
    assert sch.runs_schema().metadata[b"tradespace.table"] == b"runs"


# ---------------------------------------------------------------- helpers

def _row(key: str, status: str = "ok", dv: float = 100.0, t: float | None = None, **kw):
    t = time.time() if t is None else t
    row = dict(key=key, study="s", status=status, solver_status="Solve_Succeeded",
               message="", n_arms=8, delta_i_target_deg=5.0, dv_total_mps=dv,
               finished_at=dt.datetime.fromtimestamp(t, dt.timezone.utc))
    row.update(kw)
    return row


def _traj(n_arms: int = 8, n: int = 11) -> dict:
    tr = {"node": np.arange(n), "t_s": np.linspace(0, 100, n), "alt_km": np.full(n, 80.0),
          "alpha_deg": np.append(np.full(n - 1, 9.0), np.nan)}
    for j in range(1, n_arms + 1):
        tr[f"arm{j}_deg"] = np.append(np.full(n - 1, 18.0), np.nan)
    return tr


def _fill(store: Store, study: str, keys, traj=True, **kw):
    with store.open(study) as w:
        for k in keys:
            w.write(_row(k, **kw), _traj() if traj else None)


# ---------------------------------------------------------------- reading directly

def test_pandas_and_duckdb_read_the_store_directly(tmp_path):
    store = Store(tmp_path)
    _fill(store, "s", [f"k{i}" for i in range(5)], dv=float("nan"), status="failed")
    runs_dir = tmp_path / "s" / "runs"
    df = pd.read_parquet(runs_dir)
    assert len(df) == 5 and list(df.columns) == sch.runs_schema().names
    assert df.dv_total_mps.isna().all()
    assert df.n_arms.dtype == np.int32
    # NaN is stored as null, so SQL comparisons exclude failed rows
    con = duckdb.connect()
    n = con.execute(f"SELECT count(*) FROM read_parquet('{runs_dir}/*.parquet') "
                    "WHERE dv_total_mps IS NULL").fetchone()[0]
    assert n == 5
    tr = pd.read_parquet(tmp_path / "s" / "trajectories")
    assert len(tr) == 5 * 11 and tr.alpha_deg.isna().sum() == 5
    nodes = con.execute(f"SELECT key, count(*) FROM read_parquet('{tmp_path}/s/trajectories/"
                        "*.parquet') GROUP BY key").fetchall()
    assert sorted(c for _, c in nodes) == [11] * 5
    # units travel with the files
    f = pq.read_schema(next(runs_dir.glob("*.parquet"))).field("dv_total_mps")
    assert f.metadata[b"unit"] == b"m/s"


def test_empty_study_reads_with_all_columns(tmp_path):
    Store(tmp_path).open("s").close()
    assert list(pd.read_parquet(tmp_path / "s" / "runs").columns) == sch.runs_schema().names
    assert len(pd.read_parquet(tmp_path / "s" / "trajectories").columns) == 11 + 8 + 4


def test_batches_and_tiers_bound_the_files(tmp_path):
    store = Store(tmp_path)
    _fill(store, "s", [f"k{i}" for i in range(20)])          # one batch: one file each
    assert len(list((tmp_path / "s" / "runs").glob("*.parquet"))) == 1
    assert len(list((tmp_path / "s" / "trajectories").glob("*.parquet"))) == 1
    with store.open("s", batch_rows=5, fanout=4, merge_s=0) as w:     # merge when full
        for i in range(100):
            w.write(_row(f"n{i}"), _traj())
            w.maybe_compact()
            assert len(store.live_files("s", "runs")) <= 1 + 3 * 3   # < fanout per level
        assert 1 < len(store.live_files("s", "runs"))
    df = pd.read_parquet(tmp_path / "s" / "runs")
    assert len(df) == 120 and df.key.is_unique
    assert pd.read_parquet(tmp_path / "s" / "trajectories").groupby("key").size().eq(11).all()


def test_a_batch_is_written_on_an_exception(tmp_path):
    store = Store(tmp_path)
    with pytest.raises(KeyboardInterrupt), store.open("s") as w:
        w.write(_row("a"), _traj())
        raise KeyboardInterrupt
    assert pd.read_parquet(tmp_path / "s" / "runs").key.tolist() == ["a"]


def test_read_10000_runs(tmp_path):
    """10 000 rows in one compacted file read back whole (how long the read takes is
    measured by benchmarks/bench_pipeline.py, read_10000; not a pass/fail limit here)."""
    store = Store(tmp_path, durable=False)
    rows = [_row(f"{i:016x}", dv=float(i), iterations=i % 50, solve_s=0.3) for i in range(10000)]
    d = tmp_path / "big" / "runs"
    d.mkdir(parents=True)
    write_parquet_atomic(rows_to_table(rows), d, part_name("c"))
    with store.open("big"):
        pass
    df = store.read_runs("big")
    assert len(df) == 10000 and df.key.is_unique
    by_key = df.set_index("key")
    assert by_key.loc[f"{1234:016x}", "dv_total_mps"] == 1234.0
    assert by_key.loc[f"{9999:016x}", "iterations"] == 9999 % 50
    assert df.dv_total_mps.sum() == sum(range(10000))


# ---------------------------------------------------------------- crash safety

def test_temp_files_are_invisible_and_removed(tmp_path):
    store = Store(tmp_path)
    _fill(store, "s", ["a", "b"])
    d = tmp_path / "s" / "runs"
    (d / ".00000-p-1-dead.parquet.abc.tmp").write_bytes(b"half a file")
    assert len(pd.read_parquet(d)) == 2
    con = duckdb.connect()
    assert con.execute(f"SELECT count(*) FROM read_parquet('{d}/*.parquet')").fetchone()[0] == 2
    with store.open("s") as w:
        assert w.last_repair["temp_files"] == 1
    assert not list(d.glob(".*"))


def test_crash_during_compaction_is_repaired(tmp_path):
    """A compacted file renamed into place before the files it replaces were deleted."""
    store = Store(tmp_path)
    d = tmp_path / "s" / "runs"
    d.mkdir(parents=True)
    parts = []
    for k in ("a", "b", "c"):
        parts.append(write_parquet_atomic(rows_to_table([_row(k)]), d, part_name("p")).name)
    merged = rows_to_table([_row(k) for k in ("a", "b", "c")])
    meta = dict(merged.schema.metadata)
    meta[b"tradespace.replaces"] = json.dumps(parts).encode()
    write_parquet_atomic(merged.replace_schema_metadata(meta), d, part_name("c"))
    assert len(pd.read_parquet(d)) == 6                 # what a crash would leave on disk
    assert sorted(store.read_runs("s").key) == ["a", "b", "c"]   # our readers cope
    with store.open("s") as w:
        assert w.last_repair["replaced_files"] == 3
    assert sorted(pd.read_parquet(d).key) == ["a", "b", "c"]    # and repair fixes the files


def test_orphan_trajectories_are_removed(tmp_path):
    store = Store(tmp_path)
    _fill(store, "s", ["a"])
    # a job killed between its trajectory write and its runs row
    td = tmp_path / "s" / "trajectories"
    from tradespace.store import trajectory_table
    write_parquet_atomic(trajectory_table("orphan", _traj(), sch.trajectory_schema(8)), td,
                         part_name("p"))
    assert set(store.read_trajectories("s").key) == {"a"}   # readers drop orphans
    with store.open("s") as w:
        assert w.last_repair["orphan_trajectories"] == 1
        w.write(_row("orphan"), _traj())                      # the job re-runs
    tr = pd.read_parquet(td)
    assert tr.groupby("key").size().to_dict() == {"a": 11, "orphan": 11}


def test_supersede_moves_failed_rows_to_history(tmp_path):
    store = Store(tmp_path)
    _fill(store, "s", ["a", "b"], status="failed", dv=float("nan"))
    with store.open("s") as w:
        assert w.supersede(["a"]) == 1
        assert sorted(w.status_by_key()) == ["b"]
        w.write(_row("a", status="ok"), _traj())
    runs = pd.read_parquet(tmp_path / "s" / "runs")
    assert runs.set_index("key").status.to_dict() == {"a": "ok", "b": "failed"}
    assert pd.read_parquet(tmp_path / "s" / "history").key.tolist() == ["a"]
    assert pd.read_parquet(tmp_path / "s" / "trajectories").groupby("key").size().to_dict() \
        == {"a": 11, "b": 11}


def test_later_row_wins_and_compaction_dedupes(tmp_path):
    store = Store(tmp_path)
    t = time.time()
    with store.open("s") as w:
        w.write(_row("a", status="failed", t=t))
        w.write(_row("a", status="ok", t=t + 1))
        assert store.read_runs("s").empty      # buffered: a batch is written when due
        w.flush()
        assert store.read_runs("s").status.tolist() == ["ok"]
    assert pd.read_parquet(tmp_path / "s" / "runs").status.tolist() == ["ok"]


def test_single_writer_lock(tmp_path):
    store = Store(tmp_path)
    w = store.open("s")
    with pytest.raises(StoreLocked, match=f"pid {os.getpid()}"):
        store.open("s")
    w.close()
    store.open("s").close()


def test_trajectory_schema_widens_when_a_study_gains_arms(tmp_path):
    store = Store(tmp_path)
    _fill(store, "s", ["a"])
    with store.open("s", n_arm_columns=12) as w:
        w.write(_row("b", n_arms=12), _traj(12))
    files = list((tmp_path / "s" / "trajectories").glob("*.parquet"))
    assert all("arm12_deg" in pq.read_schema(f).names for f in files)  # narrower rewritten
    tr = pd.read_parquet(tmp_path / "s" / "trajectories")
    assert "arm12_deg" in tr and tr[tr.key == "a"].arm12_deg.isna().all()
    assert tr[tr.key == "b"].arm12_deg.notna().sum() == 10


def test_trajectory_wider_than_store_is_rejected(tmp_path):
    with Store(tmp_path).open("s", n_arm_columns=8) as w, pytest.raises(ValueError):
        w.write(_row("a"), _traj(10))


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ops=st.lists(st.one_of(st.tuples(st.just("w"), st.sampled_from("abcde")),
                              st.tuples(st.just("c"), st.booleans()),
                              st.tuples(st.just("reopen"), st.none())), max_size=25))
def test_one_row_per_key_whatever_the_sequence(tmp_path_factory, ops):
    root = tmp_path_factory.mktemp("h")
    store = Store(root, durable=False)
    w = store.open("s")
    last, t = {}, 1e9
    for op, arg in ops:
        if op == "w":
            t += 1
            w.write(_row(arg, dv=t, t=t), _traj())
            last[arg] = t
            w.maybe_compact()
        elif op == "c":
            w.compact(full=arg)
        else:
            w.close()
            w = store.open("s")
    w.flush()                                  # readers see written batches only
    got = store.read_runs("s").set_index("key").dv_total_mps.to_dict()
    assert got == last
    w.close()
    df = pd.read_parquet(root / "s" / "runs")
    assert df.set_index("key").dv_total_mps.to_dict() == last and df.key.is_unique
    tr = pd.read_parquet(root / "s" / "trajectories")
    assert all(n == 11 for n in tr.groupby("key").size()) and set(tr.key) == set(last)


@pytest.mark.parametrize("full", [True, False])
def test_a_key_written_again_keeps_only_its_latest_trajectory(tmp_path, full):
    """Found by the property test above: the runs merge kept the latest row of a key
    written in two sessions, and the trajectory merge kept both copies of its nodes."""
    store = Store(tmp_path, durable=False)
    for alt, dv in ((80.0, 1.0), (95.0, 2.0)):
        with store.open("s") as w:
            tr = _traj()
            tr["alt_km"] = np.full(11, alt)
            w.write(_row("a", dv=dv, t=1e9 + dv), tr)
            w.write(_row(f"b{alt:g}", dv=dv), _traj())
            w.compact(full=full)
    runs = pd.read_parquet(tmp_path / "s" / "runs")
    assert runs.key.is_unique and runs.set_index("key").dv_total_mps["a"] == 2.0
    tr = pd.read_parquet(tmp_path / "s" / "trajectories")
    a = tr[tr.key == "a"]
    assert len(a) == 11 and (a.alt_km == 95.0).all()


# ---------------------------------------------------------------- queries

def test_query_runs(tmp_path):
    store = Store(tmp_path)
    with store.open("s") as w:
        for i in range(6):
            w.write(_row(f"k{i}", dv=100.0 * i, status="ok" if i % 2 else "failed"))
    df = query_runs(store, "s", where="status = 'ok' AND dv_total_mps > 150",
                    columns=["key", "dv_total_mps"], order_by="dv_total_mps DESC")
    assert df.key.tolist() == ["k5", "k3"] and list(df.columns) == ["key", "dv_total_mps"]
    assert len(query_runs(store, "s", keys=["k1", "k2"])) == 2
    with pytest.raises(QueryError, match="did you mean 'dv_total_mps'"):
        query_runs(store, "s", columns=["dv_total"])
    with pytest.raises(QueryError, match="invalid query"):
        query_runs(store, "s", where="no_such_column > 1")


def test_format_run_has_units(tmp_path):
    text = format_run("s", _row("k", dv=1234.5, peak_heat_rate_w_cm2=210.0), 11)
    assert "dv_total_mps" in text and "1234.5 m/s" in text and "210 W/cm^2" in text
    assert "trajectory: 11 nodes" in text
