"""The serial executor: each task runs in this process."""

from __future__ import annotations

import math
import signal
import threading
import time
from collections import deque

from ..tasks import Outcome, SolveFn, Task, execute_task, resolve_solver, worker_label
from .base import Executor


class _Timeout(BaseException):
    """Raised by SIGALRM in the serial executor (BaseException: solvers' ``except
    Exception`` must not swallow it)."""


class SerialExecutor(Executor):
    """Runs each task in this process when ``wait`` is called.

    The hard time limit uses SIGALRM (main thread, POSIX), which interrupts Python
    code but not a long call inside compiled code; a crash of the solver (segfault,
    ``os._exit``) ends the run. Use the local executor for isolation.
    """

    name = "serial"

    def __init__(self, solver: str | SolveFn | None = None, **_ignored):
        self.solver = solver
        self.cache: dict = {}
        self._queue: deque[Task] = deque()
        self._fns = None

    def start(self) -> None:
        self._fns = resolve_solver(self.solver)

    def capacity(self) -> int:
        return 0 if self._queue else 1

    def submit(self, task: Task) -> None:
        self._queue.append(task)

    def running(self) -> int:
        return len(self._queue)

    def wait(self, timeout: float | None = None) -> list[Outcome]:
        if not self._queue:
            if timeout:
                time.sleep(min(timeout, 0.01))
            return []
        if self._fns is None:
            self.start()
        task = self._queue.popleft()
        started = time.time()
        try:
            return [self._run_with_alarm(task)]
        except _Timeout:
            self.cache.clear()  # a solve interrupted mid-build may leave a broken entry
            return [Outcome.failure(task, "timeout", "exceeded the hard time limit of "
                                    f"{task.time_limit_s:g} s", started, worker_label())]

    def _run_with_alarm(self, task: Task) -> Outcome:
        """Run the task, with SIGALRM raising :class:`_Timeout` at its hard limit
        (when that is possible here)."""
        solve, loader = self._fns
        use_alarm = (math.isfinite(task.time_limit_s) and hasattr(signal, "setitimer")
                     and threading.current_thread() is threading.main_thread())
        if not use_alarm:
            return execute_task(task, solve, loader, self.cache)

        def on_alarm(signum, frame):
            raise _Timeout()

        previous = signal.signal(signal.SIGALRM, on_alarm)
        try:
            signal.setitimer(signal.ITIMER_REAL, task.time_limit_s)
            try:
                return execute_task(task, solve, loader, self.cache)
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
        finally:
            if previous is not None:   # None: a handler not installed from Python
                signal.signal(signal.SIGALRM, previous)
