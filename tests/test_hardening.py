"""Hardening: a sandboxed and bounded query, bounded and lazily expanded grids, bounded
study files, output files that are never clobbered and written atomically, every fault
a one-line message with a documented exit code, and the CLI conventions.

Stores are small and solved with the closed-form stand-in solver. Faults that need the
operating system (a full disk, a read-only file system) are simulated by patching the
store's ``open``; ``test_real_mounts`` repeats them on a real tmpfs when the tests run
as root and may mount.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import duckdb
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from tradespace.cli import app
from tradespace.pipeline.run import run_study
from tradespace.pipeline.scheduler import Scheduler
from tradespace.pipeline.standin import closed_form_solve
from tradespace.pipeline.status import plan_text, study_status
from tradespace.store import QueryError, run_select, sandboxed_duckdb
from tradespace.store import files as store_files
from tradespace.store import writer as store_writer
from tradespace.store.query import QUERY_TIMEOUT_S
from tradespace.study import (
    DESIGN_DIM,
    TOP_LEVEL,
    WARM_INCOMPATIBLE_AXES,
    GridNeighbours,
    StudyError,
    load_study,
    loads_study,
    parse_study,
)
from tradespace.study import jobs as study_mod
from tradespace.study.parameters import PARAMS
from tradespace.study.studyfile import MAX_KEY_PARTS, MAX_STUDY_BYTES

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
CLOSED_FORM = "tradespace.pipeline.standin:closed_form_solve"
runner = CliRunner()

GRID = "delta_i_target_deg = [1, 2, 3]\nn_arms = [6, 8]"
SECRET = "TOPSECRET-7f3a"


def failing_solve(params, warm=None, *, cache=None):
    """The closed-form stand-in, failing for Δi ≥ 3°."""
    res = closed_form_solve(params, warm, cache=cache)
    if params["delta_i_target_deg"] >= 3:
        res = dataclasses.replace(res, run=dict(res.run, status="failed",
                                                message="too far (test)"))
    return res


LONG_MESSAGE = ("IPOPT restoration phase failed after 312 iterations: the constraint "
                "violation stayed at 3.2e-2 because the heading constraint and the "
                "heat-rate limit cannot both be met near the lower altitude band; try a "
                "wider band or a looser heat-rate limit")


def long_message_solve(params, warm=None, *, cache=None):
    """The closed-form stand-in, failing with a long message for Δi ≥ 2°."""
    res = closed_form_solve(params, warm, cache=cache)
    if params["delta_i_target_deg"] >= 2:
        res = dataclasses.replace(res, run=dict(res.run, status="failed",
                                                solver_status="Restoration_Failed",
                                                message=LONG_MESSAGE))
    return res


def write_study(directory: Path, grid: str = GRID, name: str = "mini") -> Path:
    f = directory / f"{name}.toml"
    f.write_text(f'name = "{name}"\n[solver]\nn_intervals = 10\nmax_wall_s = 5\n'
                 f"[grid]\n{grid}\n")
    return f


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def one_line_error(res, code: int, *needles: str) -> str:
    """Assert exit ``code`` and one error line (no traceback) containing ``needles``."""
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output, res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, res.output
    for n in needles:
        assert n in errors[0], res.output
    return errors[0]


def make_store(directory: Path, grid: str = GRID, name: str = "mini") -> tuple[Path, Path]:
    f = write_study(directory, grid, name)
    store = directory / "store"
    run_study(load_study(f), store, executor="serial", solver=closed_form_solve)
    return f, store


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """A solved 6-job study (read-only use) and a secret file next to it."""
    d = tmp_path_factory.mktemp("solved")
    f, store = make_store(d)
    (d / "secret.txt").write_text(f"{SECRET}:x:0:0\n")
    return f, store, d / "secret.txt"


@pytest.fixture
def fresh(tmp_path):
    """A solved 6-job study that the test may damage."""
    return make_store(tmp_path)


# ---------------------------------------------------------------- sandboxed query

#: Table functions that read files (plus every such function this DuckDB lists).
FILE_FUNCTIONS = sorted({
    "read_csv", "read_csv_auto", "read_text", "read_blob", "read_json", "read_json_auto",
    "read_ndjson", "read_ndjson_auto", "read_json_objects", "read_ndjson_objects",
    "read_parquet", "parquet_scan", "parquet_metadata", "parquet_schema",
    "parquet_file_metadata", "parquet_kv_metadata", "glob", "sniff_csv", "read_duckdb",
    *(r[0] for r in duckdb.connect().execute(
        "SELECT DISTINCT function_name FROM duckdb_functions() WHERE function_type = "
        "'table' AND regexp_matches(function_name, 'read|parquet|csv|json|glob|sniff|text"
        "|blob|scan')").fetchall())} - {"arrow_scan", "arrow_scan_dumb", "pandas_scan",
                                        "python_arrow_scan", "seq_scan"})


@pytest.mark.parametrize("fn", FILE_FUNCTIONS)
def test_file_functions_refused(solved, fn, tmp_path, monkeypatch):
    f, store, secret = solved
    monkeypatch.chdir(tmp_path)
    for where in (f"1=0 UNION ALL SELECT * FROM {fn}('{secret}')",
                  f"key IN (SELECT * FROM {fn}('{secret}'))",
                  f"EXISTS (FROM {fn}('{secret}'))"):
        res = invoke("query", f, "--store", store, "--where", where, "--columns", "key")
        one_line_error(res, 2)
        assert SECRET not in res.output
    # the sandbox alone (without the filter's keyword check) refuses the file too
    con = sandboxed_duckdb({"runs": pa.table({"key": ["a"]})})
    try:
        with pytest.raises(QueryError) as err:
            run_select(con, f"SELECT * FROM {fn}('{secret}')")
        assert SECRET not in str(err.value)
    finally:
        con.close()
    assert list(tmp_path.iterdir()) == []


ATTACKS = {
    "where": [
        "1=1; COPY (SELECT 'x' AS x) TO 'f.csv'",
        "1=1); COPY (SELECT 'x' AS x) TO 'f.csv'; SELECT (1",
        "1=1; ATTACH 'evil.db' AS evil",
        "1=1; INSTALL httpfs",
        "1=1; LOAD httpfs",
        "1=1; SET enable_external_access = true",
        "1=1; PRAGMA enable_profiling",
        "1=1; CREATE TABLE t AS SELECT 1",
        "status = 'ok'; SELECT 1",
        "key IN (SELECT key FROM runs)",
        "key IN (FROM runs SELECT key)",
        "key IN (TABLE runs)",
        "1=1 --",
        "1=1 /* c */",
        "EXISTS (SELECT * FROM duckdb_settings())",
        "1=0 UNION ALL SELECT current_setting('home_directory')",
    ],
    "sort": [
        "1; COPY (SELECT 1) TO 'g.csv' --",
        "key; ATTACH 'evil.db'",
        "(SELECT 1)",
        "read_text('f')",
        "key DESC, 1",
        "no_such_column",
        'key" FROM read_text(\'f\') --',
    ],
    "columns": [
        "key, (SELECT 1)",
        'key" FROM read_text(\'f\') --',
        "*",
        "no_such_column",
    ],
}


@pytest.mark.parametrize(("option", "text"), [(o, t) for o, ts in ATTACKS.items()
                                              for t in ts])
def test_query_attacks_refused(solved, option, text, tmp_path, monkeypatch):
    f, store, _ = solved
    monkeypatch.chdir(tmp_path)
    res = invoke("query", f, "--store", store, f"--{option}", text)
    one_line_error(res, 2)
    assert list(tmp_path.iterdir()) == [], "an attack created a file"


def test_sandbox_statements_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    con = sandboxed_duckdb({"runs": pa.table({"key": ["a", "b"]})})
    try:
        for sql in ("COPY (SELECT 1) TO 'x.csv'", "ATTACH 'x.db'", "INSTALL httpfs",
                    "SET enable_external_access = true", "PRAGMA version",
                    "SELECT 1; SELECT 2", "CREATE TABLE t AS SELECT 1",
                    "SELECT * FROM read_csv('x.csv')", "EXPORT DATABASE 'dump'"):
            with pytest.raises(QueryError):
                run_select(con, sql)
        # the configuration is locked even for direct statements
        with pytest.raises(duckdb.Error):
            con.execute("SET enable_external_access = true")
        with pytest.raises(duckdb.Error):
            con.execute("COPY (SELECT 1) TO 'y.csv'")
        assert run_select(con, "SELECT count(*) AS n FROM runs").n.iloc[0] == 2
    finally:
        con.close()
    assert list(tmp_path.iterdir()) == []


def test_legitimate_queries(solved):
    f, store, _ = solved
    study = load_study(f)
    res = invoke("query", f, "--store", store, "--where",
                 "status = 'ok' AND savings_pct > 30 AND message <> 'a;b -- c'",
                 "--sort", "delta_i_target_deg DESC, n_arms ASC NULLS LAST", "--csv",
                 store.parent / "q.csv")
    assert res.exit_code == 0, res.output
    q = pd.read_csv(store.parent / "q.csv")
    assert len(q) == 6 and list(q.delta_i_target_deg) == [3, 3, 2, 2, 1, 1]
    # default: the study's grid order (the last axis varies fastest)
    res = invoke("query", f, "--store", store, "--csv", store.parent / "g.csv")
    assert res.exit_code == 0
    assert list(pd.read_csv(store.parent / "g.csv").key) == [j.key for j in study.jobs]
    res = invoke("query", f, "--store", store, "--sort", "savings_pct", "--columns",
                 "key,savings_pct")
    assert res.exit_code == 0 and "savings_pct" in res.output
    res = invoke("query", f, "--store", store, "--sort", "savngs_pct")
    one_line_error(res, 2, "did you mean 'savings_pct'")


@pytest.mark.parametrize("where", ["dv_total > 1", '"dv_total" > 1', "runs.dv_total > 1",
                                   "abs(dv_total) > 0 AND status = 'ok'"])
def test_unknown_column_in_the_filter_named(solved, where):
    """A filter naming a column the runs table lacks says so and suggests the closest
    one, as --sort does (not DuckDB's binder message)."""
    f, store, _ = solved
    line = one_line_error(invoke("query", f, "--store", store, "--where", where), 2,
                          "unknown column 'dv_total'", "did you mean 'dv_total_mps'?")
    assert "Binder" not in line


def test_query_time_limit(solved):
    """A filter that would run for 10 minutes (100 s per row) ends at the time limit
    with one line and exit 2."""
    f, store, _ = solved
    t0 = time.monotonic()
    res = invoke("query", f, "--store", store, "--where", "sleep_ms(100000) IS NULL",
                 "--timeout", "1")
    one_line_error(res, 2, "time limit of 1 s", "--timeout")
    assert time.monotonic() - t0 < 300
    assert f"default {QUERY_TIMEOUT_S:g}" in invoke("query", "--help").output


def test_query_memory_limit(solved, tmp_path):
    """A filter building a 1.6 GB list on a 6-row table ends in one line and exit 2,
    and the process never holds the list. The CLI runs under a 4 GB address-space
    limit, so the test cannot exhaust the machine whatever the sandbox does."""
    import resource
    import threading

    f, store, _ = solved

    def at_most_4_gb():
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), str(ROOT)]))
    with open(tmp_path / "err", "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "tradespace.cli", "query", str(f),
                                 "--store", str(store), "--where",
                                 "len(range(200000000)) > 0"], env=env,
                                stdout=subprocess.DEVNULL, stderr=err,
                                preexec_fn=at_most_4_gb)
    watchdog = threading.Timer(300, proc.kill)   # a hang fails the test, not the session
    watchdog.start()
    _, status, usage = os.wait4(proc.pid, 0)
    watchdog.cancel()
    proc.returncode = os.waitstatus_to_exitcode(status)
    text = (tmp_path / "err").read_text()
    assert proc.returncode == 2, text
    assert "Traceback" not in text and text.count("\n") == 1, text
    assert "memory limit of" in text, text
    assert usage.ru_maxrss < 1 << 20, usage.ru_maxrss   # kB: less than 1 GB resident


