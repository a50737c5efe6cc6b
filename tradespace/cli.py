"""The ``tradespace`` command line (typer). Commands only parse arguments and call
library functions (:mod:`tradespace.study`, :mod:`tradespace.pipeline`,
:mod:`tradespace.store`, the Python API :mod:`tradespace.api`).

Commands defined in other modules are loaded lazily, only when invoked or listed:
add ``"name": "module:attribute"`` to :data:`LAZY_COMMANDS` (or declare an entry point
in the group ``tradespace.commands``). The attribute may be a plain function (typer turns its
signature into options), a ``typer.Typer`` or a click command.

``run`` has two hidden options, for tests and solver plugins: ``--solver
module:function`` (also the environment variable ``TRADESPACE_SOLVER``) replaces
``tradespace.pipeline.jobsolve:solve_job`` by any function with its signature, e.g.
``tradespace.pipeline.standin:closed_form_solve`` to try the pipeline without CasADi; and
``--kill-margin SECONDS`` sets how far beyond a job's ``max_wall_s`` its worker is
killed.
"""

from __future__ import annotations

import contextlib
import enum
import errno
import importlib
import importlib.util
import inspect
import json
import os
import signal
import stat
import sys
from pathlib import Path

import click
import typer
from typer.core import TyperGroup

from .pipeline.executors.base import EXECUTORS
from .pipeline.tasks import SOLVER_ENV

#: Commands living in other modules: name → "module:attribute". A command is listed
#: only if its module exists.
LAZY_COMMANDS: dict[str, str] = {
    "validate": "tradespace.betts.validate:validate_cmd",
    "report": "tradespace.report:report_cmd",
    "compare": "tradespace.report.compare:compare_cmd",
}
ENTRY_POINT_GROUP = "tradespace.commands"


def _lazy_targets() -> dict[str, str]:
    targets = dict(LAZY_COMMANDS)
    with contextlib.suppress(Exception):
        from importlib.metadata import entry_points
        for ep in entry_points(group=ENTRY_POINT_GROUP):
            targets.setdefault(ep.name, ep.value)
    return targets


def _module_exists(target: str) -> bool:
    try:
        return importlib.util.find_spec(target.partition(":")[0]) is not None
    except (ImportError, ValueError):
        return False


def _load_command(name: str, target: str) -> click.Command:
    mod_name, _, attr = target.partition(":")
    try:
        obj = getattr(importlib.import_module(mod_name), attr)
    except Exception as exc:
        message = f"command {name!r} ({target}) cannot be loaded: {type(exc).__name__}: {exc}"

        @click.command(name=name, help=f"(unavailable) {message}")
        def unavailable():
            typer.echo(f"error: {message}", err=True)
            raise typer.Exit(1)
        return unavailable
    if isinstance(obj, click.Command):
        return obj
    if isinstance(obj, typer.Typer):
        cmd = typer.main.get_command(obj)
    else:
        sub = typer.Typer(add_completion=False)
        sub.command(name=name)(obj)
        cmd = typer.main.get_command(sub)
    cmd.name = name
    return cmd


def _reflow(text: str | None) -> str | None:
    """A help text with each paragraph on one line: the help screen wraps paragraphs to
    the terminal, and a docstring's own line breaks would break its lines twice.
    Paragraphs starting with ``\\b`` (click's no-rewrap marker) are kept as written."""
    if not text:
        return text
    paras = inspect.cleandoc(text).split("\n\n")
    return "\n\n".join(p if p.startswith("\b") else " ".join(p.split()) for p in paras)


def _reflowed(cmd: click.Command) -> click.Command:
    if not getattr(cmd, "_tradespace_reflowed", False):
        cmd.help = _reflow(cmd.help)
        cmd._tradespace_reflowed = True
    return cmd


class LazyGroup(TyperGroup):
    """A typer group that also lists and loads :data:`LAZY_COMMANDS` (help texts
    reflowed: :func:`_reflow`), writes on a terminal of any encoding
    (:func:`_encodable_output`) and ends a failed write of the output in one line
    (:func:`_output_failed`)."""

    def main(self, *args, **kwargs):
        _encodable_output()
        return super().main(*args, **kwargs)

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except OSError as exc:   # what no command caught, e.g. a write of the output
            _output_failed(exc)

    def list_commands(self, ctx: click.Context) -> list[str]:
        names = list(super().list_commands(ctx))
        names += [n for n, t in _lazy_targets().items() if n not in names and _module_exists(t)]
        return names

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        cmd = super().get_command(ctx, cmd_name)
        if cmd is None:
            target = _lazy_targets().get(cmd_name)
            if target is not None and _module_exists(target):
                cmd = _load_command(cmd_name, target)
        if isinstance(cmd, click.Group):
            for sub in cmd.commands.values():
                _reflowed(sub)
        return None if cmd is None else _reflowed(cmd)


