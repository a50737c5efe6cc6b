"""The embedded results store: versioned Parquet tables, batched writes, tiered merges.

Layout of a store directory (``--store DIR``, default ``data/``)::

    DIR/NAME/runs/*.parquet          one row per job key (schema: tradespace.schema)
    DIR/NAME/trajectories/*.parquet  one row per (key, node)
    DIR/NAME/history/*.parquet       failed runs rows replaced by --retry-failed
    DIR/NAME/.lock                   held (flock) by the one process writing the study

``runs``, ``trajectories`` and ``history`` are symlinks into the current version of the
study (``DIR/NAME/current -> versions/vNNNNNN``; see :mod:`tradespace.store_layout`), so
``pandas.read_parquet(DIR/NAME/runs)``, ``pyarrow.dataset``, polars and DuckDB's
``read_parquet('DIR/NAME/runs/*.parquet')`` read them without this package.

How the guarantees are kept
---------------------------
* **Batched, atomic files.** The writer buffers finished jobs and writes one part file
  per table per batch (every ``batch_rows`` rows or ``batch_s`` seconds, whichever comes
  first, and when it is closed, also by an exception or Ctrl-C). Every file is written
  under a temporary name starting with ``.`` (ignored by pyarrow, pandas and the
  ``*.parquet`` glob), fdatasync'ed and renamed into place. ``kill -9`` loses at most the
  unwritten batch (those jobs simply run again), never a partial file.
* **Commit marker.** A batch's trajectory part is written before its runs part; the runs
  row commits the job. Trajectories without a runs row (a kill between the two) are
  removed when the study is next opened for writing.
* **Tiered compaction, constant cost per job.** Batch parts are level 0; when
  ``fanout`` files of one level exist they are merged (streamed row group by row group,
  never the whole table in memory) into one file of the next level, so each row is
  rewritten O(log N) times and the number of files stays O(fanout × log N).
* **Readers never see a duplicate.** A merge builds the *next version* (hard links to
  the files it keeps plus the merged file) and switches ``current`` with one atomic
  rename; the files it replaced stay in the retired version for a grace period. So at
  every instant, and after ``kill -9`` at any point, the tables on disk hold each key
  once. A reader that resolves the path first (``os.path.realpath``, as this module's
  readers do) never fails either; a reader that lists ``DIR/NAME/runs`` and opens its
  files after a switch may find one gone (FileNotFoundError: read again) -- no file
  layout can prevent that for readers that re-resolve the path per file.
* **Schema versions.** Files carry ``tradespace.schema_version``; older files are
  passed through :func:`tradespace.schema.migrate`; a file of a newer version, or with
  columns this version does not know, is never rewritten (a :class:`StoreError` says
  which file and what to do).
* **Single writer.** Opening a study for writing takes an exclusive ``flock`` on
  ``DIR/NAME/.lock``; the OS releases it when the process dies, even by ``kill -9``.

``tradespace store check`` / ``store repair`` (:mod:`tradespace.store_check`) verify a
study and quarantine unreadable files (their jobs become pending again).
"""

from __future__ import annotations

import contextlib
import difflib
import errno
import json
import math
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

from . import schema as _schema
from . import store_layout as L
from .schema import (
    MAX_ARMS,
    RUNS_COLUMNS,
    SCHEMA_VERSION,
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
#: A batch is written every BATCH_ROWS finished jobs or BATCH_S seconds, whichever first.
BATCH_ROWS, BATCH_S = 256, 2.0
#: Files of one level merged into one file of the next level.
FANOUT = 8
_LEVEL = re.compile(r"-(p|c(\d*))-")
_VERSION_KEY = b"tradespace.schema_version"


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
                        "the store (`tradespace store repair STUDY.toml` does, and the "
                        "jobs it held simply run again) and retry")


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
        required = _REQUIRED.get(table or Path(p).parent.name.split(".")[0], ("key",))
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

def _stamp(path: Path) -> int | None:
    head = path.name.split("-", 1)[0]
    return int(head) if head.isdigit() else None


