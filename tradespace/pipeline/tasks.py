"""Tasks, outcomes and the solver entry point: what an executor runs and returns.

:func:`execute_task` runs one solve in a worker and never raises for the job's own
failures: every exception becomes an :class:`Outcome`. Each worker keeps one solver
``cache`` dict across its jobs (CasADi objects never cross processes or threads).

The solver is ``tradespace.pipeline.jobsolve:solve_job`` (see that module's contract), or any
function with the same signature given as ``"module:function"`` (``--solver`` or the
environment variable ``TRADESPACE_SOLVER``; for tests and plugins). It returns a
:class:`JobResult`, or the equivalent dict ``{"run": {...}, "trajectory": ...,
"warm": ...}``. Its companion ``warm_from_trajectory(df)`` (an attribute of the function,
or a function of that name in its module) lets a resumed sweep warm-start from stored
results.

This module is imported by every worker process: it imports only the standard library.
"""

from __future__ import annotations

import importlib
import math
import os
import socket
import sys
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

DEFAULT_SOLVER = "tradespace.pipeline.jobsolve:solve_job"
#: Environment variable naming an alternative solver "module:function" (tests, plugins).
SOLVER_ENV = "TRADESPACE_SOLVER"

SolveFn = Callable[..., Any]


class RunnerError(RuntimeError):
    """A problem that stops the whole run (e.g. the solver cannot be loaded)."""


@dataclass
class JobResult:
    """What a solver returns for one job.

    run : the runs-row fields (``status``, ``solver_status``, ``message``,
        ``iterations``, the result fields of :mod:`tradespace.store.schema`, …).
    trajectory : column name → per-node values, or None.
    warm : the solver's warm-start data for a neighbouring job, or None.
    """

    run: dict
    trajectory: dict | None = None
    warm: dict | None = None

    @classmethod
    def coerce(cls, obj: Any) -> JobResult:
        """``obj`` as a JobResult: a JobResult, or the dict form ``{"run": {...},
        "trajectory": ..., "warm": ...}`` (trajectory and warm optional)."""
        if isinstance(obj, JobResult):
            result = obj
        elif isinstance(obj, Mapping):
            if "run" not in obj:
                raise TypeError("solver returned a dict without a 'run' entry (keys: "
                                f"{sorted(map(str, obj))}); expected a JobResult or "
                                "{'run': {...}, 'trajectory': ..., 'warm': ...}")
            result = cls(obj["run"], obj.get("trajectory"), obj.get("warm"))
        else:
            raise TypeError(f"solver returned {type(obj).__name__}, expected a JobResult or "
                            "a dict {'run': {...}, 'trajectory': ..., 'warm': ...}")
        if not isinstance(result.run, dict):
            raise TypeError(f"solver result's 'run' is a {type(result.run).__name__}, "
                            "expected a dict of runs-row fields")
        return result


@dataclass
class Task:
    """One solve attempt of one job."""

    task_id: int
    key: str
    params: dict
    warm: dict | None = None
    warm_trajectory: Any = None     # a stored trajectory (DataFrame) to build `warm` from
    warm_from: str | None = None    # key of the neighbour that provides the warm start
    time_limit_s: float = math.inf  # hard limit (solver limit + margin) for executors
    #: more starts: solutions of nested problems (warm dicts, or stored trajectories to
    #: build them from), passed as ``extra_starts`` to a solver that takes them
    extra: tuple = ()

    @property
    def has_warm(self) -> bool:
        """Whether this task carries a warm start (built or to be built)."""
        return self.warm is not None or self.warm_trajectory is not None


@dataclass
class Outcome:
    """What came back from one task."""

    task_id: int
    key: str
    kind: str                       # "done" | "exception" | "timeout" | "crashed"
    result: JobResult | None
    error: str | None
    started: float                  # epoch seconds
    finished: float
    worker: str
    warm_from: str | None = None
    warm_used: bool = False

    @classmethod
    def failure(cls, task: Task, kind: str, message: str, started: float,
                worker: str) -> Outcome:
        """An outcome without a result (the task did not finish), ending now."""
        return cls(task.task_id, task.key, kind, None, message, started, time.time(),
                   worker, task.warm_from, task.has_warm)

    @property
    def ok(self) -> bool:
        return (self.kind == "done" and self.result is not None
                and self.result.run.get("status") == "ok")

    @property
    def reason(self) -> str:
        if self.kind == "done":
            run = self.result.run if self.result is not None else {}
            return (f"{run.get('solver_status', '?')}: {run.get('message', '')}".strip(": ")
                    if not self.ok else "ok")
        return f"{self.kind}: {self.error}"