def test_ctrl_c_interrupts_a_running_query(solved):
    """Ctrl-C during a long query stops it: exit 130 with one line, within seconds
    rather than the 10 minutes the filter would sleep."""
    import signal
    import threading

    f, store, _ = solved
    stop = threading.Event()

    def press_ctrl_c():
        stop.wait(2.0)                     # the query is running by then
        while not stop.is_set():
            os.kill(os.getpid(), signal.SIGINT)
            stop.wait(0.5)

    helper = threading.Thread(target=press_ctrl_c)
    helper.start()
    t0 = time.monotonic()
    try:
        res = invoke("query", f, "--store", store, "--where", "sleep_ms(100000) IS NULL",
                     "--timeout", "1000")
    finally:
        stop.set()
        helper.join()
    one_line_error(res, 130, "interrupted")
    assert time.monotonic() - t0 < 300


# ---------------------------------------------------------------- bounded, lazy grids

def test_huge_grid_refused_with_counts(tmp_path):
    f = tmp_path / "huge.toml"
    f.write_text('name = "huge"\n[grid]\n'
                 "delta_i_target_deg = { start = 1, stop = 25, num = 1000 }\n"
                 "mass_kg = { start = 1000, stop = 1500, num = 1000 }\n"
                 "nose_radius_m = { start = 0.3, stop = 0.7, num = 1000 }\n")
    for cmd in ("run", "status", "query"):
        res = invoke(cmd, f, "--store", tmp_path / "s")
        one_line_error(res, 2, "1000000000 jobs", "delta_i_target_deg 1000",
                       "nose_radius_m 1000", "mass_kg 1000", "--max-jobs")
    assert not (tmp_path / "s").exists()
    small = write_study(tmp_path)
    one_line_error(invoke("status", small, "--store", tmp_path, "--max-jobs", 5), 2,
                   "6 jobs", "at most 5 jobs")
    assert invoke("status", small, "--store", tmp_path, "--max-jobs", 6).exit_code == 0
    with pytest.raises(StudyError, match="at most 1000000 jobs"):
        load_study(f)
    assert load_study(f, max_jobs=None).n_jobs == 10**9   # nothing expanded