def part_name(kind: str, inputs: Sequence[Path] = ()) -> str:
    """A new file name: unique, ``kind`` "p" (part) or "cN" (merged at level N), led by
    a time stamp: now for a new batch, the newest input's for a file merged or
    rewritten from ``inputs``. So name order is the order the rows were written in (the
    tiers merge a level's oldest files), and "the last copy in name order" is the
    latest."""
    stamps = [t for t in map(_stamp, inputs) if t is not None]
    stamp = max(stamps) if stamps else time.time_ns()
    return f"{stamp:020d}-{kind}-{os.getpid()}-{secrets.token_hex(4)}.parquet"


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
    with _atomic_file(directory, name, durable) as f:
        pq.write_table(table, f, compression=compression, row_group_size=row_group_size)
    if durable and sync_dir:
        L.fsync_dir(directory)
    return directory / name


@contextlib.contextmanager
def _atomic_file(directory: Path, name: str, durable: bool):
    """A binary file to write, under a temporary name starting with ``.`` (which
    readers ignore); on success flushed, fdatasync'ed (``durable``) and renamed to
    ``directory/name``; on any failure removed (an OSError becomes a
    :class:`StoreIOError`)."""
    final = directory / name
    tmp = directory / f".{name}.{secrets.token_hex(3)}.tmp"
    try:
        with open(tmp, "wb") as f:
            yield f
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


def _file_info(path: Path) -> tuple[str, tuple[str, ...], int]:
    """(schema version, column names, rows) of a data file, from its footer (cached:
    files are immutable once renamed into place)."""
    st = os.stat(path)
    return _file_info_cached(str(path), st.st_size, st.st_mtime_ns, st.st_ino)


@lru_cache(maxsize=8192)
def _file_info_cached(path: str, size: int, mtime_ns: int, ino: int):
    md = pq.read_metadata(path)
    sch = md.schema.to_arrow_schema()
    meta = sch.metadata or {}
    version = meta.get(_VERSION_KEY, b"1").decode()
    return version, tuple(sch.names), md.num_rows


def _known_columns(kind: str) -> set[str]:
    return set((trajectory_schema(MAX_ARMS) if kind == TRAJECTORIES else runs_schema()).names)


def check_file(path: Path, kind: str) -> tuple[str, tuple[str, ...], int]:
    """:func:`_file_info` of a file of table ``kind``, refusing a file of a newer schema
    version or with columns this version does not know (a :class:`StoreError` naming
    the file and what to do)."""
    with _reading(path, kind):
        version, names, rows = _file_info(path)
    missing = [c for c in _REQUIRED.get(kind, ("key",)) if c not in names]
    if missing:
        raise corrupt_file_error(path, f"a Parquet file without the {kind} column(s) "
                                 f"{', '.join(missing)}: not written by tradespace")
    try:
        newer = int(version) > int(SCHEMA_VERSION)
    except ValueError:
        newer = True
    if newer:
        raise StoreError(f"{path}: written with schema version {version}, newer than this "
                         f"tradespace's {SCHEMA_VERSION}; use a newer tradespace for this "
                         "store (this version never rewrites it)")
    if version == SCHEMA_VERSION:
        unknown = [c for c in names if c not in _known_columns(kind)]
        if unknown:
            raise StoreError(f"{path}: column(s) {', '.join(unknown)} unknown to this "
                             f"tradespace (schema version {SCHEMA_VERSION}); it was "
                             "probably written by a newer tradespace: use that version for "
                             "this store (this version never rewrites it, so nothing is "
                             "dropped)")
    return version, names, rows


def _migrate(table: pa.Table, kind: str, version: str, path: Path) -> pa.Table:
    try:
        return _schema.migrate(table, kind, version)
    except ValueError as exc:     # schema.SchemaError
        raise StoreError(f"{path}: {exc}; use a newer tradespace for this store") from None


