"""Validation of the optimal-control layer against published optima (``tradespace validate``).

The cases are the Betts benchmarks of docs/validation.md §B–C, solved through our
own equations of motion with ω = 0 and the fixed drag polars
(:mod:`tradespace.betts.problems`, :mod:`tradespace.betts.vehicles`):

- ``shuttle_crossrange``: final latitude θ_f, target |ours − 34.1412°| ≤ 0.02°;
- ``shuttle_crossrange_heating``: θ_f with q ≤ 70 BTU/ft²/s, target 30.6255° ± 0.02°;
- ``plane_change``: exit speed v_f, target 22043.5079 ft/s within 0.05 %.

A case passes when IPOPT converged *and* the metric is within its tolerance.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
from collections.abc import Iterable

import typer

from .problems import CASES, solve_betts


class UnknownCaseError(KeyError):
    """A case name that is not one of :data:`tradespace.betts.problems.CASES`."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


def _resolve(cases: str | Iterable[str] | None) -> list[str]:
    if cases is None:
        return list(CASES)
    names = [cases] if isinstance(cases, str) else list(cases)
    bad = [c for c in names if c not in CASES]
    if bad:
        raise UnknownCaseError(
            f"unknown validation case(s) {', '.join(map(repr, bad))}; "
            f"valid cases: {', '.join(CASES)}")
    return names


def _jsonable(v):
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if hasattr(v, "item"):  # numpy scalars
        return _jsonable(v.item())
    return v


def run_validation(cases: str | Iterable[str] | None = None, **solve_kw) -> list[dict]:
    """Solve the named Betts cases (all if None) and compare with the published optima.

    Returns one dict per case with at least ``case``, ``metric``, ``unit``, ``ours``,
    ``published``, ``abs_error`` (ours − published, in ``unit``), ``rel_error``,
    ``tolerance`` / ``tol_kind`` ("abs" in ``unit`` or "rel"), ``passed``, ``tf``,
    ``tf_published``, ``solve_s`` (IPOPT call only), ``build_s``, ``iterations``,
    ``status``, ``max_defect`` (CVODES re-integration, scaled states), ``n_intervals``,
    ``substeps`` and ``source``. ``solve_kw`` go to
    :func:`~tradespace.betts.problems.solve_betts` (e.g. ``n_intervals``, ``substeps``).

    Raises :class:`UnknownCaseError` for a name not in ``CASES``.
    """
    rows = []
    for name in _resolve(cases):
        r = solve_betts(name, **solve_kw)
        row = {k: _jsonable(v) for k, v in r.to_dict().items()}
        row["source"] = CASES[name].source
        rows.append(row)
    return rows


def _tolerance_text(row: dict) -> str:
    if row["tol_kind"] == "rel":
        return f"{100 * row['tolerance']:g} %"
    return f"{row['tolerance']:g} {row['unit']}"


def format_table(rows: list[dict]) -> str:
    """A plain-text table of :func:`run_validation` rows."""
    head = ("case", "metric", "ours", "published", "error", "rel_error", "tolerance",
            "tf [s]", "tf pub", "solve [s]", "iter", "N x M", "defect", "result")
    body = []
    for r in rows:
        ours = r["ours"] if r["ours"] is not None else math.nan
        body.append((
            r["case"], f"{r['metric']} [{r['unit']}]", f"{ours:.5f}", f"{r['published']:.5f}",
            f"{(r['abs_error'] if r['abs_error'] is not None else math.nan):+.5f}",
            f"{(r['rel_error'] if r['rel_error'] is not None else math.nan):.2e}",
            _tolerance_text(r), f"{r['tf']:.2f}", f"{r['tf_published']:.2f}",
            f"{r['solve_s']:.3f}", str(r["iterations"]), f"{r['n_intervals']}x{r['substeps']}",
            f"{(r['max_defect'] if r['max_defect'] is not None else math.nan):.1e}",
            "PASS" if r["passed"] else f"FAIL ({r['status']})",
        ))
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h)
              for i, h in enumerate(head)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.ljust(w) for c, w in zip(b, widths, strict=True)) for b in body]
    return "\n".join(lines)


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send anything native code writes to file descriptor 1 to stderr instead, so
    ``--json`` output is the only thing on stdout."""
    try:
        fd = sys.__stdout__.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        os.dup2(sys.__stderr__.fileno(), fd)
        yield
    finally:
        with contextlib.suppress(Exception):
            sys.__stdout__.flush()
        os.dup2(saved, fd)
        os.close(saved)


def validate_cmd(
    case: str | None = typer.Option(
        None, "--case", metavar="NAME",
        help=f"Run one case only: {', '.join(CASES)} (default: all)."),
    json_out: bool = typer.Option(
        False, "--json", help="Print a JSON list of result objects (only JSON on stdout)."),
    intervals: int | None = typer.Option(
        None, "--intervals", min=5, max=1000, metavar="N",
        help="Multiple-shooting intervals (default: each case's own, 100); fewer intervals "
             "are coarser: the published optimum is reached only as N grows."),
):
    """Validate the optimal control against the Betts benchmarks (shuttle maximum
    crossrange with and without the heating limit, aeroassisted plane change).
    Exits 1 if a case misses its tolerance, 2 for an unknown case."""
    try:
        names = _resolve(case)
    except UnknownCaseError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    with _stdout_to_stderr() if json_out else contextlib.nullcontext():
        rows = run_validation(names, **({} if intervals is None else
                                         {"n_intervals": intervals}))
    if json_out:
        typer.echo(json.dumps(rows, indent=2))
    else:
        typer.echo(format_table(rows))
        n_fail = sum(not r["passed"] for r in rows)
        typer.echo(f"\n{len(rows) - n_fail}/{len(rows)} cases within tolerance")
    if any(not r["passed"] for r in rows):
        raise typer.Exit(1)


__all__ = ["UnknownCaseError", "format_table", "run_validation", "validate_cmd"]
