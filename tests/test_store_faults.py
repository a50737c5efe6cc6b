"""A damaged or unexpected store layout, as users meet it through the commands: nothing
stored is deleted unless proven superseded, nothing is read or written through a
symlink that leaves the study directory, only files of the store's own schema and key
are merged, and `store check` reports what `store repair` fixes (and what status,
query and run would refuse)."""

from __future__ import annotations

import gc
import os
import shutil
import sys
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from tradespace.cli import app
from tradespace.store import Store, part_name, rows_to_table, write_parquet_atomic
from tradespace.store import layout as L

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_schema_store import _row, _traj  # noqa: E402

pytestmark = pytest.mark.fault

CLOSED_FORM = "tradespace.pipeline.standin:closed_form_solve"
runner = CliRunner()


def _study(directory: Path, n: int = 6) -> Path:
    f = directory / "flt.toml"
    values = ", ".join(str(i + 1) for i in range(n))
    f.write_text(f'name = "flt"\n[solver]\nn_intervals = 10\nmax_wall_s = 5\n[grid]\n'
                 f'delta_i_target_deg = [{values}]\n')
    return f


def _invoke(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def _run(f: Path, store: Path):
    return _invoke("run", f, "--store", store, "--solver", CLOSED_FORM, "-e", "serial",
                   "--no-progress")


def _one_line_error(res, code: int, *words: str) -> None:
    """The command exited with ``code`` and said so in one line naming ``words``."""
    out = res.output.strip()
    assert res.exit_code == code, res.output
    assert "Traceback" not in out and "Exception ignored" not in out, out
    assert out.startswith("error:") and "\n" not in out, out
    for w in words:
        assert w in out, out


def _stored(store: Path) -> pd.DataFrame:
    return pd.read_parquet(os.path.realpath(store / "flt" / "runs"))


def _data_files(d: Path) -> dict[str, bytes]:
    """Every file under ``d`` (relative path → bytes)."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*"))
            if p.is_file() and not p.is_symlink()}


@pytest.fixture
def solved(tmp_path):
    """A study of 6 jobs run in two runs (so it has several files and versions)."""
    store = tmp_path / "store"
    assert _run(_study(tmp_path, 3), store).exit_code == 0
    f = _study(tmp_path, 6)
    assert _run(f, store).exit_code == 0
    return f, store, set(_stored(store).key)


# ---------------------------------------------------------------- the current pointer

def _break_current(sdir: Path, how: str) -> None:
    cur = sdir / "current"
    cur.unlink()
    if how == "not a version":
        os.symlink("versions/latest", cur)
    elif how == "missing version":
        os.symlink("versions/v000099", cur)


@pytest.mark.parametrize("how", ["removed", "not a version", "missing version"])
def test_broken_current_pointer_is_reported_then_rebuilt_never_deleted(solved, how):
    f, store, keys = solved
    sdir = store / "flt"
    before = _data_files(sdir / "versions")
    _break_current(sdir, how)
    for cmd in ("status", "query"):
        _one_line_error(_invoke(cmd, f, "--store", store), 3, "current", "store repair")
    _one_line_error(_run(f, store), 3, "current", "store repair")
    after = _data_files(sdir / "versions")
    assert set(before) <= set(after) and all(after[k] == v for k, v in before.items())
    res = _invoke("store", "check", f, "--store", store)
    assert res.exit_code == 1 and "current" in res.output, res.output
    res = _invoke("store", "repair", f, "--store", store)
    assert res.exit_code == 0, res.output
    assert "rebuilt" in res.output and "6 runs rows: ok" in res.output, res.output
    assert set(_stored(store).key) == keys and _stored(store).key.is_unique
    res = _run(f, store)
    assert res.exit_code == 0 and "this run: 0 jobs" in res.output, res.output
    assert _invoke("store", "check", f, "--store", store).exit_code == 0


def test_a_copy_that_followed_the_symlinks_is_read_and_written_whole(solved, tmp_path):
    """`shutil.copytree` (or `cp -rL`) of a study turns its symlinks into directories:
    readers read it as it is, and the next run carries every row over."""
    f, store, keys = solved
    copy = tmp_path / "copy"
    shutil.copytree(store, copy)
    assert not (copy / "flt" / "current").is_symlink()
    res = _invoke("status", f, "--store", copy)
    assert res.exit_code == 0 and "6 ok" in res.output, res.output
    bigger = _study(tmp_path, 7)
    res = _run(bigger, copy)
    assert res.exit_code == 0 and "skipped (already stored): 6 ok" in res.output, res.output
    assert (copy / "flt" / "current").is_symlink()
    assert keys < set(_stored(copy).key) and len(_stored(copy)) == 7
    assert _stored(copy).key.is_unique
    assert _invoke("store", "check", bigger, "--store", copy).exit_code == 0


def test_rebuilt_version_keeps_each_keys_newest_copy(tmp_path):
    """A key re-run after a failure (its failed row moved to history) has two copies in
    the versions present; the rebuilt version keeps the newer, once, and every other
    key."""
    store = Store(tmp_path)
    with store.open("s") as w:
        w.write(_row("a", status="failed", dv=float("nan"), t=1000.0), _traj())
        w.write(_row("b", t=1000.0), _traj())
    with store.open("s", batch_rows=1, fanout=2) as w:
        w.supersede(["a"])
        w.write(_row("a", t=2000.0), _traj())
        for k in "cdef":
            w.write(_row(k, t=2000.0), _traj())
            w.maybe_compact()
    assert len(L.versions(tmp_path / "s")) > 1
    (tmp_path / "s" / "current").unlink()
    store.open("s").close()                   # the writer rebuilds rather than deleting
    runs = store.read_runs("s").set_index("key")
    assert sorted(runs.index) == list("abcdef")
    assert runs.loc["a", "status"] == "ok"
    tr = store.read_trajectories("s")
    assert tr.groupby("key").size().to_dict() == {k: 11 for k in "abcdef"}
    assert pd.read_parquet(tmp_path / "s" / "history").key.tolist() == ["a"]


def test_an_unpublished_version_check_and_repair_agree(tmp_path):
    """A compaction killed after building its version (before the switch): check
    reports it, repair removes it and says so, check is then clean."""
    f = _study(tmp_path, 3)
    store = tmp_path / "store"
    assert _run(f, store).exit_code == 0
    sdir = store / "flt"
    cur = L.current_version(sdir)
    shutil.copytree(sdir / "versions" / L.version_dir_name(cur),
                    sdir / "versions" / L.version_dir_name(cur + 1), copy_function=os.link)
    res = _invoke("store", "check", f, "--store", store)
    assert res.exit_code == 1 and "unpublished" in res.output, res.output
    res = _invoke("store", "repair", f, "--store", store)
    assert res.exit_code == 0 and "nothing to repair" not in res.output, res.output
    assert "unpublished" in res.output, res.output
    assert _invoke("store", "check", f, "--store", store).exit_code == 0


def test_an_unpublished_version_with_rows_of_its_own_is_not_deleted(tmp_path):
    """A version above `current` holding a key the current version lacks is not the
    leftover of a compaction: its rows are kept (in a rebuilt version)."""
    store = Store(tmp_path)
    with store.open("s") as w:
        w.write(_row("a"), _traj())
    sdir = tmp_path / "s"
    cur = L.current_version(sdir)
    newer = sdir / "versions" / L.version_dir_name(cur + 1)
    shutil.copytree(sdir / "versions" / L.version_dir_name(cur), newer,
                    copy_function=os.link)
    write_parquet_atomic(rows_to_table([_row("z")]), newer / "runs", part_name("p"))
    store.open("s").close()
    assert sorted(store.read_runs("s").key) == ["a", "z"]


# ---------------------------------------------------------------- symlinks out of the study

def _escape(sdir: Path, outside: Path, entry: str) -> None:
    """Make ``entry`` of the study a symlink to a copy of itself in ``outside``."""
    cur = L.version_dir_name(L.current_version(sdir))
    if entry == "runs":
        shutil.copytree(os.path.realpath(sdir / "runs"), outside / "runs")
        (sdir / "runs").unlink()
        os.symlink(outside / "runs", sdir / "runs")
    elif entry == "current":
        shutil.copytree(sdir / "versions" / cur, outside / cur)
        (sdir / "current").unlink()
        os.symlink(outside / cur, sdir / "current")
    elif entry == "versions":
        shutil.move(sdir / "versions", outside / "versions")
        os.symlink(outside / "versions", sdir / "versions")
    elif entry == "a version":
        shutil.move(sdir / "versions" / cur, outside / cur)
        os.symlink(outside / cur, sdir / "versions" / cur)
    elif entry == "quarantine":
        (outside / "q").mkdir()
        os.symlink(outside / "q", sdir / "quarantine")
    (outside / "precious.parquet").write_bytes(b"not the store's")


@pytest.mark.parametrize("entry", ["runs", "current", "versions", "a version", "quarantine"])
def test_a_symlink_out_of_the_study_is_refused(solved, tmp_path, entry):
    f, store, _ = solved
    sdir = store / "flt"
    outside = tmp_path / "outside"
    outside.mkdir()
    _escape(sdir, outside, entry)
    # a damaged file, so that repair would have something to move to quarantine/
    files = sorted(Path(os.path.realpath(sdir / "runs")).glob("*.parquet"))
    files[-1].write_bytes(files[-1].read_bytes()[:100])
    before = _data_files(outside)
    for args in (("status", f), ("query", f), ("store", "check", f),
                 ("store", "repair", f)):
        _one_line_error(_invoke(*args, "--store", store), 3, "outside")
    _one_line_error(_run(f, store), 3, "outside")
    assert _data_files(outside) == before                # nothing written or removed


# ---------------------------------------------------------------- foreign files

FOREIGN = {
    "integer keys": pa.table({"key": [1, 2], "status": [3, 4]}),
    "null keys": pa.table({"key": ["zz1", None], "status": ["ok", "ok"]}),
    "no key column": pa.table({"name": ["zz1"], "status": ["ok"]}),
    "wrong type": pa.table({"key": ["zz1"], "status": ["ok"], "dv_total_mps": ["fast"]}),
    "other columns": pa.table({"key": ["zz1"], "status": ["ok"], "colour": ["red"]}),
}


@pytest.mark.parametrize("what", list(FOREIGN))
def test_a_foreign_file_is_reported_and_quarantined_never_merged(solved, what):
    f, store, keys = solved
    runs_dir = Path(os.path.realpath(store / "flt" / "runs"))
    pq.write_table(FOREIGN[what], runs_dir / "0000-p-1-foreign.parquet")
    res = _invoke("store", "check", f, "--store", store)
    assert res.exit_code == 1 and "0000-p-1-foreign.parquet" in res.output, res.output
    for cmd in ("status", "query"):              # readers refuse it, with the fix
        _one_line_error(_invoke(cmd, f, "--store", store), 3, "0000-p-1-foreign.parquet",
                        "store repair")
    _one_line_error(_run(f, store), 3, "0000-p-1-foreign.parquet", "store repair")
    Store(store).open("flt").close()             # the next open moves it aside
    q = store / "flt" / "quarantine"
    assert (q / "runs-0000-p-1-foreign.parquet").exists()
    assert pq.read_table(q / "runs-0000-p-1-foreign.parquet").equals(FOREIGN[what])
    assert set(_stored(store).key) == keys
    assert _invoke("store", "check", f, "--store", store).exit_code == 0


def test_repair_quarantines_a_file_with_null_keys(solved):
    f, store, keys = solved
    runs_dir = Path(os.path.realpath(store / "flt" / "runs"))
    pq.write_table(FOREIGN["null keys"], runs_dir / "0000-p-1-nulls.parquet")
    res = _invoke("store", "repair", f, "--store", store)
    assert res.exit_code == 0 and "quarantined runs/0000-p-1-nulls.parquet" in res.output, \
        res.output
    assert set(_stored(store).key) == keys
    assert _invoke("store", "check", f, "--store", store).exit_code == 0


def test_a_file_labelled_with_an_older_schema_it_does_not_have(solved):
    """A runs file of this schema's columns that says it is of schema 1: check says
    what status says, and repair moves it aside cleanly."""
    f, store, keys = solved
    runs_dir = Path(os.path.realpath(store / "flt" / "runs"))
    src = sorted(runs_dir.glob("*.parquet"))[-1]
    t = pq.read_table(src)
    meta = dict(t.schema.metadata)
    meta[b"tradespace.schema_version"] = b"1"
    bad = runs_dir / "0000-p-1-relabelled.parquet"
    pq.write_table(t.replace_schema_metadata(meta), bad)
    status = _invoke("status", f, "--store", store)
    _one_line_error(status, 3, bad.name)
    res = _invoke("store", "check", f, "--store", store)
    assert res.exit_code == 1 and bad.name in res.output, res.output
    res = _invoke("store", "repair", f, "--store", store)
    assert res.exit_code == 0, res.output
    assert "Exception ignored" not in res.output and "Traceback" not in res.output
    assert f"quarantined runs/{bad.name}" in res.output, res.output
    assert _invoke("status", f, "--store", store).exit_code == 0
    assert set(_stored(store).key) == keys


def test_a_directory_with_a_data_file_name_is_named_and_moved_aside(solved):
    f, store, keys = solved
    runs_dir = Path(os.path.realpath(store / "flt" / "runs"))
    (runs_dir / "x.parquet").mkdir()
    res = _invoke("store", "check", f, "--store", store)
    assert res.exit_code == 1 and "x.parquet" in res.output and "directory" in res.output, \
        res.output
    res = _invoke("store", "repair", f, "--store", store)
    assert res.exit_code == 0, res.output
    assert "permission" not in res.output.lower() and "x.parquet" in res.output
    assert (store / "flt" / "quarantine" / "runs-x.parquet").is_dir()
    assert _invoke("store", "check", f, "--store", store).exit_code == 0
    assert set(_stored(store).key) == keys


def test_an_entry_that_is_not_the_stores_outlives_its_retired_version(tmp_path):
    """A directory with a data file's name made during a run: merges leave it out of
    the next version, and when its version is deleted it is moved to quarantine/."""
    store = Store(tmp_path)
    with store.open("s", batch_rows=1, fanout=2) as w:
        w.write(_row("a"), _traj())
        w.maybe_compact()
        (w.table_dir("runs") / "x.parquet").mkdir()
        (w.table_dir("runs") / "x.parquet" / "notes.txt").write_text("mine")
        for k in "bcdefghijk":                   # enough batch files for merges
            w.write(_row(k), _traj())
            w.maybe_compact()
    L.collect_garbage(tmp_path / "s", grace_s=0)
    assert len(L.versions(tmp_path / "s")) == 1
    (kept,) = (tmp_path / "s" / "quarantine").glob("runs-*x.parquet")
    assert (kept / "notes.txt").read_text() == "mine"
    assert sorted(store.read_runs("s").key) == list("abcdefghijk")


# ---------------------------------------------------------------- interrupted and live writers

def test_ctrl_c_during_the_final_merge_leaves_a_clean_store(tmp_path, monkeypatch):
    """KeyboardInterrupt inside the merge at close: no 'Exception ignored', and check
    finds nothing to repair (or repair fixes what check reports)."""
    unraisable = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    store = Store(tmp_path)
    w = store.open("s", batch_rows=1, fanout=4)
    for i in range(4):                 # four batch files: the close merges them
        w.write(_row(f"k{i}"), _traj())
        w.flush()
    real = pq.ParquetWriter.write_table

    def interrupted(self, *a, **kw):
        raise KeyboardInterrupt
    monkeypatch.setattr(pq.ParquetWriter, "write_table", interrupted)
    with pytest.raises(KeyboardInterrupt):
        w.close()
    gc.collect()
    monkeypatch.setattr(pq.ParquetWriter, "write_table", real)
    assert unraisable == []
    f = tmp_path / "s.toml"
    f.write_text('name = "s"\n[grid]\ndelta_i_target_deg = [1]\n')
    res = _invoke("store", "check", f, "--store", tmp_path)
    assert res.exit_code == 0, res.output
    assert sorted(store.read_runs("s").key) == ["k0", "k1", "k2", "k3"]


def test_check_while_a_writer_holds_the_lock_reports_only_real_problems(tmp_path):
    """While a run writes, a trajectory part waits for its runs part and a compaction
    builds its version: check says the study is being written and reports neither."""
    f = _study(tmp_path, 3)
    store = tmp_path / "store"
    assert _run(f, store).exit_code == 0
    sdir = store / "flt"
    w = Store(store).open("flt")
    try:
        from tradespace.store import trajectory_table
        from tradespace.store.schema import trajectory_schema
        write_parquet_atomic(trajectory_table("0" * 16, _traj(), trajectory_schema(8)),
                             w.table_dir("trajectories"), part_name("p"))
        cur = L.current_version(sdir)
        shutil.copytree(sdir / "versions" / L.version_dir_name(cur),
                        sdir / "versions" / L.version_dir_name(cur + 1),
                        copy_function=os.link)
        res = _invoke("store", "check", f, "--store", store)
        assert res.exit_code == 0, res.output
        assert "being written" in res.output, res.output
        # a real problem is still reported
        pq.write_table(FOREIGN["integer keys"], w.table_dir("runs") / "0000-p-1-f.parquet")
        res = _invoke("store", "check", f, "--store", store)
        assert res.exit_code == 1 and "0000-p-1-f.parquet" in res.output, res.output
        assert "orphan" not in res.output and "unpublished" not in res.output
    finally:
        shutil.rmtree(sdir / "versions" / L.version_dir_name(cur + 1), ignore_errors=True)
        w.close()


def test_a_check_probing_the_lock_does_not_make_a_writer_fail(tmp_path):
    """`store check` probes the writer's lock for an instant; a writer opening then
    still gets it."""
    import fcntl
    import threading

    store = Store(tmp_path)
    store.open("s").close()
    fd = os.open(tmp_path / "s" / ".lock", os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_SH)
    threading.Timer(0.03, lambda: (fcntl.flock(fd, fcntl.LOCK_UN), os.close(fd))).start()
    store.open("s").close()


def test_a_run_switches_versions_at_most_once_per_merge_interval(tmp_path):
    """Batches every row, a tier full every eight: within one merge interval the current
    version changes at most once (when 32 batch files wait; plain readers listing the
    table meanwhile keep their files), and the close merges everything."""
    store = Store(tmp_path, durable=False)
    seen = set()
    with store.open("s", batch_rows=1, fanout=8) as w:
        for i in range(40):
            w.write(_row(f"k{i:03d}"), _traj())
            w.maybe_compact()
            seen.add(L.current_version(tmp_path / "s"))
    assert len(seen) <= 2, seen
    df = pd.read_parquet(tmp_path / "s" / "runs")
    assert len(df) == 40 and df.key.is_unique
    assert len(store.live_files("s", "runs")) <= 2


def test_a_resumed_run_reads_stored_warm_starts_by_index(tmp_path, monkeypatch):
    """A resumed run warm-starts from neighbours solved by the run before (their
    trajectories only in the store): each is read from the row group that holds it,
    never by a read of the study's whole runs and trajectories tables, so a warm start
    costs the same whatever the store's size."""
    from tradespace.store.store import Store as StoreClass

    store = tmp_path / "store"
    f = tmp_path / "w.toml"
    grid = 'name = "w"\n[solver]\nn_intervals = 10\n[grid]\narm_length_m = [4, 5]\n'
    f.write_text(grid + "delta_i_target_deg = [1, 2, 3]\n")
    assert _run(f, store).exit_code == 0
    whole = []
    real = StoreClass.read_trajectories
    monkeypatch.setattr(StoreClass, "read_trajectories",
                        lambda self, *a, **kw: whole.append(a) or real(self, *a, **kw))
    f.write_text(grid + "delta_i_target_deg = [1, 2, 3, 4, 5, 6]\n")
    res = _run(f, store)
    assert res.exit_code == 0 and "6 jobs (6 ok" in res.output, res.output
    assert "6 warm-started" in res.output, res.output
    assert whole == []
