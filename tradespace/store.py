"""The embedded results store: Parquet part files, atomic writes, one row per key.

Layout of a store directory (``--store DIR``, default ``data/``)::

    DIR/NAME/runs/*.parquet          one row per job key (schema: tradespace.schema)
    DIR/NAME/trajectories/*.parquet  one row per (key, node)
    DIR/NAME/history/*.parquet       failed runs rows replaced by --retry-failed
    DIR/NAME/.lock                   held (flock) by the one process writing the study

Both tables are plain directories of Parquet files, so ``pandas.read_parquet(DIR/NAME/runs)``
and DuckDB's ``read_parquet('DIR/NAME/runs/*.parquet')`` read them without this package.

How the guarantees are kept
---------------------------
* **Atomic files.** Every file is written under a temporary name starting with ``.``
  (ignored by pyarrow, pandas and the ``*.parquet`` glob), flushed and fdatasync'ed, then
  renamed into place with :func:`os.replace`. A reader never sees a partial file; a crash
  leaves at most a temporary file, removed at the next open. A killed process (even
  ``kill -9``) loses nothing it had written. The directories are fsync'ed after every
  compaction (before the merged files are deleted) and when a run ends, but not after
  each job's rename (that costs ~4 ms per directory here): after a power cut or OS crash
  the last jobs' files may be missing, never partial, and those jobs simply re-run.
* **Commit marker.** A job's trajectory part is written before its runs row; the runs row
  commits the job. A trajectory whose key has no runs row is an orphan (the job was killed
  between the two writes); :meth:`StudyWriter.repair` removes orphans when a study is
  opened for writing, so a re-run of the job cannot duplicate its nodes.
* **One row per key.** The runner never writes a key twice in one run, and skips keys that
  already have a row. ``--retry-failed`` first *moves* the failed rows it will re-run to
  ``history/`` (one crash-safe compaction), so a retried key never has two rows.
* **Crash-safe compaction.** Part files (``…-p-….parquet``, one per job) are merged into
  compacted files (``…-c-….parquet``) at the start and end of a run and every
  ``compact_every`` jobs. A compacted file lists in its Parquet metadata the files it
  replaces; it is renamed into place *before* those are deleted, and any replaced file a
  crash left behind is deleted at the next open (and ignored by this module's readers).
  Compaction also unifies the schema of all files (e.g. when a study gains arm columns),
  since pandas reads a directory with the first file's schema.
* **Single writer.** Opening a study for writing takes an exclusive ``flock`` on
  ``DIR/NAME/.lock``; the OS releases it when the process dies, even by ``kill -9``.

Readers in this module (:meth:`Store.read_runs`, …) additionally ignore replaced files,
drop orphan trajectories and de-duplicate by key (the later ``finished_at`` wins), so they
give one row per key even while a run is writing.
"""

from __future__ import annotations

import contextlib
import difflib
import errno
import json
import os
import re
import secrets
import time
from collections.abc import Iterable, Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from .schema import (
    MAX_ARMS,
    RUNS_COLUMNS,
    n_arm_columns_of,
    runs_schema,
    trajectory_schema,
)

try:  # POSIX advisory locks; on other platforms the lock is a no-op
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

RUNS, TRAJECTORIES, HISTORY = "runs", "trajectories", "history"
DEFAULT_STORE = Path("data")
_REPLACES = b"tradespace.replaces"
#: Compression of compacted files; per-job parts use snappy (zstd's per-column set-up
#: costs ~3 ms on a one-row file with 70 columns).
_COMPRESSION = "zstd"
_PART_COMPRESSION = "snappy"


class StoreError(RuntimeError):
    """A problem with the store that stops a command (not a solver failure)."""


class StoreLocked(StoreError):
    """Another process is writing this study."""


class StoreCorrupt(StoreError):
    """A file in the store is not a readable Parquet file of this store's tables."""


class StoreIOError(StoreError):
    """The store cannot be read or written (permissions, a full disk, a bad path)."""


#: Columns a file of each table must have (a Parquet file without them is foreign).
_REQUIRED = {RUNS: ("key", "status"), HISTORY: ("key", "status"),
             TRAJECTORIES: ("key", "node")}


def _short(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]


def corrupt_file_error(path: Path, detail: str) -> StoreCorrupt:
    """The one-line error for an unreadable or foreign file of the store."""
    return StoreCorrupt(f"{path}: not a readable results file ({detail}); move it out of "
                        "the store (the jobs it held will simply run again) and retry")


