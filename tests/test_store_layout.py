"""The versioned store layout: plain Parquet readers never see a duplicate key or a
half-written file, also after kill -9 inside a compaction, and while a writer writes
and compacts; schema versions and unknown columns are checked, never dropped."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import duckdb
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from tradespace.store import Store, StoreError, part_name, rows_to_table, write_parquet_atomic
from tradespace.store import schema as sch
from tradespace.store.layout import KILL_ENV

ROOT = Path(__file__).resolve().parents[1]

#: A writer process: batches of 4 rows, fanout 2, merges as soon as a tier is full (no
#: merge interval), so the first merge comes after 8 rows.
WRITER = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    from test_schema_store import _row, _traj
    from tradespace.store import Store
    store = Store({root!r})
    n, traj = int(sys.argv[1]), sys.argv[2] == "1"
    with store.open("s", batch_rows=4, fanout=2, merge_s=0) as w:
        for i in range(n):
            w.write(_row(f"k{{i:04d}}", dv=float(i)), _traj() if traj else None)
            w.maybe_compact()
""")


def _writer(tmp_path: Path, n: int, traj: bool, env: dict | None = None):
    code = WRITER.format(tests=str(ROOT / "tests"), root=str(tmp_path))
    return subprocess.run([sys.executable, "-c", code, str(n), "1" if traj else "0"],
                          env={**os.environ, **(env or {})}, capture_output=True, text=True,
                          timeout=120)


def _plain_reads(table_dir: Path) -> dict[str, pd.DataFrame]:
    """The table read by plain readers, no tradespace code involved."""
    out = {"pandas": pd.read_parquet(table_dir),
           "pyarrow.dataset": ds.dataset(table_dir, format="parquet").to_table().to_pandas(),
           "duckdb": duckdb.connect().execute(
               f"SELECT * FROM read_parquet('{table_dir}/*.parquet')").df()}
    if importlib.util.find_spec("polars") is not None:
        import polars as pl
        out["polars"] = pl.read_parquet(f"{table_dir}/*.parquet").to_pandas()
    return out


@pytest.mark.parametrize("traj", [True, False], ids=["trajectories", "runs"])
@pytest.mark.parametrize("point", ["linked", "merged", "swapped", "gc"])
def test_kill_inside_compaction_then_plain_readers(tmp_path, point, traj):
    """SIGKILL at each point of the first merge (of trajectories when the rows have
    them, else of runs): plain readers, before any tradespace code runs again, see
    every committed row exactly once."""
    res = _writer(tmp_path, 12, traj, {KILL_ENV: point})
    assert res.returncode == -signal.SIGKILL, res.stderr
    committed = {f"k{i:04d}" for i in range(8)}       # two batches of 4 before the merge
    for reader, df in _plain_reads(tmp_path / "s" / "runs").items():
        assert df.key.is_unique, reader
        assert set(df.key) == committed, reader
    if traj:
        for reader, df in _plain_reads(tmp_path / "s" / "trajectories").items():
            sizes = df.groupby("key").size()
            assert set(sizes.index) == committed and (sizes == 11).all(), reader
            assert not df.duplicated(["key", "node"]).any(), reader
    # and the next writer finishes the job: every row once, the rest written
    assert _writer(tmp_path, 12, traj).returncode == 0
    df = pd.read_parquet(tmp_path / "s" / "runs")
    assert df.key.is_unique and len(df) == 12


READER = textwrap.dedent("""
    import json, os, sys, pandas as pd
    runs, stop, out = sys.argv[1], sys.argv[2], sys.argv[3]
    st = {"reads": 0, "failed": 0, "dups": 0, "shrank": 0, "plain_reads": 0,
          "plain_failed": 0, "plain_dups": 0}
    last = 0
    while True:
        done = os.path.exists(stop)
        try:
            df = pd.read_parquet(os.path.realpath(runs))
            st["reads"] += 1
            st["dups"] += int(not df.key.is_unique)
            st["shrank"] += int(len(df) < last)
            last = len(df)
        except Exception:
            st["failed"] += 1
        try:
            df = pd.read_parquet(runs)
            st["plain_reads"] += 1
            st["plain_dups"] += int(not df.key.is_unique)
        except FileNotFoundError:
            st["plain_failed"] += 1
        if done:
            break
    json.dump(st, open(out, "w"))
""")


