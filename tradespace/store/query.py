"""Queries of the runs table in a DuckDB sandbox, and the text of one run."""

from __future__ import annotations

import contextlib
import difflib
import os
import re
import threading
from collections.abc import Callable, Iterable, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from .files import StoreError, short_error
from .schema import RUNS_COLUMNS, SUMMARY_COLUMNS
from .store import Store

# ---------------------------------------------------------------- queries and display

class QueryError(StoreError):
    """A bad column name or SQL filter, or a query over its time or memory limit."""


#: Wall-time limit of one query [s] (``tradespace query --timeout``).
QUERY_TIMEOUT_S = 60.0
#: Memory one query may take [bytes], beyond three times the size of the runs table
#: (the table is copied into DuckDB, and a result may be as large).
QUERY_MEMORY_BYTES = 1 << 30
#: DuckDB threads of one query.
QUERY_THREADS = 1
#: Seconds a query has to stop once interrupted (at its time limit or by Ctrl-C).
_STOP_GRACE_S = 10.0


#: Keywords refused in ``--where``: a filter is an expression over the runs columns, not
#: a query of its own (no subqueries, no other tables, no second statement).
_FORBIDDEN_KEYWORDS = frozenset({
    "select", "from", "table", "with", "union", "except", "intersect", "values",
    "summarize", "describe", "show", "pivot", "unpivot", "copy", "attach", "detach",
    "install", "load", "set", "reset", "pragma", "create", "drop", "alter", "insert",
    "update", "delete", "call", "export", "import", "use", "checkpoint", "vacuum",
    "begin", "commit", "rollback", "prepare", "execute", "into", "returning", "lateral",
    "join", "window", "qualify"})

_SORT_ITEM = re.compile(r'\s*("?)([A-Za-z_][A-Za-z0-9_]*)\1(?:\s+(ASC|DESC))?'
                        r"(?:\s+NULLS\s+(FIRST|LAST))?\s*", re.IGNORECASE)


def _unknown_column(c: str, names: Sequence[str], what: str = "column") -> QueryError:
    hint = difflib.get_close_matches(c, names, n=1)
    return QueryError(f"unknown {what} {c!r}" + (f"; did you mean {hint[0]!r}?" if hint
                                                else "") + " (see docs/database.md)")


#: DuckDB's words for a column the query names but the table lacks.
_MISSING_COLUMN = re.compile(r'Referenced column "([^"]+)" not found'
                             r'|does not have a column named "([^"]+)"')


def _filter_error(exc: QueryError, where: str, names: Sequence[str]) -> QueryError:
    """``exc`` from the query of a ``--where`` filter, said in the filter's terms: a
    column the runs table lacks is named, with the closest runs column (as --sort)."""
    m = _MISSING_COLUMN.search(str(exc))
    if m is None:
        return exc
    col = m.group(1) or m.group(2)
    return QueryError(f"--where {where!r}: invalid query: {_unknown_column(col, names)}")


def check_filter(where: str) -> str:
    """``where`` if it is a plain SQL expression (no comment, no ``;``, no subquery or
    statement keyword); raises :class:`QueryError` otherwise."""
    import duckdb

    try:
        tokens = duckdb.tokenize(where)
    except Exception as exc:  # noqa: BLE001 - any tokenizer failure is a bad filter
        raise QueryError(f"--where {where!r} cannot be parsed: {short_error(exc)}") from None
    for n, (pos, kind) in enumerate(tokens):
        end = tokens[n + 1][0] if n + 1 < len(tokens) else len(where)
        text = where[pos:end].strip()
        name = str(kind).rsplit(".", 1)[-1]
        if name == "comment":
            raise QueryError(f"--where {where!r}: comments are not allowed in a filter")
        if name == "operator" and ";" in text:
            raise QueryError(f"--where {where!r}: one expression only (no ';')")
        if name == "keyword" and text.lower() in _FORBIDDEN_KEYWORDS:
            raise QueryError(f"--where {where!r}: {text.upper()} is not allowed: a filter "
                             "is an expression over the runs columns (no subqueries or "
                             "statements)")
    return where


def parse_sort(order_by: str, names: Sequence[str]) -> str:
    """``--sort`` text → a safe ORDER BY clause: comma-separated runs columns, each
    optionally ASC/DESC and NULLS FIRST/LAST; raises :class:`QueryError` otherwise."""
    items = []
    for part in order_by.split(","):
        m = _SORT_ITEM.fullmatch(part)
        if m is None:
            raise QueryError(f"--sort {order_by!r}: give columns, each optionally ASC or "
                             "DESC (and NULLS FIRST/LAST), comma-separated, e.g. "
                             "'dv_total_mps DESC, key'")
        _, col, direction, nulls = m.groups()
        if col not in names:
            raise _unknown_column(col, names, "sort column")
        items.append(f'"{col}"' + (f" {direction.upper()}" if direction else "")
                     + (f" NULLS {nulls.upper()}" if nulls else ""))
    return ", ".join(items)


