"""What the report commands (``report``, ``compare``) share: reading a study file,
checking ``--out`` and turning the report's errors into one line and the documented
exit code (1 nothing to report, 2 bad input, 3 a store or file-system fault)."""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from pathlib import Path

import typer


def load_study_or_exit(path: Path):
    """The validated study of ``path``, or exit 2 with a one-line message."""
    from ..study import StudyError, load_study

    try:
        return load_study(path)
    except StudyError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    except OSError as exc:
        typer.echo(f"error: cannot read {path}: {exc.strerror or exc}", err=True)
        raise typer.Exit(2) from None


def _not_a_directory(path: Path) -> Path | None:
    """The nearest existing one of ``path`` and its parents when it is not a directory
    (a regular file, ``/dev/null``, ...), else None (also when it cannot be told)."""
    for p in (path, *path.parents):
        try:
            if p.exists():
                return None if p.is_dir() else p
        except OSError:
            return None
    return None


def out_dir_or_exit(path: Path) -> Path:
    """``path`` if a report directory can be there (a directory, or a path that can be
    created under directories); else exit 2 with one line naming it and what is wrong,
    before anything is read or written."""
    bad = _not_a_directory(path)
    if bad is None:
        return path
    what = "is not a directory" if bad == path else f"is under {bad}, which is not a directory"
    typer.echo(f"error: --out {path} {what}: give the directory to write the report to "
               "(created if missing)", err=True)
    raise typer.Exit(2)


def check_writable(path: Path) -> None:
    """Create the directory ``path`` and write (and remove) a file in it: an OSError
    here, before a long computation, rather than when its results are written."""
    path.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryFile(dir=path):
        pass


def _inside(name, directory: Path) -> bool:
    here, top = os.path.abspath(name), os.path.abspath(directory)
    return here == top or here.startswith(top.rstrip(os.sep) + os.sep)


def _os_error_line(exc: OSError, out: Path | None) -> str:
    """One line for an OS error: in the report directory, the file, what is wrong and
    what to do; elsewhere, the store's wording."""
    from ..store import io_error

    if out is None or exc.filename is None or not _inside(exc.filename, out):
        return str(io_error(exc))
    hint = ("free some space or give another --out" if exc.errno == errno.ENOSPC else
            "give --out a directory you may write to")
    return f"cannot write the report: {exc.filename}: {exc.strerror or exc} ({hint})"


@contextlib.contextmanager
def report_errors(out: Path | None = None):
    """Exit 1 on a :class:`ReportError` (nothing to report), 3 on a store fault or an
    OS error (e.g. ``out`` read-only or full), each with one line."""
    from ..store import StoreError
    from .data import ReportError

    try:
        yield
    except ReportError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(1) from None
    except StoreError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(3) from None
    except OSError as exc:
        typer.echo(f"error: {_os_error_line(exc, out)}", err=True)
        raise typer.Exit(3) from None
