"""The trade-study pipeline: study jobs → scheduled, warm-started solves → the store.

One concern per module:

* :mod:`.tasks`: :class:`Task`, :class:`Outcome`, :class:`JobResult`, the solver entry
  point (:func:`resolve_solver`) and :func:`execute_task` (what a worker runs);
* :mod:`.executors`: the :class:`~.executors.base.Executor` interface and registry
  (:func:`make_executor`), and the serial, local (process pool) and dask executors;
* :mod:`.scheduler`: which job runs next, warm from which neighbour (pure logic);
* :mod:`.rows`: the runs row of an outcome, and the code version;
* :mod:`.progress`: progress displays;
* :mod:`.eta`: the run's remaining-time estimate (per-class job costs, jobs near a
  failure predicted at a failed job's cost);
* :mod:`.run`: :func:`run_study`;
* :mod:`.status`: :func:`study_status` and :func:`plan_text` (``--dry-run``);
* :mod:`.config`: a job's typed configuration (:class:`~.config.JobConfig`) from its
  parameters, shared by the solver adapter and the report's re-solves;
* :mod:`.jobsolve`: the default solver (:func:`~.jobsolve.solve_job`): a job's
  configuration → one problem-(28) solve → runs and trajectory columns;
* :mod:`.refine`: the refinement rule (expected hypervolume improvement) and
  ``tradespace refine`` (:func:`~.refine.refine_study`);
* :mod:`.standin`: a closed-form stand-in solver, to exercise the pipeline without CasADi.

The names below are imported on first use, so ``import tradespace.pipeline`` stays
light (no CasADi, no Dask, no optimal-control layer).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: Public name → the module (relative to this package) defining it.
_EXPORTS = {
    "DEFAULT_SOLVER": ".tasks", "SOLVER_ENV": ".tasks", "JobResult": ".tasks",
    "Outcome": ".tasks", "RunnerError": ".tasks", "Task": ".tasks",
    "execute_task": ".tasks", "resolve_solver": ".tasks",
    "EXECUTORS": ".executors.base", "Executor": ".executors.base",
    "make_executor": ".executors.base", "register_executor": ".executors.base",
    "Scheduler": ".scheduler", "build_row": ".rows", "code_version": ".rows",
    "RunSummary": ".run", "kill_margin": ".run", "run_study": ".run",
    "StudyStatus": ".status", "plan_text": ".status", "study_status": ".status",
}

__all__ = ["DEFAULT_SOLVER", "EXECUTORS", "Executor", "JobResult", "Outcome", "RunSummary",
    "RunnerError", "SOLVER_ENV", "Scheduler", "StudyStatus", "Task", "build_row",
    "code_version", "execute_task", "kill_margin", "make_executor", "plan_text",
    "register_executor", "resolve_solver", "run_study", "study_status"]

if TYPE_CHECKING:  # for type checkers and IDEs; at run time see __getattr__
    from .executors.base import EXECUTORS, Executor, make_executor, register_executor
    from .rows import build_row, code_version
    from .run import RunSummary, kill_margin, run_study
    from .scheduler import Scheduler
    from .status import StudyStatus, plan_text, study_status
    from .tasks import (
        DEFAULT_SOLVER,
        SOLVER_ENV,
        JobResult,
        Outcome,
        RunnerError,
        Task,
        execute_task,
        resolve_solver,
    )


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    return getattr(importlib.import_module(module, __name__), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
