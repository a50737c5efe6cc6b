"""Parquet files of the store: errors, names, atomic writes, checked reads (a one-line
error naming a bad file; older schema versions migrated), tables from records and
de-duplication: the pieces the reader, the writer and check/repair share."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import secrets
import sys
import time
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from . import layout as L
from .schema import (
    SCHEMA_VERSION,
    align,
    migrate,
    n_arm_columns_of,
    runs_schema,
    table_schema,
)

RUNS, TRAJECTORIES, HISTORY = "runs", "trajectories", "history"
#: The Monte Carlo tables: one row per sample (keyed like runs), its flown nodes (keyed
#: like trajectories, by sample key and node).
SAMPLES, SAMPLE_TRAJECTORIES = "samples", "sample_trajectories"
#: Tables of one row per (key, node); the others hold one row per key.
NODE_TABLES = (TRAJECTORIES, SAMPLE_TRAJECTORIES)
#: Each node table and the table whose rows commit its keys (a node table's key with
#: no row there is an orphan of a batch never committed).
COMMITTED_BY = {TRAJECTORIES: RUNS, SAMPLE_TRAJECTORIES: SAMPLES}
DEFAULT_STORE = Path("data")
_REPLACES_KEY = b"tradespace.replaces"
#: Compression of every file the store writes.
COMPRESSION = "zstd"
#: A batch is written every BATCH_ROWS finished jobs or BATCH_S seconds, whichever first.
BATCH_ROWS, BATCH_S = 256, 2.0
#: Files of one level merged into one file of the next level.
FANOUT = 8
#: During a run, merges (each a version switch) happen at most every MERGE_S seconds
#: (or when many batch files wait: writer.WAITING_BATCHES); batch files accumulate
#: meanwhile (the merge when the writer closes is not delayed).
MERGE_S = float(os.environ.get("TRADESPACE_STORE_MERGE_S", "30"))
LEVEL_PATTERN = re.compile(r"-(p|c(\d*))-")
_VERSION_KEY = b"tradespace.schema_version"


class StoreError(RuntimeError):
    """A problem with the store that stops a command (not a solver failure)."""


class StoreLocked(StoreError):
    """Another process is writing this study."""


class StoreCorrupt(StoreError):
    """A file in the store is not a readable Parquet file of this store's tables."""


class StoreForeign(StoreCorrupt):
    """A readable Parquet file in a table directory that this store did not write (other
    columns, no or a non-text ``key`` column, null keys, wrong types): never merged,
    moved to ``quarantine/`` by the next writer or ``tradespace store repair``."""


class StoreIOError(StoreError):
    """The store cannot be read or written (permissions, a full disk, a bad path)."""


#: Columns a file of each table must have (a Parquet file without them is foreign).
REQUIRED_COLUMNS = {RUNS: ("key", "status"), HISTORY: ("key", "status"),
             TRAJECTORIES: ("key", "node"), SAMPLES: ("key", "outcome"),
             SAMPLE_TRAJECTORIES: ("key", "node")}


def short_error(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]


def _corrupt_file_error(path: Path, detail: str) -> StoreCorrupt:
    """The one-line error for an unreadable file of the store."""
    return StoreCorrupt(f"{path}: not a readable results file ({detail}); move it out of "
                        "the store (`tradespace store repair STUDY.toml` does, and the "
                        "jobs it held simply run again) and retry")


def _foreign_file_error(path: Path, detail: str) -> StoreForeign:
    """The one-line error for a Parquet file this store did not write."""
    return StoreForeign(f"{path}: not a file of this store ({detail}), never merged; move "
                        "it out of the store (`tradespace store repair STUDY.toml` moves it "
                        "to quarantine/) and retry")


def refuse_escapes(study_dir: Path) -> None:
    """Raise :class:`StoreIOError` if an entry of the study directory (a table, ``current``,
    ``versions`` or one of them, ``quarantine``, ``designs``, ``.lock``) resolves outside
    it: the store never reads or writes through such a symlink."""
    bad = L.escaping_entry(study_dir)
    if bad is not None:
        entry, target = bad
        raise StoreIOError(f"{entry}: a symlink to {target}, outside the study directory "
                           f"{study_dir}; the store never reads or writes through it: "
                           "restore the entry inside the study directory and retry")