def read_table(files: Sequence[Path], schema: pa.Schema, filter=None, *,
               kind: str | None = None) -> pa.Table:
    """The rows of ``files`` (in file order) with exactly ``schema``'s columns.

    One multi-threaded dataset scan; a file missing a column gives nulls. Files of an
    older schema version are read one by one through :func:`tradespace.schema.migrate`;
    a file of a newer version raises :class:`StoreError`. Falls back to reading file by
    file (casting types) if the files' types do not match the schema.
    """
    if not files:
        return schema.empty_table()
    kind = kind or Path(files[0]).parent.name.split(".")[0]
    old = set()
    for p in files:
        try:
            version = check_file(p, kind)[0] if kind in _REQUIRED else SCHEMA_VERSION
        except StoreError as exc:
            if "unknown to this" in str(exc):
                continue      # reading ignores columns it does not know
            raise
        if version != SCHEMA_VERSION:
            old.add(p)
    if old:
        tables = []
        for p in files:
            with _reading(p, kind):
                t = pq.read_table(p)
            if p in old:
                t = _migrate(t, kind, check_file(p, kind)[0], p)
            tables.append(align(t, schema))
        t = pa.concat_tables(tables)
        return t if filter is None else t.filter(filter)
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
        """The data files of a table now (symlinks resolved: every listed file stays
        readable for the layout's grace period)."""
        sdir = self.study_dir(study)
        d = L.resolved_table_dir(sdir, table)
        if L.current_version(sdir) is not None:
            try:
                return L.table_files(d)
            except PermissionError as exc:
                raise io_error(exc, d) from None
        return _listing(d)[0]

    # -- reading
    def read_runs_table(self, study: str, columns: Sequence[str] | None = None) -> pa.Table:
        """The runs table of a study as Arrow, one row per key (empty if none)."""
        schema = runs_schema()
        if columns:
            need = list(dict.fromkeys([*columns, "key", "finished_at"]))
            schema = pa.schema([schema.field(c) for c in need if c in schema.names],
                               metadata=schema.metadata)

        def read():
            files = self.live_files(study, RUNS)
            return _dedupe_runs(read_table(files, schema, kind=RUNS))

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
        return trajectory_schema(min(max(width, 1), MAX_ARMS) if width else 8)

    def read_trajectories(self, study: str, keys: Iterable[str] | None = None) -> pd.DataFrame:
        """Trajectory nodes of committed runs (orphans dropped), sorted by key and node."""
        keys = None if keys is None else list(keys)
        committed = self.read_runs_table(study, ["key"]).column("key").cast(pa.string())
        if keys is not None:
            committed = pc.filter(committed, pc.is_in(committed, value_set=pa.array(
                keys, type=pa.string())))
        schema = self.trajectory_schema(study)

        def read():
            if keys == []:
                return schema.empty_table()
            flt = None if keys is None else pc.field("key").isin(keys)
            return _dedupe_nodes(read_table(self.live_files(study, TRAJECTORIES), schema,
                                            filter=flt, kind=TRAJECTORIES))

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
    def open(self, study: str, *, n_arm_columns: int = 8, compact_every: int | None = None,
             batch_rows: int | None = None, batch_s: float | None = None,
             fanout: int = FANOUT) -> StudyWriter:
        """Open a study for writing: lock it and repair it (see :class:`StudyWriter`)."""
        return StudyWriter(self, study, n_arm_columns=n_arm_columns,
                           compact_every=compact_every, batch_rows=batch_rows,
                           batch_s=batch_s, fanout=fanout)


def acquire_lock(study_dir: Path, study: str, root: Path):
    """Take the study's exclusive writer lock (an open file; close it to release)."""
    path = study_dir / ".lock"
    f = open(path, "a+")  # noqa: SIM115 - held for the writer's lifetime
    if fcntl is not None:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            holder = f.read().strip() or "?"
            f.close()
            raise StoreLocked(f"study {study!r} in {root} is being written by another "
                              f"process (pid {holder}); wait for it to finish or stop "
                              "it") from None
    f.seek(0)
    f.truncate()
    f.write(f"{os.getpid()}\n")
    f.flush()
    return f


def release_lock(f) -> None:
    if f is not None:
        with contextlib.suppress(OSError):
            if fcntl is not None:
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)
            f.close()


def level_of(path: Path, rows: int | None = None) -> int:
    """Tier of a file: 0 for a batch part, N for a file merged at level N (a legacy
    compacted file's level follows from its row count)."""
    m = _LEVEL.search(path.name)
    if m and m.group(1) == "p":
        return 0
    if m and m.group(2):
        return int(m.group(2))
    if rows is None:
        rows = _file_info(path)[2]
    return max(1, round(math.log(max(rows, 1) / BATCH_ROWS, FANOUT))) if rows else 0


