"""``tradespace store check`` and ``store repair``: verify a study's files, quarantine
what does not belong.

:func:`check_study` reads every file of the study in full and reports: a broken
``current`` pointer, unreadable files, files this store did not write (foreign: other
columns, no or a non-text key, null keys, wrong types), entries with a data file's name
that are not files, files of a newer schema or with unknown columns, keys stored more
than once, trajectories whose nodes are not exactly 0 … n−1 once each, orphan
trajectories (no runs row), runs rows whose trajectory is missing, and files left by an
interrupted write or compaction. While a writer holds the study's lock, what a writer
leaves between two of its steps (a trajectory part before its runs part, a temporary
file, a version being built) is not reported, only what is wrong whatever it does.

:func:`repair_study` rebuilds a broken pointer from the versions present, removes the
versions an interrupted compaction left (once proven superseded), moves foreign,
unreadable and stray entries to ``DIR/NAME/quarantine/`` (with a note saying what and
why) and moves the rows that can no longer stand (a runs row whose trajectory is gone or
broken, trajectories without a runs row) there too, as Parquet files: the jobs
concerned are pending again, so ``tradespace run`` re-runs exactly them. Nothing is
deleted.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from . import layout as L
from .files import (
    REQUIRED_COLUMNS,
    RUNS,
    TRAJECTORIES,
    StoreCorrupt,
    StoreError,
    StoreForeign,
    check_file,
    foreign_reason,
    part_name,
    refuse_escapes,
    short_error,
)
from .merge import level_of, stream_merge
from .recover import (
    entry_kind,
    layout_problems,
    move_stray,
    prepare_layout,
    quarantine_copy,
    quarantine_foreign,
    quarantine_move,
    stamp_now,
)
from .schema import runs_schema
from .store import Store
from .writer import acquire_lock, lock_holder, release_lock


@dataclass
class CheckReport:
    """What :func:`check_study` found in one study: the problems (``ok`` when there are
    none), notes, and what :func:`repair_study` acts on (the unreadable files, the runs
    rows that cannot stand and the orphan trajectories)."""

    study: str
    files: int = 0
    rows: int = 0
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    #: (table, path, reason) of each unreadable file
    unreadable: list[tuple[str, Path, str]] = field(default_factory=list)
    #: keys whose runs row cannot stand (trajectory missing or inconsistent)
    broken_keys: set[str] = field(default_factory=set)
    orphan_keys: set[str] = field(default_factory=set)
    #: pid of the process that held the study's lock during the check (None: none)
    writer: str | None = None
    #: what a writer may leave between two of its steps (reported only without one)
    transient: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def format(self) -> str:
        head = (f"study {self.study}: {self.files} files, {self.rows} runs rows: "
                + ("ok" if self.ok else f"{len(self.problems)} problem(s)"))
        lines = [head] + [f"  problem: {p}" for p in self.problems] \
            + [f"  note: {n}" for n in self.notes]
        if not self.ok:
            when = ("once the run writing it has finished (or is stopped): "
                    if self.writer is not None else "")
            lines.append(f"  fix: {when}tradespace store repair STUDY.toml (moves unreadable "
                         "and foreign files and the rows that depend on them to "
                         "quarantine/; their jobs run again)")
        return "\n".join(lines)


def _read_all(path: Path, kind: str) -> None:
    """Read every row group of ``path`` (raises on any damage)."""
    f = pq.ParquetFile(path)
    for c in REQUIRED_COLUMNS[kind]:
        if c not in f.schema_arrow.names:
            raise ValueError(f"no {c!r} column: not a file of this store")
    for g in range(f.num_row_groups):
        f.read_row_group(g)


def _has_study(sdir: Path) -> bool:
    return sdir.is_dir() and any(os.path.lexists(sdir / n)
                                 for n in (*L.TABLE_NAMES, L.CURRENT, L.VERSIONS))


def check_study(store: Store, study: str, *, probe_lock: bool = True) -> CheckReport:
    """Read every file of ``study`` in full and report what is wrong with it (the list
    in the module docstring); raises :class:`StoreError` if there is no such study, or
    an entry resolves outside its directory. Changes nothing. With ``probe_lock``
    (false only for the holder of the lock), a writer holding the study's lock is
    detected before and after the scan, and what it may leave between its steps is
    then only a note."""
    sdir = store.study_dir(study)
    if not _has_study(sdir):
        raise StoreError(f"no study {study!r} in {store.root}")
    refuse_escapes(sdir)
    rep = CheckReport(study, writer=lock_holder(sdir) if probe_lock else None)
    tables = _check_versions(rep, sdir)
    if tables is None:
        return rep
    scan = _Scan()
    for table, d in tables.items():
        if d.is_dir():
            _scan_table(rep, scan, table, d)
    committed = _check_runs_keys(rep, scan)
    have = _check_nodes(rep, scan)
    _check_links(rep, scan, committed, have)
    if probe_lock and rep.writer is None:
        rep.writer = lock_holder(sdir)          # a writer that started meanwhile
    if rep.writer is None:
        rep.problems += rep.transient
    else:
        rep.notes.append(f"the study is being written (pid {rep.writer}): what a writer "
                         "leaves between its steps (trajectories before their runs rows, "
                         "temporary files, a version being built) is not checked; check "
                         "again when it has finished")
    return rep


@dataclass
class _Scan:
    """What :func:`check_study` keeps of the readable files."""

    #: the key column of each runs file
    runs_keys: list[pa.Array] = field(default_factory=list)
    #: the keys of each runs file whose row says it has a trajectory
    claims: list[pa.Table] = field(default_factory=list)
    #: per trajectories file, per key: node count, min, max, sum and sum of squares
    node_stats: list[pd.DataFrame] = field(default_factory=list)


def _check_versions(rep: CheckReport, sdir: Path) -> dict[str, Path] | None:
    """The layout: a broken pointer, unpublished versions and a half-converted legacy
    table are problems; a legacy layout and retired versions are notes. Returns the
    directory of each table to scan (all of one version, resolved once), or None when
    the pointer is broken (nothing to scan until repair rebuilds it)."""
    problem, unpublished = layout_problems(sdir)
    if problem is not None and L.current_problem(sdir) is not None:
        rep.problems.append(f"{problem}: repair rebuilds the current version from the "
                            "versions present (each key once, its newest copy)")
        return None
    if problem is not None:
        rep.transient.append(f"{problem}: repair rebuilds the current version from "
                             "them and the current one")
    cur = L.current_version(sdir)
    if cur is None:
        rep.notes.append("legacy layout (tables as plain directories): converted to "
                         "versioned directories at the next write")
    else:
        older = [v for v in L.versions(sdir) if v < cur]
        if older:
            rep.notes.append(f"{len(older)} retired version(s) kept for readers (removed "
                             f"{L.GRACE_S:.0f} s after they were retired)")
    if unpublished:
        rep.transient.append(f"{len(unpublished)} unpublished version(s) left by an "
                             "interrupted compaction: "
                             f"{', '.join(map(L.version_dir_name, unpublished))} (every row "
                             "of them is in the current version: repair removes them)")
    if any(p.name.startswith(".") and ".legacy-" in p.name for p in sdir.iterdir()):
        rep.problems.append("a legacy table directory left by an interrupted conversion")
    base = Path(os.path.realpath(sdir / L.CURRENT)) if cur is not None else sdir
    return {t: base / t for t in L.TABLE_NAMES}


def _scan_table(rep: CheckReport, scan: _Scan, table: str, d: Path) -> None:
    """Check every file of one table directory and collect the keys of the readable
    ones into ``scan``."""
    temps = [p for p in d.iterdir() if p.name.startswith(".") and p.name.endswith(".tmp")]
    if temps:
        rep.transient.append(f"{table}: {len(temps)} temporary file(s) left by an "
                             "interrupted write: " + ", ".join(p.name for p in temps[:3]))
    for p in L.stray_entries(d):
        rep.problems.append(f"{table}/{p.name}: {entry_kind(p)} (repair moves it to "
                            "quarantine/)")
    for p in L.table_files(d):
        rep.files += 1
        if not _readable(rep, table, p):
            continue
        if table == RUNS:
            t = pq.read_table(p, columns=["key", "has_trajectory"]) \
                if "has_trajectory" in pq.read_schema(p).names \
                else pq.read_table(p, columns=["key"])
            scan.runs_keys.append(t.column("key").cast(pa.string()).combine_chunks())
            if "has_trajectory" in t.column_names:
                scan.claims.append(t.filter(pc.equal(t.column("has_trajectory"), True))
                                   .select(["key"]))
        elif table == TRAJECTORIES:
            t = pq.read_table(p, columns=["key", "node"]).to_pandas()
            t["node"] = t.node.astype(np.int64)
            t["sq"] = t.node ** 2
            scan.node_stats.append(t.groupby("key").agg(
                n=("node", "size"), lo=("node", "min"), hi=("node", "max"),
                s=("node", "sum"), s2=("sq", "sum")))


def _readable(rep: CheckReport, table: str, p: Path) -> bool:
    """Whether file ``p`` of ``table`` reads in full as a file of this schema; if not,
    the problem is reported (and the file listed as unreadable unless it is only of a
    newer schema, or foreign: the next writer or repair moves a foreign file aside)."""
    try:
        check_file(p, table)
        _read_all(p, table)
    except StoreForeign:
        rep.problems.append(f"{table}/{p.name}: not a file of this store "
                            f"({foreign_reason(p, table)}); it is never merged: repair "
                            "moves it to quarantine/")
        return False
    except StoreCorrupt as exc:
        rep.problems.append(f"{table}/{p.name}: unreadable ({exc})")
        rep.unreadable.append((table, p, short_error(exc)))
        return False
    except StoreError as exc:
        rep.problems.append(str(exc))
        return False
    except (pa.ArrowException, OSError, ValueError) as exc:
        rep.problems.append(f"{table}/{p.name}: unreadable ({short_error(exc)})")
        rep.unreadable.append((table, p, short_error(exc)))
        return False
    return True


def _check_runs_keys(rep: CheckReport, scan: _Scan) -> set[str]:
    """Count the runs rows and report keys stored twice; returns the committed keys."""
    keys = pa.concat_arrays(scan.runs_keys) if scan.runs_keys else pa.array([], pa.string())
    rep.rows = len(keys)
    ndistinct = pc.count_distinct(keys).as_py() if len(keys) else 0
    if ndistinct < len(keys):
        rep.problems.append(f"runs: {len(keys) - ndistinct} key(s) stored more than once")
    return set(keys.to_pylist())


def _check_nodes(rep: CheckReport, scan: _Scan) -> set[str]:
    """Report keys whose trajectory nodes are not exactly 0 … n−1 once each (from the
    per-file sums: a key's nodes are right if their count, range, sum and sum of squares
    are those of 0 … n−1); returns the keys that have trajectory nodes."""
    if not scan.node_stats:
        return set()
    st = pd.concat(scan.node_stats).groupby(level=0).sum()
    st["lo"] = pd.concat(scan.node_stats).groupby(level=0).lo.min()
    st["hi"] = pd.concat(scan.node_stats).groupby(level=0).hi.max()
    n = st.n
    good = (st.lo == 0) & (st.hi == n - 1) & (st.s == n * (n - 1) // 2) & \
        (st.s2 == (n - 1) * n * (2 * n - 1) // 6)
    bad = st.index[~good.to_numpy()]
    if len(bad):
        rep.problems.append(f"trajectories: {len(bad)} key(s) whose nodes are not "
                            f"0 … n-1 once each (e.g. {bad[0]})")
        rep.broken_keys.update(bad)
    return set(st.index)


def _check_links(rep: CheckReport, scan: _Scan, committed: set[str], have: set[str]) -> None:
    """Report trajectories without a runs row (orphans) and runs rows whose claimed
    trajectory is missing; only committed keys stay in ``rep.broken_keys``."""
    orphans = have - committed
    if orphans:
        rep.transient.append(f"trajectories: {len(orphans)} key(s) without a runs row "
                             f"(orphans, e.g. {sorted(orphans)[0]})")
        rep.orphan_keys = orphans
    claimed = set(pa.concat_tables(scan.claims).column("key").to_pylist()) \
        if scan.claims else set()
    missing = claimed - have
    if missing:
        rep.transient.append(f"runs: {len(missing)} row(s) whose stored trajectory is "
                             f"missing (e.g. {sorted(missing)[0]})")
        rep.broken_keys.update(missing)
    rep.broken_keys &= committed


def _note(qdir: Path, name: str, text: str) -> None:
    (qdir / f"{name}.txt").write_text(text + "\n")


def repair_study(store: Store, study: str) -> list[str]:
    """Bring the study back to a consistent state without deleting a row (the list in
    the module docstring), under the study's lock, then let the writer finish (older
    schemas rewritten, keys stored twice merged); returns what was done, one line each
    ("nothing to repair" if nothing was)."""
    sdir = store.study_dir(study)
    if not _has_study(sdir):
        raise StoreError(f"no study {study!r} in {store.root}")
    refuse_escapes(sdir)
    stamp = stamp_now()
    lock = acquire_lock(sdir, study, store.root)
    try:
        done = prepare_layout(sdir, store.durable, stamp)
        done += quarantine_foreign(sdir, store.durable, stamp)
        done += _quarantine_unreadable(sdir, check_study(store, study, probe_lock=False),
                                       store.durable, stamp)
        done += _quarantine_temp_files(sdir, stamp)
        # the rows that depend on what was removed: re-check the now readable files
        rep = check_study(store, study, probe_lock=False)
        if rep.broken_keys or rep.orphan_keys:
            done.append(_quarantine_rows(store, study, rep, stamp))
    finally:
        release_lock(lock)
    w = store.open(study)      # the writer's own repair (schemas, duplicates)
    try:
        done += _writer_repairs(w.last_repair)
    finally:
        w.close()
    return done or ["nothing to repair"]


def _quarantine_unreadable(sdir: Path, rep: CheckReport, durable: bool,
                           stamp: str) -> list[str]:
    """Hard-link the unreadable files ``rep`` found into quarantine/ and publish a
    version without them; entries that are not files are moved there."""
    done, drop = [], {}
    for table, p, why in rep.unreadable:
        done.append(quarantine_copy(sdir, table, p, why, stamp))
        drop.setdefault(table, []).append(p.name)
    if drop:
        L.publish(sdir, drop, {}, durable=durable)
    for t in L.TABLE_NAMES:
        done += [move_stray(sdir, t, p, stamp)
                 for p in L.stray_entries(L.resolved_table_dir(sdir, t))]
    return done


def _quarantine_temp_files(sdir: Path, stamp: str) -> list[str]:
    """Move temporary files an interrupted write left to quarantine/."""
    done = []
    for t in L.TABLE_NAMES:
        for p in L.resolved_table_dir(sdir, t).iterdir():
            if p.name.startswith(".") and p.name.endswith(".tmp"):
                quarantine_move(sdir, t, p, "a temporary file left by an interrupted "
                                "write", stamp)
                done.append(f"quarantined temporary file {t}/{p.name}")
    return done


def _writer_repairs(report: dict) -> list[str]:
    """What the writer's own repair on open did, one line each."""
    done = list(report.get("notes", ()))
    if report["rewritten"]:
        done.append(f"rewrote {report['rewritten']} file(s) of an older schema version or "
                    "trajectories width to the current one")
    if RUNS in report["compacted"]:
        done.append("merged the rows of keys stored more than once (the latest kept)")
    if report["orphan_trajectories"]:
        done.append(f"removed {report['orphan_trajectories']} trajectories of batches "
                    "whose runs rows were never written")
    if report.get("orphan_sample_trajectories"):
        done.append(f"removed the nodes of {report['orphan_sample_trajectories']} samples "
                    "of batches whose samples rows were never written")
    if report["temp_files"] or report["replaced_files"]:
        done.append(f"removed {report['temp_files']} temporary file(s) and "
                    f"{report['replaced_files']} file(s) a merged file replaces")
    return done