def io_error(exc: OSError, path: str | os.PathLike | None = None) -> StoreIOError:
    """The one-line error for an OS error on the store, with what to do."""
    where = exc.filename or path or "store"
    what = exc.strerror or _short(exc)
    if exc.errno == errno.ENOSPC:
        hint = ("free some space (or use another --store) and run again: finished jobs are "
                "kept and the run resumes")
    elif exc.errno == errno.EROFS:
        hint = "use a writable --store (or mount it read-write)"
    elif isinstance(exc, PermissionError) or exc.errno in (errno.EACCES, errno.EPERM):
        hint = "check the permissions of the store directory (or use another --store)"
    elif isinstance(exc, (NotADirectoryError, FileExistsError)):
        hint = "--store must be a directory"
    else:
        hint = "check the store directory"
    return StoreIOError(f"{where}: {what}; {hint}")


def _diagnose(files: Sequence[Path], table: str | None = None) -> StoreError | None:
    """The first file among ``files`` that cannot be read in full or lacks a required
    column of its table, as a one-line error (None if all are fine)."""
    for p in files:
        required = _REQUIRED.get(table or Path(p).parent.name, ("key",))
        try:
            f = pq.ParquetFile(p)
            names = f.schema_arrow.names
            for c in required:
                if c not in names:
                    return corrupt_file_error(p, f"no {c!r} column: not a file of this "
                                              "store")
            f.read()
        except FileNotFoundError:
            continue
        except PermissionError as exc:
            return io_error(exc, p)
        except (pa.ArrowException, OSError, ValueError) as exc:
            return corrupt_file_error(p, _short(exc))
    return None


@contextlib.contextmanager
def _reading(files: Sequence[Path] | Path, table: str | None = None):
    """Turn an Arrow or OS error while reading ``files`` into a one-line store error
    naming the bad file (a vanished file, FileNotFoundError, passes: callers retry)."""
    try:
        yield
    except (FileNotFoundError, StoreError):
        raise
    except PermissionError as exc:
        raise io_error(exc, files if isinstance(files, Path) else None) from None
    except (pa.ArrowException, OSError, ValueError, KeyError) as exc:
        files = [files] if isinstance(files, Path) else list(files)
        err = _diagnose(files, table)
        if err is not None:
            raise err from None
        if len(files) == 1:
            raise corrupt_file_error(files[0], _short(exc)) from None
        raise


# ---------------------------------------------------------------- file primitives

def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def part_name(kind: str) -> str:
    """A new file name: time-ordered, unique, ``kind`` "p" (part) or "c" (compacted)."""
    return f"{time.time_ns():020d}-{kind}-{os.getpid()}-{secrets.token_hex(4)}.parquet"


_sync_file = getattr(os, "fdatasync", os.fsync)


def write_parquet_atomic(table: pa.Table, directory: Path, name: str, *,
                         durable: bool = True, sync_dir: bool = True,
                         row_group_size: int | None = None,
                         compression: str = _COMPRESSION) -> Path:
    """Write ``table`` to ``directory/name`` atomically: temp file, flush, fdatasync
    (``durable``), rename, and fsync of the directory (``durable`` and ``sync_dir``).

    Without the directory fsync a power cut may forget the rename (the file then simply
    is not there: no partial file is ever visible); a killed process loses nothing.
    """
    directory = Path(directory)
    final = directory / name
    tmp = directory / f".{name}.{secrets.token_hex(3)}.tmp"
    try:
        with open(tmp, "wb") as f:
            pq.write_table(table, f, compression=compression, row_group_size=row_group_size)
            f.flush()
            if durable:
                _sync_file(f.fileno())
        os.replace(tmp, final)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise io_error(exc, final) from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    if durable and sync_dir:
        _fsync_dir(directory)
    return final


@lru_cache(maxsize=4096)
def _replaced_by(path: str) -> tuple[str, ...]:
    """Names of the files a compacted file replaces (from its Parquet metadata)."""
    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(_REPLACES)
    return tuple(json.loads(raw)) if raw else ()


def _is_data_file(p: Path) -> bool:
    return p.name.endswith(".parquet") and not p.name.startswith((".", "_"))


def _listing(directory: Path) -> tuple[list[Path], list[Path]]:
    """(live files in time order, files replaced by a compacted file that still exist)."""
    try:
        if not directory.is_dir():
            return [], []
        files = sorted(p for p in directory.iterdir() if _is_data_file(p))
    except PermissionError as exc:
        raise io_error(exc, directory) from None
    replaced = set()
    for p in files:
        if "-c-" in p.name:
            with contextlib.suppress(FileNotFoundError), _reading(p):
                replaced.update(_replaced_by(str(p)))
    live = [p for p in files if p.name not in replaced]
    return live, [p for p in files if p.name in replaced]


def align(table: pa.Table, schema: pa.Schema) -> pa.Table:
    """``table`` with exactly ``schema``'s columns (missing ones null, types cast)."""
    cols = []
    for f in schema:
        if f.name in table.column_names:
            col = table.column(f.name)
            if col.type != f.type:
                col = col.cast(f.type)
        else:
            col = pa.nulls(table.num_rows, f.type)
        cols.append(col)
    return pa.Table.from_arrays(cols, schema=schema)