class StudyWriter:
    """The single writer of one study; use as a context manager.

    Opening takes the study's lock and runs :meth:`repair`. :meth:`write` buffers one
    finished job; a batch is written every ``batch_rows`` rows or ``batch_s`` seconds
    (checked by :meth:`maybe_compact`, which the run loop calls often), and always by
    :meth:`close` -- also when the block exits by an exception or Ctrl-C. A ``kill -9``
    loses at most the unwritten batch (those jobs run again).
    """

    def __init__(self, store: Store, study: str, *, n_arm_columns: int = 8,
                 compact_every: int | None = None, batch_rows: int | None = None,
                 batch_s: float | None = None, fanout: int = FANOUT):
        self.store, self.study = store, study
        self.durable = store.durable
        env_rows = os.environ.get("TRADESPACE_STORE_BATCH_ROWS")
        self.batch_rows = max(1, int(env_rows or batch_rows or BATCH_ROWS))
        self.batch_s = BATCH_S if batch_s is None else float(batch_s)
        self.fanout = max(2, int(fanout))
        del compact_every   # accepted for old callers: the tiers decide when to merge
        self.dir = store.study_dir(study)
        self._rows: list[dict] = []
        self._nodes_to_dedupe = False   # set when a runs merge dropped a key's older row
        self._trajs: list[pa.Table] = []
        self._t_first = 0.0
        self._lock_file = None
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            self._lock_file = acquire_lock(self.dir, study, store.root)
        except OSError as exc:
            raise io_error(exc, self.dir) from None
        try:
            legacy = self._legacy_cleanup()
            self.layout_report = L.ensure_layout(self.dir, self.durable)
            width = max(int(n_arm_columns), self._stored_width())
            if not 1 <= width <= MAX_ARMS:
                raise StoreError(f"n_arm_columns = {width} must be in [1, {MAX_ARMS}]")
            self.runs_schema = runs_schema()
            self.traj_schema = trajectory_schema(width)
            self.last_repair = self.repair()
            self.last_repair["temp_files"] += legacy["temp_files"]
            self.last_repair["replaced_files"] += legacy["replaced_files"]
        except OSError as exc:
            self._release_lock()
            raise io_error(exc, self.dir) from None
        except BaseException:
            self._release_lock()
            raise

    # -- paths and files
    def table_dir(self, table: str) -> Path:
        """The current version's directory of ``table`` (where batches go)."""
        return L.resolved_table_dir(self.dir, table)

    def files(self, table: str) -> list[Path]:
        return L.table_files(self.table_dir(table))

    def _schema_of(self, table: str) -> pa.Schema:
        return self.traj_schema if table == TRAJECTORIES else self.runs_schema

    def _stored_width(self) -> int:
        width = 0
        for p in self.files(TRAJECTORIES):
            with _reading(p, TRAJECTORIES):
                width = max(width, n_arm_columns_of(pq.read_schema(p)))
        return width

    def _legacy_cleanup(self) -> dict:
        """Before a legacy study (tables as plain directories) is converted: remove
        its temporary files and the files a compacted file already replaced."""
        report = {"temp_files": 0, "replaced_files": 0}
        if L.current_version(self.dir) is not None:
            return report
        for t in L.TABLE_NAMES:
            d = self.dir / t
            if not d.is_dir() or d.is_symlink():
                continue
            for p in d.iterdir():
                if p.name.startswith(".") and p.name.endswith(".tmp"):
                    p.unlink(missing_ok=True)
                    report["temp_files"] += 1
            for p in _listing(d)[1]:
                p.unlink(missing_ok=True)
                report["replaced_files"] += 1
        return report

    # -- lock
    def _release_lock(self):
        f, self._lock_file = self._lock_file, None
        release_lock(f)

    def __enter__(self) -> StudyWriter:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        # after an error only write the buffered batch and release the lock
        if exc_type is None:
            self.close()
            return
        try:
            self.close(compact=False)
        except Exception:  # noqa: BLE001 - the original error is the one to report
            self._release_lock()

    def close(self, *, compact: bool = True) -> None:
        """Write the buffered batch, merge tiers (``compact``) and release the lock."""
        if self._lock_file is None:
            return
        try:
            self.flush()
            if compact:
                self._tiered()
                if _has_duplicates(_keys_of(self.files(RUNS))):
                    self._dedupe_all()
                self._ensure_nonempty()
                L.collect_garbage(self.dir)
        except OSError as exc:
            raise io_error(exc, self.dir) from None
        finally:
            self._release_lock()

    # -- repair
    def repair(self) -> dict:
        """Make the files consistent after any crash; returns what was done.

        Removes temporary files, refuses files of a newer schema or with unknown
        columns, rewrites files of an older schema (through :func:`schema.migrate`) or a
        narrower trajectories schema, de-duplicates runs rows and removes orphan
        trajectories (no runs row). Unpublished versions were removed on open.
        """
        report = {"temp_files": 0, "replaced_files": 0, "orphan_trajectories": 0,
                  "compacted": [], "rewritten": 0,
                  "unpublished_versions": self.layout_report["unpublished_versions"]}
        for t in L.TABLE_NAMES:
            for p in self.table_dir(t).iterdir():
                if p.name.startswith(".") and p.name.endswith(".tmp"):
                    p.unlink(missing_ok=True)
                    report["temp_files"] += 1
        rewrite: dict[str, list[Path]] = {}
        for t in L.TABLE_NAMES:
            target = self._schema_of(t)
            for p in self.files(t):
                version, names, _ = check_file(p, t)
                if version != SCHEMA_VERSION or names != tuple(target.names):
                    rewrite.setdefault(t, []).append(p)
        for t, files in rewrite.items():
            for p in files:
                self._merge(t, [p], level=level_of(p))
                report["rewritten"] += 1
        keys = _keys_of(self.files(RUNS))
        if _has_duplicates(keys):
            self._dedupe_all()
            report["compacted"].append(RUNS)
            keys = _keys_of(self.files(RUNS))
        committed = pc.unique(keys)
        drop, add = [], []
        for p in self.files(TRAJECTORIES):
            if level_of(p) != 0:
                continue      # merged files never hold orphans: repair ran before
            tk = pc.unique(_keys_of([p]))
            orphan = pc.invert(pc.is_in(tk, value_set=committed))
            n = pc.sum(orphan.cast(pa.int64())).as_py() or 0
            if n:
                report["orphan_trajectories"] += n
                drop.append(p.name)
                add.append(self._writer_of(TRAJECTORIES, [p], level=0, keep=committed))
        if drop:
            L.publish(self.dir, {TRAJECTORIES: drop}, {TRAJECTORIES: add},
                      durable=self.durable)
            report["compacted"].append(TRAJECTORIES)
        L.collect_garbage(self.dir)
        return report

    def _ensure_nonempty(self) -> None:
        """Every table has a file, so a plain reader sees its columns when empty."""
        for t in L.TABLE_NAMES:
            if not self.files(t):
                write_parquet_atomic(self._schema_of(t).empty_table(), self.table_dir(t),
                                     part_name("p"), durable=self.durable)

    # -- merging
    def _writer_of(self, table: str, inputs: list[Path], *, level: int,
                   keep: pa.Array | None = None, drop_keys: pa.Array | None = None,
                   dedupe: bool = False):
        schema = self._schema_of(table)
        masks = _dedupe_masks(inputs) if dedupe and table != TRAJECTORIES else None
        if masks is not None and table == RUNS:
            # a key was written twice (direct use of the writer): its older trajectory
            # nodes go too, once the runs merge is published
            self._nodes_to_dedupe = True

        def write(directory: Path) -> Path | None:
            return stream_merge(inputs, directory, part_name(f"c{level}", inputs), schema,
                                kind=table, keep=keep, drop_keys=drop_keys, masks=masks,
                                durable=self.durable)
        return write

    def _merge(self, table: str, inputs: list[Path], *, level: int | None = None,
               dedupe: bool = False) -> None:
        if not inputs:
            return
        if level is None:
            level = max(level_of(p) for p in inputs) + 1
        L.publish(self.dir, {table: [p.name for p in inputs]},
                  {table: [self._writer_of(table, inputs, level=level, dedupe=dedupe)]},
                  durable=self.durable)

    def _dedupe_all(self) -> None:
        """A key written twice (only by direct use of the writer: a run never does):
        merge every runs file keeping the latest row, and every trajectories file
        keeping the latest copy of each node."""
        self._merge(RUNS, self.files(RUNS), dedupe=True)
        self._dedupe_nodes()

    def _dedupe_nodes(self) -> None:
        """Keep the last copy (name order: the latest written) of each (key, node)."""
        self._nodes_to_dedupe = False
        files = self.files(TRAJECTORIES)
        masks = _node_masks(files) if files else None
        if masks is not None:
            level = max(level_of(p) for p in files) + 1

            def write(directory: Path) -> Path:
                return stream_merge(files, directory, part_name(f"c{level}", files),
                                    self.traj_schema, kind=TRAJECTORIES, masks=masks,
                                    durable=self.durable)
            L.publish(self.dir, {TRAJECTORIES: [p.name for p in files]},
                      {TRAJECTORIES: [write]}, durable=self.durable)

    def _tiered(self) -> int:
        """Merge ``fanout`` files of one level into one of the next, while any level has
        that many; returns the number of merges."""
        n = 0
        for t in (TRAJECTORIES, RUNS, HISTORY):
            while True:
                by_level: dict[int, list[Path]] = {}
                for p in self.files(t):
                    by_level.setdefault(level_of(p), []).append(p)
                full = [lv for lv, fs in sorted(by_level.items()) if len(fs) >= self.fanout]
                if not full:
                    break
                lv = full[0]
                self._merge(t, by_level[lv][: self.fanout], level=lv + 1,
                            dedupe=t != TRAJECTORIES)
                n += 1
        if self._nodes_to_dedupe:
            self._dedupe_nodes()
        return n

    def compact(self, full: bool = True) -> None:
        """Write the buffered batch, then merge: every file of each table into one
        (``full``), or by tiers."""
        self.flush()
        try:
            if full:
                for t in L.TABLE_NAMES:
                    files = self.files(t)
                    if len(files) > 1:
                        self._merge(t, files, dedupe=t != TRAJECTORIES)
                if self._nodes_to_dedupe:
                    self._dedupe_nodes()
            else:
                self._tiered()
        except OSError as exc:
            raise io_error(exc, self.dir) from None

    def maybe_compact(self) -> bool:
        """Write the buffered batch if it is due (``batch_rows`` rows or ``batch_s``
        seconds old), then merge full tiers. Cheap when nothing is due."""
        if not self._rows:
            return False
        if len(self._rows) < self.batch_rows and \
                time.monotonic() - self._t_first < self.batch_s:
            return False
        try:
            self.flush()
            return self._tiered() > 0
        except OSError as exc:
            raise io_error(exc, self.dir) from None

    # -- records
    def status_by_key(self) -> dict[str, str]:
        self.flush()
        return self.store.status_by_key(self.study)

    def supersede(self, keys: Iterable[str]) -> int:
        """Move the runs rows of ``keys`` to ``history/`` and drop their trajectories.

        Used by ``--retry-failed`` before re-running them, so that a key never has two
        rows. Crash-safe: history is written first, then one version switch drops the
        rows and their trajectories together.
        """
        self.flush()
        keys = pa.array(sorted(set(keys)), type=pa.string())
        if len(keys) == 0:
            return 0
        runs = self.store.read_runs_table(self.study)
        old = runs.filter(pc.is_in(runs.column("key"), value_set=keys))
        if old.num_rows == 0:
            return 0
        write_parquet_atomic(align(old, self.runs_schema), self.table_dir(HISTORY),
                             part_name("p"), durable=self.durable)
        drop: dict[str, list[str]] = {}
        add: dict[str, list] = {}
        for t in (RUNS, TRAJECTORIES):
            for p in self.files(t):
                hit = pc.any(pc.is_in(_keys_of([p]), value_set=keys)).as_py()
                if hit:
                    drop.setdefault(t, []).append(p.name)
                    add.setdefault(t, []).append(
                        self._writer_of(t, [p], level=level_of(p), drop_keys=keys))
        L.publish(self.dir, drop, add, durable=self.durable)
        return old.num_rows

    def write(self, row: dict, trajectory: dict | None = None) -> None:
        """Buffer one finished job: its runs row and trajectory (if any). Raises
        ValueError at once for an invalid trajectory (nothing buffered then)."""
        if trajectory is not None:
            self._trajs.append(trajectory_table(row["key"], trajectory, self.traj_schema))
        if not self._rows:
            self._t_first = time.monotonic()
        self._rows.append(dict(row, has_trajectory=trajectory is not None))

    def buffered_trajectory(self, key: str) -> pd.DataFrame | None:
        """The trajectory of ``key`` if it is in the batch not yet written (as
        :meth:`Store.read_trajectory` gives it once written), else None."""
        for t in reversed(self._trajs):
            if len(t) and t.column("key")[0].as_py() == key:
                return t.to_pandas().sort_values("node").reset_index(drop=True)
        return None

    def flush(self) -> None:
        """Write the buffered batch: its trajectories part, then its runs part (the
        commit). The buffer is emptied even if a write fails (those jobs re-run)."""
        if not self._rows:
            return
        rows, trajs = self._rows, self._trajs
        self._rows, self._trajs = [], []
        runs = _dedupe_runs(rows_to_table(rows, self.runs_schema))
        if trajs:
            t = _dedupe_nodes(pa.concat_tables(trajs))
            write_parquet_atomic(t, self.table_dir(TRAJECTORIES), part_name("p"),
                                 durable=self.durable)
        write_parquet_atomic(runs, self.table_dir(RUNS), part_name("p"),
                             durable=self.durable)