def test_large_study_lazy():
    study = loads_study('name = "big"\n[grid]\n'
                        "delta_i_target_deg = { start = 1, stop = 25, num = 100 }\n"
                        "mass_kg = { start = 1000, stop = 1500, num = 100 }\n"
                        "nose_radius_m = { start = 0.3, stop = 0.7, num = 100 }\n")
    assert study.n_jobs == 10**6
    it = study.iter_jobs()
    first = [next(it) for _ in range(3)]
    last = study.job_at(study.n_jobs - 1)
    assert "jobs" not in study.__dict__           # never expanded
    assert [j.index for j in first] == [0, 1, 2] and last.coords == (99, 99, 99)
    assert study.job_at(1).key == first[1].key
    neighbours = GridNeighbours(study)
    assert neighbours.indices(0) == [10000, 100, 1]
    assert neighbours.indices(10101) == [101, 20101, 10001, 10201, 10100, 10102]
    assert "keys" not in neighbours.__dict__      # index arithmetic: no key listed


MULTI = ('name = "multi"\n[grid]\ndelta_i_target_deg = [1, 2, 3, 4]\nn_arms = [6, 8]\n'
         'mode = ["free", "max_ld"]\nmid_alt_band_km = [[50, 60], "none", [60, 70]]\n')


def _neighbours_by_coordinates(study, exclude_axes) -> dict[str, tuple[str, ...]]:
    """The grid-neighbour graph from the expanded jobs' coordinates: the jobs whose
    coordinates differ by 1 on exactly one grid axis, axis by axis, -1 before +1."""
    by_coords = {j.coords: j.key for j in study.jobs}
    out = {}
    for j in study.jobs:
        nbrs = []
        for a, name in enumerate(study.dims):
            if name in exclude_axes or name == DESIGN_DIM:
                continue
            for step in (-1, 1):
                c = list(j.coords)
                c[a] += step
                k = by_coords.get(tuple(c))
                if k is not None:
                    nbrs.append(k)
        out[j.key] = tuple(nbrs)
    return out


def test_lazy_neighbours_and_positions_match_the_expanded_grid():
    study = loads_study(MULTI)
    keys = [j.key for j in study.jobs]
    index = {k: i for i, k in enumerate(keys)}
    for exclude in ((), WARM_INCOMPATIBLE_AXES):
        graph = _neighbours_by_coordinates(study, exclude)
        lazy = GridNeighbours(study, exclude, keys=keys, index=index)
        assert {k: lazy[k] for k in keys} == graph
        assert GridNeighbours(loads_study(MULTI), exclude) == graph   # keys listed lazily
    fresh = loads_study(MULTI)
    assert [j.key for j in fresh.iter_jobs()] == keys and "jobs" not in fresh.__dict__
    assert [fresh.job_at(i).params for i in range(len(keys))] == [j.params for j in
                                                                   study.jobs]
    sched = Scheduler(fresh, keys)
    # the positions the scheduler computes lazily equal those from the expanded jobs
    for j in study.jobs:
        for a, (name, values) in enumerate(study.axes.items()):
            vals = list(values)
            if all(isinstance(v, (int, float)) for v in vals):
                lo, hi = min(vals), max(vals)
                want = (vals[j.coords[a]] - lo) / (hi - lo)
            else:
                want = j.coords[a] / (len(vals) - 1)
            assert sched.pos[j.index, a] == want, name