def read_table(files: Sequence[Path], schema: pa.Schema, filter=None) -> pa.Table:
    """The rows of ``files`` (in file order) with exactly ``schema``'s columns.

    One multi-threaded dataset scan; a file missing a column gives nulls. Falls back to
    reading file by file (casting types) if the files' types do not match the schema.
    """
    if not files:
        return schema.empty_table()
    with _reading(files):
        try:
            t = ds.dataset([str(p) for p in files], schema=schema,
                           format="parquet").to_table(filter=filter)
            t = t.replace_schema_metadata(schema.metadata)
        except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError):
            tables = []
            for p in files:
                with _reading(p):
                    tables.append(align(pq.read_table(p), schema))
            t = pa.concat_tables(tables)
            t = t if filter is None else t.filter(filter)
    if "key" in t.column_names and t.column("key").null_count:   # a foreign file
        err = _diagnose(files)
        if err is not None:
            raise err
    return t


def _retrying(fn, attempts: int = 5):
    """Call ``fn``; retry if a file vanished (a concurrent compaction)."""
    for i in range(attempts):
        try:
            return fn()
        except FileNotFoundError:
            if i == attempts - 1:
                raise
            time.sleep(0.05 * (i + 1))
    raise AssertionError("unreachable")  # pragma: no cover


# ---------------------------------------------------------------- tables from records

def rows_to_table(rows: Sequence[dict], schema: pa.Schema | None = None) -> pa.Table:
    """Runs rows (dicts keyed by column name) → Arrow table; NaN stored as null."""
    schema = schema or runs_schema()
    arrays = []
    for f in schema:
        vals = [r.get(f.name) for r in rows]
        if pa.types.is_floating(f.type):
            vals = [None if v is None else float(v) for v in vals]
            arrays.append(pa.array(np.array(vals, dtype=float) if vals else [], type=f.type,
                                   from_pandas=True))
        else:
            arrays.append(pa.array(vals, type=f.type))
    return pa.Table.from_arrays(arrays, schema=schema)


def trajectory_table(key: str, trajectory: dict, schema: pa.Schema) -> pa.Table:
    """A solver trajectory (column → 1-D array over nodes) → Arrow table for ``key``.

    Columns the schema lacks are dropped; schema columns the trajectory lacks are null;
    NaN is stored as null. Raises ValueError if the arrays differ in length or an arm
    column does not fit the schema.
    """
    lengths = {k: len(np.atleast_1d(v)) for k, v in trajectory.items()}
    if not lengths:
        raise ValueError("empty trajectory")
    n = next(iter(lengths.values()))
    if any(m != n for m in lengths.values()):
        raise ValueError(f"trajectory arrays differ in length: {lengths}")
    for k in trajectory:
        if k.startswith("arm") and k.endswith("_deg") and k not in schema.names:
            raise ValueError(f"trajectory column {k} exceeds the store's "
                             f"{n_arm_columns_of(schema)} arm columns")
    arrays = []
    for f in schema:
        if f.name == "key":
            arrays.append(pa.array([key] * n, type=f.type))
        elif f.name == "node" and "node" not in trajectory:
            arrays.append(pa.array(np.arange(n), type=f.type))
        elif f.name in trajectory:
            v = np.asarray(trajectory[f.name])
            if pa.types.is_floating(f.type):
                arrays.append(pa.array(v.astype(float), type=f.type, from_pandas=True))
            else:
                arrays.append(pa.array(v.astype(np.int64), type=f.type))
        else:
            arrays.append(pa.nulls(n, f.type))
    return pa.Table.from_arrays(arrays, schema=schema)


def _dedupe_runs(table: pa.Table) -> pa.Table:
    """One row per key: the latest ``finished_at`` wins (ties: the later file/row)."""
    n = table.num_rows
    if n == 0 or pc.count_distinct(table.column("key")).as_py() == n:
        return table
    fin = table.column("finished_at").cast(pa.int64()).fill_null(np.iinfo(np.int64).min)
    df = pd.DataFrame({"key": table.column("key").to_numpy(zero_copy_only=False),
                       "fin": fin.to_numpy(), "i": np.arange(n)})
    keep = df.sort_values(["fin", "i"]).drop_duplicates("key", keep="last")["i"].sort_values()
    return table.take(pa.array(keep.to_numpy()))


def _dedupe_nodes(table: pa.Table) -> pa.Table:
    """One row per (key, node): the last one (file order) wins."""
    n = table.num_rows
    if n == 0:
        return table
    df = pd.DataFrame({"key": table.column("key").to_numpy(zero_copy_only=False),
                       "node": table.column("node").to_numpy(zero_copy_only=False)})
    dup = df.duplicated(["key", "node"], keep="last").to_numpy()
    return table.filter(pa.array(~dup)) if dup.any() else table


