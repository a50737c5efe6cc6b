"""Reports of a study, drawn from its Parquet store: the paper's Fig. 2–4 analogues,
controls and loads, Table 3 (Markdown, CSV, LaTeX), results against every swept
parameter, Pareto fronts of design trades, which parameters matter, the comparison with
the paper's published values, an offline explorer, and an ``index.md`` / self-contained
``index.html`` under ``reports/NAME/`` (:mod:`.build`); and the comparison of two
studies (``tradespace compare``, :mod:`.compare`).

    tradespace report studies/paper_case1.toml [--store data] [--out reports/paper_case1]
    tradespace report studies/paper_case1.toml --sensitivity   # also re-solve variants

Only ``--sensitivity`` solves anything (it writes ``sensitivity.csv``); the report
itself reads the store and that file.
"""

from __future__ import annotations

import time
from pathlib import Path

import typer

from .build import ReportResult, build_report
from .data import ReportError, StudyData, load_study_data
from .pareto import non_dominated

__all__ = ["ReportError", "ReportResult", "StudyData", "build_report", "load_study_data",
           "non_dominated", "report_cmd"]


_STUDY_ARG = typer.Argument(..., metavar="STUDY.toml", help="Study file (TOML).",
                            dir_okay=False)
_STORE_OPT = typer.Option(Path("data"), "--store", "-s", metavar="DIR",
                          help="Results store directory; the study lives in DIR/NAME/.")
_OUT_OPT = typer.Option(None, "--out", "-o", metavar="DIR",
                        help="Report directory, created if missing (default: reports/NAME).")
_SENS_OPT = typer.Option(
    False, "--sensitivity",
    help="First re-solve the paper's points of the study under model variants (nose off, "
         "C_p,max, pressure rule, bands, intervals; ~1 min) and write OUT/sensitivity.csv, "
         "which the report's comparison reads.")


def report_cmd(
    study_file: Path = _STUDY_ARG,
    store: Path = _STORE_OPT,
    out: Path | None = _OUT_OPT,
    sensitivity: bool = _SENS_OPT,
):
    """Figures, tables, Pareto fronts and the paper comparison of a study, from the store.

    Writes OUT/index.md, OUT/index.html (self-contained), OUT/explorer.html (interactive,
    offline), OUT/figures/*.png|pdf and OUT/tables/*.csv|md|tex. Exits with 1 and a
    message if the store holds no successful run of the study, 2 on a bad study file or
    an OUT that is not a directory (a file, /dev/null), 3 on a store fault (missing,
    unreadable) or when OUT cannot be written (read-only, full).
    """
    from .cli_common import check_writable, load_study_or_exit, out_dir_or_exit, report_errors

    t0 = time.perf_counter()
    study = load_study_or_exit(study_file)
    out_dir = out_dir_or_exit(out if out is not None else Path("reports") / study.name)
    with report_errors(out_dir):
        if sensitivity:
            from .sensitivity import measure_sensitivity

            data = load_study_data(study, store)
            check_writable(out_dir)   # before the re-solves, not after them
            typer.echo(f"re-solving {study.name}'s paper points under model variants …",
                       err=True)
            measure_sensitivity(data, out_dir, log=lambda m: typer.echo(m, err=True))
        result = build_report(study, store, out_dir)
    typer.echo(f"wrote {out_dir}/index.md and index.html: {len(result.figures)} figures, "
               f"{len(result.tables)} tables"
               + (", paper comparison with measured sensitivities" if result.sensitivity
                  else "") + f" ({time.perf_counter() - t0:.1f} s)")