def query_memory(tables: dict[str, pa.Table]) -> int:
    """The memory a query over ``tables`` may take [bytes]: :data:`QUERY_MEMORY_BYTES`
    beyond three times their size."""
    return QUERY_MEMORY_BYTES + 3 * sum(t.nbytes for t in tables.values())


def sandboxed_duckdb(tables: dict[str, pa.Table]):
    """An in-memory DuckDB connection holding ``tables`` (copied in), then locked down:
    no file system or network access (``enable_external_access = false``), no
    extension auto-loading or installing, :data:`QUERY_THREADS` threads and a
    ``memory_limit`` of :func:`query_memory`, and the configuration locked
    (``lock_configuration = true``) so that no statement can undo it."""
    import duckdb

    con = duckdb.connect(":memory:", config={"autoinstall_known_extensions": False,
                                             "autoload_known_extensions": False})
    try:
        for name, table in tables.items():
            src = f"__src_{name}"
            con.register(src, table)
            con.execute(f'CREATE TABLE "{name}" AS SELECT * FROM "{src}"')
            con.unregister(src)
        con.execute(f"SET threads = {QUERY_THREADS}")
        con.execute(f"SET memory_limit = '{query_memory(tables)}B'")
        con.execute("SET enable_external_access = false")
        con.execute("SET lock_configuration = true")
    except BaseException:
        con.close()
        raise
    return con


def run_select(con, sql: str, *, timeout_s: float | None = QUERY_TIMEOUT_S,
               memory_bytes: int | None = QUERY_MEMORY_BYTES):
    """Execute ``sql`` on a sandboxed connection if it is exactly one SELECT statement,
    as a DataFrame.

    The query is stopped (:class:`QueryError`) after ``timeout_s`` seconds or when it
    needs more than ``memory_bytes`` of new memory (None: no limit); Ctrl-C
    (KeyboardInterrupt) stops it too, and is raised again.
    """
    import duckdb

    try:
        statements = duckdb.extract_statements(sql)
    except duckdb.Error as exc:
        raise QueryError(f"invalid query: {short_error(exc)}") from None
    if len(statements) != 1 or statements[0].type != duckdb.StatementType.SELECT:
        raise QueryError("invalid query: one SELECT statement only")
    try:
        return _bounded(lambda: con.execute(sql).df(), con, timeout_s, memory_bytes)
    except duckdb.OutOfMemoryException:
        raise QueryError(f"the query needs more than its memory limit of "
                         f"{_size(memory_bytes)}; simplify the filter") from None
    except duckdb.Error as exc:
        raise QueryError(f"invalid query: {short_error(exc)}") from None


def _size(n: int | None) -> str:
    return "?" if n is None else f"{n / 2**30:.3g} GiB"


