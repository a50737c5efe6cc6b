"""Bringing a study with an unexpected layout back to a consistent one without losing a
row: files this store did not write and entries that are not data files are moved to
``quarantine/`` (with a note each), an unpublished version is removed only once every
row of it is proven to be in the current version, and a broken ``current`` pointer is
replaced by a new version built from every version present (each key once, its newest
copy). Used by the writer when it opens a study and by ``tradespace store repair``; the
caller holds the study's lock."""

from __future__ import annotations

import datetime as dt
import os
import shutil
from pathlib import Path

import pyarrow.parquet as pq

from . import layout as L
from .files import (
    HISTORY,
    NODE_TABLES,
    RUNS,
    TRAJECTORIES,
    StoreCorrupt,
    StoreError,
    check_file,
    foreign_reason,
    keys_of,
    part_name,
    short_error,
)
from .merge import dedupe_masks, level_of, node_masks, stream_merge
from .schema import MAX_ARMS, n_arm_columns_of, table_schema, trajectory_schema


def stamp_now() -> str:
    """The time stamp written into quarantine notes (UTC, to the second)."""
    return dt.datetime.now(dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")


# ---------------------------------------------------------------- quarantine

def _free_name(qdir: Path, name: str) -> Path:
    """``qdir/name``, or ``qdir/name.N`` for the first N not taken (nothing overwritten)."""
    target, n = qdir / name, 1
    while os.path.lexists(target) or os.path.lexists(f"{target}.txt"):
        target, n = qdir / f"{name}.{n}", n + 1
    return target


def _quarantine_dir(study_dir: Path) -> Path:
    qdir = study_dir / L.QUARANTINE
    qdir.mkdir(exist_ok=True)
    return qdir


def _note(target: Path, text: str) -> None:
    Path(f"{target}.txt").write_text(text + "\n", encoding="utf-8")


def quarantine_copy(study_dir: Path, table: str, path: Path, why: str, stamp: str) -> str:
    """Hard-link the data file ``path`` of ``table`` into ``quarantine/`` with a note
    saying why; the caller then publishes a version without it. Returns what was
    done, in one line."""
    target = _free_name(_quarantine_dir(study_dir), f"{table}-{path.name}")
    os.link(path, target)
    _note(target, f"moved from {table}/ at {stamp}: {why}")
    return f"quarantined {table}/{path.name} ({why})"


def entry_kind(path: Path) -> str:
    """What a table directory's entry that is not a data file is, in words."""
    if path.is_symlink():
        return "a symlink, not a data file"
    if path.is_dir():
        return "a directory, not a data file"
    return "not a regular file"


def quarantine_move(study_dir: Path, table: str, path: Path, why: str, stamp: str) -> Path:
    """Move ``path`` (an entry of a table directory) to ``quarantine/`` under a name not
    taken, with a note saying why (a rename: its contents are untouched)."""
    target = _free_name(_quarantine_dir(study_dir), f"{table}-{path.name.lstrip('.')}")
    os.rename(path, target)
    _note(target, f"moved from {table}/ at {stamp}: {why}")
    return target


def move_stray(study_dir: Path, table: str, path: Path, stamp: str) -> str:
    """Move an entry with a data file's name that is not a regular file (a directory,
    a symlink, …) from a table directory to ``quarantine/``. Returns what was done, in
    one line."""
    why = entry_kind(path)
    quarantine_move(study_dir, table, path, why, stamp)
    return f"moved {table}/{path.name} ({why}) to quarantine/"


def quarantine_foreign(study_dir: Path, durable: bool, stamp: str) -> list[str]:
    """Move what does not belong in the current version's table directories to
    ``quarantine/``: entries that are not regular files, and Parquet files this store
    did not write (:func:`~tradespace.store.files.foreign_reason`; one version switch
    drops them). Unreadable files are left to ``tradespace store repair``. Returns what
    was done."""
    done, drop = [], {}
    for t in L.TABLE_NAMES:
        d = L.resolved_table_dir(study_dir, t)
        done += [move_stray(study_dir, t, p, stamp) for p in L.stray_entries(d)]
        for p in L.table_files(d):
            try:
                why = foreign_reason(p, t)
            except Exception:  # noqa: BLE001 - unreadable: check_file names it
                continue
            if why is not None:
                done.append(quarantine_copy(study_dir, t, p, f"not a file of this store: "
                                            f"{why}", stamp))
                drop.setdefault(t, []).append(p.name)
    if drop:
        L.publish(study_dir, drop, {}, durable=durable)
    return done


# ---------------------------------------------------------------- versions

def _inodes(files) -> set[tuple[int, int]]:
    out = set()
    for p in files:
        st = os.stat(p)
        out.add((st.st_dev, st.st_ino))
    return out


def _superseded(vdir: Path, tables: dict[str, Path]) -> bool:
    """Whether every data file of version ``vdir`` is one of the files of ``tables``
    (table → directory) or holds only keys those hold: nothing of it would be lost."""
    for t in L.TABLE_NAMES:
        have = L.table_files(tables[t]) if tables[t].is_dir() else []
        inodes = _inodes(have)
        own = [p for p in L.table_files(vdir / t) if _inodes([p]) - inodes]
        if not own:
            continue
        try:
            theirs = set(keys_of(own).to_pylist())
            if not theirs <= set(keys_of(have).to_pylist()):
                return False
        except StoreError:
            return False
    return True


def layout_problems(study_dir: Path) -> tuple[str | None, list[int]]:
    """(why the current version must be rebuilt, or None; the unpublished versions
    proven superseded, which may be removed). An unpublished version is one above the
    current (a compaction killed before its switch) or, without a pointer, one left by
    an interrupted conversion of a legacy layout; one holding a row the current
    version (or the legacy tables) lacks makes the layout one to rebuild."""
    problem = L.current_problem(study_dir)
    if problem is not None:
        return problem, []
    cur = L.current_version(study_dir)
    vroot = study_dir / L.VERSIONS
    if cur is None:
        pending = L.versions(study_dir)
        tables = {t: study_dir / t for t in L.TABLE_NAMES}
    else:
        pending = [v for v in L.versions(study_dir) if v > cur]
        tables = {t: vroot / L.version_dir_name(cur) / t for t in L.TABLE_NAMES}
    proven = [v for v in pending if _superseded(vroot / L.version_dir_name(v), tables)]
    if len(proven) < len(pending):
        other = ", ".join(L.version_dir_name(v) for v in pending if v not in proven)
        return (f"version(s) {other} hold rows that its current version lacks "
                "(not left by an interrupted compaction)"), []
    return None, proven


def prepare_layout(study_dir: Path, durable: bool, stamp: str | None = None) -> list[str]:
    """Make the layout consistent for writing: rebuild a broken pointer
    (:func:`rebuild_current`), or remove the unpublished versions proven superseded;
    then create or convert the layout (:func:`tradespace.store.layout.ensure_layout`).
    Deletes nothing else. Returns what was done (one line each)."""
    stamp = stamp or stamp_now()
    study_dir.mkdir(parents=True, exist_ok=True)
    problem, removable = layout_problems(study_dir)
    done = []
    if problem is not None:
        done += rebuild_current(study_dir, durable, problem, stamp)
    elif removable:
        for v in removable:
            shutil.rmtree(study_dir / L.VERSIONS / L.version_dir_name(v))
        done.append(f"removed {len(removable)} unpublished version(s) left by an "
                    f"interrupted compaction ({', '.join(map(L.version_dir_name, removable))};"
                    " every row of them is in the current version)")
    L.ensure_layout(study_dir, durable)
    return done


def _sources(study_dir: Path, stamp: str, done: list[str]) -> dict[str, list[Path]]:
    """Every distinct data file (by inode) of every version and legacy table directory,
    per table, in name (time) order; entries that are not data files are moved to
    quarantine/ (``done`` says so)."""
    dirs = [study_dir / L.VERSIONS / L.version_dir_name(v) for v in L.versions(study_dir)]
    if _plain_current(study_dir):
        dirs.append(study_dir / L.CURRENT)
    out: dict[str, list[Path]] = {t: [] for t in L.TABLE_NAMES}
    seen: set[tuple[int, int]] = set()
    for t in L.TABLE_NAMES:
        places = [d / t for d in dirs] + ([study_dir / t] if t in L.legacy_tables(study_dir)
                                          else [])
        for d in places:
            done += [move_stray(study_dir, t, p, stamp) for p in L.stray_entries(d)]
            for p in L.table_files(d):
                ino = next(iter(_inodes([p])))
                if ino not in seen:
                    seen.add(ino)
                    out[t].append(p)
        out[t].sort(key=lambda p: p.name)
    return out


def _plain_current(study_dir: Path) -> bool:
    """Whether ``current`` is a directory of its own (not a symlink to a version)."""
    cur = study_dir / L.CURRENT
    return cur.is_dir() and not cur.is_symlink()


def _usable(study_dir: Path, table: str, p: Path, stamp: str, done: list[str]) -> bool:
    """Whether ``p`` reads in full as a file of ``table``; if not it is hard-linked into
    quarantine/ (``done`` says so)."""
    try:
        why = foreign_reason(p, table)
        if why is None:
            check_file(p, table)         # a newer tradespace's file: refused, kept
            f = pq.ParquetFile(p)
            for g in range(f.num_row_groups):
                f.read_row_group(g)
            return True
        why = f"not a file of this store: {why}"
    except StoreCorrupt as exc:
        why = f"unreadable: {short_error(exc)}"
    except StoreError:
        raise
    except Exception as exc:  # noqa: BLE001 - any damage makes the file unusable
        why = f"unreadable: {short_error(exc)}"
    done.append(quarantine_copy(study_dir, table, p, why, stamp))
    return False


def _carry(files: list[Path], dst: Path, table: str, durable: bool) -> None:
    """Put the rows of ``files`` into the new table directory ``dst``, each key (of
    trajectories: each (key, node)) once, its newest copy: hard links when they hold no
    row twice, else one streamed merge."""
    if not files:
        return
    masks = (node_masks(files) if table in NODE_TABLES
             else dedupe_masks(files, exact=table == HISTORY))
    if masks is None and len({p.name for p in files}) == len(files):
        for p in files:
            os.link(p, dst / p.name)
        return
    if table == TRAJECTORIES:
        width = max(n_arm_columns_of(pq.read_schema(p)) for p in files)
        schema = trajectory_schema(min(max(width, 1), MAX_ARMS))
    else:
        schema = table_schema(table)
    level = max(level_of(p) for p in files) + 1
    stream_merge(files, dst, part_name(f"c{level}", files), schema, kind=table,
                 masks=masks, durable=durable)


def rebuild_current(study_dir: Path, durable: bool, why: str, stamp: str) -> list[str]:
    """Publish a new version built from every version present (and legacy table
    directories): each key once, its newest copy; unreadable and foreign files are
    hard-linked into quarantine/ instead. The versions it was built from are then
    superseded (retired, removed after the grace period). Returns what was done."""
    done: list[str] = []
    sources = _sources(study_dir, stamp, done)
    built_from = len(L.versions(study_dir))
    new = max(L.versions(study_dir), default=0) + 1
    dst = study_dir / L.VERSIONS / L.version_dir_name(new)
    dst.mkdir(parents=True)
    try:
        for t in L.TABLE_NAMES:
            (dst / t).mkdir()
            _carry([p for p in sources[t] if _usable(study_dir, t, p, stamp, done)],
                   dst / t, t, durable)
        if durable:
            for d in (*(dst / t for t in L.TABLE_NAMES), dst, dst.parent):
                L.fsync_dir(d)
    except BaseException:
        shutil.rmtree(dst, ignore_errors=True)
        raise
    if _plain_current(study_dir):       # its files are in the new version now
        L.remove_superseded(study_dir, study_dir / L.CURRENT)
    L.switch_current(study_dir, new, durable)
    rows = len(keys_of(L.table_files(dst / RUNS)))
    return [f"rebuilt the current version as {L.version_dir_name(new)} from "
            f"{built_from} version(s) present ({why}): {rows} runs rows, each key once "
            "(its newest copy)"] + done