def test_status_dry_run_and_run_never_expand(tmp_path, monkeypatch):
    f = write_study(tmp_path, "delta_i_target_deg = [1, 2, 3, 4]\nn_arms = [6, 8]")

    def boom(study):
        raise AssertionError("the grid was expanded in full")

    monkeypatch.setattr(study_mod, "expand_grid", boom)
    study = load_study(f)
    store = tmp_path / "store"
    s = run_study(study, store, executor="serial", solver=closed_form_solve)
    assert (s.ok, s.warm) == (8, 6)     # n_arms: one cold start per arm count
    st_ = study_status(study, store)
    assert (st_.ok, st_.pending) == (8, 0)
    assert "would run 0 jobs" in plan_text(study, store)


# ---------------------------------------------------------------- store faults

def _runs_file(store: Path) -> Path:
    return sorted((store / "mini" / "runs").glob("*.parquet"))[-1]


def _damage(kind: str, path: Path) -> None:
    data = path.read_bytes()
    if kind == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif kind == "bitflip":
        b = bytearray(data)
        for i in range(len(b) // 4, len(b) - 16, 97):
            b[i] ^= 0xFF
        path.write_bytes(bytes(b))
    elif kind == "foreign":
        path.unlink()
        pq.write_table(pa.table({"a": [1, 2]}), path.with_name("foreign.parquet"))
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "text":
        path.write_text("not parquet at all\n")


@pytest.mark.parametrize("kind", ["truncated", "bitflip", "foreign", "empty", "text"])
def test_corrupt_store_file_named(fresh, kind):
    f, store = fresh
    bad = _runs_file(store)
    _damage(kind, bad)
    name = "foreign.parquet" if kind == "foreign" else bad.name
    key = pd.read_parquet(store / "mini" / "trajectories").key.iloc[0]
    for args in (("status", f), ("query", f), ("show", key[:6]),
                 ("run", f, "--solver", CLOSED_FORM, "-e", "serial", "--no-progress")):
        res = invoke(*args, "--store", store)
        one_line_error(res, 3, name, "move it out of the store")
    res = invoke("report", f, "--store", store, "--out", store.parent / "rep")
    assert res.exit_code != 0 and "Traceback" not in res.output and name in res.output


def test_corrupt_trajectory_file_named(fresh):
    f, store = fresh
    bad = sorted((store / "mini" / "trajectories").glob("*.parquet"))[-1]
    _damage("truncated", bad)
    key = pd.read_parquet(store / "mini" / "runs").key.iloc[0]
    one_line_error(invoke("show", key, "--store", store, "--trajectory"), 3, bad.name)


class _FakeOpen:
    """The store's ``open``: fail writes with ``err`` after ``allow`` successful ones."""

    def __init__(self, err: int, allow: int = 0):
        self.err, self.allow, self.calls = err, allow, 0

    def __call__(self, file, mode="r", *a, **k):
        if "w" in mode or "a" in mode:
            self.calls += 1
            if self.calls > self.allow:
                raise OSError(self.err, os.strerror(self.err), str(file))
        return open(file, mode, *a, **k)


def patch_open(monkeypatch, fake):
    """Every file the store opens for writing goes through ``fake``."""
    for mod in (store_files, store_writer):
        monkeypatch.setattr(mod, "open", fake, raising=False)


def test_full_disk_then_resume(tmp_path, monkeypatch):
    monkeypatch.setenv("TRADESPACE_STORE_BATCH_ROWS", "1")   # a file per job, as counted
    f = write_study(tmp_path)
    store = tmp_path / "store"
    fake = _FakeOpen(errno.ENOSPC, allow=1 + 2 * 2)     # the lock, then two jobs
    patch_open(monkeypatch, fake)
    res = invoke("run", f, "--store", store, "--solver", CLOSED_FORM, "-e", "serial",
                 "--no-progress")
    one_line_error(res, 3, "No space left on device", "store", "run again")
    monkeypatch.undo()
    res = invoke("run", f, "--store", store, "--solver", CLOSED_FORM, "-e", "serial",
                 "--no-progress")
    assert res.exit_code == 0, res.output
    assert "skipped (already stored): 2 ok" in res.output
    assert len(pd.read_parquet(store / "mini" / "runs")) == 6


def test_read_only_and_permission_denied(fresh, monkeypatch):
    f, store = fresh
    patch_open(monkeypatch, _FakeOpen(errno.EROFS))
    monkeypatch.setattr(Path, "mkdir", lambda *a, **k: (_ for _ in ()).throw(
        OSError(errno.EROFS, "Read-only file system", str(a[0]))))
    run = ("run", f, "--store", store, "--solver", CLOSED_FORM, "-e", "serial",
           "--no-progress")
    res = invoke(*run)                       # nothing to do: only reads
    assert res.exit_code == 0 and "skipped (already stored): 6 ok" in res.output
    assert invoke("status", f, "--store", store).exit_code == 0
    bigger = write_study(store.parent, GRID.replace("[1, 2, 3]", "[1, 2, 3, 4]"))
    one_line_error(invoke("run", bigger, *run[2:]), 3, "Read-only file system",
                   "writable --store")
    patch_open(monkeypatch, _FakeOpen(errno.EACCES))
    monkeypatch.setattr(Path, "mkdir", lambda *a, **k: (_ for _ in ()).throw(
        PermissionError(errno.EACCES, "Permission denied", str(a[0]))))
    one_line_error(invoke("run", bigger, *run[2:]), 3, "Permission denied", "permissions")


def test_unreadable_file_permission(fresh, monkeypatch):
    f, store = fresh
    bad = _runs_file(store)
    real = pq.ParquetFile

    def denied(p, *a, **k):
        if Path(str(p)).name == bad.name:
            raise PermissionError(errno.EACCES, "Permission denied", str(p))
        return real(p, *a, **k)

    monkeypatch.setattr(pq, "ParquetFile", denied)
    _damage("truncated", bad)          # reading fails; the diagnosis meets the denial
    one_line_error(invoke("status", f, "--store", store), 3, bad.name, "Permission denied")


def test_store_path_missing_or_a_file(tmp_path):
    f = write_study(tmp_path)
    missing, afile = tmp_path / "nope", tmp_path / "afile"
    afile.write_text("x")
    for cmd in (("status", f), ("query", f), ("show", "abc")):
        one_line_error(invoke(*cmd, "--store", missing), 3, str(missing), "does not exist")
        one_line_error(invoke(*cmd, "--store", afile), 3, str(afile), "not a directory")
    one_line_error(invoke("run", f, "--store", afile, "--solver", CLOSED_FORM,
                          "--no-progress"), 3, "not a directory")
    assert afile.read_text() == "x"


def test_csv_paths(solved, tmp_path):
    f, store, _ = solved
    one_line_error(invoke("query", f, "--store", store, "--csv", tmp_path / "no" / "x.csv"),
                   2, "does not exist")
    one_line_error(invoke("query", f, "--store", store, "--csv", tmp_path), 2,
                   "is a directory")
    assert invoke("query", f, "--store", store, "--csv", tmp_path / "x.csv").exit_code == 0


def _query_csv(f, store, csv, *more):
    return invoke("query", f, "--store", store, "--csv", csv, *more)


def test_csv_never_overwrites_without_force(solved, tmp_path):
    """An existing file, or a symlink to one elsewhere, is left untouched unless
    --force is given; with it, the file (or the link itself) is replaced."""
    f, store, _ = solved
    old = tmp_path / "old.csv"
    old.write_text("precious\n")
    one_line_error(_query_csv(f, store, old), 2, str(old), "exists", "--force")
    assert old.read_text() == "precious\n"
    outside = tmp_path / "outside.txt"
    outside.write_text("outside\n")
    link = tmp_path / "link.csv"
    link.symlink_to(outside)
    one_line_error(_query_csv(f, store, link), 2, str(link), "--force")
    assert outside.read_text() == "outside\n" and link.is_symlink()
    assert _query_csv(f, store, old, "--force").exit_code == 0
    assert len(pd.read_csv(old)) == 6
    assert _query_csv(f, store, link, "--force").exit_code == 0
    assert outside.read_text() == "outside\n" and not link.is_symlink()
    assert len(pd.read_csv(link)) == 6


def test_csv_never_the_study_file_or_the_store(solved, tmp_path):
    """The study file and any file inside the store are refused even with --force (a
    CSV inside the store would be a foreign file there)."""
    f, store, _ = solved
    text = f.read_text()
    for target in (f, store / "mini" / "runs" / "x.csv", store / "x.csv"):
        one_line_error(_query_csv(f, store, target, "--force"), 2, str(target))
        assert not (target.exists() and target != f)
    link = tmp_path / "to_study.csv"
    link.symlink_to(f)
    one_line_error(_query_csv(f, store, link, "--force"), 2, str(link), "study file")
    assert f.read_text() == text
    assert invoke("status", f, "--store", store).exit_code == 0


def test_csv_name_too_long(solved, tmp_path):
    f, store, _ = solved
    one_line_error(_query_csv(f, store, tmp_path / ("x" * 300 + ".csv")), 2,
                   "file name too long")


def test_csv_written_atomically_on_a_full_disk(solved, tmp_path):
    """A write that fails midway (here the file-size limit of the process, a real
    EFBIG from the kernel) leaves the old file intact and no partial file, and ends in
    one line and exit 3."""
    import resource
    import signal as sig

    f, store, _ = solved
    old = tmp_path / "old.csv"
    old.write_text("precious\n")

    def small_files():
        sig.signal(sig.SIGXFSZ, sig.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (200, 200))

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), str(ROOT)]))
    p = subprocess.run([sys.executable, "-m", "tradespace.cli", "query", str(f), "--store",
                        str(store), "--csv", str(old), "--force"], env=env,
                       capture_output=True, text=True, timeout=120, preexec_fn=small_files)
    assert p.returncode == 3, p.stderr
    assert "Traceback" not in p.stderr and p.stderr.count("\n") == 1, p.stderr
    assert str(old) in p.stderr and "File too large" in p.stderr
    assert old.read_text() == "precious\n"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["old.csv"]