def io_error(exc: OSError, path: str | os.PathLike | None = None) -> StoreIOError:
    """The one-line error for an OS error on the store, with what to do."""
    where = exc.filename or path or "store"
    what = exc.strerror or short_error(exc)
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
        required = REQUIRED_COLUMNS.get(table or Path(p).parent.name.split(".")[0], ("key",))
        try:
            f = pq.ParquetFile(p)
            names = f.schema_arrow.names
            for c in required:
                if c not in names:
                    return _corrupt_file_error(p, f"no {c!r} column: not a file of this "
                                              "store")
            f.read()
        except FileNotFoundError:
            continue
        except PermissionError as exc:
            return io_error(exc, p)
        except (pa.ArrowException, OSError, ValueError) as exc:
            return _corrupt_file_error(p, short_error(exc))
    return None


@contextlib.contextmanager
def read_errors(files: Sequence[Path] | Path, table: str | None = None):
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
            raise _corrupt_file_error(files[0], short_error(exc)) from None
        raise


# ---------------------------------------------------------------- file primitives

def _file_stamp(path: Path) -> int | None:
    head = path.name.split("-", 1)[0]
    return int(head) if head.isdigit() else None


def part_name(kind: str, inputs: Sequence[Path] = ()) -> str:
    """A new file name: unique, ``kind`` "p" (part) or "cN" (merged at level N), led by
    a time stamp: now for a new batch, the newest input's for a file merged or
    rewritten from ``inputs``. So name order is the order the rows were written in (the
    tiers merge a level's oldest files), and "the last copy in name order" is the
    latest."""
    stamps = [t for t in map(_file_stamp, inputs) if t is not None]
    stamp = max(stamps) if stamps else time.time_ns()
    return f"{stamp:020d}-{kind}-{os.getpid()}-{secrets.token_hex(4)}.parquet"


_sync_file = getattr(os, "fdatasync", os.fsync)


def write_parquet_atomic(table: pa.Table, directory: Path, name: str, *,
                         durable: bool = True, sync_dir: bool = True,
                         row_group_size: int | None = None) -> Path:
    """Write ``table`` to ``directory/name`` atomically: temp file, flush, fdatasync
    (``durable``), rename, and fsync of the directory (``durable`` and ``sync_dir``).

    Without the directory fsync a power cut may forget the rename (the file then simply
    is not there: no partial file is ever visible); a killed process loses nothing.
    """
    directory = Path(directory)
    with atomic_file(directory, name, durable) as f:
        pq.write_table(table, f, compression=COMPRESSION, row_group_size=row_group_size)
    if durable and sync_dir:
        L.fsync_dir(directory)
    return directory / name


@contextlib.contextmanager
def atomic_file(directory: Path, name: str, durable: bool):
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
    raw = meta.get(_REPLACES_KEY)
    return tuple(json.loads(raw)) if raw else ()


def live_and_replaced(directory: Path) -> tuple[list[Path], list[Path]]:
    """(live files in time order, files replaced by a compacted file that still exist)."""
    try:
        if not directory.is_dir():
            return [], []
        files = L.table_files(directory)
    except PermissionError as exc:
        raise io_error(exc, directory) from None
    replaced = set()
    for p in files:
        if "-c-" in p.name:
            with contextlib.suppress(FileNotFoundError), read_errors(p):
                replaced.update(_replaced_by(str(p)))
    live = [p for p in files if p.name not in replaced]
    return live, [p for p in files if p.name in replaced]


def file_info(path: Path) -> tuple[str, tuple[str, ...], int]:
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
    # the column names interned: the cached entries of a long run share one copy
    return version, tuple(sys.intern(n) for n in sch.names), md.num_rows


def _known_columns(kind: str) -> set[str]:
    return set(table_schema(kind).names)


def _text(t: pa.DataType) -> bool:
    return pa.types.is_string(t) or pa.types.is_large_string(t)


