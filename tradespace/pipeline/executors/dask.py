"""Run a study's jobs on a Dask cluster (``tradespace run … --executor dask``).

:class:`DaskExecutor` implements the :class:`~tradespace.pipeline.executors.base.Executor`
interface on ``dask.distributed``, so :func:`tradespace.pipeline.run.run_study` works
unchanged: its :class:`~tradespace.pipeline.scheduler.Scheduler` still decides which job
runs next and from which solved neighbour it starts warm (the neighbour's warm dict
travels inside the :class:`~tradespace.pipeline.tasks.Task`), and the client process is
the store's only writer. Workers only compute and send an
:class:`~tradespace.pipeline.tasks.Outcome` back. Dask itself is imported only when the
executor starts.

* **Cluster.** With an address (``--scheduler tcp://HOST:PORT``, or Dask's own
  ``DASK_SCHEDULER_ADDRESS`` / ``scheduler-address`` config) it connects to a running
  scheduler; without, it starts a :class:`distributed.LocalCluster` sized to the machine:
  one worker process per core, one thread each (so no CasADi object is shared between
  threads, and BLAS/OpenMP get one thread per worker through Dask's
  ``distributed.nanny.pre-spawn-environ``), with lighter polling than Dask's defaults
  (:data:`LOCAL_CLUSTER_CONFIG`).
* **Jobs.** One ``client.submit(..., pure=False)`` per task, under a key unique to this
  run. The runner fills the free worker threads (:meth:`DaskExecutor.capacity`; a cold
  start only goes to a free thread, otherwise jobs would be started cold that could
  have started warm from a neighbour solved a moment later), then queues up to
  ``queue_ahead`` more tasks, warm-startable ones only (:meth:`DaskExecutor.queue_room`),
  so that the Dask scheduler sees pending work: ``cluster.adapt()`` only grows a cluster
  whose scheduler has tasks waiting. A done-callback queues each finished future;
  ``wait`` returns their outcomes.
* **Solver cache.** Each worker thread resolves the solver once and keeps one ``cache``
  dict across all its jobs (module-level thread-local state of the worker process;
  with one thread per worker, that is one cache per worker).
* **Fault tolerance, exactly once.** A worker lost mid-job (killed, node gone) is
  handled by Dask: the scheduler re-runs the task on another worker (up to
  ``distributed.scheduler.allowed-failures`` times, default 3, then ``KilledWorker``,
  recorded as a ``crashed`` row). However often a task ran, its future resolves once;
  the executor maps each future to its task and forgets it when it delivers its
  outcome (or when it is timed out and cancelled), so a late or repeated completion is
  ignored: the runner gets exactly one outcome per task, and writes one row per key.
* **Time limit.** Each job's solver gets ``max_wall_s`` (it stops itself). The hard
  limit (``max_wall_s`` + margin, :attr:`Task.time_limit_s`) is measured from the
  moment the task starts on a worker (workers send a start event; a task re-run after
  a worker loss restarts its clock). A task over it is cancelled, recorded as a
  ``timeout`` row, and its worker process is SIGKILLed by its nanny, which starts a
  fresh one (a worker without a nanny kills itself), since a thread stuck in compiled
  code cannot be interrupted.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import math
import os
import queue
import secrets
import signal
import threading
import time
import warnings
from dataclasses import dataclass
from typing import Any

from ..rows import code_version
from ..tasks import Outcome, RunnerError, SolveFn, Task, execute_task, resolve_solver, solver_spec
from .base import Executor
from .local import default_workers

#: What Dask's timeouts raise (distinct classes before Python 3.11).
_TIMEOUTS = (TimeoutError, asyncio.TimeoutError)

# ---------------------------------------------------------------- worker side

_LOCAL = threading.local()


def _solver_state(solver_id: str, solver) -> tuple:
    """This thread's (solve, warm_loader) and solver cache, built on first use."""
    state = getattr(_LOCAL, "state", None)
    if state is None or state[0] != solver_id:
        fns = resolve_solver(solver)   # RunnerError if it cannot be loaded: stops the run
        state = _LOCAL.state = (solver_id, fns, {})
    return state