# ---------------------------------------------------------------- study files

BASE = 'name = "s"\n[solver]\nn_intervals = 10\n'


@pytest.mark.parametrize(("content", "needle"), [
    (b'name = "caf\xe9"\n[mission]\ndelta_i_target_deg = 5\n', "not UTF-8"),
    (bytes(range(256)) * 4, "not UTF-8"),
    (b"\x00\x01\x02name\x00", "not valid TOML"),
    (b'name = "a\\n"\n[mission]\ndelta_i_target_deg = 5\n', "name"),
    (b'name = "a/../b"\n[mission]\ndelta_i_target_deg = 5\n', "name"),
    (BASE.encode() + b"[grid]\ndelta_i_target_deg = {start = 1, stop = 2, step = 5e-324}\n",
     "at most 100000 values"),
    (BASE.encode() + b"[grid]\ndelta_i_target_deg = {start = -1e308, stop = 1e308, "
     b"step = 1}\n", "too wide"),
    (BASE.encode() + b"[grid]\ndelta_i_target_deg = {start = -1e308, stop = 1e308, "
     b"num = 3}\n", "too wide"),
    (BASE.encode() + b"[grid]\ndelta_i_target_deg = {start = 1, stop = 1" + b"0" * 400
     + b", step = 1}\n", "delta_i_target_deg"),
    (BASE.encode() + b"[grid]\ndelta_i_target_deg = {start = 1, stop = 5, num = "
     + b"9" * 30 + b"}\n", "at most 100000"),
    (BASE.encode() + b"[mission]\ndelta_i_target_deg = " + b"9" * 400 + b"\n", "delta_i"),
    (BASE.encode() + b'[mission]\ndelta_i_target_deg = 5\n[design]\nkind = "sobol"\n'
     b"n = 1000000\n[design.bounds]\nmass_kg = [900, 1300]\n", "design.n"),
    (b'name = "s.."\n[mission]\ndelta_i_target_deg = 5\n', "must not end in '.'"),
])
def test_bad_study_files(tmp_path, content, needle):
    f = tmp_path / "bad.toml"
    f.write_bytes(content)
    for cmd in ("run", "status"):
        one_line_error(invoke(cmd, f, "--store", tmp_path / "s"), 2, str(f), needle)
    assert not (tmp_path / "s").exists()