#: Exit codes of every command (also in the README's CLI section).
EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_STORE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
#: Exit code when stdout is closed before the output is written (e.g. ``| head``), as
#: for a Unix tool ended by SIGPIPE.
EXIT_PIPE = 141
EXIT_CODES_HELP = (
    "Exit codes: 0 all done and ok; 1 some jobs failed (run: --allow-failures exits 0), "
    "or a report has nothing to show; 2 bad input (study file, options, a query refused "
    "or over its time or memory limit, a --csv path); 3 store or file-system fault "
    "(missing or not a directory, unreadable or foreign file, permissions, disk full, "
    "output that cannot be written); 130 interrupted (Ctrl-C, SIGTERM; run again to "
    "resume); 141 the reader of the output went away (e.g. | head).")

app = typer.Typer(
    name="tradespace",
    cls=LazyGroup,
    help="Trade studies of shape-morphing aeroshells for skip-entry plane change: run "
         "sweeps of optimal-control solves into a Parquet results store and query them."
         "\n\n" + EXIT_CODES_HELP,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("tradespace")
    except PackageNotFoundError:  # pragma: no cover - not installed
        return "unknown"


def _version_callback(value: bool):
    if value:
        _echo(f"tradespace {_version()}")
        raise typer.Exit()


@app.callback()
def _main(
    version: bool = typer.Option(False, "--version", callback=_version_callback,
                                 is_eager=True, help="Print the version and exit."),
):
    """Trade studies of shape-morphing aeroshells for skip-entry plane change."""


#: ``--executor`` choices: the runner's executor registry.
ExecutorName = enum.Enum("ExecutorName", {k: k for k in sorted(EXECUTORS)}, type=str)

STUDY_ARG = typer.Argument(..., metavar="STUDY.toml", help="Study file (TOML).")
EXECUTOR_OPT = typer.Option(
    "local", "--executor", "-e",
    help="serial: in this process; local: a pool of worker processes; dask: a Dask "
         "cluster (a LocalCluster on this machine, or the one at --scheduler).")
STORE_OPT = typer.Option(Path("data"), "--store", "-s", metavar="DIR",
                         help="Results store directory; the study lives in DIR/NAME/.")
MAX_JOBS_OPT = typer.Option(
    None, "--max-jobs", min=1, metavar="N",
    help="Refuse studies of more than N jobs (default 1000000), before expanding them.")
PROGRESS_OPT = typer.Option(True, "--progress/--no-progress",
                            help="Show a progress bar on stderr.")
SOLVER_OPT = typer.Option(
    None, "--solver", hidden=True, envvar=SOLVER_ENV,
    help="Solve function as module:function (for testing and plugins).")
ALLOW_FAILURES_OPT = typer.Option(
    False, "--allow-failures",
    help="Exit 0 even if some jobs of the study failed (default: exit 1).")


def _fail(message: str, code: int = 1):
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def _encodable_output() -> None:
    """Make stdout and stderr replace what their encoding cannot show (e.g. '×' or
    'Δ' with PYTHONIOENCODING=ascii) instead of failing on it."""
    for stream in (sys.stdout, sys.stderr):
        encoding = getattr(stream, "encoding", None) or "utf-8"
        try:
            "×Δ…−—²".encode(encoding)
        except UnicodeEncodeError:
            with contextlib.suppress(AttributeError, ValueError):
                stream.reconfigure(errors="replace")
        except LookupError:
            pass


def _echo(text: str = "") -> None:
    """Print ``text`` on stdout; a write that fails ends the command
    (:func:`_output_failed`)."""
    try:
        typer.echo(text)
    except OSError as exc:
        _output_failed(exc)


def _output_failed(exc: OSError):
    """End the command after a failed write of its output: quietly with
    :data:`EXIT_PIPE` when the reader went away (a closed pipe, e.g. ``| head``),
    else in one line with exit 3 (e.g. a full disk). Stdout then points at /dev/null,
    so that the final flush of what could not be written raises nothing more."""
    with contextlib.suppress(Exception):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    if isinstance(exc, BrokenPipeError) or exc.errno == errno.EPIPE:
        raise typer.Exit(EXIT_PIPE)
    what = f"{exc.filename}" if exc.filename else "cannot write the output"
    _fail(f"{what}: {exc.strerror or exc}", EXIT_STORE)


@contextlib.contextmanager
def _errors():
    """Turn library errors into a one-line message and an exit code (2: bad input,
    3: store fault, 130: Ctrl-C)."""
    from .pipeline.tasks import RunnerError
    from .store import QueryError, StoreError, io_error
    from .study import StudyError

    try:
        yield
    except StudyError as exc:
        _fail(str(exc), EXIT_INPUT)
    except QueryError as exc:
        _fail(str(exc), EXIT_INPUT)
    except StoreError as exc:
        _fail(str(exc), EXIT_STORE)
    except RunnerError as exc:
        _fail(str(exc), EXIT_FAILED)
    except BrokenPipeError as exc:   # the reader of the output went away
        _output_failed(exc)
    except OSError as exc:   # anything the store did not name itself
        _fail(str(io_error(exc)), EXIT_STORE)
    except KeyboardInterrupt:
        _fail("interrupted", EXIT_INTERRUPTED)


def _load(path: Path, max_jobs: int | None = None, store: Path | None = None):
    """The study of ``path``; with ``store``, with the designs ``tradespace refine``
    stored there for it."""
    from .study import MAX_JOBS, load_study

    study = load_study(path, max_jobs=max_jobs or MAX_JOBS)
    if store is not None and study.design is not None:
        from .store.designs import include_refined

        study = include_refined(study, store)
    return study


def _store(path: Path):
    """The store at ``path``, which must exist (readers)."""
    from .store import Store

    st = Store(path)
    st.check_readable()
    return st


@contextlib.contextmanager
def _interrupts():
    """Ctrl-C (SIGINT) and SIGTERM stop a run: the first one raises KeyboardInterrupt
    (the run writes what finished and returns its summary); every later one is ignored
    (SIG_IGN, which also holds during the interpreter's exit), so that a burst of them
    cannot cut the clean-up, the summary or the exit short. After an interruption they
    stay ignored until the process exits; otherwise the previous handlers come back."""
    fired: list[int] = []

    def first_only(signum, frame):
        if not fired:
            fired.append(signum)
            for sig in previous:
                signal.signal(sig, signal.SIG_IGN)
            raise KeyboardInterrupt

    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(ValueError):  # not in the main thread
            previous[sig] = signal.signal(sig, first_only)
    try:
        yield
    finally:
        if not fired:
            for sig, handler in previous.items():
                if handler is not None:   # None: a handler not installed from Python
                    signal.signal(sig, handler)


#: The name ``refine`` uses for :func:`_interrupts`.
_sigterm_interrupts = _interrupts


def _finish_run(summary, allow_failures: bool, retry_hint: str) -> None:
    """Print a run's summary and exit as documented (130 interrupted, also said on
    stderr; 1 failures)."""
    _echo(summary.format())
    if summary.interrupted:
        samples = getattr(summary, "samples", None)
        more = f" and {samples.pending} samples" if samples is not None else ""
        _fail(f"interrupted: {summary.pending} jobs{more} pending; run again to resume "
              "(finished results are kept)", EXIT_INTERRUPTED)
    if summary.already_failed + summary.failed and not allow_failures:
        typer.echo(f"error: {summary.already_failed + summary.failed} jobs of the study "
                   f"failed (see above or tradespace status); {retry_hint}", err=True)
        raise typer.Exit(EXIT_FAILED)


RUN_JOBS_OPT = typer.Option(
    None, "--jobs", "-j", min=1,
    help="Worker processes of the local executor or of the Dask LocalCluster "
         "(default: all cores; more than the cores only with --oversubscribe, else "
         "clamped to them with a note); with --scheduler, at most this many jobs at once.")
OVERSUBSCRIBE_OPT = typer.Option(
    False, "--oversubscribe",
    help="Start as many workers as --jobs asks even beyond the cores of this machine.")
SCHEDULER_OPT = typer.Option(
    None, "--scheduler", metavar="tcp://HOST:PORT",
    help="With --executor dask: the address of a running Dask scheduler to use "
         "(default: start a LocalCluster).")
QUEUE_AHEAD_OPT = typer.Option(
    None, "--queue-ahead", min=0, metavar="N",
    help="With --executor dask: warm-startable jobs queued on the Dask scheduler "
         "beyond the running ones, so that an adaptive cluster (cluster.adapt()) "
         "grows; 0: none (default: max(2 x worker threads, 8)).")
KILL_MARGIN_OPT = typer.Option(
    None, "--kill-margin", hidden=True, min=0.0,
    help="Seconds beyond a job's max_wall_s before its worker is killed.")


@app.command("run")
def run_cmd(
    study_file: Path = STUDY_ARG,
    store: Path = STORE_OPT,
    jobs: int | None = RUN_JOBS_OPT,
    oversubscribe: bool = OVERSUBSCRIBE_OPT,
    executor: ExecutorName = EXECUTOR_OPT,
    scheduler: str | None = SCHEDULER_OPT,
    queue_ahead: int | None = QUEUE_AHEAD_OPT,
    retry_failed: bool = typer.Option(
        False, "--retry-failed", help="Also re-run jobs whose stored result failed."),
    dry_run: bool = typer.Option(
        False, "--dry-run", help="Print the grid size and a sample of jobs; run nothing."),
    progress: bool = PROGRESS_OPT,
    solver: str | None = SOLVER_OPT,
    kill_margin: float | None = KILL_MARGIN_OPT,
    max_jobs: int | None = MAX_JOBS_OPT,
    allow_failures: bool = ALLOW_FAILURES_OPT,
):
    """Run a study's jobs that are not in the store yet (resumable: re-run to continue).

    Results are stored in batches (every 256 jobs or 2 s, whichever first); Ctrl-C,
    SIGTERM or an error writes the batch before stopping (further Ctrl-C are ignored
    while it stops), and kill -9 loses at most the unwritten batch (those jobs simply
    run again on resume). After the sweep, rows a nested problem's stored solution beats
    (rigid or banded inside free, a tighter limit inside a looser one) are re-solved
    from it, and every row is graded in the `quality` column (`ok` or `suspect: …`,
    docs/studies.md). A study with [dispersions] then flies the Monte Carlo samples of
    every ok design not stored yet, on the same executor (a sample that fails is a
    stored outcome, not a failed job). Exits 0 when every job of the study is stored
    and ok, 1 when some failed (unless --allow-failures), 2 on bad input, 3 on a store
    fault, 130 when interrupted.
    """
    from .pipeline.run import run_study
    from .pipeline.status import plan_text
    from .store import Store

    if scheduler is not None and executor.value != "dask":
        _fail("--scheduler needs --executor dask", 2)
    if queue_ahead is not None and executor.value != "dask":
        _fail("--queue-ahead needs --executor dask", 2)
    if scheduler is None:
        jobs = _local_workers(jobs, oversubscribe)
    with _interrupts():
        with _errors():
            study = _load(study_file, max_jobs, store)
            if dry_run:
                Store(store).check_writable_root()
                _echo(plan_text(study, store, retry_failed=retry_failed, n_workers=jobs))
                return
            exe, options = _run_executor(executor.value, scheduler, queue_ahead, solver,
                                         jobs)
            if oversubscribe:
                options["oversubscribe"] = True
            summary = run_study(study, store, executor=exe, n_workers=jobs,
                                retry_failed=retry_failed, solver=solver,
                                progress="auto" if progress else False,
                                kill_margin_s=kill_margin, executor_options=options)
        _finish_run(summary, allow_failures,
                    "--retry-failed re-runs them, --allow-failures exits 0")


def _local_workers(jobs: int | None, oversubscribe: bool) -> int | None:
    """``--jobs`` for workers on this machine: clamped to its cores, with a one-line
    note on stderr, unless ``--oversubscribe``."""
    from .pipeline.executors.local import default_workers, worker_count

    if jobs is None:
        return None
    n = worker_count(jobs, oversubscribe=oversubscribe)
    if n < jobs:
        typer.echo(f"note: --jobs {jobs} is more than the {default_workers()} cores of this "
                   f"machine; starting {n} workers (--oversubscribe starts {jobs})", err=True)
    return n


def _run_executor(name: str, scheduler: str | None, queue_ahead: int | None,
                  solver: str | None, jobs: int | None):
    """What ``run`` executes on: the executor's name and its options, or, with
    ``--scheduler``, the dask executor on that running cluster (sized by it: ``--jobs``
    caps the jobs at once)."""
    from .pipeline.executors.base import make_executor

    if scheduler is not None:
        return make_executor("dask", solver=solver, n_workers=jobs, address=scheduler,
                             queue_ahead=queue_ahead), {}
    return name, ({} if queue_ahead is None else {"queue_ahead": queue_ahead})


@app.command("refine")
def refine_cmd(
    study_file: Path = STUDY_ARG,
    n: int = typer.Option(..., "--n", min=1, max=100_000,
                          help="Number of designs to add."),
    objectives: str | None = typer.Option(
        None, "--objectives", metavar="COL,COL",
        help="Runs columns to minimise (default: dv_total_mps,peak_heat_rate_w_cm2)."),
    store: Path = STORE_OPT,
    jobs: int | None = typer.Option(
        None, "--jobs", "-j", min=1, help="Worker processes (default: all cores)."),
    executor: ExecutorName = EXECUTOR_OPT,
    progress: bool = PROGRESS_OPT,
    solver: str | None = SOLVER_OPT,
    max_jobs: int | None = MAX_JOBS_OPT,
    allow_failures: bool = ALLOW_FAILURES_OPT,
):
    """Add n designs to a sampled study where they most improve its front, and run them.

    The designs are chosen by expected hypervolume improvement of the front of the
    objectives (Gaussian-process surrogates; docs/analysis.md) and stored with the
    study in STORE/NAME/designs/.

    The study must have a \\[design] section and solved runs. Each call is a new
    round: the designs keep their keys, and run, status and report include them.
    The runs are resumable as with run (Ctrl-C, then tradespace run STUDY.toml).
    Exits 2 on bad input (no \\[design], objectives that are not numeric runs columns,
    more designs than new candidate points: the message gives the allowed range) and
    on a damaged round file in STORE/NAME/designs/ (move it out to drop the round).
    """
    from .pipeline.refine import (
        DEFAULT_OBJECTIVES,
        RefineError,
        RefineInputError,
        check_objectives,
        refine_study,
    )
    from .pipeline.run import run_study

    objs = tuple(c.strip() for c in (objectives or "").split(",") if c.strip()) \
        or DEFAULT_OBJECTIVES
    with _errors():
        try:
            check_objectives(objs)
            study = _load(study_file, max_jobs, store)
            from .store import Store

            Store(store).check_writable_root()
            study, path, added = refine_study(study, store, n, objs)
        except RefineInputError as exc:
            _fail(str(exc), EXIT_INPUT)
        except RefineError as exc:
            _fail(str(exc), EXIT_FAILED)
        if path is None:
            typer.echo("refine: every proposed design is in the study already; nothing "
                       "added")
        else:
            per = study.n_jobs // study.design.n_designs
            typer.echo(f"refine: added {added} designs ({added * per} jobs) to "
                       f"{study.name}, round file {path}")
        with _sigterm_interrupts():
            summary = run_study(study, store, executor=executor.value, n_workers=jobs,
                                solver=solver, progress="auto" if progress else False)
    _finish_run(summary, allow_failures, "`tradespace run --retry-failed` re-runs them")


@app.command("status")
def status_cmd(
    study_file: Path = STUDY_ARG,
    store: Path = STORE_OPT,
    as_json: bool = typer.Option(False, "--json", help="Print the status as JSON."),
    max_jobs: int | None = MAX_JOBS_OPT,
):
    """Done / failed / pending jobs of a study, the failures grouped by reason class,
    and for a study with [dispersions] its Monte Carlo samples by outcome."""
    from .pipeline.status import study_status

    with _errors():
        study = _load(study_file, max_jobs, store)
        st = study_status(study, _store(store))
    _echo(json.dumps(st.to_dict(), indent=2) if as_json else st.format())


@app.command("best")
def best_cmd(
    study_file: Path = STUDY_ARG,
    store: Path = STORE_OPT,
    objective: str | None = typer.Option(
        None, "--objective", metavar="COLUMN",
        help="The runs column to minimise among the feasible designs (default: the gross "
             "mass gross_mass_kg for a study minimising it, else the total ΔV "
             "dv_total_mps)."),
    as_json: bool = typer.Option(False, "--json", help="Print the table as JSON."),
    max_jobs: int | None = MAX_JOBS_OPT,
):
    """The best feasible design per target value (and swept limit level), with its
    margins, the runner-up and what separates them, and the designs feasible nowhere."""
    from .report.decision import decision, format_decision, group_columns, study_objective
    from .store import query_runs
    from .store.schema import RESULT_FIELDS

    if objective is not None and objective not in RESULT_FIELDS:
        _fail(f"--objective {objective!r}: not a result column; one of "
              f"{', '.join(RESULT_FIELDS)}", EXIT_INPUT)
    with _errors():
        study = _load(study_file, max_jobs, store)
        objective = study_objective(study) if objective is None else objective
        grid = list(study.iter_keys())
        runs = query_runs(_store(store), study.name, keys=grid, grid_order=grid,
                          montecarlo=study.montecarlo)
        table, nowhere = decision(study, runs, objective)
    if as_json:
        rows = [{k: _plain(v) for k, v in r.items()} for r in table.to_dict("records")]
        _echo(json.dumps({"best": rows, "feasible_nowhere": nowhere}, indent=2,
                         default=str))
        return
    _echo(format_decision(table, nowhere, group_columns(study), objective))


@app.command("show")
def show_cmd(
    key: str = typer.Argument(..., help="Job key (a unique prefix is enough)."),
    store: Path = STORE_OPT,
    as_json: bool = typer.Option(False, "--json", help="Print the runs row as JSON."),
    trajectory: bool = typer.Option(False, "--trajectory", "-t",
                                    help="Also print the trajectory nodes."),
    study_name: str | None = typer.Option(
        None, "--study", metavar="NAME",
        help="Only this study's runs (when a key is stored in several studies)."),
):
    """One run's parameters, results and solver record (a failed run: its best
    iterate), and the summaries of its Monte Carlo samples when it has some."""
    from .store import format_run

    with _errors():
        st = _store(store)
        if study_name is not None and study_name not in st.studies():
            _fail(f"no study {study_name!r} in {store} (studies: "
                  f"{', '.join(st.studies()) or 'none'})", EXIT_INPUT)
        found = st.find(key, study=study_name)
        if not found:
            _fail(f"no run with key {key!r} in {store}", EXIT_FAILED)
        if len({row["key"] for _, row in found}) > 1:
            keys = ", ".join(sorted({row["key"] for _, row in found})[:10])
            _fail(f"key prefix {key!r} is ambiguous: {keys}", EXIT_INPUT)
        if len(found) > 1 and not as_json:
            studies = ", ".join(sorted(study for study, _ in found))
            typer.echo(f"note: key {found[0][1]['key']} is stored in {len(found)} studies "
                       f"({studies}); --study NAME shows one", err=True)
        for study, row in found:
            traj = st.read_trajectory(study, row["key"])
            if as_json:
                rec = {k: _plain(v) for k, v in row.to_dict().items()}
                _echo(json.dumps(dict(rec, study=study), indent=2, default=str))
            else:
                _echo(format_run(study, row, len(traj)))
            if trajectory and not traj.empty:
                _echo(traj.dropna(axis=1, how="all").to_string(index=False))


COLUMNS_OPT = typer.Option(
    None, "--columns", "-c",
    help="Columns to show, comma-separated or repeated; 'all' for every column "
         "(default: key, status, the grid axes and the main results; CSV: all).")
CSV_OPT = typer.Option(
    None, "--csv", metavar="FILE",
    help="Write the rows to a CSV file, atomically (a failed write leaves no partial "
         "file and an old file intact). An existing file is replaced only with --force; "
         "the study file and files inside the store never are.")
FORCE_OPT = typer.Option(False, "--force", help="With --csv: replace an existing file.")

def _plain(v):
    """A JSON-ready value: timestamps as ISO text, numpy scalars as Python, NaN as null."""
    if hasattr(v, "isoformat"):
        return v.isoformat()
    if hasattr(v, "item"):
        v = v.item()
    if isinstance(v, float) and v != v:
        return None
    return v


_DEFAULT_COLUMNS = ("key", "status", "dv_total_mps", "savings_pct", "savings_parking_pct",
                    "peak_heat_rate_w_cm2", "peak_load_factor_g", "iterations", "solve_s", "warm_start_from")


def _refuse_old_names(**options: str | list[str] | None) -> None:
    """Exit with an input error naming the new name when an option uses a runs column
    name of schema 1 (renamed in schema 2, docs/database.md)."""
    from .store.schema import renamed_columns_in

    for opt, value in options.items():
        text = ",".join(value) if isinstance(value, list) else value
        found = renamed_columns_in(text or "")
        if found:
            names = "; ".join(f"{old!r} is now {new!r}" for old, new in found)
            _fail(f"--{opt.replace('_', '-')}: column renamed in schema 2: {names} "
                  "(docs/database.md, \"Changes in schema 2\")", EXIT_INPUT)


@app.command("query")
def query_cmd(
    study_file: Path = STUDY_ARG,
    store: Path = STORE_OPT,
    where: str | None = typer.Option(
        None, "--where", "-w", metavar="SQL",
        help="DuckDB filter expression over the runs columns, e.g. \"status = 'ok' AND "
             "savings_pct > 30\" (run in a sandbox: no files, subqueries or statements)."),
    columns: list[str] | None = COLUMNS_OPT,
    sort: str | None = typer.Option(
        None, "--sort", metavar="COLUMNS",
        help="Sort columns, each optionally ASC/DESC, e.g. 'dv_total_mps DESC, key' "
             "(default: the study's grid order)."),
    limit: int | None = typer.Option(
        None, "--limit", "-n", min=0, help="At most this many rows (terminal default 50)."),
    csv: Path | None = CSV_OPT,
    force: bool = FORCE_OPT,
    all_rows: bool = typer.Option(
        False, "--all", help="Include stored rows whose keys are not in the study's grid."),
    timeout: float | None = typer.Option(
        None, "--timeout", min=0.1, max=86400.0, metavar="SECONDS",
        help="Stop the query after this many seconds (default 60; exit 2)."),
    max_jobs: int | None = MAX_JOBS_OPT,
):
    """Query a study's runs (DuckDB SQL filters); print them or write CSV.

    A query runs in a sandbox with limits: --timeout seconds and 1 GiB of memory beyond
    three times the runs table; a query over a limit stops with one line and exit 2,
    and Ctrl-C stops a running query (exit 130).
    """
    from .api import Study

    existed = False
    if csv is not None:
        existed = _check_csv_path(csv, force=force, study_file=study_file, store=store)
    _refuse_old_names(where=where, sort=sort, columns=columns)
    with _errors():
        study = Study(_load(study_file, max_jobs, store), _store(store), study_file)
        cols = _query_columns(study.spec, columns, default=csv is None)
        df = study.runs(where, columns=cols or None, sort=sort, limit=limit,
                        all_rows=all_rows, timeout_s=timeout)
    if csv is not None:
        _write_csv(df, csv, existed)
        _echo(f"wrote {len(df)} rows to {csv}")
        return
    _print_rows(df, 50 if limit is None else limit)


def _check_csv_path(csv: Path, *, force: bool, study_file: Path, store: Path,
                    option: str = "--csv", directory_ok: bool = False) -> bool:
    """Exit with an input error unless ``--csv`` may write ``csv``: a new file in an
    existing directory or, with ``force``, an existing regular file (a symlink is
    replaced itself, never what it points to; with ``directory_ok`` also an existing
    directory, e.g. a Zarr store). The study file and anything inside the store are
    refused even with ``force``. Returns whether ``csv`` exists."""
    try:
        problem, exists = _csv_problem(csv, force, study_file, store, directory_ok)
    except OSError as exc:
        problem, exists = _os_problem(exc), False
    if problem:
        _fail(f"{option} {csv}: {problem}", EXIT_INPUT)
    return exists


#: OS errors that say a path the user gave is wrong (bad input, not a fault).
_BAD_PATH = (errno.ENAMETOOLONG, errno.ENOTDIR, errno.EISDIR)


def _os_problem(exc: OSError) -> str:
    """What is wrong with a path the user gave, from the OS error it raised."""
    if exc.errno == errno.ENAMETOOLONG:
        return "file name too long; give a shorter name"
    if exc.errno == errno.ENOTDIR:
        return "a part of the path is not a directory"
    return f"cannot be used: {exc.strerror or exc}"


def _csv_problem(csv: Path, force: bool, study_file: Path, store: Path,
                 directory_ok: bool = False) -> tuple[str | None, bool]:
    """Why ``csv`` may not be written (None: it may), and whether it exists. Raises
    OSError for a path the OS refuses (e.g. a name too long)."""
    parent = csv.parent if str(csv.parent) else Path(".")
    if not parent.is_dir():
        return (f"directory {parent} does not exist; create it or give another path",
                False)
    here = Path(os.path.realpath(parent)) / csv.name     # the path itself (a link: the link)
    try:
        st = os.lstat(csv)
    except FileNotFoundError:
        st = None
    target = Path(os.path.realpath(csv))                  # what it points to
    root = Path(os.path.realpath(store))
    if any(p.is_relative_to(root) for p in (here, target)):
        return f"is inside the store {store}; write the CSV elsewhere", st is not None
    if study_file.exists() and any(p == Path(os.path.realpath(study_file))
                                   for p in (here, target)):
        return "is the study file; give another path", True
    if st is None:
        return None, False
    if (stat.S_ISDIR(st.st_mode) or target.is_dir()) and not directory_ok:
        return "is a directory; give a file name", True
    if stat.S_ISDIR(st.st_mode):
        return (None, True) if force else (
            "exists; give --force to replace it, or another path", True)
    if stat.S_ISLNK(st.st_mode) and target.exists():
        st = os.stat(target)
    if not (stat.S_ISREG(st.st_mode) or stat.S_ISLNK(st.st_mode)):
        return "exists and is not a regular file; give another path", True
    if not force:
        return "exists; give --force to replace it, or another path", True
    return None, True


def _write_csv(df, csv: Path, existed: bool) -> None:
    """Write ``df`` to ``csv`` atomically (a temporary file beside it, then a rename):
    on failure one line, exit 3 (2 for a name the OS refuses), and no partial file."""
    from .store import StoreError
    from .store.files import atomic_file

    parent = csv.parent if str(csv.parent) else Path(".")
    try:
        with atomic_file(parent, csv.name, durable=True) as fh:
            df.to_csv(fh, index=False)
    except StoreError as exc:
        cause = exc.__cause__ or exc.__context__
        what = cause.strerror if isinstance(cause, OSError) and cause.strerror else exc
        kept = "the old file is unchanged" if existed else "nothing was written"
        code = EXIT_INPUT if isinstance(cause, OSError) and cause.errno in _BAD_PATH \
            else EXIT_STORE
        _fail(f"--csv {csv}: cannot write: {what} ({kept})", code)


def _query_columns(study, columns: list[str] | None, *, default: bool) -> list[str]:
    """The ``--columns`` asked for (comma-separated or repeated); none (every column)
    for ``all``, or when none is given and not ``default``; else, with ``default``, the
    key, the status, the study's axes and the main results."""
    cols = [c.strip() for item in (columns or []) for c in item.split(",") if c.strip()]
    if cols == ["all"]:
        return []
    if cols or not default:
        return cols
    axes = [a for a in study.axes if a != "mid_alt_band_km"]
    if "mid_alt_band_km" in study.axes:
        axes += ["mid_alt_min_km", "mid_alt_max_km"]
    return list(dict.fromkeys([_DEFAULT_COLUMNS[0], _DEFAULT_COLUMNS[1], *axes,
                               *_DEFAULT_COLUMNS[2:]]))


def _print_rows(df, limit: int) -> None:
    """The first ``limit`` rows as a table, and how many more there are."""
    import pandas as pd

    shown = df.head(limit)
    with pd.option_context("display.max_columns", None, "display.width", 200,
                           "display.max_colwidth", 40):
        _echo(shown.to_string(index=False) if len(shown) else "(no rows)")
    if len(df) > len(shown):
        _echo(f"… {len(df) - len(shown)} more rows (use --limit or --csv)")


class ExportFormat(str, enum.Enum):
    csv = "csv"
    parquet = "parquet"
    netcdf = "netcdf"
    zarr = "zarr"


EXPORT_FORMAT_OPT = typer.Option(..., "--format", "-f",
                                 help="csv, parquet, netcdf (.nc) or zarr.")
EXPORT_OUT_OPT = typer.Option(..., "--out", "-o", metavar="PATH",
                              help="File (a directory for zarr) to write.")
EXPLORE_ARG = typer.Argument(..., metavar="STUDY.toml...", help="One or more study files.")
EXPLORE_OUT_OPT = typer.Option(Path("explorer.html"), "--out", "-o", metavar="FILE",
                               help="The page to write (default explorer.html).")


@app.command("export")
def export_cmd(
    study_file: Path = STUDY_ARG,
    fmt: ExportFormat = EXPORT_FORMAT_OPT,
    out: Path = EXPORT_OUT_OPT,
    store: Path = STORE_OPT,
    force: bool = typer.Option(False, "--force", help="Replace an existing PATH."),
    max_jobs: int | None = MAX_JOBS_OPT,
):
    """Write a study's runs (this study file's keys only) to a file.

    csv: every runs column at full precision; parquet: the stored column types with
    units in the field metadata; netcdf and zarr: an xarray dataset with one dimension
    per grid axis (a sampled study: one dimension 'run'), NaN where a job failed or has
    not run, CF units and long_name on every variable, and the trajectories as
    variables trajectory_<column> padded with NaN along a 'node' dimension
    (docs/api.md). The output is written under a temporary name and renamed into
    place; an existing PATH is replaced only with --force, the study file and paths in
    the store never. Exits 2 on bad input, 3 on a store fault or a write that fails.
    """
    from .api import Study

    existed = _check_csv_path(out, force=force, study_file=study_file, store=store,
                              option="--out", directory_ok=fmt is ExportFormat.zarr)
    with _errors():
        study = Study(_load(study_file, max_jobs, store), _store(store), study_file)
        study.export(out, fmt.value, force=existed)
        n = len(study.runs(columns=["key"]))
    _echo(f"wrote {n} runs of {study.name} to {out} ({fmt.value})")


@app.command("explore")
def explore_cmd(
    study_files: list[Path] = EXPLORE_ARG,
    store: Path = STORE_OPT,
    out: Path = EXPLORE_OUT_OPT,
    max_jobs: int | None = MAX_JOBS_OPT,
):
    """One offline explorer page for one or several studies.

    The page of a report (explorer.html) over the stored runs of every study file
    given (each file's keys only), side by side: with several studies a 'study' column
    and axis to filter, brush and colour by. Exits 1 when the store holds no run of a
    study, 2 on bad input, 3 on a store fault."""
    from .report.explorer import write_explorer_of

    if len(set(study_files)) != len(study_files):
        _fail("explore: a study file is given twice", EXIT_INPUT)
    with _errors():
        st = _store(store)
        studies = [_load(f, max_jobs, store) for f in study_files]
        names = [s.name for s in studies]
        if len(set(names)) != len(names):
            _fail(f"explore: two study files have the same name ({', '.join(names)})",
                  EXIT_INPUT)
        empty = [s.name for s in studies if s.name not in st.studies()]
        if empty:
            _fail(f"no runs of {', '.join(empty)} in {store}; run them first", EXIT_FAILED)
        n = write_explorer_of(studies, st, out)
    _echo(f"wrote {out}: {n} runs of {', '.join(names)}")


store_app = typer.Typer(
    name="store", help="Check a study's files and repair them (quarantine).",
    no_args_is_help=True, context_settings={"help_option_names": ["-h", "--help"]})
app.add_typer(store_app, name="store")


@store_app.command("check")
def store_check_cmd(study_file: Path = STUDY_ARG, store: Path = STORE_OPT,
                    max_jobs: int | None = MAX_JOBS_OPT):
    """Read every file of a study: a valid current pointer, every file readable and of
    this store (not foreign), keys unique, trajectory nodes 0..n-1 once each, no
    orphans, nothing left from an interrupted write. While a run writes the study, only
    what is wrong whatever the run does is reported. Exits 0 when clean, 1 when
    something needs `tradespace store repair`, 3 when the store cannot be read (or an
    entry of the study is a symlink out of it)."""
    from .store.check import check_study

    with _errors():
        study = _load(study_file, max_jobs)
        rep = check_study(_store(store), study.name)
    typer.echo(rep.format())
    if not rep.ok:
        raise typer.Exit(EXIT_FAILED)


@store_app.command("repair")
def store_repair_cmd(study_file: Path = STUDY_ARG, store: Path = STORE_OPT,
                     max_jobs: int | None = MAX_JOBS_OPT):
    """Rebuild a broken current pointer from the versions present, remove the versions
    an interrupted compaction left (once every row of them is in the current one), and
    move unreadable and foreign files, entries that are not data files, and the rows
    that depend on them, to DIR/NAME/quarantine/ (with a note each; no row is deleted);
    their jobs become pending, so `tradespace run` re-runs exactly them. Prints what was
    done, then the check."""
    from .store.check import check_study, repair_study

    with _errors():
        study = _load(study_file, max_jobs)
        st = _store(store)
        for line in repair_study(st, study.name):
            typer.echo(line)
        rep = check_study(st, study.name)
    typer.echo(rep.format())
    if not rep.ok:
        raise typer.Exit(EXIT_FAILED)


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