def resolve_solver(solver: str | SolveFn | None = None) -> tuple[SolveFn, Callable | None]:
    """The solve function and its ``warm_from_trajectory`` (or None) for a solver spec.

    ``solver`` is a callable, ``"module:function"``, or None for the environment variable
    ``TRADESPACE_SOLVER`` or else :data:`DEFAULT_SOLVER`.
    """
    if solver is None:
        solver = os.environ.get(SOLVER_ENV) or DEFAULT_SOLVER
    if callable(solver):
        fn, module = solver, sys.modules.get(getattr(solver, "__module__", ""), None)
    else:
        mod_name, sep, attr = str(solver).partition(":")
        if not sep or not mod_name or not attr:
            raise RunnerError(f"solver {solver!r} must be given as 'module:function'")
        try:
            module = importlib.import_module(mod_name)
            fn = getattr(module, attr)
        except (ImportError, AttributeError) as exc:
            raise RunnerError(f"cannot load solver {solver!r}: {type(exc).__name__}: {exc}"
                              ) from None
    loader = getattr(fn, "warm_from_trajectory", None) or getattr(
        module, "warm_from_trajectory", None)
    return fn, loader


def solver_spec(solver: str | SolveFn | None) -> str | SolveFn:
    """``solver``, or the environment's / default solver when None (what a worker
    process is told to load)."""
    return solver if solver is not None else (os.environ.get(SOLVER_ENV) or DEFAULT_SOLVER)


def worker_label(pid: int | None = None) -> str:
    """``host:pid`` of a worker (default: this process)."""
    return f"{socket.gethostname()}:{os.getpid() if pid is None else pid}"


def _build_warm(task: Task, warm_loader: Callable | None) -> tuple[dict | None, str | None]:
    """The task's warm start, built from its stored trajectory if need be, and a note
    when that failed (the job then starts cold)."""
    if task.warm is None and task.warm_trajectory is not None and warm_loader is not None:
        try:
            return warm_loader(task.warm_trajectory), None
        except Exception as exc:  # an unusable stored trajectory: start cold
            return None, f"warm start from stored trajectory failed: {exc}"
    return task.warm, None


def takes_extra_starts(solve: SolveFn) -> bool:
    """Whether a solve function takes the keyword ``extra_starts``."""
    import inspect

    try:
        ps = inspect.signature(solve).parameters
    except (TypeError, ValueError):
        return False
    return "extra_starts" in ps or any(p.kind is p.VAR_KEYWORD for p in ps.values())


def _build_extra(task: Task, solve: SolveFn, warm_loader: Callable | None) -> dict:
    """The keywords with the task's extra starts (none when it has none, or the solver
    takes none); an extra start that cannot be built is left out."""
    if not task.extra or not takes_extra_starts(solve):
        return {}
    out = []
    for e in task.extra:
        if isinstance(e, Mapping):
            out.append(e)
        elif warm_loader is not None:
            try:
                out.append(warm_loader(e))
            except Exception:  # an unusable stored trajectory: one start fewer
                continue
    return {"extra_starts": tuple(out)} if out else {}


def execute_task(task: Task, solve: SolveFn, warm_loader: Callable | None,
                 cache: dict) -> Outcome:
    """Run one task in the current process; solver exceptions become an Outcome."""
    started = time.time()
    warm, note = _build_warm(task, warm_loader)
    try:
        extra = _build_extra(task, solve, warm_loader)
        result = JobResult.coerce(solve(dict(task.params), warm, cache=cache, **extra))
        if note:
            result.run["message"] = f"{result.run.get('message', '')} ({note})".strip()
        kind, error = "done", None
    except (Exception, SystemExit) as exc:
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
        result, kind, error = None, "exception", f"{type(exc).__name__}: {exc}{where}"
    return Outcome(task.task_id, task.key, kind, result, error, started, time.time(),
                   worker_label(), task.warm_from, warm is not None)
