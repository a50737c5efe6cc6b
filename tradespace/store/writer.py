"""The single writer of a study: the lock, batched writes, tiered streaming merges
and the versioned switch (the guarantees are listed in :mod:`tradespace.store`)."""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterable
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from . import layout as L
from .files import (
    BATCH_ROWS,
    BATCH_S,
    COMMITTED_BY,
    FANOUT,
    HISTORY,
    MERGE_S,
    NODE_TABLES,
    RUNS,
    SAMPLE_TRAJECTORIES,
    SAMPLES,
    TRAJECTORIES,
    StoreError,
    StoreLocked,
    check_file,
    dedupe_nodes,
    dedupe_runs,
    io_error,
    keys_of,
    live_and_replaced,
    part_name,
    read_errors,
    refuse_escapes,
    rows_to_table,
    trajectory_table,
    write_parquet_atomic,
)
from .index import TrajectoryIndex
from .merge import dedupe_masks, has_duplicates, level_of, node_masks, stream_merge
from .recover import prepare_layout, quarantine_foreign, stamp_now
from .schema import (
    MAX_ARMS,
    SCHEMA_VERSION,
    align,
    n_arm_columns_of,
    runs_schema,
    table_schema,
    trajectory_schema,
)

__all__ = ["StudyWriter", "acquire_lock", "level_of", "lock_holder", "release_lock",
           "stream_merge"]

#: Batch files waiting for a merge that make one due before the merge interval ends
#: (times the fanout): bounds the files a plain reader opens during a run.
WAITING_BATCHES = 4

try:  # POSIX advisory locks; on other platforms the lock is a no-op
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None

def _flock_exclusive(fd: int, attempts: int = 5) -> bool:
    """Take an exclusive lock without blocking; a few quick retries, so that the
    instant :func:`lock_holder` of a ``store check`` holds it is no failure."""
    for i in range(attempts):
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except OSError:
            if i < attempts - 1:
                time.sleep(0.02)
    return False


def acquire_lock(study_dir: Path, study: str, root: Path):
    """Take the study's exclusive writer lock (an open file; close it to release)."""
    path = study_dir / ".lock"
    f = open(path, "a+")  # noqa: SIM115 - held for the writer's lifetime
    if fcntl is not None:
        if not _flock_exclusive(f.fileno()):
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


def lock_holder(study_dir: Path) -> str | None:
    """The pid (as written in ``.lock``) of the process writing the study now, or None
    if no writer holds its lock. Only probes the lock (a shared lock taken and dropped
    at once); creates nothing."""
    if fcntl is None:  # pragma: no cover
        return None
    try:
        fd = os.open(study_dir / ".lock", os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return os.read(fd, 64).decode(errors="replace").strip() or "?"
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def release_lock(f) -> None:
    if f is not None:
        with contextlib.suppress(OSError):
            if fcntl is not None:
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)
            f.close()


