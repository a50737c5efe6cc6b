"""Compatibility module: the Dask executor now lives in
:mod:`tradespace.pipeline.executors.dask` (``--executor dask``).

The names below are re-exported so that ``from tradespace.dask_executor import
DaskExecutor`` keeps working. Dask itself is imported only when an executor starts.
"""

from __future__ import annotations

from .pipeline.executors.dask import (
    LOCAL_CLUSTER_CONFIG,
    START_TOPIC,
    DaskExecutor,
    run_task,
)

__all__ = ["LOCAL_CLUSTER_CONFIG", "START_TOPIC", "DaskExecutor", "run_task"]