def _quarantine_rows(store: Store, study: str, rep: CheckReport, stamp: str) -> str:
    """Move the runs rows of ``rep.broken_keys`` and the trajectories of those and of
    ``rep.orphan_keys`` to quarantine/ (one version switch)."""
    sdir = store.study_dir(study)
    qdir = sdir / L.QUARANTINE
    qdir.mkdir(exist_ok=True)
    broken = pa.array(sorted(rep.broken_keys), type=pa.string())
    both = pa.array(sorted(rep.broken_keys | rep.orphan_keys), type=pa.string())
    drop: dict[str, list[str]] = {}
    add: dict[str, list] = {}
    for table, keys in ((RUNS, broken), (TRAJECTORIES, both)):
        if len(keys) == 0:
            continue
        schema = runs_schema() if table == RUNS else store.trajectory_schema(study)
        for p in L.table_files(L.resolved_table_dir(sdir, table)):
            hit = pc.any(pc.is_in(pq.read_table(p, columns=["key"]).column("key")
                                  .cast(pa.string()), value_set=keys)).as_py()
            if not hit:
                continue
            saved = stream_merge([p], qdir, f"{table}-rows-{stamp}-{p.name}", schema,
                                 kind=table, keep=keys, durable=store.durable)
            _note(qdir, saved.name, f"rows of {table}/{p.name} moved aside by `tradespace "
                  f"store repair` at {stamp}: their runs row or trajectory was unreadable "
                  "or inconsistent; the jobs run again")
            drop.setdefault(table, []).append(p.name)
            add.setdefault(table, []).append(_rewriter(p, schema, table, level_of(p),
                                                       keys, store.durable))
    if drop:
        L.publish(sdir, drop, add, durable=store.durable)
    return (f"moved {len(broken)} runs row(s) whose trajectory was missing or inconsistent "
            f"and the trajectories of {len(both)} key(s) to quarantine/ (those jobs are "
            "pending again)")


def _rewriter(p: Path, schema, table: str, level: int, keys, durable: bool):
    def write(directory: Path) -> Path:
        return stream_merge([p], directory, part_name(f"c{level}", [p]), schema, kind=table,
                            drop_keys=keys, durable=durable)
    return write
