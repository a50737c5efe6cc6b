"""The store's on-disk layout: versioned table directories behind atomic symlinks.

A study directory (``DIR/NAME``) holds::

    runs         -> current/runs            symlinks that never change
    trajectories -> current/trajectories
    history      -> current/history
    current      -> versions/v000012        replaced atomically (rename of a new symlink)
    versions/v000012/{runs,trajectories,history}/*.parquet
    quarantine/                             what repair (or the writer) moved aside

A *version* is a complete set of the three tables' files. New batches of rows are
written into the current version (each file atomically: temp name, fsync, rename; its
keys are disjoint from every other file's). A compaction never touches the current
version: it builds the next one from hard links to the files it keeps plus the merged
file, fsyncs it, and switches ``current`` with one ``rename(2)``. Every instant on disk
is therefore a consistent table for any Parquet reader (no duplicate key, nothing
half-written), also after ``kill -9`` at any point. A retired version is deleted only
:data:`GRACE_S` seconds after it was retired, so a reader that resolved the path first
(``os.path.realpath``, as this package's readers do) can always open every file it
listed. Symlinks are required (POSIX); there is no fallback for file systems without
them.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
import signal
import time
from collections.abc import Callable, Iterable
from pathlib import Path

VERSIONS, CURRENT, QUARANTINE = "versions", "current", "quarantine"
TABLE_NAMES = ("runs", "trajectories", "history", "samples", "sample_trajectories")
#: Tables every version has; a version written before the Monte Carlo tables existed
#: lacks those (read as empty; the writer creates them on open).
CORE_TABLES = TABLE_NAMES[:3]
#: Seconds a retired version is kept for readers that listed it.
GRACE_S = float(os.environ.get("TRADESPACE_STORE_GRACE_S", "120"))
#: Test hook: SIGKILL this process at the named point of a version switch
#: ("linked", "merged", "swapped", "gc").
KILL_ENV = "TRADESPACE_STORE_KILL_AT"
_VERSION = re.compile(r"^v(\d{6,})$")


def kill_point(name: str) -> None:
    """Kill this process (SIGKILL) if the test hook names ``name``."""
    if os.environ.get(KILL_ENV) == name:
        os.kill(os.getpid(), signal.SIGKILL)


def fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def version_dir_name(n: int) -> str:
    return f"v{n:06d}"


def is_data_name(name: str) -> bool:
    """Whether ``name`` is the name of a data file (``*.parquet``, not hidden)."""
    return name.endswith(".parquet") and not name.startswith((".", "_"))


def _inside(path: str, base: str) -> bool:
    return path == base or path.startswith(base.rstrip(os.sep) + os.sep)


#: Entries of a study directory that must stay inside it (besides each version).
_ENTRIES = (*TABLE_NAMES, CURRENT, VERSIONS, QUARANTINE, "designs", ".lock")


def escaping_entry(study_dir: Path) -> tuple[Path, str] | None:
    """The first entry of the study directory (a table, ``current``, ``versions``, each
    ``versions/vNNNNNN`` and its tables, ``quarantine``, ``designs``, ``.lock``) whose
    resolved path lies outside the (resolved) study directory, with that path; None
    if every one stays inside. Reads no file: only links are resolved."""
    base = os.path.realpath(study_dir)
    entries = [study_dir / n for n in _ENTRIES]
    for e in entries:
        if os.path.lexists(e) and not _inside(real := os.path.realpath(e), base):
            return e, real
    vdir = study_dir / VERSIONS
    names = sorted(os.listdir(vdir)) if vdir.is_dir() else []
    for n in names:
        if _VERSION.match(n):
            for e in (vdir / n, *(vdir / n / t for t in TABLE_NAMES)):
                if os.path.lexists(e) and not _inside(real := os.path.realpath(e), base):
                    return e, real
    return None


def legacy_tables(study_dir: Path) -> list[str]:
    """Tables stored as plain directories (the layout before versioned directories)."""
    return [t for t in TABLE_NAMES
            if (study_dir / t).is_dir() and not (study_dir / t).is_symlink()]


def pointer_problem(study_dir: Path) -> str | None:
    """What is wrong with the study's ``current`` pointer for a reader, or None (a valid
    pointer; a new study; a legacy one, whose tables are plain directories, read as
    they are): missing while versions exist, not a symlink, pointing at something that
    is not a version, at a version that does not exist or at one without its table
    directories."""
    if legacy_tables(study_dir):
        return None
    return current_problem(study_dir)


def current_problem(study_dir: Path) -> str | None:
    """What is wrong with the ``current`` entry itself, or None (a symlink to a
    complete version, or none and no version); also for a legacy layout (e.g. a copy
    of a study that followed its symlinks has a plain ``current`` directory)."""
    link = study_dir / CURRENT
    have = versions(study_dir)
    if not os.path.lexists(link):
        if not have or legacy_tables(study_dir):
            return None
        return (f"its `current` pointer is missing ({len(have)} version(s) present: "
                f"{', '.join(version_dir_name(v) for v in have)})")
    if not link.is_symlink():
        return ("its `current` entry is not a symlink to a version (a copy of the study "
                "that followed its symlinks?)")
    target = os.readlink(link)
    real = Path(os.path.realpath(link))
    if not _VERSION.match(real.name) or \
            real.parent != Path(os.path.realpath(study_dir / VERSIONS)):
        return f"its `current` pointer points at {target!r}, not at a version (versions/vNNNNNN)"
    if not real.is_dir():
        return f"its `current` pointer points at {target!r}, which does not exist"
    missing = [t for t in CORE_TABLES if not (real / t).is_dir()]
    if missing:
        return (f"its current version {target!r} has no {', '.join(missing)} "
                "directory")
    return None


def current_version(study_dir: Path) -> int | None:
    """The number of the published version (None for a legacy or new study)."""
    try:
        target = os.readlink(study_dir / CURRENT)
    except OSError:
        return None
    m = _VERSION.match(Path(target).name)
    return int(m.group(1)) if m else None


def versions(study_dir: Path) -> list[int]:
    d = study_dir / VERSIONS
    if not d.is_dir():
        return []
    return sorted(int(m.group(1)) for p in d.iterdir() if (m := _VERSION.match(p.name)))


def resolved_table_dir(study_dir: Path, table: str) -> Path:
    """The directory that holds ``table``'s files now, with symlinks resolved (a reader
    listing it can open every listed file for :data:`GRACE_S` seconds)."""
    return Path(os.path.realpath(study_dir / table))


def _symlink_atomic(target: str, link: Path) -> None:
    tmp = link.with_name(f".{link.name}.{secrets.token_hex(3)}.tmp")
    os.symlink(target, tmp)
    try:
        os.replace(tmp, link)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def ensure_layout(study_dir: Path, durable: bool = True) -> dict:
    """Create the layout, or convert a legacy one (tables as plain directories), or
    finish a conversion a crash interrupted. Idempotent; deletes no version (the caller,
    :func:`tradespace.store.recover.prepare_layout`, first removes the unpublished ones
    it proved superseded and rebuilds a broken pointer). Returns what it did. Files a
    legacy compacted file replaced are removed by the caller before; here every data
    file of a legacy directory is carried over."""
    report = {"converted": False}
    study_dir.mkdir(parents=True, exist_ok=True)
    cur = current_version(study_dir)
    if cur is None:
        n = max(versions(study_dir), default=0) + 1
        vdir = study_dir / VERSIONS / version_dir_name(n)
        for t in TABLE_NAMES:
            (vdir / t).mkdir(parents=True, exist_ok=True)
            legacy = study_dir / t
            if legacy.is_dir() and not legacy.is_symlink():
                report["converted"] = True
                for p in table_files(legacy):
                    os.link(p, vdir / t / p.name)
            if durable:
                fsync_dir(vdir / t)
        if durable:
            fsync_dir(vdir)
            fsync_dir(study_dir / VERSIONS)
        _symlink_atomic(f"{VERSIONS}/{version_dir_name(n)}", study_dir / CURRENT)
    else:
        _add_missing_tables(study_dir / VERSIONS / version_dir_name(cur), durable)
    for t in TABLE_NAMES:
        link = study_dir / t
        if link.is_symlink():
            continue
        if link.is_dir():                           # legacy directory: its files are in v1
            old = study_dir / f".{t}.legacy-{secrets.token_hex(3)}"
            os.replace(link, old)
            _symlink_atomic(f"{CURRENT}/{t}", link)
            remove_superseded(study_dir, old, t)
        else:
            _symlink_atomic(f"{CURRENT}/{t}", link)
    for p in study_dir.iterdir():                   # a conversion killed after the swap
        if p.name.startswith(".") and ".legacy-" in p.name and p.is_dir():
            remove_superseded(study_dir, p, p.name[1:].split(".")[0])
    if durable:
        fsync_dir(study_dir)
    return report


def _add_missing_tables(vdir: Path, durable: bool) -> None:
    """Give the version ``vdir`` the (empty) directories of tables added since it was
    written (the Monte Carlo tables): its other tables are untouched."""
    added = False
    for t in TABLE_NAMES:
        if not (vdir / t).is_dir():
            (vdir / t).mkdir()
            added = True
    if added and durable:
        fsync_dir(vdir)


def table_files(directory: Path) -> list[Path]:
    """Data files of one table directory, in name (time) order: regular files with a
    data file's name (anything else of that name is a :func:`stray_entries`)."""
    try:
        with os.scandir(directory) as it:
            return sorted(Path(e.path) for e in it
                          if is_data_name(e.name) and e.is_file(follow_symlinks=False))
    except FileNotFoundError:
        return []


