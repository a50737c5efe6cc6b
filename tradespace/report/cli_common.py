"""What the report commands (``report``, ``compare``) share: reading a study file and
turning the report's errors into one line and the documented exit code (1 nothing to
report, 2 bad input, 3 store fault)."""

from __future__ import annotations

import contextlib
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


@contextlib.contextmanager
def report_errors():
    """Exit 1 on a :class:`ReportError` (nothing to report), 3 on a store fault."""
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