def _cli_bounded(*args, timeout: float = 120):
    """The CLI in a process of its own, under a 4 GB address-space limit and a time
    limit: a test of an unbounded read cannot exhaust the machine or hang the session."""
    import resource

    def at_most_4_gb():
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), str(ROOT)]))
    return subprocess.run([sys.executable, "-m", "tradespace.cli", *map(str, args)],
                          env=env, capture_output=True, text=True, timeout=timeout,
                          preexec_fn=at_most_4_gb)


@pytest.mark.parametrize("kind", ["/dev/zero", "/dev/urandom", "fifo", "directory"])
def test_study_file_must_be_a_regular_file(tmp_path, kind):
    """A device, a FIFO (which would block forever) or a directory as the study file:
    one line naming it, exit 2, at once."""
    path = Path(kind)
    if kind == "fifo":
        path = tmp_path / "study.toml"
        os.mkfifo(path)
    elif kind == "directory":
        path = tmp_path / "study.toml"
        path.mkdir()
    p = _cli_bounded("status", path, "--store", tmp_path / "s")
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr, p.stderr
    assert str(path) in p.stderr and "not a regular file" in p.stderr, p.stderr


def test_study_file_size_capped(tmp_path):
    """A study file above the size cap is refused before it is parsed, naming the cap."""
    f = tmp_path / "big.toml"
    f.write_text('name = "big"\n[mission]\ndelta_i_target_deg = 5\n'
                 + "# padding\n" * (MAX_STUDY_BYTES // 10 + 1))
    one_line_error(invoke("status", f, "--store", tmp_path / "s"), 2, str(f),
                   f"at most {MAX_STUDY_BYTES} bytes")
    with pytest.raises(StudyError, match="at most"):
        loads_study(f.read_text())


@pytest.mark.parametrize("shape", ["a{} = 1", "[a{}]", "x = {{ a{} = 1 }}"])
def test_pathologically_dotted_keys_refused(tmp_path, shape):
    """A dotted key of 20,000 parts (40 kB; the TOML parser would take a minute and
    gigabytes) is refused before parsing, naming the line and the depth allowed."""
    f = tmp_path / "deep.toml"
    f.write_text('name = "deep"\n' + shape.format(".a" * 20_000) + "\n")
    p = _cli_bounded("status", f, "--store", tmp_path / "s")
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr, p.stderr
    assert str(f) in p.stderr and "line 2" in p.stderr, p.stderr
    assert f"at most {MAX_KEY_PARTS} parts" in p.stderr, p.stderr
    ok = 'name = "ok"\ndescription = "v1.2.3.4.5.6.7.8.9.10.11.12"\n[mission]\n' \
         'delta_i_target_deg = 5.5\n[design]\n'
    with pytest.raises(StudyError, match="design.kind"):   # a deep dot in a string is fine
        loads_study(ok)


def test_bom_tolerated_and_names_in_full(tmp_path):
    f = tmp_path / "bom.toml"
    f.write_bytes(b"\xef\xbb\xbf" + b'name = "bom"\n[mission]\ndelta_i_target_deg = 5\n')
    assert load_study(f).name == "bom"
    assert loads_study('\ufeffname = "b"\n[mission]\ndelta_i_target_deg = 5\n').name == "b"
    with pytest.raises(StudyError, match="name"):
        parse_study({"name": "ok\n", "mission": {"delta_i_target_deg": 5}})


# -- property: random malformed study files never give a traceback

_VOCAB = [*TOP_LEVEL, *PARAMS, "start", "stop", "step", "num", "x", ""]
_SCALARS = (st.none() | st.booleans() | st.integers() | st.integers(-10, 30)
            | st.floats(allow_nan=True, allow_infinity=True)
            | st.sampled_from([5e-324, 1e308, -1e308, 2.0**63, 0.0, -0.0])
            | st.text(max_size=8) | st.sampled_from(["none", "free", "max_ld", "a\n", "é"]))
_VALUES = st.recursive(
    _SCALARS,
    lambda inner: (st.lists(inner, max_size=4)
                   | st.dictionaries(st.sampled_from(_VOCAB), inner, max_size=4)),
    max_leaves=12)
_DOCS = st.fixed_dictionaries(
    {"name": st.one_of(st.just("s"), _SCALARS)},
    optional={k: st.dictionaries(st.sampled_from(_VOCAB), _VALUES, max_size=5)
              for k in ("vehicle", "mission", "solver", "grid", "x")}
    | {"description": _VALUES})


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=_DOCS)
def test_property_random_studies_never_traceback(doc):
    try:
        study = parse_study(doc, "<random>")
    except StudyError as exc:
        assert "\n" not in str(exc).strip() or "a\n" in repr(doc)
        return
    assert study.n_jobs >= 1


_TOML_LINES = st.lists(st.sampled_from([
    'name = "s"', "name = 's\\n'", "[grid]", "[mission]", "[solver]", "[vehicle]",
    "delta_i_target_deg = 5", "delta_i_target_deg = [1, 2]", "n_arms = [6, 8]",
    "delta_i_target_deg = { start = 1, stop = 1e308, step = 5e-324 }",
    "n_arms = { start = 3, stop = 24, num = 99999999999999999999 }",
    "mid_alt_band_km = [[50, 60], \"none\"]", "x = 1", "= =", "[[grid]]", "\ufeff",
    "mass_kg = nan", "mass_kg = -inf", "mass_kg = 1" + "0" * 40, "mode = \"free\"",
]), max_size=10)


@settings(max_examples=150, deadline=None)
@given(lines=_TOML_LINES, noise=st.binary(max_size=12), where=st.integers(0, 400))
def test_property_random_files_never_traceback(lines, noise, where):
    text = "\n".join(lines).encode()
    data = text[:where] + noise + text[where:]
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "s.toml"
        f.write_bytes(data)
        try:
            load_study(f)
        except StudyError as exc:
            assert str(exc).startswith(str(f))


def test_cli_malformed_study_exit_2(tmp_path):
    f = tmp_path / "m.toml"
    f.write_bytes(b"[grid]\nn_arms = { start = 3, stop = 24, num = 1e400 }\n\xff")
    one_line_error(invoke("status", f, "--store", tmp_path), 2, str(f))


# ---------------------------------------------------------------- CLI conventions

def test_version():
    res = invoke("--version")
    assert res.exit_code == 0 and res.output.startswith("tradespace ")


def test_help_documents_exit_codes():
    out = invoke("--help").output
    assert "Exit codes" in out and "3 store or file-system fault" in " ".join(out.split())
    assert "--allow-failures" in invoke("run", "--help").output
    assert "--max-jobs" in invoke("status", "--help").output


def test_run_exit_code_on_failures(tmp_path):
    f = write_study(tmp_path)
    store = tmp_path / "store"
    args = ("run", f, "--store", store, "--solver", "test_hardening:failing_solve",
            "-e", "serial", "--no-progress")
    res = invoke(*args)
    one_line_error(res, 1, "2 jobs of the study failed", "--allow-failures")
    assert "4 ok, 2 failed" in res.output
    one_line_error(invoke(*args), 1, "2 jobs")          # still failed when nothing to do
    assert invoke(*args, "--allow-failures").exit_code == 0
    res = invoke("run", f, "--store", store, "--solver", CLOSED_FORM, "-e", "serial",
                 "--no-progress", "--retry-failed")
    assert res.exit_code == 0 and "re-ran 2 failed jobs" in res.output


def test_show_study_option(tmp_path):
    fa, store = make_store(tmp_path, name="a")
    make_store(tmp_path, name="b")
    key = pd.read_parquet(store / "a" / "runs").key.iloc[0]
    res = invoke("show", key, "--store", store)
    assert res.exit_code == 0 and "(study a)" in res.output and "(study b)" in res.output
    assert "--study NAME" in res.output
    res = invoke("show", key, "--store", store, "--study", "b")
    assert res.exit_code == 0 and "(study b)" in res.output and "(study a)" not in res.output
    one_line_error(invoke("show", key, "--store", store, "--study", "zz"), 2, "no study")


def test_status_and_show_wrap_long_messages_at_words(tmp_path, monkeypatch):
    """A failure message longer than the terminal is wrapped at word boundaries (the
    terminal would cut it mid-word): no line is wider than the terminal unless it is a
    single unbreakable value, and the message reads in full."""
    monkeypatch.chdir(tmp_path)
    f = write_study(tmp_path)
    run = ("run", f.name, "--store", "s", "--solver", "test_hardening:long_message_solve",
           "-e", "serial", "--no-progress")
    assert invoke(*run).exit_code == 1
    runs = pd.read_parquet(tmp_path / "s" / "mini" / "runs")
    key = runs[runs.status == "failed"].key.iloc[0]

    def wrapped(*args):
        res = runner.invoke(app, list(args), env={"COLUMNS": "80"}, catch_exceptions=False)
        assert res.exit_code == 0, res.output
        for line in res.output.splitlines():
            assert len(line) <= 80 or len(line.split()) <= 2, line
        assert " ".join(LONG_MESSAGE.split()) in " ".join(res.output.split())
        return res.output

    assert "4 × Restoration_Failed" in wrapped("status", f.name, "--store", "s")
    wrapped("show", key, "--store", "s")


def test_dry_run_estimates_time(tmp_path):
    f, store = make_store(tmp_path)
    assert "estimated run time" not in invoke("run", f, "--store", store, "--dry-run").output
    bigger = write_study(tmp_path, GRID.replace("[1, 2, 3]", "[1, 2, 3, 4, 5]"))
    out = invoke("run", bigger, "--store", store, "--dry-run", "--jobs", "2").output
    assert "would run 4 jobs" in out and "estimated run time" in out
    assert "over 6 stored runs / 2 worker(s)" in out


def test_exit_codes_in_a_real_process(tmp_path):
    f = write_study(tmp_path)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), str(ROOT)]))
    cli = [sys.executable, "-m", "tradespace.cli"]

    def rc(*args):
        return subprocess.run([*cli, *map(str, args)], env=env, capture_output=True,
                              text=True, timeout=120)

    p = rc("run", f, "--store", tmp_path / "s", "--solver", "test_hardening:failing_solve",
           "-e", "serial", "--no-progress")
    assert p.returncode == 1 and p.stderr.count("\n") == 1, p.stderr
    p = rc("status", f, "--store", tmp_path / "missing")
    assert p.returncode == 3 and "does not exist" in p.stderr and "Traceback" not in p.stderr
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"name = \"\xe9\"\n")
    p = rc("status", bad)
    assert p.returncode == 2 and "not UTF-8" in p.stderr and p.stderr.count("\n") == 1