def stray_entries(directory: Path) -> list[Path]:
    """Entries of a table directory with a data file's name that are not regular files
    (a directory, a symlink, …): never read as data, moved aside by repair."""
    try:
        with os.scandir(directory) as it:
            return sorted(Path(e.path) for e in it
                          if is_data_name(e.name) and not e.is_file(follow_symlinks=False))
    except FileNotFoundError:
        return []


def publish(study_dir: Path, drop: dict[str, Iterable[str]],
            add: dict[str, list[Callable[[Path], Path | None]]], *,
            durable: bool = True) -> int:
    """Build the next version from the current one and switch to it atomically.

    drop : table → names of files not carried over.
    add : table → functions that each write one new file into the given (new) table
        directory and return its path (or None for nothing written).
    Returns the new version number. A crash before the switch leaves the current
    version untouched (the unpublished one is removed at the next open); after it, the
    new version is complete.
    """
    cur = current_version(study_dir)
    if cur is None:
        raise RuntimeError(f"{study_dir}: no published version")
    new = max([cur, *versions(study_dir)]) + 1
    src = study_dir / VERSIONS / version_dir_name(cur)
    dst = study_dir / VERSIONS / version_dir_name(new)
    dst.mkdir()
    try:
        _build_version(src, dst, drop, add)
        if durable:
            for t in TABLE_NAMES:
                fsync_dir(dst / t)
            fsync_dir(dst)
            fsync_dir(study_dir / VERSIONS)
    except BaseException:       # an error or Ctrl-C: the unpublished version goes
        shutil.rmtree(dst, ignore_errors=True)
        raise
    kill_point("merged")
    switch_current(study_dir, new, durable)
    kill_point("swapped")
    with contextlib.suppress(OSError):
        os.utime(src)          # its retirement time: kept GRACE_S seconds from now
    collect_garbage(study_dir)
    kill_point("gc")
    return new


