"""The executor interface and the registry of executors by name.

The runner calls, in a loop: ``capacity()`` → ``submit(task)`` for as many tasks as
there are free workers (warm or cold starts), then ``queue_room()`` → ``submit(task)``
for as many warm-startable tasks as the executor may queue ahead of its workers (none
by default; the dask executor queues some so that an adaptive cluster sees pending
work), then ``wait(timeout)`` for the outcomes that are done. Executors are
registered by name (the CLI's ``--executor`` choices) as ``"module:Class"`` strings,
imported when first made, or as factories: this module never imports an executor's
module (nor Dask).
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections.abc import Callable

from ..tasks import Outcome, RunnerError, Task


class Executor(ABC):
    """Runs tasks. Implementations: serial, local process pool and a Dask cluster
    (:class:`tradespace.pipeline.executors.dask.DaskExecutor`)."""

    name = "?"
    n_workers = 1

    def __enter__(self) -> Executor:
        self.start()
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(cancel=exc_type is not None)

    def start(self) -> None:  # noqa: B027 - optional hook
        """Acquire resources (start workers)."""

    @abstractmethod
    def capacity(self) -> int:
        """How many tasks can be submitted now."""

    def queue_room(self) -> int:
        """How many more tasks may be submitted now beyond :meth:`capacity`, to wait
        in a queue for a worker (the runner submits only warm-startable ones there).
        Default 0: tasks are submitted only to free workers."""
        return 0

    @abstractmethod
    def submit(self, task: Task) -> None:
        """Start a task."""

    @abstractmethod
    def running(self) -> int:
        """Number of submitted tasks whose outcome has not been returned by wait()."""

    @abstractmethod
    def wait(self, timeout: float | None = None) -> list[Outcome]:
        """Outcomes of finished tasks; blocks up to ``timeout`` s for at least one."""

    def close(self, cancel: bool = False) -> None:  # noqa: B027 - optional hook
        """Release resources; with ``cancel``, abandon running tasks."""


#: Executors by name: ``"module:Class"`` (imported on use) or a factory taking
#: ``solver=``, ``n_workers=`` and executor-specific keywords.
_REGISTRY: dict[str, str | Callable[..., Executor]] = {
    "serial": "tradespace.pipeline.executors.serial:SerialExecutor",
    "local": "tradespace.pipeline.executors.local:LocalExecutor",
    "dask": "tradespace.pipeline.executors.dask:DaskExecutor",
}

#: Names of the registered executors (the CLI's ``--executor`` choices).
EXECUTORS: tuple[str, ...] = tuple(_REGISTRY)


def register_executor(name: str, target: str | Callable[..., Executor]) -> None:
    """Register an executor under ``name``: ``"module:Class"`` or a factory."""
    global EXECUTORS
    if isinstance(target, str) and ":" not in target:
        raise ValueError(f"executor target {target!r} must be 'module:Class' or callable")
    _REGISTRY[name] = target
    EXECUTORS = tuple(_REGISTRY)


def executor_factory(name: str) -> Callable[..., Executor]:
    """The class or factory registered as ``name`` (its module imported now)."""
    try:
        target = _REGISTRY[name]
    except KeyError:
        raise RunnerError(f"unknown executor {name!r}; choose one of {sorted(_REGISTRY)}"
                          ) from None
    if not isinstance(target, str):
        return target
    mod_name, _, attr = target.partition(":")
    try:
        return getattr(importlib.import_module(mod_name), attr)
    except (ImportError, AttributeError) as exc:
        raise RunnerError(f"cannot load the {name} executor ({target}): "
                          f"{type(exc).__name__}: {exc}") from None


def make_executor(name: str, solver=None, n_workers: int | None = None,
                  **options) -> Executor:
    """An executor by name; ``options`` go to its constructor (e.g. the dask
    executor's ``address``)."""
    return executor_factory(name)(solver=solver, n_workers=n_workers, **options)