def _cli_process(*args, stdout=subprocess.PIPE, env: dict | None = None):
    """The CLI in a process of its own; its stdout goes to ``stdout``."""
    full_env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), str(ROOT)]),
                    **(env or {}))
    return subprocess.run([sys.executable, "-m", "tradespace.cli", *map(str, args)],
                          env=full_env, stdout=stdout, stderr=subprocess.PIPE, text=True,
                          timeout=120)


@pytest.mark.parametrize("cmd", ["show", "query", "status"])
def test_closed_stdout_ends_quietly(solved, cmd):
    """Output into a pipe nobody reads any more (`show KEY | head -1` once head has
    gone) is not a store fault: no message, and the exit code of a tool ended by
    SIGPIPE (141)."""
    f, store, _ = solved
    key = pd.read_parquet(store / "mini" / "runs").key.iloc[0]
    args = {"show": ("show", key), "query": ("query", f), "status": ("status", f)}[cmd]
    r, w = os.pipe()
    os.close(r)                           # the reader is gone before anything is written
    try:
        p = _cli_process(*args, "--store", store, stdout=w)
    finally:
        os.close(w)
    assert (p.returncode, p.stderr) == (141, "")


def test_full_stdout_is_one_line(solved):
    """`query > /dev/full`: one line naming the cause, exit 3, no traceback."""
    f, store, _ = solved
    with open("/dev/full", "w") as full:
        p = _cli_process("query", f, "--store", store, stdout=full)
    assert p.returncode == 3, p.stderr
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr, p.stderr
    assert "No space left on device" in p.stderr and "output" in p.stderr