def _keys_of(files: Sequence[Path]) -> pa.Array:
    """The key column of some files, as one flat string array."""
    chunks = []
    for p in files:
        with _reading(p):
            chunks += [c.cast(pa.string())
                       for c in pq.read_table(p, columns=["key"]).column("key").chunks]
    return pa.concat_arrays(chunks) if chunks else pa.array([], type=pa.string())


# ---------------------------------------------------------------- store

class Store:
    """A directory of studies (``--store DIR``)."""

    def __init__(self, root: str | os.PathLike = DEFAULT_STORE, *, durable: bool = True):
        self.root = Path(root)
        self.durable = durable

    def __repr__(self) -> str:
        return f"Store({str(self.root)!r})"

    def study_dir(self, study: str) -> Path:
        return self.root / study

    def check_readable(self) -> None:
        """Raise :class:`StoreIOError` if the store directory does not exist or is not a
        directory (readers would otherwise see an empty store)."""
        if not self.root.exists():
            raise StoreIOError(f"store {self.root} does not exist: give the results "
                               "directory with --store DIR (run a study to create it)")
        if not self.root.is_dir():
            raise StoreIOError(f"store {self.root} is not a directory: give the results "
                               "directory with --store DIR")

    def check_writable_root(self) -> None:
        """Raise :class:`StoreIOError` if the store path exists but is not a directory."""
        if self.root.exists() and not self.root.is_dir():
            raise StoreIOError(f"store {self.root} is not a directory: give the results "
                               "directory with --store DIR")

    def table_dir(self, study: str, table: str) -> Path:
        return self.root / study / table

    def studies(self) -> list[str]:
        """Names of the studies that have a runs table."""
        if not self.root.is_dir():
            return []
        return sorted(p.name for p in self.root.iterdir() if (p / RUNS).is_dir())

    def live_files(self, study: str, table: str) -> list[Path]:
        return _listing(self.table_dir(study, table))[0]

    # -- reading
    def read_runs_table(self, study: str, columns: Sequence[str] | None = None) -> pa.Table:
        """The runs table of a study as Arrow, one row per key (empty if none)."""
        schema = runs_schema()

        def read():
            files = self.live_files(study, RUNS)
            return _dedupe_runs(read_table(files, schema))

        table = _retrying(read)
        return table.select(list(columns)) if columns else table

    def read_runs(self, study: str, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """The runs table of a study as a DataFrame, one row per key."""
        return self.read_runs_table(study, columns).to_pandas()

    def status_by_key(self, study: str) -> dict[str, str]:
        """key → status ("ok" or "failed") of every stored run."""
        t = self.read_runs_table(study, ["key", "status"])
        return dict(zip(t.column("key").to_pylist(), t.column("status").to_pylist(),
                        strict=True))

    def trajectory_schema(self, study: str) -> pa.Schema:
        """The widest trajectories schema among the study's files (8 arms if none)."""
        width = 0
        for p in self.live_files(study, TRAJECTORIES):
            with contextlib.suppress(FileNotFoundError), _reading(p):
                width = max(width, n_arm_columns_of(pq.read_schema(p)))
        return trajectory_schema(width or 8)

    def read_trajectories(self, study: str, keys: Iterable[str] | None = None) -> pd.DataFrame:
        """Trajectory nodes of committed runs (orphans dropped), sorted by key and node."""
        keys = None if keys is None else list(keys)
        committed = pa.array(self.read_runs_table(study, ["key"]).column("key").to_pylist(),
                             type=pa.string())
        if keys is not None:
            committed = pc.filter(committed, pc.is_in(committed, value_set=pa.array(
                keys, type=pa.string())))
        schema = self.trajectory_schema(study)

        def read():
            if keys == []:
                return schema.empty_table()
            flt = None if keys is None else pc.field("key").isin(keys)
            return _dedupe_nodes(read_table(self.live_files(study, TRAJECTORIES), schema,
                                            filter=flt))

        t = _retrying(read)
        t = t.filter(pc.is_in(t.column("key"), value_set=committed))
        return t.sort_by([("key", "ascending"), ("node", "ascending")]).to_pandas()

    def read_trajectory(self, study: str, key: str) -> pd.DataFrame:
        """The nodes of one run (empty if it has none)."""
        return self.read_trajectories(study, [key]).reset_index(drop=True)

    def find(self, key_prefix: str, study: str | None = None
             ) -> list[tuple[str, pd.Series]]:
        """Runs whose key starts with ``key_prefix``, in every study (or in ``study``):
        [(study, row)]."""
        out = []
        for name in ([study] if study is not None else self.studies()):
            t = self.read_runs_table(name)
            mask = pc.starts_with(t.column("key"), key_prefix)
            for _, row in t.filter(mask).to_pandas().iterrows():
                out.append((name, row))
        return out

    # -- writing
    def open(self, study: str, *, n_arm_columns: int = 8, compact_every: int = 64
             ) -> StudyWriter:
        """Open a study for writing: lock it and repair it (see :class:`StudyWriter`)."""
        return StudyWriter(self, study, n_arm_columns=n_arm_columns,
                           compact_every=compact_every)


class StudyWriter:
    """The single writer of one study; use as a context manager.

    Opening takes the study's lock and runs :meth:`repair`; closing compacts and
    releases the lock. :meth:`write` records one finished job durably.
    """

    def __init__(self, store: Store, study: str, *, n_arm_columns: int = 8,
                 compact_every: int = 64):
        self.store, self.study = store, study
        self.durable = store.durable
        self.compact_every = max(1, int(compact_every))
        self.dir = store.study_dir(study)
        self.runs_dir = self.dir / RUNS
        self.traj_dir = self.dir / TRAJECTORIES
        self.history_dir = self.dir / HISTORY
        try:
            for d in (self.runs_dir, self.traj_dir, self.history_dir):
                d.mkdir(parents=True, exist_ok=True)
            self._lock_file = self._acquire_lock()
        except OSError as exc:
            raise io_error(exc, self.dir) from None
        try:
            existing = n_arm_columns_of(store.trajectory_schema(study)) \
                if store.live_files(study, TRAJECTORIES) else 0
            width = max(int(n_arm_columns), existing)
            if not 1 <= width <= MAX_ARMS:
                raise StoreError(f"n_arm_columns = {width} must be in [1, {MAX_ARMS}]")
            self.runs_schema = runs_schema()
            self.traj_schema = trajectory_schema(width)
            self._parts = 0
            #: tables of the part files this writer wrote and has not compacted yet
            self._written: dict[str, dict[str, pa.Table]] = {RUNS: {}, TRAJECTORIES: {}}
            self.last_repair = self.repair()
        except OSError as exc:
            self._release_lock()
            raise io_error(exc, self.dir) from None
        except BaseException:
            self._release_lock()
            raise

    # -- lock
    def _acquire_lock(self):
        path = self.dir / ".lock"
        f = open(path, "a+")  # noqa: SIM115 - held for the writer's lifetime
        if fcntl is not None:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                f.seek(0)
                holder = f.read().strip() or "?"
                f.close()
                raise StoreLocked(f"study {self.study!r} in {self.store.root} is being "
                                  f"written by another process (pid {holder}); wait for it "
                                  f"to finish or stop it") from None
        f.seek(0)
        f.truncate()
        f.write(f"{os.getpid()}\n")
        f.flush()
        return f

    def _release_lock(self):
        f, self._lock_file = getattr(self, "_lock_file", None), None
        if f is not None:
            with contextlib.suppress(OSError):
                if fcntl is not None:
                    fcntl.flock(f.fileno(), fcntl.LOCK_UN)
                f.close()

    def __enter__(self) -> StudyWriter:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        # after an error (e.g. a full disk) only release the lock: the next open repairs
        self.close(compact=exc_type is None)

    def close(self, *, compact: bool = True) -> None:
        """Compact (if anything was written) and release the lock."""
        if self._lock_file is None:
            return
        try:
            if compact:
                self.compact(full=True)
            if self.durable:
                for d in (self.runs_dir, self.traj_dir, self.history_dir):
                    _fsync_dir(d)
        except OSError as exc:
            raise io_error(exc, self.dir) from None
        finally:
            self._release_lock()

    # -- repair and compaction
    def repair(self) -> dict:
        """Make the files consistent after any crash; returns what was done.

        Removes temporary files and files already replaced by a compacted one, removes
        orphan trajectories (no runs row), de-duplicates runs rows and merges part files,
        and rewrites files whose schema differs from the current one.
        """
        report = {"temp_files": 0, "replaced_files": 0, "orphan_trajectories": 0,
                  "compacted": []}
        for d in (self.runs_dir, self.traj_dir, self.history_dir):
            for p in d.iterdir():
                if p.name.startswith(".") and p.name.endswith(".tmp"):
                    p.unlink(missing_ok=True)
                    report["temp_files"] += 1
            _, replaced = _listing(d)
            for p in replaced:
                p.unlink(missing_ok=True)
                report["replaced_files"] += 1
        if self._needs_compaction(self.runs_dir, self.runs_schema):
            self._compact_runs()
            report["compacted"].append(RUNS)
        committed = self._committed_keys()
        traj_keys = pc.unique(_keys_of(self.store.live_files(self.study, TRAJECTORIES)))
        orphans = pc.invert(pc.is_in(traj_keys, value_set=committed))
        report["orphan_trajectories"] = pc.sum(orphans.cast(pa.int64())).as_py() or 0
        if report["orphan_trajectories"] or self._needs_compaction(self.traj_dir,
                                                                   self.traj_schema):
            self._compact_trajectories(keep_keys=committed)
            report["compacted"].append(TRAJECTORIES)
        if self.durable:
            for d in (self.runs_dir, self.traj_dir, self.history_dir):
                _fsync_dir(d)
        return report

    def _needs_compaction(self, directory: Path, schema: pa.Schema) -> bool:
        live, _ = _listing(directory)
        if any("-p-" in p.name for p in live) or len(live) > 1:
            return True
        for p in live:
            with _reading(p):
                if not pq.read_schema(p).remove_metadata().equals(schema.remove_metadata()):
                    return True
        return False

    def _committed_keys(self) -> pa.Array:
        return _keys_of(self.store.live_files(self.study, RUNS))

    def _read(self, directory: Path, schema: pa.Schema, files: list[Path]) -> pa.Table:
        """The rows of ``files``: parts this writer wrote come from memory (reading back
        a one-row, 60-column Parquet file costs ~1.5 ms), the others from disk."""
        cache = self._written.get(directory.name, {})
        if not any(p.name in cache for p in files):
            return read_table(files, schema)
        tables, disk = [], []
        for p in files:
            if p.name in cache:
                if disk:
                    tables.append(read_table(disk, schema))
                    disk = []
                tables.append(cache[p.name])
            else:
                disk.append(p)
        if disk:
            tables.append(read_table(disk, schema))
        return pa.concat_tables(tables).replace_schema_metadata(schema.metadata)

    def _compact(self, directory: Path, schema: pa.Schema, files: list[Path], build,
                 row_group_size: int | None = None) -> Path:
        table = build(self._read(directory, schema, files))
        meta = dict(schema.metadata or {})
        meta[_REPLACES] = json.dumps([p.name for p in files]).encode()
        table = table.replace_schema_metadata(meta)
        out = write_parquet_atomic(table, directory, part_name("c"), durable=self.durable,
                                   row_group_size=row_group_size)
        cache = self._written.get(directory.name, {})
        for p in files:
            p.unlink(missing_ok=True)
            cache.pop(p.name, None)
        if self.durable:
            _fsync_dir(directory)
        return out

    def _compact_runs(self, drop_keys: pa.Array | None = None, parts_only: bool = False):
        files = self.store.live_files(self.study, RUNS)
        if parts_only:
            files = [p for p in files if "-p-" in p.name]
        if not files:
            return

        def build(t):
            t = _dedupe_runs(t)
            if drop_keys is not None:
                t = t.filter(pc.invert(pc.is_in(t.column("key"), value_set=drop_keys)))
            return t

        self._compact(self.runs_dir, self.runs_schema, files, build)

    def _compact_trajectories(self, keep_keys: pa.Array | None = None,
                              parts_only: bool = False):
        files = self.store.live_files(self.study, TRAJECTORIES)
        if parts_only:
            files = [p for p in files if "-p-" in p.name]
        if not files:
            return

        def build(t):
            t = _dedupe_nodes(t)
            if keep_keys is not None:
                t = t.filter(pc.is_in(t.column("key"), value_set=keep_keys))
            return t.sort_by([("key", "ascending"), ("node", "ascending")])

        self._compact(self.traj_dir, self.traj_schema, files, build, row_group_size=65536)

    def compact(self, full: bool = True) -> None:
        """Merge part files: all files into one (``full``) or only the per-job parts."""
        if full:
            if self._needs_compaction(self.runs_dir, self.runs_schema):
                self._compact_runs()
            if self._needs_compaction(self.traj_dir, self.traj_schema):
                self._compact_trajectories(keep_keys=self._committed_keys())
            for d, schema in ((self.runs_dir, self.runs_schema),
                              (self.traj_dir, self.traj_schema)):
                if not _listing(d)[0]:  # so that readers see the columns of an empty table
                    write_parquet_atomic(schema.empty_table(), d, part_name("c"),
                                         durable=self.durable)
        else:
            self._compact_trajectories(parts_only=True)
            self._compact_runs(parts_only=True)
            if len(self.store.live_files(self.study, RUNS)) > 8:
                self.compact(full=True)
        self._parts = 0

    def maybe_compact(self) -> bool:
        """Merge the per-job parts once ``compact_every`` of them have accumulated."""
        if self._parts >= self.compact_every:
            try:
                self.compact(full=False)
            except OSError as exc:
                raise io_error(exc, self.dir) from None
            return True
        return False

    # -- records
    def status_by_key(self) -> dict[str, str]:
        return self.store.status_by_key(self.study)

    def supersede(self, keys: Iterable[str]) -> int:
        """Move the runs rows of ``keys`` to ``history/`` and drop their trajectories.

        Used by ``--retry-failed`` before re-running them, so that a key never has two
        rows. Crash-safe: history is written first, then one compaction drops the rows.
        """
        keys = pa.array(sorted(set(keys)), type=pa.string())
        if len(keys) == 0:
            return 0
        runs = self.store.read_runs_table(self.study)
        old = runs.filter(pc.is_in(runs.column("key"), value_set=keys))
        if old.num_rows == 0:
            return 0
        write_parquet_atomic(old, self.history_dir, part_name("p"), durable=self.durable)
        self._compact_runs(drop_keys=keys)
        self._compact_trajectories(keep_keys=self._committed_keys())
        return old.num_rows

    def write(self, row: dict, trajectory: dict | None = None) -> None:
        """Record one finished job: its trajectory (if any), then its runs row."""
        key = row["key"]
        if trajectory is not None:
            t = trajectory_table(key, trajectory, self.traj_schema)
            p = write_parquet_atomic(t, self.traj_dir, part_name("p"), durable=self.durable,
                                     sync_dir=False, compression=_PART_COMPRESSION)
            self._written[TRAJECTORIES][p.name] = t
        row = dict(row, has_trajectory=trajectory is not None)
        t = rows_to_table([row], self.runs_schema)
        p = write_parquet_atomic(t, self.runs_dir, part_name("p"), durable=self.durable,
                                 sync_dir=False, compression=_PART_COMPRESSION)
        self._written[RUNS][p.name] = t
        self._parts += 1


# ---------------------------------------------------------------- queries and display

class QueryError(StoreError):
    """A bad column name or SQL filter."""


#: Keywords refused in ``--where``: a filter is an expression over the runs columns, not
#: a query of its own (no subqueries, no other tables, no second statement).
_FORBIDDEN_KEYWORDS = frozenset({
    "select", "from", "table", "with", "union", "except", "intersect", "values",
    "summarize", "describe", "show", "pivot", "unpivot", "copy", "attach", "detach",
    "install", "load", "set", "reset", "pragma", "create", "drop", "alter", "insert",
    "update", "delete", "call", "export", "import", "use", "checkpoint", "vacuum",
    "begin", "commit", "rollback", "prepare", "execute", "into", "returning", "lateral",
    "join", "window", "qualify"})

_SORT_ITEM = re.compile(r'\s*("?)([A-Za-z_][A-Za-z0-9_]*)\1(?:\s+(ASC|DESC))?'
                        r"(?:\s+NULLS\s+(FIRST|LAST))?\s*", re.IGNORECASE)


def _unknown_column(c: str, names: Sequence[str], what: str = "column") -> QueryError:
    hint = difflib.get_close_matches(c, names, n=1)
    return QueryError(f"unknown {what} {c!r}" + (f"; did you mean {hint[0]!r}?" if hint
                                                else "") + " (see docs/database.md)")


def check_filter(where: str) -> str:
    """``where`` if it is a plain SQL expression (no comment, no ``;``, no subquery or
    statement keyword); raises :class:`QueryError` otherwise."""
    import duckdb

    try:
        tokens = duckdb.tokenize(where)
    except Exception as exc:  # noqa: BLE001 - any tokenizer failure is a bad filter
        raise QueryError(f"--where {where!r} cannot be parsed: {_short(exc)}") from None
    for n, (pos, kind) in enumerate(tokens):
        end = tokens[n + 1][0] if n + 1 < len(tokens) else len(where)
        text = where[pos:end].strip()
        name = str(kind).rsplit(".", 1)[-1]
        if name == "comment":
            raise QueryError(f"--where {where!r}: comments are not allowed in a filter")
        if name == "operator" and ";" in text:
            raise QueryError(f"--where {where!r}: one expression only (no ';')")
        if name == "keyword" and text.lower() in _FORBIDDEN_KEYWORDS:
            raise QueryError(f"--where {where!r}: {text.upper()} is not allowed: a filter "
                             "is an expression over the runs columns (no subqueries or "
                             "statements)")
    return where


def parse_sort(order_by: str, names: Sequence[str]) -> str:
    """``--sort`` text → a safe ORDER BY clause: comma-separated runs columns, each
    optionally ASC/DESC and NULLS FIRST/LAST; raises :class:`QueryError` otherwise."""
    items = []
    for part in order_by.split(","):
        m = _SORT_ITEM.fullmatch(part)
        if m is None:
            raise QueryError(f"--sort {order_by!r}: give columns, each optionally ASC or "
                             "DESC (and NULLS FIRST/LAST), comma-separated, e.g. "
                             "'dv_total_mps DESC, key'")
        _, col, direction, nulls = m.groups()
        if col not in names:
            raise _unknown_column(col, names, "sort column")
        items.append(f'"{col}"' + (f" {direction.upper()}" if direction else "")
                     + (f" NULLS {nulls.upper()}" if nulls else ""))
    return ", ".join(items)


def sandboxed_duckdb(tables: dict[str, pa.Table]):
    """An in-memory DuckDB connection holding ``tables`` (copied in), then locked down:
    no file system or network access (``enable_external_access = false``), no
    extension auto-loading or installing, and the configuration locked
    (``lock_configuration = true``) so that no statement can undo it."""
    import duckdb

    con = duckdb.connect(":memory:", config={"autoinstall_known_extensions": False,
                                             "autoload_known_extensions": False})
    try:
        for name, table in tables.items():
            src = f"__src_{name}"
            con.register(src, table)
            con.execute(f'CREATE TABLE "{name}" AS SELECT * FROM "{src}"')
            con.unregister(src)
        con.execute("SET enable_external_access = false")
        con.execute("SET lock_configuration = true")
    except BaseException:
        con.close()
        raise
    return con


def run_select(con, sql: str):
    """Execute ``sql`` on a sandboxed connection if it is exactly one SELECT statement."""
    import duckdb

    try:
        statements = duckdb.extract_statements(sql)
    except duckdb.Error as exc:
        raise QueryError(f"invalid query: {_short(exc)}") from None
    if len(statements) != 1 or statements[0].type != duckdb.StatementType.SELECT:
        raise QueryError("invalid query: one SELECT statement only")
    try:
        return con.execute(sql).df()
    except duckdb.Error as exc:
        raise QueryError(f"invalid query: {_short(exc)}") from None


_GRID_INDEX = "__grid_index"


def query_runs(store: Store, study: str, *, where: str | None = None,
               columns: Sequence[str] | None = None, keys: Iterable[str] | None = None,
               order_by: str | None = None, limit: int | None = None,
               grid_order: Sequence[str] | None = None) -> pd.DataFrame:
    """Runs of a study filtered with a DuckDB SQL expression, in a sandbox.

    where : a SQL boolean expression over runs columns, e.g.
        ``"status = 'ok' AND savings_pct > 30"`` (no subqueries, comments or ``;``).
    columns : columns to return (default all); unknown names raise :class:`QueryError`.
    keys : restrict to these keys (e.g. the study's current grid).
    order_by : runs columns, each optionally ASC/DESC, e.g. ``"dv_total_mps DESC"``.
    grid_order : keys in the study's grid order: without ``order_by`` the rows come in
        this order (rows whose keys are not in it last, by key).

    The query runs in an in-memory DuckDB without file or network access
    (:func:`sandboxed_duckdb`), as exactly one SELECT statement.
    """
    table = store.read_runs_table(study)
    if keys is not None:
        table = table.filter(pc.is_in(table.column("key"),
                                      value_set=pa.array(list(keys), type=pa.string())))
    names = table.column_names
    cols = list(columns) if columns else names
    for c in cols:
        if c not in names:
            raise _unknown_column(c, names)
    sql = "SELECT " + ", ".join(f'"{c}"' for c in cols) + " FROM runs"
    if where:
        sql += f" WHERE ({check_filter(where)}\n)"
    if order_by:
        sql += f" ORDER BY {parse_sort(order_by, names)}"
    elif grid_order is not None:
        idx = pc.index_in(table.column("key"),
                          value_set=pa.array(list(grid_order), type=pa.string()))
        table = table.append_column(_GRID_INDEX, idx.cast(pa.int64()))
        sql += f' ORDER BY "{_GRID_INDEX}" NULLS LAST, "key"'
    if limit is not None:
        sql += f" LIMIT {int(limit)}"
    con = sandboxed_duckdb({"runs": table})
    try:
        return run_select(con, sql)
    finally:
        con.close()


def format_run(study: str, row: pd.Series | dict, trajectory_nodes: int | None = None) -> str:
    """One run's parameters, solver record and results, grouped, with units."""
    row = dict(row)
    lines = [f"run {row.get('key')}  (study {study})"]
    titles = {"parameter": "parameters", "effort": "effort limits", "solver": "solver record",
              "result": "results", "provenance": "provenance"}
    for group, title in titles.items():
        lines.append(f"  {title}:")
        for c in RUNS_COLUMNS:
            if c.group != group or c.name in ("params_json",):
                continue
            v = row.get(c.name)
            if v is None or (isinstance(v, float) and np.isnan(v)):
                if c.name in ("extra_json", "retry_reason"):
                    continue
                txt = "—"
            elif isinstance(v, float):
                txt = f"{v:.6g}"
            else:
                txt = str(v)
            unit = f" {c.unit}" if c.unit and txt != "—" else ""
            lines.append(f"    {c.name:<28} {txt}{unit}")
    if trajectory_nodes is not None:
        lines.append(f"  trajectory: {trajectory_nodes} nodes")
    return "\n".join(lines)
