"""The store layer: the embedded results database (versioned Parquet tables, batched
writes, tiered merges), its schema, check/repair, stored design rounds and the query
sandbox. It knows the study layer (job parameters) and nothing of the physics.

- :mod:`~tradespace.store.schema`: the column registry, failed-row rules, migration;
- :mod:`~tradespace.store.layout`: versioned table directories behind atomic symlinks;
- :mod:`~tradespace.store.files`: the Parquet file pieces the others share (atomic
  writes, checked reads, which files are the store's own);
- :mod:`~tradespace.store.merge`: streamed merges of a table's files, one row per key;
- :mod:`~tradespace.store.recover`: an unexpected layout made consistent without losing
  a row (quarantine, a rebuilt ``current`` pointer);
- :mod:`~tradespace.store.index`: key → row group of the trajectories (warm starts);
- :mod:`~tradespace.store.store`: :class:`Store`, the store as readers see it;
- :mod:`~tradespace.store.writer`: :class:`StudyWriter`, the single writer of a study;
- :mod:`~tradespace.store.query`: queries in a DuckDB sandbox, the text of one run;
- :mod:`~tradespace.store.check`: ``tradespace store check`` and ``store repair``;
- :mod:`~tradespace.store.designs`: the design rounds ``tradespace refine`` added.

Layout of a store directory (``--store DIR``, default ``data/``)::

    DIR/NAME/runs/*.parquet          one row per job key (schema: tradespace.store.schema)
    DIR/NAME/trajectories/*.parquet  one row per (key, node)
    DIR/NAME/history/*.parquet       failed runs rows replaced by --retry-failed
    DIR/NAME/.lock                   held (flock) by the one process writing the study

``runs``, ``trajectories`` and ``history`` are symlinks into the current version of the
study (``DIR/NAME/current -> versions/vNNNNNN``; see :mod:`tradespace.store.layout`), so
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
  rewritten O(log N) times and the number of files stays O(fanout × log N). During a
  run merges happen at most every ``merge_s`` seconds (30), so plain readers see few
  version switches; batch parts accumulate meanwhile.
* **Readers never see a duplicate.** A merge builds the *next version* (hard links to
  the files it keeps plus the merged file) and switches ``current`` with one atomic
  rename; the files it replaced stay in the retired version for a grace period. So at
  every instant, and after ``kill -9`` at any point, the tables on disk hold each key
  once. A reader that resolves the path first (``os.path.realpath``, as this package's
  readers do) never fails either; a reader that lists ``DIR/NAME/runs`` and opens its
  files after a switch may find one gone (FileNotFoundError: read again) -- no file
  layout can prevent that for readers that re-resolve the path per file.
* **Schema versions.** Files carry ``tradespace.schema_version``; older files are
  passed through :func:`tradespace.store.schema.migrate`; a file of a newer version, or with
  columns this version does not know, is never rewritten (a :class:`StoreError` says
  which file and what to do).
* **Single writer.** Opening a study for writing takes an exclusive ``flock`` on
  ``DIR/NAME/.lock``; the OS releases it when the process dies, even by ``kill -9``.

* **Nothing lost, nothing foreign, nothing outside.** Only files of the store's own
  schema and key are merged (a foreign file is moved to ``quarantine/``); data is
  deleted only when proven superseded (a broken ``current`` pointer is rebuilt from the
  versions present); no entry that resolves outside ``DIR/NAME`` is read or written
  through.

``tradespace store check`` / ``store repair`` (:mod:`tradespace.store.check`) verify a
study and quarantine unreadable and foreign files (their jobs become pending again).
"""

from .check import CheckReport, check_study, repair_study
from .files import (
    DEFAULT_STORE,
    HISTORY,
    RUNS,
    TRAJECTORIES,
    StoreCorrupt,
    StoreError,
    StoreForeign,
    StoreIOError,
    StoreLocked,
    io_error,
    part_name,
    read_table,
    rows_to_table,
    trajectory_table,
    write_parquet_atomic,
)
from .merge import stream_merge
from .query import QueryError, format_run, query_runs, run_select, sandboxed_duckdb
from .store import Store
from .writer import StudyWriter

__all__ = [
    "DEFAULT_STORE", "HISTORY", "RUNS", "TRAJECTORIES", "CheckReport", "QueryError", "Store",
    "StoreCorrupt", "StoreError", "StoreForeign", "StoreIOError", "StoreLocked", "StudyWriter",
    "check_study", "format_run", "io_error", "part_name", "query_runs", "read_table",
    "repair_study", "rows_to_table", "run_select", "sandboxed_duckdb", "stream_merge",
    "trajectory_table", "write_parquet_atomic",
]