def _has_duplicates(keys: pa.Array) -> bool:
    return len(keys) > 0 and pc.count_distinct(keys).as_py() < len(keys)


def _dedupe_masks(files: Sequence[Path]) -> dict[str, np.ndarray] | None:
    """file name → keep-mask over its rows so that each key is kept once (the latest
    ``finished_at`` wins; ties: the later file/row); None if the keys are unique."""
    parts = []
    for i, p in enumerate(files):
        with _reading(p, RUNS):
            t = pq.read_table(p, columns=["key", "finished_at"])
        fin = t.column("finished_at").cast(pa.int64()).fill_null(np.iinfo(np.int64).min)
        parts.append(pd.DataFrame({"key": t.column("key").cast(pa.string()).to_numpy(
            zero_copy_only=False), "fin": fin.to_numpy(), "f": i,
            "r": np.arange(t.num_rows)}))
    df = pd.concat(parts, ignore_index=True)
    if df.key.is_unique:
        return None
    keep = np.zeros(len(df), bool)
    keep[df.sort_values(["fin", "f", "r"]).drop_duplicates("key", keep="last").index] = True
    df["keep"] = keep
    return {files[i].name: g.sort_values("r").keep.to_numpy() for i, g in df.groupby("f")}


def _node_masks(files: Sequence[Path]) -> dict[str, np.ndarray] | None:
    """file name → keep-mask keeping the last copy (file order) of each (key, node);
    None if there is no duplicate."""
    parts = []
    for i, p in enumerate(files):
        with _reading(p, TRAJECTORIES):
            t = pq.read_table(p, columns=["key", "node"])
        parts.append(pd.DataFrame({"key": t.column("key").cast(pa.string()).to_numpy(
            zero_copy_only=False), "node": t.column("node").to_numpy(), "f": i}))
    df = pd.concat(parts, ignore_index=True)
    keep = ~df.duplicated(["key", "node"], keep="last").to_numpy()
    if keep.all():
        return None
    df["keep"] = keep
    return {files[i].name: g.keep.to_numpy() for i, g in df.groupby("f")}


