"""Run a study: schedule its jobs with neighbour warm starts, execute them, store them.

Pieces, from the inside out:

* :func:`execute_task` runs one solve in a worker and never raises for the job's own
  failures: every exception becomes an :class:`Outcome`. Each worker process keeps one
  solver ``cache`` dict across its jobs (CasADi objects never cross processes/threads).
* Executors run tasks behind one small interface (:class:`Executor`: ``capacity``,
  ``submit``, ``wait``, ``close``), which a Dask executor can implement too:
  :class:`SerialExecutor` (in-process) and :class:`LocalExecutor` (a pool of spawned
  worker processes, default one per core, which kills and replaces a worker whose job
  overruns its time limit by a margin, and turns a dead worker's job into a failure).
* :class:`Scheduler` decides what runs next: a job with an already-solved grid
  neighbour starts warm from it (recorded as ``warm_start_from``); when a worker is idle
  and no such job exists, a cold job as far as possible from the jobs already started.
  A warm-started job that fails is retried cold; a cold job that fails while some of
  its neighbours are still unresolved is held and retried warm once a neighbour solves.
* :func:`run_study` ties these to the store: skips keys already done (``retry_failed``
  re-runs the failures), writes each result durably as soon as it arrives, shows
  progress and returns a :class:`RunSummary`.

The solver is ``tradespace.jobsolve:solve_job`` (see the module's contract), or any
function with the same signature given as ``"module:function"`` (for tests and
plugins). Its companion ``warm_from_trajectory(df)`` (an attribute of the function, or a
function of that name in its module) lets a resumed sweep warm-start from stored
results.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import heapq
import importlib
import json
import math
import multiprocessing as mp
import multiprocessing.connection as mpc
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from abc import ABC, abstractmethod
from collections import Counter, deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .study import (
    Study,
    canonical_json,
    job_axis_values,
)

# The store (pandas, pyarrow) is imported only where the main process needs it, so that
# spawned worker processes, which import this module, start quickly.

DEFAULT_SOLVER = "tradespace.jobsolve:solve_job"
#: Environment variable naming an alternative solver "module:function" (tests, plugins).
SOLVER_ENV = "TRADESPACE_SOLVER"

SolveFn = Callable[..., dict]


class RunnerError(RuntimeError):
    """A problem that stops the whole run (e.g. the solver cannot be loaded)."""


# ---------------------------------------------------------------- tasks and outcomes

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


@dataclass
class Outcome:
    """What came back from one task."""

    task_id: int
    key: str
    kind: str                       # "done" | "exception" | "timeout" | "crashed"
    result: dict | None
    error: str | None
    started: float                  # epoch seconds
    finished: float
    worker: str
    warm_from: str | None = None
    warm_used: bool = False

    @property
    def ok(self) -> bool:
        return self.kind == "done" and (self.result or {}).get("run", {}).get("status") == "ok"

    @property
    def reason(self) -> str:
        if self.kind == "done":
            run = (self.result or {}).get("run", {})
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


def _worker_label() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def execute_task(task: Task, solve: SolveFn, warm_loader: Callable | None,
                 cache: dict) -> Outcome:
    """Run one task in the current process; solver exceptions become an Outcome."""
    started = time.time()
    warm, note = task.warm, None
    if warm is None and task.warm_trajectory is not None and warm_loader is not None:
        try:
            warm = warm_loader(task.warm_trajectory)
        except Exception as exc:  # an unusable stored trajectory: start cold
            warm, note = None, f"warm start from stored trajectory failed: {exc}"
    try:
        result = solve(dict(task.params), warm, cache=cache)
        if not isinstance(result, dict) or not isinstance(result.get("run"), dict):
            raise TypeError(f"solver returned {type(result).__name__}, expected a dict "
                            "with a 'run' dict")
        if note:
            result["run"]["message"] = f"{result['run'].get('message', '')} ({note})".strip()
        kind, error = "done", None
    except (Exception, SystemExit) as exc:
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
        result, kind, error = None, "exception", f"{type(exc).__name__}: {exc}{where}"
    return Outcome(task.task_id, task.key, kind, result, error, started, time.time(),
                   _worker_label(), task.warm_from, warm is not None)


_THREAD = threading.local()


def execute_in_thread(task: Task, solver: str | SolveFn | None = None) -> Outcome:
    """Run a task with the calling thread's own solver and cache.

    For executors whose workers run tasks on thread pools (e.g. Dask): each thread
    resolves the solver once and keeps its own cache, so no CasADi object is ever
    shared between threads or processes.
    """
    fns = getattr(_THREAD, "fns", None)
    if fns is None or _THREAD.spec != solver:
        _THREAD.fns, _THREAD.spec, _THREAD.cache = resolve_solver(solver), solver, {}
    solve, loader = _THREAD.fns
    return execute_task(task, solve, loader, _THREAD.cache)


# ---------------------------------------------------------------- executors

class Executor(ABC):
    """Runs tasks. The runner calls, in a loop: ``capacity()`` → ``submit(task)`` for as
    many tasks as there is room, then ``wait(timeout)`` for the outcomes that are done.
    Implementations: serial, local process pool, and a Dask cluster
    (:class:`tradespace.dask_executor.DaskExecutor`)."""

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
        solve, loader = self._fns
        use_alarm = (math.isfinite(task.time_limit_s) and hasattr(signal, "setitimer")
                     and threading.current_thread() is threading.main_thread())
        started = time.time()
        previous = None
        try:
            if use_alarm:
                def on_alarm(signum, frame):
                    raise _Timeout()
                previous = signal.signal(signal.SIGALRM, on_alarm)
                signal.setitimer(signal.ITIMER_REAL, task.time_limit_s)
            try:
                out = execute_task(task, solve, loader, self.cache)
            finally:
                if use_alarm:
                    signal.setitimer(signal.ITIMER_REAL, 0)
        except _Timeout:
            self.cache.clear()  # a solve interrupted mid-build may leave a broken entry
            out = Outcome(task.task_id, task.key, "timeout",
                          None, f"exceeded the hard time limit of {task.time_limit_s:g} s",
                          started, time.time(), _worker_label(), task.warm_from,
                          task.warm is not None or task.warm_trajectory is not None)
        finally:
            if previous is not None:
                signal.signal(signal.SIGALRM, previous)
        return [out]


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


@dataclass
class _Worker:
    proc: Any
    conn: Any
    state: str = "starting"   # starting | idle | busy
    task: Task | None = None
    started: float = 0.0
    deadline: float = math.inf
    pid: int | None = None


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover
        return os.cpu_count() or 1


class LocalExecutor(Executor):
    """A pool of ``n_workers`` spawned worker processes (default: all cores).

    Each worker loads the solver once and keeps its solver cache across jobs. A task
    overrunning ``task.time_limit_s`` gets its worker killed (SIGKILL) and replaced; a
    worker that dies mid-task (crash, ``os._exit``, OOM kill) turns its task into a
    ``crashed`` outcome and is replaced.
    """

    name = "local"
    startup_timeout_s = 120.0

    def __init__(self, solver: str | SolveFn | None = None, n_workers: int | None = None,
                 **_ignored):
        self.solver = solver if solver is not None else (
            os.environ.get(SOLVER_ENV) or DEFAULT_SOLVER)
        self.n_workers = max(1, int(n_workers or default_workers()))
        self._ctx = mp.get_context("spawn")
        self._workers: list[_Worker] = []
        self._out: list[Outcome] = []
        self._startup_failures = 0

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

    def _poll(self, timeout: float | None) -> None:
        now = time.monotonic()
        busy = [w for w in self._workers if w.state == "busy"]
        t = timeout if timeout is not None else math.inf
        if busy:
            t = min(t, max(0.0, min(w.deadline for w in busy) - now))
        objs = [w.conn for w in self._workers] + [w.proc.sentinel for w in self._workers]
        ready = set(mpc.wait(objs, None if math.isinf(t) else t))
        for w in list(self._workers):
            if w.conn in ready:
                self._receive(w)
            if w in self._workers and w.proc.sentinel in ready and not w.conn.poll():
                self._dead(w)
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
        if w not in self._workers:
            return
        w.proc.join(1.0)
        code = w.proc.exitcode
        if code is not None and code < 0:
            try:
                how = f"killed by signal {signal.Signals(-code).name}"
            except ValueError:
                how = f"killed by signal {-code}"
        else:
            how = f"exit code {code}"
        if w.state == "busy":
            self._lost(w, "crashed", f"worker process died ({how})")
        else:
            was_starting = w.state == "starting"
            self._discard(w)
            if was_starting:
                self._startup_failures += 1
                if self._startup_failures >= 3:
                    raise RunnerError(f"worker processes die on start-up ({how})")
            self._spawn()

    def _lost(self, w: _Worker, kind: str, message: str) -> None:
        task = w.task
        self._discard(w)
        self._out.append(Outcome(task.task_id, task.key, kind, None, message, w.started,
                                 time.time(), f"{socket.gethostname()}:{w.pid}",
                                 task.warm_from,
                                 task.warm is not None or task.warm_trajectory is not None))
        self._spawn()

    def _discard(self, w: _Worker) -> None:
        if w in self._workers:
            self._workers.remove(w)
        if w.proc.is_alive():
            w.proc.kill()
        w.proc.join(5.0)
        with contextlib.suppress(OSError):
            w.conn.close()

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


def _dask_executor(**options) -> Executor:
    """:class:`tradespace.dask_executor.DaskExecutor`, imported only when used."""
    try:
        from .dask_executor import DaskExecutor
    except ImportError as exc:  # pragma: no cover - dask[distributed] is a dependency
        raise RunnerError(f"the dask executor needs dask[distributed]: {exc}") from None
    return DaskExecutor(**options)


#: Executors by name (the CLI's ``--executor`` choices): classes or factories taking
#: ``solver=``, ``n_workers=`` and executor-specific keywords.
EXECUTORS: dict[str, Callable[..., Executor]] = {
    "serial": SerialExecutor, "local": LocalExecutor, "dask": _dask_executor}


def make_executor(name: str, solver=None, n_workers: int | None = None,
                  **options) -> Executor:
    """An executor by name; ``options`` go to its constructor (e.g. the dask
    executor's ``address``)."""
    try:
        cls = EXECUTORS[name]
    except KeyError:
        raise RunnerError(f"unknown executor {name!r}; choose one of {sorted(EXECUTORS)}"
                          ) from None
    return cls(solver=solver, n_workers=n_workers, **options)


# ---------------------------------------------------------------- scheduling

PENDING, RUNNING, WAIT_COLD, HELD, DONE_OK, DONE_FAILED = (
    "pending", "running", "wait_cold", "held", "ok", "failed")
_UNRESOLVED = (PENDING, RUNNING, WAIT_COLD)


@dataclass
class Decision:
    """What to do with a finished attempt: ``record`` its row, ``retry`` (cold) or
    ``hold`` it (a cold failure waiting for a neighbour to solve), plus held keys whose
    failure is now final (``release``)."""

    action: str
    release: list[str] = field(default_factory=list)


class Scheduler:
    """Which job runs next, and from which neighbour it starts (pure logic, no I/O).

    ``todo`` are the keys to run; ``solved`` the keys already solved (status ok), which
    seed warm starts. Positions along each axis are scaled to [0, 1] (by value for
    numeric axes, by index otherwise); distances are L1 over axes.
    """

    def __init__(self, study: Study, todo: Iterable[str], solved: Iterable[str] = (),
                 graph: dict[str, tuple[str, ...]] | None = None):
        self.study = study
        self.graph = graph if graph is not None else study.warm_neighbours
        jobs = study.jobs
        self.index = {j.key: j.index for j in jobs}
        self.keys = [j.key for j in jobs]
        self.pos = self._positions(study)
        self.solved = set(solved)
        self.state: dict[str, str] = {k: PENDING for k in todo}
        self.attempts: dict[str, list[str]] = {}
        self._mindist = np.full(len(jobs), np.inf)
        self._ready: list[tuple[int, int, str]] = []
        self._seq = 0
        self._cold: deque[str] = deque()
        for k in self.solved:
            if k in self.index:
                self._touch(k)
        for k in self.keys:
            if k in self.state and self._solved_neighbours(k):
                self._push(k)

    @staticmethod
    def _positions(study: Study) -> np.ndarray:
        cols = []
        for values in study.axes.values():
            n = len(values)
            if n == 1:
                scaled = [0.0]
            elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                lo, hi = float(min(values)), float(max(values))
                scaled = [(float(v) - lo) / (hi - lo) for v in values]
            else:
                scaled = [i / (n - 1) for i in range(n)]
            cols.append(scaled)
        out = np.zeros((study.n_jobs, len(cols)))
        for j in study.jobs:
            out[j.index] = [cols[a][c] for a, c in enumerate(j.coords)]
        return out

    def _touch(self, key: str) -> None:
        d = np.abs(self.pos - self.pos[self.index[key]]).sum(axis=1)
        np.minimum(self._mindist, d, out=self._mindist)

    def _push(self, key: str) -> None:
        self._seq += 1
        heapq.heappush(self._ready, (self._seq, self.index[key], key))

    def _solved_neighbours(self, key: str) -> list[str]:
        return [n for n in self.graph.get(key, ()) if n in self.solved]

    def best_seed(self, key: str) -> str | None:
        """The solved neighbour closest in parameter space (ties: lowest grid index)."""
        p = self.pos[self.index[key]]
        cands = self._solved_neighbours(key)
        if not cands:
            return None
        return min(cands, key=lambda n: (float(np.abs(self.pos[self.index[n]] - p).sum()),
                                         self.index[n]))

    def next_task(self) -> tuple[str, str | None] | None:
        """(key, seed key or None for a cold start), or None if nothing can start now."""
        while self._cold:
            k = self._cold.popleft()
            if self.state.get(k) == WAIT_COLD:
                return self._start(k, None)
        while self._ready:
            _, _, k = heapq.heappop(self._ready)
            st = self.state.get(k)
            if st == PENDING or (st == HELD and "warm" not in self.attempts.get(k, [])):
                seed = self.best_seed(k)
                if seed is not None:
                    return self._start(k, seed)
        pending = [self.index[k] for k, s in self.state.items() if s == PENDING]
        if not pending:
            return None
        pending.sort()
        idx = np.asarray(pending)
        best = idx[int(np.argmax(self._mindist[idx]))]   # first max: lowest index
        return self._start(self.keys[best], None)

    def _start(self, key: str, seed: str | None) -> tuple[str, str | None]:
        self.state[key] = RUNNING
        self.attempts.setdefault(key, []).append("warm" if seed else "cold")
        self._touch(key)
        return key, seed

    def report(self, key: str, ok: bool) -> Decision:
        """Record the outcome of the running attempt of ``key``."""
        kinds = self.attempts[key]
        if ok:
            self.state[key] = DONE_OK
            self.solved.add(key)
            for n in self.graph.get(key, ()):
                st = self.state.get(n)
                if st == PENDING or (st == HELD and "warm" not in self.attempts.get(n, [])):
                    self._push(n)
            return Decision("record")
        if kinds[-1] == "warm" and "cold" not in kinds:
            self.state[key] = WAIT_COLD
            self._cold.append(key)
            return Decision("retry")
        if kinds[-1] == "cold" and "warm" not in kinds and any(
                self.state.get(n) in _UNRESOLVED for n in self.graph.get(key, ())):
            self.state[key] = HELD
            return Decision("hold", self._releasable(key))
        self.state[key] = DONE_FAILED
        return Decision("record", self._releasable(key))

    def _releasable(self, key: str) -> list[str]:
        """Held neighbours of ``key`` that can no longer get a solved neighbour."""
        out = []
        for h in self.graph.get(key, ()):
            if self.state.get(h) == HELD and not any(
                    self.state.get(n) in _UNRESOLVED for n in self.graph.get(h, ())):
                self.state[h] = DONE_FAILED
                out.append(h)
        return out

    def drain(self) -> list[str]:
        """Finalise every held job (end of the sweep, or interruption)."""
        held = [k for k, s in self.state.items() if s == HELD]
        for k in held:
            self.state[k] = DONE_FAILED
        return held

    def has_work(self) -> bool:
        return any(s in _UNRESOLVED for s in self.state.values()) or any(
            self.state.get(k) == HELD and "warm" not in self.attempts.get(k, [])
            for _, _, k in self._ready)

    def counts(self) -> Counter:
        return Counter(self.state.values())


# ---------------------------------------------------------------- progress

class Progress:
    """Progress display interface (this one shows nothing)."""

    def start(self, total: int, done: int, failed: int) -> None: ...

    def update(self, ok: int, failed: int, running: int) -> None: ...

    def stop(self) -> None: ...


class TextProgress(Progress):
    """A dependency-free progress line on stderr (redrawn on a terminal, else a line
    every 10% or 30 s)."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = 0.0
        self._last_frac = -1.0

    def start(self, total: int, done: int, failed: int) -> None:
        self.total, self.base = total, done + failed
        self.t0 = time.monotonic()
        self.ok, self.failed, self.running = done, failed, 0

    def _line(self) -> str:
        done = self.ok + self.failed
        n = done - self.base
        elapsed = time.monotonic() - self.t0
        remaining = self.total - done
        eta = "?" if n == 0 else _hms(elapsed / n * remaining)
        width = 30
        filled = int(width * done / max(self.total, 1))
        return (f"[{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} "
                f"ok {self.ok} failed {self.failed} running {self.running} "
                f"elapsed {_hms(elapsed)} ETA {eta}")

    def update(self, ok: int, failed: int, running: int) -> None:
        self.ok, self.failed, self.running = ok, failed, running
        now = time.monotonic()
        frac = (ok + failed) / max(self.total, 1)
        if self.tty:
            if now - self._last >= 0.2:
                self.stream.write("\r" + self._line())
                self.stream.flush()
                self._last = now
        elif frac - self._last_frac >= 0.1 or now - self._last >= 30:
            self.stream.write(self._line() + "\n")
            self.stream.flush()
            self._last, self._last_frac = now, frac

    def stop(self) -> None:
        self.stream.write(("\r" if self.tty else "") + self._line() + "\n")
        self.stream.flush()


class RichProgress(Progress):
    """A rich progress bar on stderr (rich is installed with typer)."""

    def start(self, total: int, done: int, failed: int) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )
        from rich.progress import Progress as RichBar
        self._p = RichBar(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("ok {task.fields[ok]} failed {task.fields[failed]} "
                       "running {task.fields[running]}"),
            TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
            console=Console(stderr=True), transient=False)
        self._p.start()
        self._t = self._p.add_task("jobs", total=total, completed=done + failed,
                                   ok=done, failed=failed, running=0)

    def update(self, ok: int, failed: int, running: int) -> None:
        self._p.update(self._t, completed=ok + failed, ok=ok, failed=failed, running=running)

    def stop(self) -> None:
        self._p.stop()


def make_progress(kind: str | bool = "auto") -> Progress:
    """``"auto"``/True: rich on a terminal if installed, else text; False: none."""
    if kind is False or kind == "none":
        return Progress()
    if kind in ("auto", True) and sys.stderr.isatty():
        try:
            import rich.progress  # noqa: F401
            return RichProgress()
        except ImportError:  # pragma: no cover
            pass
    return TextProgress()


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


# ---------------------------------------------------------------- rows

@lru_cache(maxsize=1)
def code_version() -> str:
    """Package version, plus the git commit (and ``.dirty``) when run from a checkout."""
    try:
        from importlib.metadata import version
        v = version("tradespace")
    except Exception:  # pragma: no cover
        v = "unknown"
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, timeout=5,
                             capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=here, timeout=5, capture_output=True, text=True).stdout
        v += f"+g{sha}" + (".dirty" if dirty.strip() else "")
    except Exception:
        pass
    return v


def _utc(t: float) -> _dt.datetime:
    return _dt.datetime.fromtimestamp(t, _dt.timezone.utc)


def _num(v, cast=float):
    if v is None:
        return None
    try:
        x = cast(v)
    except (TypeError, ValueError):
        return None
    return x


def build_row(study: Study, key: str, outcome: Outcome, *, attempts: int = 1,
              retry_reason: str | None = None) -> tuple[dict, dict | None]:
    """The runs row and the trajectory (or None) recorded for a job's final outcome."""
    from .schema import RESULT_FIELDS, RUNS_COLUMNS

    job = study.by_key[key]
    p = job.params
    row: dict[str, Any] = {c.name: p[c.name] for c in RUNS_COLUMNS if c.name in p}
    row.update(key=key, study=study.name, params_json=canonical_json(p),
               model_version=study.model_version, code_version=code_version(),
               attempts=attempts, retry_reason=retry_reason, worker=outcome.worker,
               wall_s=outcome.finished - outcome.started, started_at=_utc(outcome.started),
               finished_at=_dt.datetime.now(_dt.timezone.utc),
               warm_start_from=outcome.warm_from if outcome.warm_used else None)
    trajectory = None
    if outcome.kind == "done":
        run = dict(outcome.result["run"])
        status = run.pop("status", None)
        row["status"] = status if status in ("ok", "failed") else "failed"
        row["solver_status"] = str(run.pop("solver_status", "") or "")
        row["message"] = str(run.pop("message", "") or "")
        if status not in ("ok", "failed"):
            row["solver_status"] = "invalid_output"
            row["message"] = f"solver returned status {status!r}; {row['message']}"
        row["iterations"] = _num(run.pop("iterations", None), int)
        row["solve_s"] = _num(run.pop("solve_s", None))
        row["build_s"] = _num(run.pop("build_s", None))
        row["plane_change_alt_km"] = 130.0
        for name in RESULT_FIELDS:
            if name in run:
                row[name] = _num(run.pop(name))
        extra = {k: v for k, v in run.items() if k not in row}
        if extra:
            row["extra_json"] = json.dumps(extra, default=_jsonable, sort_keys=True)
        trajectory = outcome.result.get("trajectory")
    else:
        row["status"] = "failed"
        row["solver_status"] = outcome.kind
        row["message"] = outcome.error or outcome.kind
    return row, trajectory


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


# ---------------------------------------------------------------- running a study

def kill_margin(max_wall_s: float) -> float:
    """Grace beyond the solver's own limit before a worker is killed [s]."""
    return max(10.0, 0.5 * max_wall_s)


@dataclass
class RunSummary:
    study: str
    store: str
    n_jobs: int
    executor: str = "serial"
    n_workers: int = 1
    already_ok: int = 0
    already_failed: int = 0
    retried_failed: int = 0
    ok: int = 0
    failed: int = 0
    pending: int = 0
    warm: int = 0
    cold_retries: int = 0
    wall_s: float = 0.0
    solve_s: float = 0.0
    interrupted: bool = False
    failures: list[tuple[str, str, str]] = field(default_factory=list)

    def format(self) -> str:
        ran = self.ok + self.failed
        lines = [f"study {self.study}: {self.n_jobs} jobs in {self.store}"]
        if self.already_ok or self.already_failed:
            lines.append(f"  skipped (already stored): {self.already_ok} ok, "
                         f"{self.already_failed} failed")
        if self.retried_failed:
            lines.append(f"  re-ran {self.retried_failed} failed jobs (old rows moved to "
                         "history/)")
        lines.append(f"  this run: {ran} jobs ({self.ok} ok, {self.failed} failed; "
                     f"{self.warm} warm-started, {self.cold_retries} cold retries) in "
                     f"{self.wall_s:.1f} s on {self.n_workers} {self.executor} worker(s)"
                     + (f", solver time {self.solve_s:.1f} s" if ran else ""))
        if self.pending:
            lines.append(f"  pending: {self.pending}"
                         + ("  (interrupted: run again to resume)" if self.interrupted
                            else ""))
        for key, label, msg in self.failures[:10]:
            lines.append(f"  failed {key} {label}: {msg}")
        if len(self.failures) > 10:
            lines.append(f"  … and {len(self.failures) - 10} more (tradespace status)")
        return "\n".join(lines)


def run_study(study: Study, store="data", *, executor: str | Executor = "local",
              n_workers: int | None = None, retry_failed: bool = False,
              solver: str | SolveFn | None = None, progress: Progress | str | bool = False,
              kill_margin_s: float | None = None, compact_every: int = 64) -> RunSummary:
    """Run the study's jobs that are not stored yet and store each result.

    store : a :class:`tradespace.store.Store` or its directory.
    executor : "serial", "local", "dask" (a local Dask cluster; see
        :mod:`tradespace.dask_executor`) or an :class:`Executor` instance.
    n_workers : workers of the local / dask executor (default: all cores; never more
        than jobs).
    retry_failed : also re-run keys whose stored row failed (old rows go to history/).
    solver : solve function or "module:function" (default: tradespace.jobsolve.solve_job).
    kill_margin_s : hard-kill margin over each job's max_wall_s (default
        :func:`kill_margin`).

    Ctrl-C (KeyboardInterrupt) stops the run cleanly: finished results are kept and the
    summary says what is pending. Raises :class:`RunnerError` or
    :class:`tradespace.store.StoreError` for problems that stop the whole run.
    """
    from .store import Store

    store = store if isinstance(store, Store) else Store(store)
    t0 = time.monotonic()
    summary = RunSummary(study.name, str(store.root), study.n_jobs)
    reporter = progress if isinstance(progress, Progress) else make_progress(progress)
    with store.open(study.name, n_arm_columns=study.max_n_arms,
                    compact_every=compact_every) as writer:
        stored = {k: s for k, s in writer.status_by_key().items() if k in study.by_key}
        if retry_failed:
            again = [k for k, s in stored.items() if s == "failed"]
            summary.retried_failed = writer.supersede(again)
            for k in again:
                del stored[k]
        summary.already_ok = sum(s == "ok" for s in stored.values())
        summary.already_failed = len(stored) - summary.already_ok
        todo = [j.key for j in study.jobs if j.key not in stored]
        summary.pending = len(todo)
        if not todo:
            summary.wall_s = time.monotonic() - t0
            return summary
        sched = Scheduler(study, todo, [k for k, s in stored.items() if s == "ok"])
        if isinstance(executor, Executor):
            exe = executor
        else:
            n = min(n_workers or default_workers(), len(todo))
            exe = make_executor(executor, solver=solver, n_workers=n)
        summary.executor, summary.n_workers = exe.name, exe.n_workers
        state = _RunState(study, store, writer, sched, summary, kill_margin_s)
        reporter.start(study.n_jobs, summary.already_ok, summary.already_failed)
        try:
            with exe:
                summary.n_workers = exe.n_workers   # known once started (e.g. a cluster)
                while sched.has_work():
                    while exe.capacity() > 0:
                        nxt = sched.next_task()
                        if nxt is None:
                            break
                        exe.submit(state.task(*nxt))
                    if exe.running() == 0 and exe.capacity() > 0:
                        raise RunnerError("scheduler stalled with work left: "
                                          f"{dict(sched.counts())}")  # pragma: no cover
                    reporter.update(summary.already_ok + summary.ok,
                                    summary.already_failed + summary.failed, exe.running())
                    for out in exe.wait(timeout=0.5):
                        state.handle(out)
                state.release(sched.drain())
        except KeyboardInterrupt:
            summary.interrupted = True
            state.release(sched.drain())
        finally:
            reporter.update(summary.already_ok + summary.ok,
                            summary.already_failed + summary.failed, 0)
            reporter.stop()
            summary.pending = summary.n_jobs - (summary.already_ok + summary.already_failed
                                                + summary.ok + summary.failed)
            summary.wall_s = time.monotonic() - t0
    return summary


class _RunState:
    """The main process's bookkeeping during a run (warm starts, held failures)."""

    def __init__(self, study, store, writer, sched, summary, kill_margin_s):
        self.study, self.store, self.writer = study, store, writer
        self.sched, self.summary = sched, summary
        self.kill_margin_s = kill_margin_s
        self.warm: dict[str, dict] = {}
        self.held: dict[str, tuple[Outcome, str]] = {}
        self.first_failure: dict[str, str] = {}
        self.next_id = 0

    def task(self, key: str, seed: str | None) -> Task:
        job = self.study.by_key[key]
        warm = traj = None
        if seed is not None:
            warm = self.warm.get(seed)
            if warm is None:
                traj = self._stored_trajectory(seed)
        if seed is not None and warm is None and traj is None:
            self.sched.attempts[key][-1] = "cold"   # nothing to start from: a cold start
        limit = float(job.params["max_wall_s"])
        margin = self.kill_margin_s if self.kill_margin_s is not None else kill_margin(limit)
        self.next_id += 1
        return Task(self.next_id, key, dict(job.params), warm, traj,
                    seed if (warm is not None or traj is not None) else None, limit + margin)

    def _stored_trajectory(self, key: str):
        try:
            df = self.store.read_trajectory(self.study.name, key)
        except Exception:
            return None
        if df.empty:
            return None
        n = self.study.by_key[key].params["n_arms"]
        drop = [c for c in df.columns if c.startswith("arm") and c.endswith("_deg")
                and int(c[3:-4]) > n]
        return df.drop(columns=drop + ["key"])

    def handle(self, out: Outcome) -> None:
        key = out.key
        kinds = self.sched.attempts[key]
        if kinds[-1] == "warm" and not out.warm_used:
            kinds[-1] = "cold"  # no warm start could be built: it was a cold attempt
        decision = self.sched.report(key, out.ok)
        if decision.action == "retry":
            self.first_failure[key] = (f"warm start from {out.warm_from} failed "
                                       f"({out.reason}); retried cold")
            self.summary.cold_retries += 1
        elif decision.action == "hold":
            self.first_failure[key] = f"cold start failed ({out.reason}); retried warm"
            self.held[key] = (out, self.first_failure[key])
        else:
            self.held.pop(key, None)
            self._record(key, out, len(kinds), self.first_failure.get(key))
        if out.ok and out.result.get("warm") is not None:
            self.warm[key] = out.result["warm"]
        self.release(decision.release)
        self._forget_warm(key)

    def release(self, keys: Iterable[str]) -> None:
        for k in keys:
            out, _ = self.held.pop(k)
            self._record(k, out, len(self.sched.attempts[k]), None)

    def _record(self, key: str, out: Outcome, attempts: int, reason: str | None) -> None:
        row, traj = build_row(self.study, key, out, attempts=attempts, retry_reason=reason)
        try:
            self.writer.write(row, traj)
        except ValueError as exc:  # an invalid trajectory from the solver
            row["message"] = f"{row['message']} (trajectory not stored: {exc})".strip()
            self.writer.write(row, None)
        s = self.summary
        if row["status"] == "ok":
            s.ok += 1
        else:
            s.failed += 1
            s.failures.append((key, self.study.by_key[key].label(), row["message"]))
        if row["warm_start_from"]:
            s.warm += 1
        s.solve_s += row.get("solve_s") or 0.0
        self.writer.maybe_compact()

    def _forget_warm(self, key: str) -> None:
        """Drop warm starts no pending neighbour can use any more (bounded memory)."""
        st = self.sched.state
        for k in (key, *self.sched.graph.get(key, ())):
            if k in self.warm and all(st.get(n) in (DONE_OK, DONE_FAILED, None)
                                      for n in self.sched.graph.get(k, ())):
                del self.warm[k]


# ---------------------------------------------------------------- status and plans

@dataclass
class StudyStatus:
    study: str
    store: str
    n_jobs: int
    ok: int
    failed: int
    pending: int
    not_in_study: int
    failures: list[dict]

    def to_dict(self) -> dict:
        return dict(self.__dict__)

    def format(self, max_groups: int = 20) -> str:
        lines = [f"study {self.study} in {self.store}: {self.n_jobs} jobs: {self.ok} ok, "
                 f"{self.failed} failed, {self.pending} pending"]
        if self.not_in_study:
            lines.append(f"  ({self.not_in_study} stored rows have keys outside this grid: "
                         "a changed study file or model version)")
        groups: dict[str, list[dict]] = {}
        for f in self.failures:
            groups.setdefault(f"{f['solver_status']}: {f['message']}", []).append(f)
        if groups:
            lines.append("  failures:")
        for reason, fs in sorted(groups.items(), key=lambda kv: -len(kv[1]))[:max_groups]:
            sample = ", ".join(f"{f['key']} ({f['label']})" for f in fs[:3])
            more = f", … {len(fs) - 3} more" if len(fs) > 3 else ""
            lines.append(f"    {len(fs)} × {reason}\n      {sample}{more}")
        return "\n".join(lines)


def study_status(study: Study, store="data") -> StudyStatus:
    """Done / failed / pending counts of a study and the reasons of its failures."""
    from .store import Store

    store = store if isinstance(store, Store) else Store(store)
    runs = store.read_runs_table(study.name, ["key", "status", "solver_status", "message"])
    rows = runs.to_pylist()
    in_study = [r for r in rows if r["key"] in study.by_key]
    ok = sum(r["status"] == "ok" for r in in_study)
    failures = [dict(key=r["key"], label=study.by_key[r["key"]].label(),
                     solver_status=r["solver_status"], message=r["message"])
                for r in in_study if r["status"] != "ok"]
    return StudyStatus(study.name, str(store.root), study.n_jobs, ok, len(failures),
                       study.n_jobs - len(in_study), len(rows) - len(in_study), failures)


def plan_text(study: Study, store="data", *, retry_failed: bool = False,
              sample: int = 5) -> str:
    """What ``run --dry-run`` prints: the grid, what the store holds, a sample of jobs."""
    from .study import study_summary

    st = study_status(study, store)
    to_run = st.pending + (st.failed if retry_failed else 0)
    lines = [study_summary(study),
             f"store {st.store}/{study.name}: {st.ok} ok, {st.failed} failed, "
             f"{st.pending} pending → would run {to_run} jobs",
             f"sample of jobs ({min(sample, study.n_jobs)} of {study.n_jobs}):"]
    jobs = study.jobs
    picks = sorted({round(i * (len(jobs) - 1) / max(sample - 1, 1)) for i in range(sample)})
    for i in picks[:sample]:
        j = jobs[i]
        vals = job_axis_values(j)
        lines.append(f"  {j.key}  {j.label() if vals else ''}".rstrip())
    return "\n".join(lines)


# ---------------------------------------------------------------- a stand-in solver

def closed_form_solve(params: dict, warm: dict | None = None, *, cache: dict | None = None
                      ) -> dict:
    """A deterministic stand-in for the real solver, with the same contract.

    Not physics: the "skip-entry" ΔV is a fixed fraction of the pure plane change
    2V sin(Δi/2) at 130 km, nudged by the geometry, so results are checkable in closed
    form. For pipeline tests, demos (``--solver tradespace.runner:closed_form_solve``)
    and as a template for solver plugins.
    """
    from .constants import EARTH, INTERFACE_ALT_M

    if cache is not None:
        cache["jobs"] = cache.get("jobs", 0) + 1
    di = params.get("delta_i_target_deg")
    if di is None:
        di = abs(params["heading_target_deg"])
    v130 = math.sqrt(EARTH.mu / (EARTH.radius + INTERFACE_ALT_M))
    vpark = math.sqrt(EARTH.mu / (EARTH.radius + 1e3 * params["parking_alt_km"]))
    dv_pc = 2 * v130 * math.sin(math.radians(di) / 2)
    dv_pc_park = 2 * vpark * math.sin(math.radians(di) / 2)
    fraction = 0.6 + 0.01 * (params["n_arms"] - 8) ** 2 / 8 + 0.02 * abs(
        params["arm_length_m"] - 4.52)
    dv = fraction * dv_pc
    n = params["n_intervals"] + 1
    t = np.linspace(0.0, 400.0, n)
    traj = {"node": np.arange(n), "t_s": t, "alt_m": 130e3 - 60e3 * np.sin(np.pi * t / 400),
            "lon_deg": t / 20, "lat_deg": di * t / 400, "speed_mps": np.full(n, 7800.0),
            "fpa_deg": np.cos(np.pi * t / 400), "heading_deg": di * t / 400,
            "alpha_deg": np.append(np.full(n - 1, 9.0), np.nan),
            "bank_deg": np.append(np.full(n - 1, 90.0), np.nan),
            "q_kpa": np.full(n, 10.0), "heat_w_cm2": np.full(n, 100.0),
            "g_load": np.full(n, 2.0)}
    for j in range(1, params["n_arms"] + 1):
        traj[f"arm{j}_deg"] = np.append(np.full(n - 1, 70.0 if j % 4 in (1, 3) else 18.0),
                                        np.nan)
    run = dict(status="ok", solver_status="Solve_Succeeded", iterations=8 if warm else 30,
               solve_s=0.0, build_s=0.0, message="closed-form stand-in",
               delta_i_deg=float(di), heading_f_deg=float(di), dv_deorbit_mps=dv / 2,
               dv_recirc_mps=dv / 2, dv_total_mps=dv, dv_plane_change_mps=dv_pc,
               dv_plane_change_parking_mps=dv_pc_park, savings_pct=100 * (1 - dv / dv_pc),
               savings_parking_pct=100 * (1 - dv / dv_pc_park), dv_mission_mps=dv * 1.1,
               savings_mission_pct=100 * (1 - 1.1 * dv / dv_pc_park), max_q_kpa=10.0,
               max_g=2.0, peak_heat_w_cm2=100.0, heat_load_kj_cm2=20.0, duration_s=400.0,
               min_alt_km=70.0, mid_alt_km=70.0, reint_max_defect=0.0, reint_end_error=0.0)
    return {"run": run, "trajectory": traj, "warm": {"delta_i_deg": np.array([di])}}


def _closed_form_warm(traj_df) -> dict:
    return {"delta_i_deg": np.array([float(traj_df["heading_deg"].iloc[-1])])}


closed_form_solve.warm_from_trajectory = _closed_form_warm