#: Event topic of task starts (one for all runs: the scheduler keeps a bounded log per
#: topic); each message carries its run's token.
START_TOPIC = "tradespace-task-start"


def run_task(task: Task, solver_id: str, solver, topic: str | None = None,
             run: str = "") -> Outcome:
    """The function a Dask worker runs for one task.

    Reports the start (event ``topic``, for the client's time-limit clock), then solves
    with this thread's solver and cache. Never raises for the job's own failures.
    """
    if topic:
        with contextlib.suppress(Exception):
            from distributed import get_worker

            get_worker().log_event(topic, {"task_id": task.task_id, "run": run})
    _, (solve, loader), cache = _solver_state(solver_id, solver)
    return execute_task(task, solve, loader, cache)


def _probe_solver(solver) -> str:
    """Run on each worker at start-up: load the solver (imports warm up); the worker's
    code version, or an error message starting with "error:"."""
    try:
        resolve_solver(solver)
    except BaseException as exc:
        return f"error: {exc}"
    return code_version()


def _kill_worker_process(dask_worker=None) -> int:
    """Run on a nanny: SIGKILL its worker process (the nanny then starts a new one)."""
    pid = dask_worker.process.process.pid
    os.kill(pid, signal.SIGKILL)
    return pid


def _exit_soon() -> None:  # pragma: no cover - runs in a worker that then dies
    threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGKILL)).start()


# ---------------------------------------------------------------- client side

#: Dask settings of the LocalCluster this executor starts (its scheduler, nannies and
#: workers). Dask's defaults poll often (event-loop ticks every 20 ms, a statistical
#: profiler every 10 ms, memory and system monitors): an idle 2-worker cluster used
#: ~11 % of a core here, ~2 % with these; with every core solving, paper_case1 took
#: 1.17× the local pool's wall time with the defaults, 1.03× with these. Settings the
#: user changed (``dask.config.set``, config files, DASK_* variables) are kept.
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}

@dataclass
class _Job:
    task: Task
    future: Any
    deadline: float                 # monotonic; provisional until the task starts
    started: float | None = None    # monotonic time of the last start event
    worker: str | None = None       # address of the worker that last started it
    starts: int = 0                 # start events (>1: re-run after a worker loss)
    resubmits: int = 0


def _solver_id(solver) -> str:
    if callable(solver):
        return f"{getattr(solver, '__module__', '?')}:{getattr(solver, '__qualname__', '?')}"
    return str(solver)