def _bounded(fn: Callable, con, timeout_s: float | None, memory_bytes: int | None):
    """``fn()`` (a query on ``con``) in a thread of its own, so that this thread can
    stop it: after ``timeout_s`` (then :class:`QueryError`) or at Ctrl-C (then
    KeyboardInterrupt), with ``con.interrupt()``. While it runs, the process may map
    at most ``memory_bytes`` more memory (:func:`_address_space_cap`): DuckDB's own
    ``memory_limit`` does not cover every allocation (e.g. a huge list)."""
    outcome: dict = {}
    done = threading.Event()

    def work():
        try:
            with _address_space_cap(memory_bytes):
                outcome["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - handed to the waiting thread
            outcome["error"] = exc
        finally:
            done.set()

    threading.Thread(target=work, name="tradespace-query", daemon=True).start()
    try:
        finished = done.wait(timeout_s)
    except KeyboardInterrupt:
        con.interrupt()
        done.wait(_STOP_GRACE_S)
        raise
    if not finished:
        con.interrupt()
        done.wait(_STOP_GRACE_S)
        raise QueryError(f"the query ran into its time limit of {timeout_s:g} s; simplify "
                         "the filter or raise --timeout")
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


def _mapped_bytes() -> int | None:
    """The address space this process maps now [bytes] (None where unknown)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return None


@contextlib.contextmanager
def _address_space_cap(extra: int | None):
    """While inside, the process may map at most ``extra`` more bytes (the soft
    ``RLIMIT_AS``; never raised above what it was); a larger allocation fails, which
    DuckDB reports as out of memory. No cap where the limit or the size is unknown."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        resource = None
    now = _mapped_bytes()
    if extra is None or resource is None or now is None:
        yield
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = now + extra
    for limit in (soft, hard):
        if limit != resource.RLIM_INFINITY:
            cap = min(cap, limit)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


_GRID_INDEX = "__grid_index"


def query_runs(store: Store, study: str, *, where: str | None = None,
               columns: Sequence[str] | None = None, keys: Iterable[str] | None = None,
               order_by: str | None = None, limit: int | None = None,
               grid_order: Sequence[str] | None = None,
               timeout_s: float | None = QUERY_TIMEOUT_S,
               montecarlo=None) -> pd.DataFrame:
    """Runs of a study filtered with a DuckDB SQL expression, in a sandbox.

    where : a SQL boolean expression over runs columns, e.g.
        ``"status = 'ok' AND savings_pct > 30"`` (no subqueries, comments or ``;``).
    columns : columns to return (default all); unknown names raise :class:`QueryError`.
    keys : restrict to these keys (e.g. the study's current grid).
    order_by : runs columns, each optionally ASC/DESC, e.g. ``"dv_total_mps DESC"``.
    grid_order : keys in the study's grid order: without ``order_by`` the rows come in
        this order (rows whose keys are not in it last, by key).
    timeout_s : the query's time limit (None: none).
    montecarlo : the study's Monte Carlo settings (its ``key`` and ``n``: the summary
        columns are over those samples), None: the latest stored setting, all samples.

    The query runs in an in-memory DuckDB without file or network access
    (:func:`sandboxed_duckdb`), as exactly one SELECT statement, within ``timeout_s``
    and :func:`query_memory` (:func:`run_select`); a query over a limit raises
    :class:`QueryError`, Ctrl-C stops it (KeyboardInterrupt).
    """
    table = (store.read_runs_view(study) if montecarlo is None else
             store.read_runs_view(study, montecarlo.key, montecarlo.n))
    if keys is not None:
        table = table.filter(pc.is_in(table.column("key"),
                                      value_set=pa.array(list(keys), type=pa.string())))
    names = table.column_names
    cols = list(columns) if columns else names
    for c in cols:
        if c not in names:
            raise _unknown_column(c, names)
    sql = "SELECT " + ", ".join(f'"{c}"' for c in cols) + " FROM runs"
    if where:
        sql += f" WHERE ({check_filter(where)}\n)"
    if order_by:
        sql += f" ORDER BY {parse_sort(order_by, names)}"
    elif grid_order is not None:
        idx = pc.index_in(table.column("key"),
                          value_set=pa.array(list(grid_order), type=pa.string()))
        table = table.append_column(_GRID_INDEX, idx.cast(pa.int64()))
        sql += f' ORDER BY "{_GRID_INDEX}" NULLS LAST, "key"'
    if limit is not None:
        sql += f" LIMIT {int(limit)}"
    tables = {"runs": table}
    con = sandboxed_duckdb(tables)
    try:
        return run_select(con, sql, timeout_s=timeout_s, memory_bytes=query_memory(tables))
    except QueryError as exc:
        raise (_filter_error(exc, where, names) if where else exc) from None
    finally:
        con.close()


def wrap_text(text: str, indent: str, hanging: str, width: int | None = None) -> list[str]:
    """``text`` as lines of at most ``width`` characters (default: the terminal's, 80
    when it is unknown), broken only between words: the first line starts with
    ``indent``, the others with ``hanging``. A word longer than a line keeps its own
    line whole."""
    import shutil
    import textwrap

    width = max(40, width or shutil.get_terminal_size((80, 24)).columns)
    return textwrap.wrap(text, width, initial_indent=indent, subsequent_indent=hanging,
                         break_long_words=False, break_on_hyphens=False) or [indent.rstrip()]


def format_run(study: str, row: pd.Series | dict, trajectory_nodes: int | None = None,
               width: int | None = None) -> str:
    """One run's parameters, solver record and results, grouped, with units; a long
    value wrapped at words to ``width`` (:func:`wrap_text`)."""
    row = dict(row)
    lines = [f"run {row.get('key')}  (study {study})"]
    titles = {"parameter": "parameters", "effort": "effort limits", "solver": "solver record",
              "result": "results",
              "diagnostic": "diagnostics: the failed solve's best iterate, the reachable Δi "
                            "(not results)",
              "provenance": "provenance"}
    notes = {}
    if row.get("mass_model") == "sized":
        notes["mass_kg"] = "(ignored: the sized entry mass is entry_mass_kg)"
    if not _is_missing(row.get("mc_samples")):
        titles["montecarlo"] = "Monte Carlo samples (percentiles over the ok samples)"
    for group, title in titles.items():
        cols = [c for c in RUNS_COLUMNS + SUMMARY_COLUMNS
                if c.group == group and c.name != "params_json"]
        if group == "diagnostic" and all(_is_missing(row.get(c.name)) for c in cols):
            continue            # an ok row, or a failure that kept no iterate
        lines.append(f"  {title}:")
        for c in cols:
            v = row.get(c.name)
            if _is_missing(v):
                if c.name in ("extra_json", "retry_reason"):
                    continue
                txt = "—"
            elif isinstance(v, float):
                txt = f"{v:.6g}"
            else:
                txt = str(v)
            unit = f" {c.unit}" if c.unit and txt != "—" else ""
            note = f"  {notes[c.name]}" if c.name in notes else ""
            label = f"    {c.name:<28} "
            lines += wrap_text(f"{txt}{unit}{note}", label, " " * len(label), width)
    if trajectory_nodes is not None:
        what = (" (the best iterate of the failed solve)" if row.get("status") != "ok"
                and trajectory_nodes else "")
        lines.append(f"  trajectory: {trajectory_nodes} nodes{what}")
    return "\n".join(lines)


def _is_missing(v) -> bool:
    return v is None or (isinstance(v, float) and np.isnan(v))