class StudyWriter:
    """The single writer of one study; use as a context manager.

    Opening takes the study's lock and runs :meth:`repair`. :meth:`write` buffers one
    finished job; a batch is written every ``batch_rows`` rows or ``batch_s`` seconds
    (checked by :meth:`maybe_compact`, which the run loop calls often), and always by
    :meth:`close` -- also when the block exits by an exception or Ctrl-C. A ``kill -9``
    loses at most the unwritten batch (those jobs run again).

    ``store`` is the :class:`~tradespace.store.Store` that opened it (:meth:`Store.open`).
    """

    def __init__(self, store, study: str, *, n_arm_columns: int = 8,
                 batch_rows: int | None = None, batch_s: float | None = None,
                 fanout: int = FANOUT, merge_s: float | None = None):
        self.store, self.study = store, study
        self.durable = store.durable
        env_rows = os.environ.get("TRADESPACE_STORE_BATCH_ROWS")
        self.batch_rows = max(1, int(env_rows or batch_rows or BATCH_ROWS))
        self.batch_s = BATCH_S if batch_s is None else float(batch_s)
        self.fanout = max(2, int(fanout))
        self.merge_s = MERGE_S if merge_s is None else max(0.0, float(merge_s))
        self.dir = store.study_dir(study)
        self._rows: list[dict] = []
        self._nodes_to_dedupe = False   # set when a runs merge dropped a key's older row
        self._trajs: list[pa.Table] = []
        self._samples: list[dict] = []          # Monte Carlo samples (write_sample)
        self._sample_trajs: list[pa.Table] = []
        self._t_first = 0.0
        self._last_merge = time.monotonic()
        self._lock_file = None
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            refuse_escapes(self.dir)
            self._lock_file = acquire_lock(self.dir, study, store.root)
        except OSError as exc:
            raise io_error(exc, self.dir) from None
        try:
            legacy = self._legacy_cleanup()
            self.layout_notes = prepare_layout(self.dir, self.durable)
            width = max(int(n_arm_columns), self._stored_width())
            if not 1 <= width <= MAX_ARMS:
                raise StoreError(f"n_arm_columns = {width} must be in [1, {MAX_ARMS}]")
            self.runs_schema = runs_schema()
            self.traj_schema = trajectory_schema(width)
            self.last_repair = self.repair()
            self.last_repair["temp_files"] += legacy["temp_files"]
            self.last_repair["replaced_files"] += legacy["replaced_files"]
            self._trajectories = TrajectoryIndex(lambda: self.files(TRAJECTORIES),
                                                 self.traj_schema)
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
        if table in (SAMPLES, SAMPLE_TRAJECTORIES):
            return table_schema(table)
        return self.traj_schema if table == TRAJECTORIES else self.runs_schema

    def _stored_width(self) -> int:
        width = 0
        for p in self.files(TRAJECTORIES):
            with read_errors(p, TRAJECTORIES):
                width = max(width, n_arm_columns_of(pq.read_schema(p)))
        return min(width, MAX_ARMS)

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
            for p in live_and_replaced(d)[1]:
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
                if has_duplicates(keys_of(self.files(RUNS))):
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

        Moves files this store did not write, and entries that are not data files, to
        ``quarantine/``; removes temporary files; refuses files of a newer schema or
        with unknown columns; rewrites files of an older schema (through
        :func:`schema.migrate`) or a narrower trajectories schema, de-duplicates runs rows
        and removes orphan trajectories (no runs row: never committed). The layout was
        made consistent on open (``layout_notes``: a rebuilt pointer, unpublished versions
        removed once proven superseded). ``notes`` in the result: what was done, one
        line each.
        """
        report = {"temp_files": 0, "replaced_files": 0, "orphan_trajectories": 0,
                  "compacted": [], "rewritten": 0,
                  "notes": self.layout_notes + quarantine_foreign(self.dir, self.durable,
                                                                  stamp_now())}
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
        keys = keys_of(self.files(RUNS))
        if has_duplicates(keys):
            self._dedupe_all()
            report["compacted"].append(RUNS)
            keys = keys_of(self.files(RUNS))
        self._drop_orphans(report, {RUNS: keys})
        L.collect_garbage(self.dir)
        return report

    def _drop_orphans(self, report: dict, keys: dict[str, pa.Array]) -> None:
        """Remove the nodes of batches whose committing rows were never written (each
        node table of :data:`COMMITTED_BY`; ``keys``: committed keys already read)."""
        drop: dict[str, list[str]] = {}
        add: dict[str, list] = {}
        for table, by in COMMITTED_BY.items():
            committed = pc.unique(keys[by] if by in keys else keys_of(self.files(by)))
            for p in self.files(table):
                if level_of(p) != 0:
                    continue      # merged files never hold orphans: repair ran before
                tk = pc.unique(keys_of([p]))
                orphan = pc.invert(pc.is_in(tk, value_set=committed))
                n = pc.sum(orphan.cast(pa.int64())).as_py() or 0
                if n:
                    what = "orphan_trajectories" if table == TRAJECTORIES else \
                        "orphan_sample_trajectories"
                    report[what] = report.get(what, 0) + n
                    drop.setdefault(table, []).append(p.name)
                    add.setdefault(table, []).append(
                        self._writer_of(table, [p], level=0, keep=committed))
        if drop:
            L.publish(self.dir, drop, add, durable=self.durable)
            report["compacted"] += list(drop)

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
        masks = dedupe_masks(inputs, exact=table == HISTORY) \
            if dedupe and table not in NODE_TABLES else None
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
        masks = node_masks(files) if files else None
        if masks is not None:
            level = max(level_of(p) for p in files) + 1

            def write(directory: Path) -> Path:
                return stream_merge(files, directory, part_name(f"c{level}", files),
                                    self.traj_schema, kind=TRAJECTORIES, masks=masks,
                                    durable=self.durable)
            L.publish(self.dir, {TRAJECTORIES: [p.name for p in files]},
                      {TRAJECTORIES: [write]}, durable=self.durable)

    def _batch_files(self) -> int:
        """Batch files (level 0) of the runs table waiting to be merged."""
        return sum(1 for p in self.files(RUNS) if level_of(p) == 0)

    def _merge_plan(self, table: str) -> tuple[int, list[Path]] | None:
        """What one merge of ``table`` does: the lowest level with at least ``fanout``
        files and every level above it that the merged file would fill in turn, merged
        at once into one file of the level above them (each row written once), as (that
        level, the files); None if no level is full."""
        by_level: dict[int, list[Path]] = {}
        for p in self.files(table):
            by_level.setdefault(level_of(p), []).append(p)
        full = [lv for lv, fs in sorted(by_level.items()) if len(fs) >= self.fanout]
        if not full:
            return None
        top = full[0]
        while len(by_level.get(top + 1, ())) + 1 >= self.fanout:
            top += 1
        return top + 1, [p for lv in range(full[0], top + 1) for p in by_level.get(lv, ())]

    def _tiered(self) -> int:
        """While some level of a table has ``fanout`` files or more, merge (see
        :meth:`_merge_plan`), every table at once: one version switch per round, and
        usually one round. Returns the number of switches."""
        n = 0
        while True:
            plan = {t: lv for t in (TRAJECTORIES, RUNS, HISTORY, SAMPLE_TRAJECTORIES,
                                    SAMPLES)
                    if (lv := self._merge_plan(t)) is not None}
            if not plan:
                break
            L.publish(self.dir, {t: [p.name for p in fs] for t, (_, fs) in plan.items()},
                      {t: [self._writer_of(t, fs, level=lv, dedupe=t not in NODE_TABLES)]
                       for t, (lv, fs) in plan.items()}, durable=self.durable)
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
                        self._merge(t, files, dedupe=t not in NODE_TABLES)
                if self._nodes_to_dedupe:
                    self._dedupe_nodes()
            else:
                self._tiered()
        except OSError as exc:
            raise io_error(exc, self.dir) from None

    def maybe_compact(self) -> bool:
        """Write the buffered batch if it is due (``batch_rows`` rows or ``batch_s``
        seconds old), then merge full tiers if the last merge is ``merge_s`` seconds
        old, or if ``WAITING_BATCHES × fanout`` batch files wait (so a plain reader of
        the table sees few version switches, and reads a bounded number of files). Cheap
        when nothing is due."""
        if not self._rows and not self._samples:
            return False
        if len(self._rows) + len(self._samples) < self.batch_rows and \
                time.monotonic() - self._t_first < self.batch_s:
            return False
        try:
            self.flush()
            if time.monotonic() - self._last_merge < self.merge_s and \
                    self._batch_files() < WAITING_BATCHES * self.fanout:
                return False
            merged = self._tiered() > 0
            if merged:
                self._last_merge = time.monotonic()
            return merged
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
                hit = pc.any(pc.is_in(keys_of([p]), value_set=keys)).as_py()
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
        if not self._rows and not self._samples:
            self._t_first = time.monotonic()
        self._rows.append(dict(row, has_trajectory=trajectory is not None))

    def buffered_rows(self) -> list[dict]:
        """The runs rows of the batch not written yet (the last of a key wins), as
        written: the caller may update a row's fields in place before :meth:`flush`."""
        return list({r["key"]: r for r in self._rows}.values())

    def write_sample(self, row: dict, trajectory: dict | None = None) -> None:
        """Buffer one flown Monte Carlo sample: its ``samples`` row and flown nodes (if
        any), written with the next batch like runs rows (nodes first, the row commits
        them). Raises ValueError at once for invalid nodes (nothing buffered then)."""
        if trajectory is not None:
            self._sample_trajs.append(trajectory_table(
                row["key"], trajectory, table_schema(SAMPLE_TRAJECTORIES)))
        if not self._rows and not self._samples:
            self._t_first = time.monotonic()
        self._samples.append(dict(row, has_trajectory=trajectory is not None))

    def buffered_trajectory(self, key: str) -> pd.DataFrame | None:
        """The trajectory of ``key`` if it is in the batch not yet written (as
        :meth:`Store.read_trajectory` gives it once written), else None."""
        for t in reversed(self._trajs):
            if len(t) and t.column("key")[0].as_py() == key:
                return t.to_pandas().sort_values("node").reset_index(drop=True)
        return None

    def stored_trajectory(self, key: str) -> pd.DataFrame | None:
        """The trajectory of a solved ``key`` (as :meth:`Store.read_trajectory` gives
        it), from the batch not yet written or from the current version's files through
        an index key → row group (each file's keys are read once), so its cost does not
        grow with the store; None if it has none."""
        df = self.buffered_trajectory(key)
        return df if df is not None else self._trajectories.read(key)

    def flush(self) -> None:
        """Write the buffered batch: its trajectories part, then its runs part (the
        commit). The buffer is emptied even if a write fails (those jobs re-run)."""
        self._flush_samples()
        if not self._rows:
            return
        rows, trajs = self._rows, self._trajs
        self._rows, self._trajs = [], []
        runs = dedupe_runs(rows_to_table(rows, self.runs_schema))
        if trajs:
            t = dedupe_nodes(pa.concat_tables(trajs))
            write_parquet_atomic(t, self.table_dir(TRAJECTORIES), part_name("p"),
                                 durable=self.durable)
        write_parquet_atomic(runs, self.table_dir(RUNS), part_name("p"),
                             durable=self.durable)

    def _flush_samples(self) -> None:
        """Write the buffered samples: their nodes part, then their rows part (the
        commit). The buffer is emptied even if a write fails (those samples fly again)."""
        if not self._samples:
            return
        rows, trajs = self._samples, self._sample_trajs
        self._samples, self._sample_trajs = [], []
        table = dedupe_runs(rows_to_table(rows, table_schema(SAMPLES)))
        if trajs:
            write_parquet_atomic(dedupe_nodes(pa.concat_tables(trajs)),
                                 self.table_dir(SAMPLE_TRAJECTORIES), part_name("p"),
                                 durable=self.durable)
        write_parquet_atomic(table, self.table_dir(SAMPLES), part_name("p"),
                             durable=self.durable)