def switch_current(study_dir: Path, n: int, durable: bool = True) -> None:
    """Point ``current`` at version ``n`` (one atomic rename of a new symlink)."""
    _symlink_atomic(f"{VERSIONS}/{version_dir_name(n)}", study_dir / CURRENT)
    if durable:
        fsync_dir(study_dir)


def _build_version(src: Path, dst: Path, drop: dict[str, Iterable[str]],
                   add: dict[str, list[Callable[[Path], Path | None]]]) -> None:
    """Fill the new version ``dst``: hard links to the files of ``src`` not dropped,
    then the files the ``add`` functions write."""
    for t in TABLE_NAMES:
        (dst / t).mkdir()
        skip = set(drop.get(t, ()))
        for p in table_files(src / t):
            if p.name not in skip:
                os.link(p, dst / t / p.name)
    kill_point("linked")
    for t, writers in add.items():
        for write in writers:
            write(dst / t)


def remove_superseded(study_dir: Path, directory: Path, table: str | None = None) -> None:
    """Delete ``directory`` (a retired version, or a converted legacy table), whose data
    files are all in the current version, after moving anything else in it with a data
    file's name (a directory, a symlink: not the store's) to ``quarantine/``."""
    tables = [directory] if table is not None else [directory / t for t in TABLE_NAMES]
    for d, t in zip(tables, [table] if table is not None else TABLE_NAMES, strict=True):
        for p in stray_entries(d):
            qdir = study_dir / QUARANTINE
            qdir.mkdir(exist_ok=True)
            os.rename(p, qdir / f"{t}-{directory.name.lstrip('.')}-{p.name}")
    shutil.rmtree(directory)


def collect_garbage(study_dir: Path, grace_s: float | None = None) -> int:
    """Delete retired versions retired more than ``grace_s`` seconds ago (anything in
    them that is not the store's is moved to quarantine/ first)."""
    grace = GRACE_S if grace_s is None else grace_s
    cur = current_version(study_dir)
    if cur is None:
        return 0
    now, n = time.time(), 0
    for v in versions(study_dir):
        if v >= cur:
            continue
        d = study_dir / VERSIONS / version_dir_name(v)
        try:
            if now - d.stat().st_mtime >= grace:
                remove_superseded(study_dir, d)
                n += 1
        except FileNotFoundError:
            continue
    return n