class DaskExecutor(Executor):
    """Runs tasks on a Dask cluster.

    solver : solve function or "module:function" (default: ``TRADESPACE_SOLVER`` or
        :data:`~tradespace.pipeline.tasks.DEFAULT_SOLVER`). Workers must be able to import it
        (and ``tradespace``).
    n_workers : without ``address``, the LocalCluster's worker processes (default: all
        cores); with ``address``, at most this many jobs at once (default: as many as
        the cluster has worker threads).
    address : ``"tcp://HOST:PORT"`` of a running scheduler, a cluster object (e.g.
        ``dask_jobqueue.SLURMCluster``; not closed here) or a ``distributed.Client``
        (used as is, not closed); None: Dask's ``scheduler-address`` config, else a new
        LocalCluster.
    cluster_kwargs : extra keyword arguments of the LocalCluster.
    queue_ahead : how many warm-startable tasks may wait on the Dask scheduler beyond
        the tasks its worker threads are running; None (default): ``max(2 × threads,``
        :attr:`min_queue_ahead` ``)``, re-read as workers join or leave; 0: none (a
        task is submitted only when a thread is free). With ``n_workers`` and an
        ``address``, the tasks in flight, queued ones included, never exceed
        ``n_workers``.
    """

    name = "dask"
    #: Seconds to wait for the scheduler / the first worker, and without any worker.
    startup_timeout_s = 120.0
    #: Seconds between refreshes of the cluster's thread count.
    refresh_s = 0.5
    #: A task whose future Dask cancels by itself (not via this executor) is submitted
    #: again this many times before it becomes a ``crashed`` outcome.
    max_resubmits = 2
    #: The smallest queue ahead of the worker threads when ``queue_ahead`` is None.
    min_queue_ahead = 8

    def __init__(self, solver: str | SolveFn | None = None, n_workers: int | None = None,
                 address: Any = None, *, cluster_kwargs: dict | None = None,
                 startup_timeout_s: float | None = None, queue_ahead: int | None = None,
                 **_ignored):
        self.solver = solver_spec(solver)
        self._solver_id = _solver_id(self.solver)
        self._requested = int(n_workers) if n_workers else None
        self.address = address
        self.cluster_kwargs = dict(cluster_kwargs or {})
        if queue_ahead is not None and int(queue_ahead) < 0:
            raise ValueError(f"queue_ahead must be >= 0 or None, not {queue_ahead!r}")
        self.queue_ahead = None if queue_ahead is None else int(queue_ahead)
        if startup_timeout_s is not None:
            self.startup_timeout_s = float(startup_timeout_s)
        self.n_workers = self._requested or 1
        self.client = None
        self.cluster = None
        self.dashboard_link: str | None = None
        self._own_client = self._own_cluster = False
        self._token = secrets.token_hex(4)
        self._topic = START_TOPIC
        self._jobs: dict[int, _Job] = {}
        self._by_key: dict[str, int] = {}
        self._done: queue.Queue = queue.Queue()
        self._out: list[Outcome] = []
        self._lock = threading.Lock()
        self._events_seen = False
        self._threads_cache = (0, -math.inf)
        self._no_workers_since: float | None = None
        self._cap: int | None = None
        self._recycling: list[threading.Thread] = []
        self._release: list = []
        #: counts of what happened: submitted, queued_ahead (submitted while every
        #: worker thread had a task), reruns (re-executions after a lost worker),
        #: timeouts, crashed, resubmitted, results_lost, and max_in_flight
        self.stats: dict[str, int] = dict(submitted=0, queued_ahead=0, reruns=0,
                                          timeouts=0, crashed=0, resubmitted=0,
                                          results_lost=0, max_in_flight=0)

    # ------------------------------------------------------------ lifecycle

    def start(self) -> None:
        if self.client is not None:
            return
        try:
            import dask
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - dask is a dependency
            raise RunnerError(f"the dask executor needs dask[distributed] ({exc})") from None
        address = self.address
        if address is None:
            address = dask.config.get("scheduler-address", None)
        try:
            if address is None:
                self._start_local_cluster()
            elif isinstance(address, Client):
                self.client = address
                self._cap = self._requested
            else:
                self._connect(address)
        except (OSError, ValueError, *_TIMEOUTS) as exc:
            self.close(cancel=True)
            raise RunnerError(f"cannot connect to the Dask scheduler at {address}: "
                              f"{type(exc).__name__}: {exc}") from None
        except Exception:
            self.close(cancel=True)
            raise
        self._wait_for_first_worker()
        self.dashboard_link = getattr(self.client, "dashboard_link", None) if (
            self._own_cluster and _has_bokeh()) else None
        self.client.subscribe_topic(self._topic, self._on_start)
        self._probe()
        info = self.client.scheduler_info(n_workers=0)
        self.n_workers = int(info.get("n_workers", 0)) or 1

    def _start_local_cluster(self) -> None:
        """A LocalCluster of single-threaded worker processes, and a client of it."""
        import dask
        from distributed import Client, LocalCluster

        n = self._requested or default_workers()
        kwargs = dict(n_workers=n, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR)
        kwargs.update(self.cluster_kwargs)
        with dask.config.set(_unset(LOCAL_CLUSTER_CONFIG)):
            self.cluster = LocalCluster(**kwargs)
        self._own_cluster = True
        self.client = Client(self.cluster, set_as_default=False)
        self._own_client = True
        self._cap = None

    def _connect(self, address: Any) -> None:
        """A client of a running scheduler (an address or a cluster object)."""
        from distributed import Client

        target = getattr(address, "scheduler_address", address)
        self.client = Client(target, set_as_default=False, timeout=self.startup_timeout_s)
        self._own_client = True
        self._cap = self._requested

    def _wait_for_first_worker(self) -> None:
        try:
            self.client.wait_for_workers(1, timeout=self.startup_timeout_s)
        except (OSError, *_TIMEOUTS) as exc:
            self.close(cancel=True)
            raise RunnerError(f"no Dask worker joined the scheduler at "
                              f"{self.client.scheduler.address} within "
                              f"{self.startup_timeout_s:g} s ({exc})") from None

    def _probe(self) -> None:
        """Load the solver on every current worker: stop early if it cannot be loaded,
        warn if a worker runs another version of the code than this process."""
        try:
            versions = self.client.run(_probe_solver, self.solver, on_error="return")
        except Exception as exc:  # pragma: no cover - e.g. a worker left meanwhile
            warnings.warn(f"could not probe the Dask workers: {exc}", RuntimeWarning,
                          stacklevel=3)
            return
        errors = {w: v for w, v in versions.items()
                  if isinstance(v, BaseException) or str(v).startswith("error:")}
        if errors:
            worker, err = next(iter(errors.items()))
            self.close(cancel=True)
            raise RunnerError(f"cannot load the solver on Dask worker {worker}: "
                              f"{str(err).removeprefix('error: ')}")
        if not self._own_cluster:
            mine = code_version()
            other = sorted({str(v) for v in versions.values() if v != mine})
            if other:
                warnings.warn(f"Dask workers run tradespace {', '.join(other)}, this "
                              f"process {mine}: rows record {mine}", RuntimeWarning,
                              stacklevel=3)

    def close(self, cancel: bool = False) -> None:
        client = self.client
        for t in self._recycling:    # let a worker replacement finish first
            t.join(10.0)
        self._recycling.clear()
        if client is not None:
            futures = [j.future for j in self._jobs.values() if j.future is not None]
            if futures:
                with contextlib.suppress(Exception):
                    client.cancel(futures, reason="tradespace run closed")
            with contextlib.suppress(Exception):
                client.unsubscribe_topic(self._topic)
            if self._own_client:
                with contextlib.suppress(Exception):
                    client.close(timeout=10)
        if self.cluster is not None and self._own_cluster:
            with contextlib.suppress(Exception):
                self.cluster.close(timeout=10)
        self._jobs.clear()
        self._by_key.clear()
        self._release.clear()
        self.client = self.cluster = None

    # ------------------------------------------------------------ interface

    def _threads(self, fresh: bool = False) -> int:
        n, t = self._threads_cache
        now = time.monotonic()
        if fresh or now - t > self.refresh_s:
            info = self.client.scheduler_info(n_workers=0)
            n = int(info.get("total_threads", 0))
            self.n_workers = max(self.n_workers, int(info.get("n_workers", 0)))
            self._threads_cache = (n, now)
        return n

    def capacity(self) -> int:
        """Free worker threads: tasks that would start at once (warm or cold)."""
        threads = self._threads()
        if threads == 0 and not self._jobs:
            try:   # every worker left between jobs: wait for one to (re)join
                self.client.wait_for_workers(1, timeout=self.startup_timeout_s)
            except (OSError, *_TIMEOUTS):
                raise RunnerError(f"the Dask cluster has had no worker for "
                                  f"{self.startup_timeout_s:g} s") from None
            threads = self._threads(fresh=True)
        if self._cap is not None:
            threads = min(threads, self._cap)
        return max(0, threads - len(self._jobs))

    def queue_limit(self, threads: int | None = None) -> int:
        """Tasks that may wait on the scheduler beyond the ``threads`` running ones."""
        if self.queue_ahead is not None:
            return self.queue_ahead
        threads = self._threads() if threads is None else threads
        return max(2 * threads, self.min_queue_ahead)

    def queue_room(self) -> int:
        """How many more tasks may be queued now, beyond :meth:`capacity`."""
        if self.client is None:
            return 0
        threads = self._threads()
        if threads == 0:    # no worker (yet): capacity() waits for one
            return 0
        limit = threads + self.queue_limit(threads)
        if self._cap is not None:
            limit = min(limit, self._cap)
        return max(0, limit - len(self._jobs))

    def running(self) -> int:
        return len(self._jobs) + len(self._out)

    def submit(self, task: Task, _job: _Job | None = None) -> None:
        if self.client is None:
            self.start()
        key = f"tradespace-solve-{task.key[:16]}-{task.task_id}-{self._token}"
        job = _job or _Job(task, None, math.inf)
        if _job is not None:   # a resubmission gets a fresh key
            key += f"-r{job.resubmits}"
        with self._lock:   # registered first: its start event may arrive at once
            job.started = job.worker = None
            job.deadline = time.monotonic() + task.time_limit_s
            self._jobs[task.task_id] = job
        fut = self.client.submit(run_task, task, self._solver_id, self.solver, self._topic,
                                 self._token, key=key, pure=False)
        with self._lock:
            job.future = fut
            self._by_key[fut.key] = task.task_id
            in_flight = len(self._jobs)
        self.stats["submitted"] += 1
        if in_flight > self._threads_cache[0]:
            self.stats["queued_ahead"] += 1
        self.stats["max_in_flight"] = max(self.stats["max_in_flight"], in_flight)
        fut.add_done_callback(self._done.put)
        # finished futures are released (dropped) only now: their release message
        # would otherwise hold this submission back in the client's batched stream
        self._release.clear()

    def wait(self, timeout: float | None = None) -> list[Outcome]:
        if not self._out:
            self._collect(timeout)
        out, self._out = self._out, []
        return out

    # ------------------------------------------------------------ internals

    def _on_start(self, event) -> None:
        """Start event of a task (runs on the client's event loop thread)."""
        _, msg = event
        if msg.get("run") != self._token:   # another run on the same cluster
            return
        with self._lock:
            self._events_seen = True
            job = self._jobs.get(msg.get("task_id"))
            if job is None:
                return
            job.starts += 1
            if job.starts > 1:
                self.stats["reruns"] += 1
            job.started = time.monotonic()
            job.worker = msg.get("worker")
            job.deadline = job.started + job.task.time_limit_s

    def _collect(self, timeout: float | None) -> None:
        if not self._jobs:
            if timeout:
                time.sleep(min(timeout, 0.01))
            return
        end = time.monotonic() + (timeout if timeout is not None else math.inf)
        while True:
            now = time.monotonic()
            with self._lock:
                next_deadline = min((j.deadline for j in self._jobs.values()),
                                    default=math.inf)
            t = max(0.0, min(end, next_deadline, now + 5.0) - now)
            try:
                fut = self._done.get(timeout=t)
            except queue.Empty:
                fut = None
            while fut is not None:
                self._finish(fut)
                try:
                    fut = self._done.get_nowait()
                except queue.Empty:
                    fut = None
            self._check_deadlines()
            self._check_workers()
            if self._out or time.monotonic() >= end or not self._jobs:
                return

    def _finish(self, fut) -> None:
        """A future is done: queue its task's outcome (at most once per task)."""
        with self._lock:
            tid = self._by_key.pop(fut.key, None)
            job = self._jobs.pop(tid, None) if tid is not None else None
        if job is None:      # timed out and cancelled before, or already delivered
            return
        self._release.append(fut)
        status = fut.status
        if status == "finished":
            self._finished(job, fut)
        elif status == "error":
            self._errored(job, fut.exception())
        else:   # "cancelled" (or "lost") by Dask itself, not by this executor
            self._cancelled(job, status)

    def _finished(self, job: _Job, fut) -> None:
        task = job.task
        try:
            out = fut.result(timeout=30)
        except _TIMEOUTS:
            # its worker died after finishing, before we fetched the result: Dask
            # recomputes it; wait for that completion instead
            self.stats["results_lost"] += 1
            with self._lock:
                self._jobs[task.task_id] = job
                self._by_key[fut.key] = task.task_id
            fut.add_done_callback(self._done.put)
            return
        except Exception as exc:   # e.g. a result that cannot be deserialised here
            out = self._failed(job, "exception",
                               f"result could not be received: {type(exc).__name__}: {exc}")
        self._out.append(out)

    def _errored(self, job: _Job, exc: BaseException) -> None:
        if isinstance(exc, RunnerError):
            raise RunnerError(f"{exc} (on Dask worker {job.worker or '?'})")
        try:
            from distributed import KilledWorker
        except ImportError:  # pragma: no cover
            KilledWorker = ()   # noqa: N806
        if isinstance(exc, KilledWorker):
            self.stats["crashed"] += 1
            self._out.append(self._failed(
                job, "crashed", "worker processes died running this job "
                f"(KilledWorker: {str(exc).split('. ')[0]})"))
        else:
            self._out.append(self._failed(job, "exception",
                                          f"Dask task failed: {type(exc).__name__}: {exc}"))

    def _cancelled(self, job: _Job, status: str) -> None:
        if self.client is None or self.client.status != "running":
            raise RunnerError("lost the connection to the Dask scheduler; finished "
                              "results are stored: run again to resume")
        if job.resubmits < self.max_resubmits:
            job.resubmits += 1
            self.stats["resubmitted"] += 1
            self.submit(job.task, _job=job)
        else:
            self.stats["crashed"] += 1
            self._out.append(self._failed(job, "crashed",
                                          f"Dask cancelled this job {job.resubmits + 1} "
                                          f"times ({status})"))

    def _failed(self, job: _Job, kind: str, message: str) -> Outcome:
        task = job.task
        now = time.time()
        started = now - (time.monotonic() - job.started) if job.started else now
        return Outcome(task.task_id, task.key, kind, None, message, started, now,
                       job.worker or "dask", task.warm_from, task.has_warm)

    def _check_deadlines(self) -> None:
        now = time.monotonic()
        with self._lock:
            late = [j for j in self._jobs.values() if now > j.deadline]
        for job in late:
            if job.started is None and self._events_seen:
                job.deadline = now + job.task.time_limit_s   # queued, not started yet
                continue
            if job.future is None or job.future.done():   # done just in time: its
                job.deadline = now + 1.0                     # callback is queued
                continue
            with self._lock:
                self._jobs.pop(job.task.task_id, None)
                self._by_key.pop(job.future.key, None)
            with contextlib.suppress(Exception):
                job.future.cancel(reason="tradespace: hard time limit")
            self.stats["timeouts"] += 1
            where = (f"; its worker {job.worker} killed (a nanny replaces it)"
                     if job.worker else "")
            self._out.append(self._failed(
                job, "timeout", f"exceeded the hard time limit of "
                f"{job.task.time_limit_s:g} s (solver limit + margin); task cancelled"
                + where))
            if job.worker:
                self._recycle(job.worker)

    def _recycle(self, worker: str) -> None:
        """Replace a worker stuck in a job, in the background (a stuck thread cannot be
        interrupted): its nanny SIGKILLs the worker process and starts a new one; a
        worker without a nanny kills itself (and is not replaced)."""
        client = self.client

        def kill():
            try:
                res = client.run(_kill_worker_process, workers=[worker], nanny=True,
                                 on_error="return")
                if all(isinstance(v, int) for v in res.values()) and res:
                    return
            except Exception:
                pass
            with contextlib.suppress(Exception):
                client.run(_exit_soon, workers=[worker], on_error="ignore")

        t = threading.Thread(target=kill, daemon=True, name="tradespace-recycle")
        t.start()
        self._recycling.append(t)

    def _check_workers(self) -> None:
        if self._threads() > 0:
            self._no_workers_since = None
            return
        now = time.monotonic()
        if self._no_workers_since is None:
            self._no_workers_since = now
        elif now - self._no_workers_since > self.startup_timeout_s:
            raise RunnerError(f"the Dask cluster has had no worker for "
                              f"{self.startup_timeout_s:g} s; finished results are "
                              "stored: run again to resume")


def _unset(settings: dict) -> dict:
    """The settings whose value the user has not changed from Dask's default."""
    import dask
    import dask.config

    out = {}
    for key, value in settings.items():
        current = dask.config.get(key, None)
        default = dask.config.get(key, None, config=_defaults())
        if current == default:
            out[key] = value
    return out


@functools.lru_cache(maxsize=1)
def _defaults() -> dict:
    """Dask's configuration defaults (without the user's files and environment)."""
    import dask.config

    merged: dict = {}
    for d in dask.config.defaults:
        dask.config.update(merged, d)
    return merged


def _has_bokeh() -> bool:
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None