def stream_merge(inputs: Sequence[Path], directory: Path, name: str, schema: pa.Schema, *,
                 kind: str, keep: pa.Array | None = None, drop_keys: pa.Array | None = None,
                 masks: dict[str, np.ndarray] | None = None, durable: bool = True,
                 chunk_rows: int = 65536) -> Path:
    """Merge ``inputs`` into ``directory/name`` row group by row group (bounded memory),
    migrated and aligned to ``schema``, optionally filtered; atomic like
    :func:`write_parquet_atomic`."""
    with _atomic_file(directory, name, durable) as f:
        writer = pq.ParquetWriter(f, schema, compression=_COMPRESSION)
        buf: list[pa.Table] = []
        n = 0
        for p in inputs:
            version = check_file(p, kind)[0]
            with _reading(p, kind):
                pf = pq.ParquetFile(p)
                offset = 0
                for g in range(pf.num_row_groups):
                    t = pf.read_row_group(g)
                    rows = t.num_rows
                    if version != SCHEMA_VERSION:
                        t = _migrate(t, kind, version, p)
                    t = align(t, schema)
                    if masks is not None and p.name in masks:
                        t = t.filter(pa.array(masks[p.name][offset: offset + rows]))
                    offset += rows
                    if keep is not None:
                        t = t.filter(pc.is_in(t.column("key"), value_set=keep))
                    if drop_keys is not None:
                        t = t.filter(pc.invert(pc.is_in(t.column("key"),
                                                        value_set=drop_keys)))
                    buf.append(t)
                    n += t.num_rows
                    if n >= chunk_rows:
                        writer.write_table(pa.concat_tables(buf), row_group_size=n)
                        buf, n = [], 0
        if buf:
            writer.write_table(pa.concat_tables(buf), row_group_size=max(n, 1))
        writer.close()
    return directory / name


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