def test_ascii_terminal(solved):
    """A terminal that cannot show '×', 'Δ' or '…' (PYTHONIOENCODING=ascii) gets them
    replaced, not a UnicodeEncodeError."""
    f, store, _ = solved
    for args in (("--help",), ("run", "--help"), ("status", f, "--store", store)):
        p = _cli_process(*args, env={"PYTHONIOENCODING": "ascii"})
        assert p.returncode == 0, p.stderr
        assert "Traceback" not in p.stderr and "Error" not in p.stderr, p.stderr
        assert p.stdout.isascii() and p.stdout.strip()


def interrupted_solve(params, warm=None, *, cache=None):
    """Like Ctrl-C arriving during the solve of Δi 2."""
    if params["delta_i_target_deg"] == 2:
        raise KeyboardInterrupt
    return closed_form_solve(params, warm, cache=cache)


def test_interrupted_run_says_so_on_stderr(tmp_path):
    """An interrupted run prints its summary on stdout and one line on stderr, and
    exits 130."""
    f = write_study(tmp_path)
    res = invoke("run", f, "--store", tmp_path / "s", "--solver",
                 "test_hardening:interrupted_solve", "-e", "serial", "--no-progress")
    assert res.exit_code == 130
    pending = 6 - len(pd.read_parquet(tmp_path / "s" / "mini" / "runs"))
    assert f"pending: {pending}  (interrupted: run again to resume)" in res.stdout
    (line,) = res.stderr.splitlines()
    assert line.startswith("error: interrupted") and f"{pending} jobs pending" in line


# ---------------------------------------------------------------- real mounts (root)

def _can_mount() -> bool:
    if not hasattr(os, "geteuid") or os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    with tempfile.TemporaryDirectory() as d:
        ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", d],
                            capture_output=True).returncode == 0
        if ok:
            subprocess.run(["umount", d], check=True)
    return ok


@pytest.mark.skipif(not _can_mount(), reason="needs root and mount (tmpfs)")
def test_real_mounts(tmp_path, monkeypatch):
    """A real full disk (a 120 kB tmpfs) and a real read-only file system."""
    monkeypatch.setenv("TRADESPACE_STORE_BATCH_ROWS", "1")   # fills the disk within 40 jobs
    f = write_study(tmp_path, "delta_i_target_deg = { start = 1, stop = 40, step = 1 }")
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=120k", "tmpfs", str(mnt)],
                   check=True)
    try:
        run = ("run", f, "--store", mnt, "--solver", CLOSED_FORM, "-e", "serial",
               "--no-progress")
        one_line_error(invoke(*run), 3, "No space left on device", "run again")
        subprocess.run(["mount", "-o", "remount,size=8m", str(mnt)], check=True)
        res = invoke(*run)
        assert res.exit_code == 0 and "40 jobs" in res.output, res.output
        subprocess.run(["mount", "-o", "remount,ro", str(mnt)], check=True)
        res = invoke(*run)
        assert res.exit_code == 0 and "skipped (already stored): 40 ok" in res.output
        assert invoke("status", f, "--store", mnt).exit_code == 0
        more = write_study(tmp_path, "delta_i_target_deg = { start = 1, stop = 41, "
                           "step = 1 }")
        one_line_error(invoke("run", more, *run[2:]), 3, "Read-only file system")
        assert json.loads(invoke("status", more, "--store", mnt, "--json").output)[
            "pending"] == 1
    finally:
        subprocess.run(["umount", str(mnt)], check=False)