def test_concurrent_plain_reader_sees_no_duplicate_and_never_fails(tmp_path):
    """A reader process reads runs with plain pandas in a loop while this process
    writes 300 rows in 75 batches and merges tiers (~75 version switches). Reading
    the resolved directory never fails and never shows a duplicate or a shrinking
    table; reading through the symlink never shows a duplicate (it may find a file
    gone after a switch: counted, see docs/store.md)."""
    import sys as _sys
    _sys.path.insert(0, str(ROOT / "tests"))
    from test_schema_store import _row

    store = Store(tmp_path, durable=False)
    with store.open("s", batch_rows=4, fanout=2):
        pass
    runs = tmp_path / "s" / "runs"
    stop, out = tmp_path / "stop", tmp_path / "stats.json"
    reader = subprocess.Popen([sys.executable, "-c", READER, str(runs), str(stop), str(out)])
    try:
        with store.open("s", batch_rows=4, fanout=2, merge_s=0) as w:
            for i in range(300):
                w.write(_row(f"k{i:04d}"))
                w.maybe_compact()
    finally:
        stop.touch()
        reader.wait(timeout=120)
    st = json.loads(out.read_text())
    assert st["reads"] >= 1 and st["failed"] == 0 and st["dups"] == 0 and st["shrank"] == 0
    assert st["plain_dups"] == 0
    assert len(pd.read_parquet(runs)) == 300


def test_readers_follow_the_symlinks(tmp_path):
    store = Store(tmp_path)
    with store.open("s", batch_rows=2, fanout=2) as w:
        import sys as _sys
        _sys.path.insert(0, str(ROOT / "tests"))
        from test_schema_store import _row
        for i in range(7):
            w.write(_row(f"k{i}"))
            w.maybe_compact()
    runs = tmp_path / "s" / "runs"
    assert runs.is_symlink() and (tmp_path / "s" / "current").is_symlink()
    for reader, df in _plain_reads(runs).items():
        assert sorted(df.key) == [f"k{i}" for i in range(7)], reader


def _future_file(tmp_path: Path, *, version: str | None = None, extra: bool = False):
    import sys as _sys
    _sys.path.insert(0, str(ROOT / "tests"))
    from test_schema_store import _fill, _row
    store = Store(tmp_path)
    _fill(store, "s", ["a"])
    t = rows_to_table([_row("z")])
    if extra:
        t = t.append_column("future_col", pa.array([1.5]))
    meta = dict(t.schema.metadata)
    if version:
        meta[b"tradespace.schema_version"] = version.encode()
    t = t.replace_schema_metadata(meta)
    return store, write_parquet_atomic(t, tmp_path / "s" / "runs", part_name("p"))


def test_unknown_column_is_refused_never_dropped(tmp_path):
    store, p = _future_file(tmp_path, extra=True)
    with pytest.raises(StoreError, match=r"future_col.*unknown.*newer tradespace"):
        store.open("s")
    assert "future_col" in pq.read_schema(p).names       # untouched
    assert pd.read_parquet(tmp_path / "s" / "runs").key.tolist().count("z") == 1
    assert set(store.read_runs("s").key) == {"a", "z"}   # reading ignores the column


def test_newer_schema_version_is_refused(tmp_path):
    store, p = _future_file(tmp_path, version=str(int(sch.SCHEMA_VERSION) + 1))
    for action in (lambda: store.open("s"), lambda: store.read_runs("s")):
        with pytest.raises(StoreError, match=rf"{p.name}.*newer.*use a newer tradespace"):
            action()
    assert p.exists()


def test_legacy_layout_is_converted(tmp_path):
    """A store written before versioned directories (tables as plain directories)."""
    import sys as _sys
    _sys.path.insert(0, str(ROOT / "tests"))
    from test_schema_store import _row
    d = tmp_path / "s" / "runs"
    d.mkdir(parents=True)
    write_parquet_atomic(rows_to_table([_row("a"), _row("b")]), d, part_name("c"))
    store = Store(tmp_path)
    assert sorted(store.read_runs("s").key) == ["a", "b"]
    with store.open("s") as w:
        w.write(_row("c"))
    assert (tmp_path / "s" / "runs").is_symlink()
    assert sorted(pd.read_parquet(tmp_path / "s" / "runs").key) == ["a", "b", "c"]
