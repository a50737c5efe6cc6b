"""The local executor: a pool of spawned worker processes on this machine.

Each worker process loads the solver once and keeps its solver cache across jobs. A
task overrunning its hard time limit gets its worker killed (SIGKILL) and replaced; a
worker that dies mid-task (crash, ``os._exit``, OOM kill) turns its task into a
``crashed`` outcome and is replaced.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
import multiprocessing.connection as mpc
import os
import signal
import threading
import time
from dataclasses import dataclass
from typing import Any

from ..tasks import (
    Outcome,
    RunnerError,
    SolveFn,
    Task,
    execute_task,
    resolve_solver,
    solver_spec,
    worker_label,
)
from .base import Executor

# ---------------------------------------------------------------- worker process


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(1.0)
        if os.getppid() != parent_pid:
            os._exit(3)


def _worker_main(conn, solver, parent_pid: int) -> None:
    """Entry point of a local worker process: load the solver, then solve tasks."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    try:
        solve, loader = resolve_solver(solver)
    except BaseException as exc:
        with contextlib.suppress(Exception):
            conn.send(("init_error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", os.getpid()))
    _serve(conn, solve, loader)


def _serve(conn, solve: SolveFn, loader) -> None:
    """Solve the tasks arriving on ``conn`` (None: stop), with one solver cache."""
    cache: dict = {}
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        out = execute_task(task, solve, loader, cache)
        try:
            conn.send(("outcome", out))
        except (BrokenPipeError, OSError):
            return
        except Exception as exc:  # unpicklable result
            out = Outcome(out.task_id, out.key, "exception", None,
                          f"solver result cannot be sent back: {type(exc).__name__}: {exc}",
                          out.started, out.finished, out.worker, out.warm_from, out.warm_used)
            conn.send(("outcome", out))


# ---------------------------------------------------------------- the pool

#: Thread-pool variables of BLAS / OpenMP libraries (IPOPT's linear solver, numpy).
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


@contextlib.contextmanager
def _thread_limits(n: int):
    """Give spawned workers ``n`` library threads each (unless the user set them), so
    that N workers do not oversubscribe the cores: measured here, two workers with
    default threads ran paper_case1 in 24 s, with one thread each in 13 s."""
    added = [v for v in THREAD_ENV if v not in os.environ]
    for v in added:
        os.environ[v] = str(n)
    try:
        yield
    finally:
        for v in added:
            os.environ.pop(v, None)


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover
        return os.cpu_count() or 1


def worker_count(requested: int | None, *, oversubscribe: bool = False) -> int:
    """The worker processes to start for ``requested`` (None: one per core): at least
    1 and at most the cores this process may use, unless ``oversubscribe``."""
    n = max(1, int(requested or default_workers()))
    return n if oversubscribe else min(n, default_workers())


@dataclass
class _Worker:
    proc: Any
    conn: Any
    state: str = "starting"   # starting | idle | busy
    task: Task | None = None
    started: float = 0.0
    deadline: float = math.inf
    pid: int | None = None


def _exit_description(code: int | None) -> str:
    """How a process ended, from its exit code."""
    if code is not None and code < 0:
        try:
            return f"killed by signal {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