def _compatible(actual: pa.DataType, expected: pa.DataType) -> bool:
    """Whether a stored column of type ``actual`` holds values of a column of type
    ``expected`` (text as text, dictionary or not; integers as integers or floats)."""
    a = actual.value_type if pa.types.is_dictionary(actual) else actual
    e = expected.value_type if pa.types.is_dictionary(expected) else expected
    if a == e or pa.types.is_null(a):
        return True
    for kind in (_text, pa.types.is_integer, pa.types.is_timestamp, pa.types.is_boolean):
        if kind(e):
            return kind(a)
    if pa.types.is_floating(e):
        return pa.types.is_floating(a) or pa.types.is_integer(a)
    return False


def _null_count(md: pq.FileMetaData, path: str, column: str) -> int:
    """Nulls in ``column`` of a file, from its row-group statistics (the column is read
    only if a row group has none)."""
    i = md.schema.to_arrow_schema().get_field_index(column)
    total = 0
    for g in range(md.num_row_groups):
        st = md.row_group(g).column(i).statistics
        if st is None or not st.has_null_count:
            return pq.read_table(path, columns=[column]).column(column).null_count
        total += st.null_count
    return total


@lru_cache(maxsize=8192)
def _foreign_cached(path: str, kind: str, size: int, mtime_ns: int, ino: int) -> str | None:
    md = pq.read_metadata(path)
    sch = md.schema.to_arrow_schema()
    meta = sch.metadata or {}
    version = meta.get(_VERSION_KEY, b"1").decode(errors="replace")
    for c in REQUIRED_COLUMNS.get(kind, ("key",)):
        if c not in sch.names:
            return f"no {c!r} column"
    if not _text(sch.field("key").type) and not (
            pa.types.is_dictionary(sch.field("key").type)
            and _text(sch.field("key").type.value_type)):
        return f"its key column is {sch.field('key').type}, not text"
    if not version.isdigit() or int(version) < 1:
        return f"schema version {version!r} is not a version of this store"
    if int(version) > int(SCHEMA_VERSION):
        return None                     # a newer tradespace's file: check_file refuses it
    target = table_schema(kind)
    for f in sch:
        if f.name in target.names and not _compatible(f.type, target.field(f.name).type):
            return f"column {f.name} is {f.type}, not {target.field(f.name).type}"
    if version != SCHEMA_VERSION or _VERSION_KEY not in meta:
        try:                            # the columns of the version it says it is of
            migrate(sch.empty_table(), kind, version)
        except ValueError as exc:       # schema.SchemaError
            said = "says it is of" if _VERSION_KEY in meta else "without a version, so of"
            return f"{said} schema version {version} but {short_error(exc)}"
    for c in ("key", "node") if kind in NODE_TABLES else ("key",):
        n = _null_count(md, path, c)
        if n:
            return f"{n} null value(s) in its {c} column"
    return None


def foreign_reason(path: Path, kind: str) -> str | None:
    """Why a readable Parquet file of table ``kind`` is not one this store wrote (no or
    a non-text key column, a required column missing, null keys or nodes, a column of
    another type than the schema's, columns that are not those of the schema version it
    says it is of), or None. From the footer and the key's statistics; cached (files are
    immutable once renamed into place)."""
    st = os.stat(path)
    return _foreign_cached(str(path), kind, st.st_size, st.st_mtime_ns, st.st_ino)


def check_file(path: Path, kind: str) -> tuple[str, tuple[str, ...], int]:
    """:func:`file_info` of a file of table ``kind``, refusing a file this store did not
    write (:class:`StoreForeign`, see :func:`foreign_reason`), of a newer schema
    version, or with columns this version does not know (a :class:`StoreError` naming
    the file and what to do)."""
    with read_errors(path, kind):
        version, names, rows = file_info(path)
        why = foreign_reason(path, kind) if kind in REQUIRED_COLUMNS else None
    if why is not None:
        raise _foreign_file_error(path, why)
    if int(version) > int(SCHEMA_VERSION):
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


def migrate_file(table: pa.Table, kind: str, version: str, path: Path) -> pa.Table:
    try:
        return migrate(table, kind, version)
    except ValueError as exc:     # schema.SchemaError
        raise StoreError(f"{path}: {exc}; use a newer tradespace for this store") from None


