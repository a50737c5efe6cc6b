"""The default solver of the pipeline (``--solver tradespace.jobsolve:solve_job``).

Kept at this path because it is the documented solver entry point; the code lives in
:mod:`tradespace.pipeline.jobsolve` (solve and column mapping) and
:mod:`tradespace.pipeline.config` (a job's typed configuration).
"""

from .pipeline.config import (
    JobConfig,
    limits_from_params,
    options_from_params,
    target_from_params,
    vehicle_from_params,
)
from .pipeline.jobsolve import (
    run_columns,
    solution_result,
    solve_job,
    trajectory_columns,
    warm_from_trajectory,
)

__all__ = [
    "JobConfig", "limits_from_params", "options_from_params", "run_columns", "solution_result",
    "solve_job", "target_from_params", "trajectory_columns", "vehicle_from_params",
    "warm_from_trajectory",
]
