"""Compatibility module: the runner now lives in :mod:`tradespace.pipeline`.

Where things moved:

* tasks, outcomes, the solver entry point: :mod:`tradespace.pipeline.tasks`
* executors: :mod:`tradespace.pipeline.executors` (``base``: interface and registry;
  ``serial``; ``local``: the process pool; ``dask``)
* scheduling: :mod:`tradespace.pipeline.scheduler`
* rows and the code version: :mod:`tradespace.pipeline.rows`
* progress displays: :mod:`tradespace.pipeline.progress`
* :func:`run_study`: :mod:`tradespace.pipeline.run`
* :func:`study_status`, :func:`plan_text`: :mod:`tradespace.pipeline.status`
* the closed-form stand-in solver: :mod:`tradespace.testing`

The names below are re-exported so that ``from tradespace.runner import run_study`` and
``--solver tradespace.runner:closed_form_solve`` keep working.
"""

from __future__ import annotations

from .pipeline.executors.base import EXECUTORS, Executor, make_executor, register_executor
from .pipeline.executors.local import THREAD_ENV, LocalExecutor, default_workers
from .pipeline.executors.serial import SerialExecutor
from .pipeline.progress import Progress, RichProgress, TextProgress, make_progress
from .pipeline.rows import build_row, code_version
from .pipeline.run import RunSummary, kill_margin, run_study
from .pipeline.scheduler import (
    DONE_FAILED,
    DONE_OK,
    HELD,
    PENDING,
    RUNNING,
    WAIT_COLD,
    Decision,
    Scheduler,
)
from .pipeline.status import StudyStatus, plan_text, study_status
from .pipeline.tasks import (
    DEFAULT_SOLVER,
    SOLVER_ENV,
    JobResult,
    Outcome,
    RunnerError,
    SolveFn,
    Task,
    execute_in_thread,
    execute_task,
    resolve_solver,
)
from .testing import closed_form_solve

__all__ = [
    "DEFAULT_SOLVER", "DONE_FAILED", "DONE_OK", "EXECUTORS", "HELD", "PENDING", "RUNNING",
    "SOLVER_ENV", "THREAD_ENV", "WAIT_COLD", "Decision", "Executor", "JobResult",
    "LocalExecutor", "Outcome", "Progress", "RichProgress", "RunSummary", "RunnerError",
    "Scheduler", "SerialExecutor", "SolveFn", "StudyStatus", "Task", "TextProgress",
    "build_row", "closed_form_solve", "code_version", "default_workers",
    "execute_in_thread", "execute_task", "kill_margin", "make_executor", "make_progress",
    "plan_text", "register_executor", "resolve_solver", "run_study", "study_status",
]