def read_table(files: Sequence[Path], schema: pa.Schema, filter=None, *,
               kind: str | None = None) -> pa.Table:
    """The rows of ``files`` (in file order) with exactly ``schema``'s columns.

    One multi-threaded dataset scan; a file missing a column gives nulls. Files of an
    older schema version are read one by one through :func:`tradespace.store.schema.migrate`;
    a file of a newer version raises :class:`StoreError`. Falls back to reading file by
    file (casting types) if the files' types do not match the schema.
    """
    if not files:
        return schema.empty_table()
    kind = kind or Path(files[0]).parent.name.split(".")[0]
    old = set()
    for p in files:
        try:
            version = check_file(p, kind)[0] if kind in REQUIRED_COLUMNS else SCHEMA_VERSION
        except StoreError as exc:
            if "unknown to this" in str(exc):
                continue      # reading ignores columns it does not know
            raise
        if version != SCHEMA_VERSION:
            old.add(p)
    if old:
        tables = []
        for p in files:
            with read_errors(p, kind):
                t = pq.read_table(p)
            if p in old:
                t = migrate_file(t, kind, check_file(p, kind)[0], p)
            tables.append(align(t, schema))
        t = pa.concat_tables(tables)
        return t if filter is None else t.filter(filter)
    with read_errors(files):
        try:
            t = ds.dataset([str(p) for p in files], schema=schema,
                           format="parquet").to_table(filter=filter)
            t = t.replace_schema_metadata(schema.metadata)
        except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError):
            tables = []
            for p in files:
                with read_errors(p):
                    tables.append(align(pq.read_table(p), schema))
            t = pa.concat_tables(tables)
            t = t if filter is None else t.filter(filter)
    if "key" in t.column_names and t.column("key").null_count:   # a foreign file
        err = _diagnose(files)
        if err is not None:
            raise err
    return t


def retry_if_vanished(fn, attempts: int = 5):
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
    lengths = {k: len(v) if isinstance(v, list) else len(np.atleast_1d(v))
               for k, v in trajectory.items()}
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
        elif f.name in trajectory and pa.types.is_list(f.type):
            arrays.append(pa.array([None if r is None else np.asarray(r, float)
                                    for r in trajectory[f.name]], type=f.type))
        elif f.name in trajectory:
            v = np.asarray(trajectory[f.name])
            if pa.types.is_floating(f.type):
                arrays.append(pa.array(v.astype(float), type=f.type, from_pandas=True))
            else:
                arrays.append(pa.array(v.astype(np.int64), type=f.type))
        else:
            arrays.append(pa.nulls(n, f.type))
    return pa.Table.from_arrays(arrays, schema=schema)


def dedupe_runs(table: pa.Table) -> pa.Table:
    """One row per key: the latest ``finished_at`` wins (ties: the later file/row)."""
    n = table.num_rows
    if n == 0 or pc.count_distinct(table.column("key")).as_py() == n:
        return table
    fin = table.column("finished_at").cast(pa.int64()).fill_null(np.iinfo(np.int64).min)
    df = pd.DataFrame({"key": table.column("key").to_numpy(zero_copy_only=False),
                       "fin": fin.to_numpy(), "i": np.arange(n)})
    keep = df.sort_values(["fin", "i"]).drop_duplicates("key", keep="last")["i"].sort_values()
    return table.take(pa.array(keep.to_numpy()))


def dedupe_nodes(table: pa.Table) -> pa.Table:
    """One row per (key, node): the last one (file order) wins."""
    n = table.num_rows
    if n == 0:
        return table
    df = pd.DataFrame({"key": table.column("key").to_numpy(zero_copy_only=False),
                       "node": table.column("node").to_numpy(zero_copy_only=False)})
    dup = df.duplicated(["key", "node"], keep="last").to_numpy()
    return table.filter(pa.array(~dup)) if dup.any() else table


def keys_of(files: Sequence[Path], table: str | None = None) -> pa.Array:
    """The key column of some files (of ``table``, for the errors), as one flat string
    array."""
    chunks = []
    for p in files:
        with read_errors(p, table):
            chunks += [c.cast(pa.string())
                       for c in pq.read_table(p, columns=["key"]).column("key").chunks]
    return pa.concat_arrays(chunks) if chunks else pa.array([], type=pa.string())


