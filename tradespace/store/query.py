"""Queries of the runs table in a DuckDB sandbox, and the text of one run."""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from .files import StoreError, short_error
from .schema import RUNS_COLUMNS
from .store import Store

# ---------------------------------------------------------------- queries and display

class QueryError(StoreError):
    """A bad column name or SQL filter."""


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


def sandboxed_duckdb(tables: dict[str, pa.Table]):
    """An in-memory DuckDB connection holding ``tables`` (copied in), then locked down:
    no file system or network access (``enable_external_access = false``), no
    extension auto-loading or installing, and the configuration locked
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
        con.execute("SET enable_external_access = false")
        con.execute("SET lock_configuration = true")
    except BaseException:
        con.close()
        raise
    return con


def run_select(con, sql: str):
    """Execute ``sql`` on a sandboxed connection if it is exactly one SELECT statement."""
    import duckdb

    try:
        statements = duckdb.extract_statements(sql)
    except duckdb.Error as exc:
        raise QueryError(f"invalid query: {short_error(exc)}") from None
    if len(statements) != 1 or statements[0].type != duckdb.StatementType.SELECT:
        raise QueryError("invalid query: one SELECT statement only")
    try:
        return con.execute(sql).df()
    except duckdb.Error as exc:
        raise QueryError(f"invalid query: {short_error(exc)}") from None


_GRID_INDEX = "__grid_index"


def query_runs(store: Store, study: str, *, where: str | None = None,
               columns: Sequence[str] | None = None, keys: Iterable[str] | None = None,
               order_by: str | None = None, limit: int | None = None,
               grid_order: Sequence[str] | None = None) -> pd.DataFrame:
    """Runs of a study filtered with a DuckDB SQL expression, in a sandbox.

    where : a SQL boolean expression over runs columns, e.g.
        ``"status = 'ok' AND savings_pct > 30"`` (no subqueries, comments or ``;``).
    columns : columns to return (default all); unknown names raise :class:`QueryError`.
    keys : restrict to these keys (e.g. the study's current grid).
    order_by : runs columns, each optionally ASC/DESC, e.g. ``"dv_total_mps DESC"``.
    grid_order : keys in the study's grid order: without ``order_by`` the rows come in
        this order (rows whose keys are not in it last, by key).

    The query runs in an in-memory DuckDB without file or network access
    (:func:`sandboxed_duckdb`), as exactly one SELECT statement.
    """
    table = store.read_runs_table(study)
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
    con = sandboxed_duckdb({"runs": table})
    try:
        return run_select(con, sql)
    finally:
        con.close()


def format_run(study: str, row: pd.Series | dict, trajectory_nodes: int | None = None) -> str:
    """One run's parameters, solver record and results, grouped, with units."""
    row = dict(row)
    lines = [f"run {row.get('key')}  (study {study})"]
    titles = {"parameter": "parameters", "effort": "effort limits", "solver": "solver record",
              "result": "results", "provenance": "provenance"}
    for group, title in titles.items():
        lines.append(f"  {title}:")
        for c in RUNS_COLUMNS:
            if c.group != group or c.name in ("params_json",):
                continue
            v = row.get(c.name)
            if v is None or (isinstance(v, float) and np.isnan(v)):
                if c.name in ("extra_json", "retry_reason"):
                    continue
                txt = "—"
            elif isinstance(v, float):
                txt = f"{v:.6g}"
            else:
                txt = str(v)
            unit = f" {c.unit}" if c.unit and txt != "—" else ""
            lines.append(f"    {c.name:<28} {txt}{unit}")
    if trajectory_nodes is not None:
        lines.append(f"  trajectory: {trajectory_nodes} nodes")
    return "\n".join(lines)