class LocalExecutor(Executor):
    """A pool of ``n_workers`` spawned worker processes (default and at most: all
    cores; more only with ``oversubscribe=True``).

    Each worker loads the solver once and keeps its solver cache across jobs. A task
    overrunning ``task.time_limit_s`` gets its worker killed (SIGKILL) and replaced; a
    worker that dies mid-task (crash, ``os._exit``, OOM kill) turns its task into a
    ``crashed`` outcome and is replaced.
    """

    name = "local"
    startup_timeout_s = 120.0

    def __init__(self, solver: str | SolveFn | None = None, n_workers: int | None = None,
                 *, oversubscribe: bool = False, **_ignored):
        self.solver = solver_spec(solver)
        self.n_workers = worker_count(n_workers, oversubscribe=oversubscribe)
        self._ctx = mp.get_context("spawn")
        self._workers: list[_Worker] = []
        self._out: list[Outcome] = []
        self._startup_failures = 0

    # ------------------------------------------------------------ interface

    def start(self) -> None:
        for _ in range(self.n_workers):
            self._spawn()
        t_end = time.monotonic() + self.startup_timeout_s
        while any(w.state == "starting" for w in self._workers):
            if time.monotonic() > t_end:
                raise RunnerError("worker processes did not start in "
                                  f"{self.startup_timeout_s:g} s")
            self._poll(0.2)
        self._out.clear()

    def capacity(self) -> int:
        return sum(w.state == "idle" for w in self._workers)

    def running(self) -> int:
        return sum(w.state == "busy" for w in self._workers) + len(self._out)

    def submit(self, task: Task) -> None:
        w = next(w for w in self._workers if w.state == "idle")
        w.state, w.task, w.started = "busy", task, time.time()
        w.deadline = time.monotonic() + task.time_limit_s
        try:
            w.conn.send(task)
        except (BrokenPipeError, OSError) as exc:
            self._lost(w, "crashed", f"worker process could not take the task ({exc})")

    def wait(self, timeout: float | None = None) -> list[Outcome]:
        if not self._out:
            self._poll(timeout)
        out, self._out = self._out, []
        return out

    def close(self, cancel: bool = False) -> None:
        for w in self._workers:
            if w.state == "busy" and cancel:
                w.proc.kill()
            else:
                with contextlib.suppress(OSError, BrokenPipeError):
                    w.conn.send(None)
        t_end = time.monotonic() + 5.0
        for w in self._workers:
            w.proc.join(max(0.0, t_end - time.monotonic()))
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(1.0)
            with contextlib.suppress(OSError):
                w.conn.close()
        self._workers.clear()

    # ------------------------------------------------------------ internals

    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(target=_worker_main, args=(child, self.solver, os.getpid()),
                                 daemon=True, name="tradespace-worker")
        with _thread_limits(max(1, default_workers() // self.n_workers)):
            proc.start()
        child.close()
        w = _Worker(proc, parent)
        self._workers.append(w)
        return w

    def _poll(self, timeout: float | None) -> None:
        """Wait up to ``timeout`` s (less if a deadline comes first) for messages or
        dead workers, handle them, then kill the workers past their deadline."""
        self._handle_ready(self._wait_ready(timeout))
        self._check_deadlines()

    def _wait_ready(self, timeout: float | None) -> set:
        """The pipes and process sentinels that are ready within ``timeout`` s or by
        the next deadline of a busy worker."""
        busy = [w for w in self._workers if w.state == "busy"]
        t = timeout if timeout is not None else math.inf
        if busy:
            t = min(t, max(0.0, min(w.deadline for w in busy) - time.monotonic()))
        objs = [w.conn for w in self._workers] + [w.proc.sentinel for w in self._workers]
        return set(mpc.wait(objs, None if math.isinf(t) else t))

    def _handle_ready(self, ready: set) -> None:
        for w in list(self._workers):
            if w.conn in ready:
                self._receive(w)
            if w in self._workers and w.proc.sentinel in ready and not w.conn.poll():
                self._dead(w)

    def _check_deadlines(self) -> None:
        now = time.monotonic()
        for w in list(self._workers):
            if w.state == "busy" and now > w.deadline:
                if w.conn.poll():        # finished just in time
                    self._receive(w)
                    continue
                self._lost(w, "timeout", f"exceeded the hard time limit of "
                           f"{w.task.time_limit_s:g} s (solver limit + margin); worker "
                           "killed and replaced")

    def _receive(self, w: _Worker) -> None:
        try:
            while w.conn.poll():
                kind, payload = w.conn.recv()
                if kind == "ready":
                    w.state, w.pid = "idle", payload
                    self._startup_failures = 0
                elif kind == "init_error":
                    self._discard(w)
                    raise RunnerError(f"cannot load the solver in a worker: {payload}")
                elif kind == "outcome":
                    self._out.append(payload)
                    w.state, w.task, w.deadline = "idle", None, math.inf
        except (EOFError, OSError):
            self._dead(w)

    def _dead(self, w: _Worker) -> None:
        """A worker process ended: its task (if any) crashed; replace the worker."""
        if w not in self._workers:
            return
        w.proc.join(1.0)
        how = _exit_description(w.proc.exitcode)
        if w.state == "busy":
            self._lost(w, "crashed", f"worker process died ({how})")
            return
        was_starting = w.state == "starting"
        self._discard(w)
        if was_starting:
            self._startup_failures += 1
            if self._startup_failures >= 3:
                raise RunnerError(f"worker processes die on start-up ({how})")
        self._spawn()

    def _lost(self, w: _Worker, kind: str, message: str) -> None:
        """The busy worker ``w`` is killed or dead: its task becomes a ``kind``
        outcome, and a new worker takes its place."""
        task = w.task
        self._discard(w)
        self._out.append(Outcome.failure(task, kind, message, w.started, worker_label(w.pid)))
        self._spawn()

    def _discard(self, w: _Worker) -> None:
        if w in self._workers:
            self._workers.remove(w)
        if w.proc.is_alive():
            w.proc.kill()
        w.proc.join(5.0)
        with contextlib.suppress(OSError):
            w.conn.close()
