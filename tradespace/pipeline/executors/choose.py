"""The executor of a run, chosen once for its jobs and for its Monte Carlo samples,
and the hard-kill margin of a task beyond its solver's own limit."""

from __future__ import annotations

from .base import Executor, make_executor
from .local import default_workers


def kill_margin(max_wall_s: float) -> float:
    """Grace beyond the solver's own limit before a worker is killed [s]."""
    return max(10.0, 0.5 * max_wall_s)


def executor_for(executor: str | Executor, solver, n_workers: int | None, n_todo: int,
                 options: dict) -> Executor:
    """The executor instance, or one made by name (no more workers than tasks)."""
    if isinstance(executor, Executor):
        return executor
    n = min(n_workers or default_workers(), n_todo)
    return make_executor(executor, solver=solver, n_workers=n, **options)
