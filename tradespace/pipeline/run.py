"""Run a study: schedule its jobs with nearest-design warm starts, execute, store them.

:func:`run_study` ties the pieces to the store: it skips keys already done
(``retry_failed`` re-runs the failures), asks the
:class:`~tradespace.pipeline.scheduler.Scheduler` what to run next, submits tasks to an
executor (:mod:`tradespace.pipeline.executors`), writes each result durably as soon as
it arrives (:func:`~tradespace.pipeline.rows.build_row`), shows progress, then runs the
checks after the sweep (:mod:`tradespace.pipeline.safeguards`: rows re-solved from better
nested solutions, every row graded in ``quality``) and returns a :class:`RunSummary`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..study import Study
from ..study.keytable import KeyTable
from .eta import RemainingTime
from .executors.base import Executor
from .executors.choose import executor_for, kill_margin
from .montecarlo import run_samples
from .progress import Progress, make_progress
from .rows import build_row
from .safeguards import safeguard_study
from .scheduler import DONE_FAILED, DONE_OK, WAIT_WARM, Scheduler
from .tasks import Outcome, RunnerError, SolveFn, Task


def proven_infeasible(out: Outcome) -> bool:
    """Whether a finished attempt failed with its target proven unreachable (its
    message starts with :data:`~tradespace.store.schema.INFEASIBLE_PREFIX`)."""
    from ..store.schema import INFEASIBLE_PREFIX

    if out.kind != "done" or out.result is None or out.ok:
        return False
    return str(out.result.run.get("message") or "").startswith(INFEASIBLE_PREFIX)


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
    #: what the checks after the sweep did (:mod:`tradespace.pipeline.safeguards`)
    checks: str = ""
    #: the Monte Carlo of a study with [dispersions] (a montecarlo.SampleSummary)
    samples: Any = None

    @property
    def resolved(self) -> int:
        """Jobs with a stored row: before this run or from it."""
        return self.already_ok + self.already_failed + self.ok + self.failed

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
        if self.checks:
            lines.append(self.checks)
        if self.pending:
            lines.append(f"  pending: {self.pending}"
                         + ("  (interrupted: run again to resume)" if self.interrupted
                            else ""))
        for key, label, msg in self.failures[:10]:
            lines.append(f"  failed {key} {label}: {msg}")
        if len(self.failures) > 10:
            lines.append(f"  … and {len(self.failures) - 10} more (tradespace status)")
        if self.samples is not None:
            lines.append(self.samples.format())
        return "\n".join(lines)


def run_study(study: Study, store="data", *, executor: str | Executor = "local",
              n_workers: int | None = None, retry_failed: bool = False,
              solver: str | SolveFn | None = None, progress: Progress | str | bool = False,
              kill_margin_s: float | None = None,
              executor_options: dict | None = None,
              sample_solver: str | SolveFn | None = None) -> RunSummary:
    """Run the study's jobs that are not stored yet and store each result.

    store : a :class:`tradespace.store.Store` or its directory.
    executor : "serial", "local", "dask" (a local Dask cluster; see
        :mod:`tradespace.pipeline.executors.dask`), another registered name (see
        :func:`~tradespace.pipeline.executors.base.register_executor`) or an
        :class:`~tradespace.pipeline.executors.base.Executor` instance.
    n_workers : workers of the local / dask executor (default: all cores; never more
        than jobs).
    retry_failed : also re-run keys whose stored row failed (old rows go to history/).
    solver : solve function or "module:function" (default: tradespace.pipeline.jobsolve.solve_job).
    kill_margin_s : hard-kill margin over each job's max_wall_s (default
        :func:`kill_margin`).
    executor_options : keywords for the executor made by name (e.g. the dask
        executor's ``address`` and ``queue_ahead``).
    sample_solver : the flight of one Monte Carlo sample, for a study with
        ``[dispersions]`` (default :data:`~tradespace.pipeline.montecarlo.SAMPLE_SOLVER`):
        once the runs are done, the samples of every ok run not stored yet fly on the
        same executor (:func:`~tradespace.pipeline.montecarlo.run_samples`).

    Ctrl-C (KeyboardInterrupt) stops the run cleanly, also before the first job
    started: finished results are kept and the summary (``interrupted``) says what is
    pending. Raises :class:`~tradespace.pipeline.tasks.RunnerError` or
    :class:`tradespace.store.StoreError` for problems that stop the whole run.
    """
    from ..store import Store
    from ..store.designs import include_refined

    store = store if isinstance(store, Store) else Store(store)
    store.check_writable_root()
    study = include_refined(study, store)   # the designs `tradespace refine` added
    t0 = time.monotonic()
    summary = RunSummary(study.name, str(store.root), study.n_jobs)
    reporter = progress if isinstance(progress, Progress) else make_progress(progress)
    try:
        _run(study, store, summary, reporter, executor=executor, n_workers=n_workers,
             retry_failed=retry_failed, solver=solver, kill_margin_s=kill_margin_s,
             executor_options=executor_options or {})
    except KeyboardInterrupt:   # before the executor ran (it handles its own)
        summary.interrupted = True
        summary.pending = summary.n_jobs - summary.resolved
    if study.montecarlo is not None and not summary.interrupted:
        summary.samples = run_samples(study, store, executor=executor, n_workers=n_workers,
                                      solver=sample_solver, progress=reporter,
                                      executor_options=executor_options,
                                      kill_margin_s=kill_margin_s)
        summary.interrupted = summary.samples.interrupted
    summary.wall_s = time.monotonic() - t0
    return summary


def _run(study: Study, store, summary: RunSummary, reporter: Progress, *, executor,
         n_workers, retry_failed, solver, kill_margin_s, executor_options) -> None:
    """The body of :func:`run_study`: skip what is stored, schedule and execute the
    rest, counting everything in ``summary``."""
    keys = KeyTable.of_study(study)     # keys only: each job is built when it starts
    if _all_stored(store, study.name, keys, retry_failed, summary):
        return
    with store.open(study.name, n_arm_columns=study.max_n_arms) as writer:
        stored, walls = _stored_status(keys, writer, summary, retry_failed)
        todo = np.flatnonzero(stored == _NOT_STORED)
        summary.pending = len(todo)
        if len(todo):
            sched = Scheduler(study, todo, np.flatnonzero(stored == _OK), keys=keys)
            del keys
            exe = executor_for(executor, solver, n_workers, len(todo), executor_options)
            del todo
            state = _RunState(study, store, writer, sched, summary, kill_margin_s)
            state.eta = _remaining_time(study, sched, stored, walls, exe.n_workers,
                                        state.job)
            del stored, walls
            _execute(exe, state, reporter)
            if not summary.interrupted:
                _checks(study, writer, solver, sched, summary)


def _checks(study: Study, writer, solver, sched: Scheduler, summary: RunSummary) -> None:
    """The checks after the sweep (:func:`~tradespace.pipeline.safeguards.safeguard_study`),
    counted in ``summary``: a failed row a nested solution mended is ok now."""
    checks = safeguard_study(study, writer, solver, sched.distance)
    summary.checks = checks.format()
    fixed = set(checks.recovered)
    this_run = fixed & {f[0] for f in summary.failures}
    summary.ok += len(this_run)
    summary.failed -= len(this_run)
    summary.already_ok += len(fixed - this_run)
    summary.already_failed -= len(fixed - this_run)
    summary.failures = [f for f in summary.failures if f[0] not in fixed]


#: A job's stored status in the arrays of :func:`_stored_rows`.
_NOT_STORED, _OK, _FAILED = 0, 1, 2


def _stored_rows(table, keys: KeyTable, walls: bool = False
                 ) -> tuple[np.ndarray, np.ndarray | None]:
    """The stored status of each job of ``keys`` (:data:`_NOT_STORED`, :data:`_OK` or
    :data:`_FAILED`; the last row of a key wins) from a runs table of ``key`` and
    ``status`` columns, and with ``walls`` each job's stored ``wall_s`` (NaN: none). The
    table is read a batch at a time: no Python object per stored row stays."""
    import pyarrow as pa
    import pyarrow.compute as pc

    status = np.zeros(len(keys), dtype=np.uint8)
    wall = np.full(len(keys), np.nan) if walls else None
    for batch in table.to_batches(max_chunksize=1 << 16):
        idx = keys.indices_of(batch.column(0).to_pylist())
        mine = idx >= 0
        ok = pc.fill_null(pc.equal(batch.column(1).cast(pa.string()), "ok"), False)
        status[idx[mine]] = np.where(ok.to_numpy(zero_copy_only=False)[mine], _OK, _FAILED)
        if walls:
            w = batch.column(2).to_numpy(zero_copy_only=False)
            wall[idx[mine]] = np.asarray(w[mine], dtype=float)
    return status, wall


def _count_stored(status: np.ndarray, summary: RunSummary) -> int:
    """Count the stored ok and failed jobs in ``summary``; the number stored."""
    summary.already_ok = int(np.count_nonzero(status == _OK))
    summary.already_failed = int(np.count_nonzero(status == _FAILED))
    return summary.already_ok + summary.already_failed


def _all_stored(store, study_name: str, keys: KeyTable, retry_failed: bool,
                summary: RunSummary) -> bool:
    """Whether every job of the study has a stored row (and no failure is to be re-run;
    ``keys``: the study's keys), counted in ``summary``. Such a run only reads: a
    read-only store, or one another process is writing, is fine (no lock, no repair)."""
    status, _ = _stored_rows(store.read_runs_table(study_name, ["key", "status"]), keys)
    if (status == _NOT_STORED).any() or (retry_failed and (status == _FAILED).any()):
        return False
    _count_stored(status, summary)
    return True


def _stored_status(keys: KeyTable, writer, summary: RunSummary,
                   retry_failed: bool) -> tuple[np.ndarray, np.ndarray]:
    """The stored status of each of the study's jobs (``keys``) and its stored wall
    time (:func:`_stored_rows`), without the failures to re-run, whose rows are moved to
    history first; counts them in ``summary``."""
    writer.flush()
    status, walls = _stored_rows(
        writer.store.read_runs_table(writer.study, ["key", "status", "wall_s"]), keys,
        walls=True)
    if retry_failed:
        again = np.flatnonzero(status == _FAILED)
        summary.retried_failed = writer.supersede(keys[i] for i in again.tolist())
        status[again] = _NOT_STORED
    _count_stored(status, summary)
    return status, walls


def _remaining_time(study: Study, sched: Scheduler, stored: np.ndarray,
                    walls: np.ndarray, n_workers: int, job) -> RemainingTime:
    """The run's :class:`~tradespace.pipeline.eta.RemainingTime`, told of the stored
    rows that stay (``stored``: each job's status, :func:`_stored_rows`) with their wall
    times (``walls``)."""
    eta = RemainingTime(study.n_jobs, sched.graph, lambda k: job(k).params, n_workers,
                        clock=lambda: time.time(), keys=sched.keys)
    for i in np.flatnonzero(stored).tolist():
        w = float(walls[i])
        eta.stored(sched.keys[i], bool(stored[i] == _OK), None if math.isnan(w) else w)
    return eta


def _execute(exe: Executor, state: _RunState, reporter: Progress) -> None:
    """Run the scheduled jobs on ``exe`` until every one is resolved or Ctrl-C
    (``summary.interrupted``, held failures recorded as they are); every finished job's
    row is written in either case, and ``summary`` says what is still pending."""
    summary, sched = state.summary, state.sched
    summary.executor, summary.n_workers = exe.name, exe.n_workers
    reporter.start(summary.n_jobs, summary.already_ok, summary.already_failed)
    try:
        with exe:
            summary.n_workers = exe.n_workers   # known once started (e.g. a cluster)
            _drive(exe, sched, state, reporter)
    except KeyboardInterrupt:
        summary.interrupted = True
        state.release(sched.drain())
    finally:
        state.flush()   # every finished job's row, also when interrupted
        _show(reporter, state, 0)
        reporter.stop()
        summary.pending = summary.n_jobs - summary.resolved


def _drive(exe: Executor, sched: Scheduler, state: _RunState, reporter: Progress) -> None:
    """Submit what the scheduler offers while the executor has room, hand each outcome
    to ``state``, until every job is resolved."""
    while sched.has_work():
        _submit(exe, sched, state)
        if exe.running() == 0 and exe.capacity() > 0:
            raise RunnerError("scheduler stalled with work left: "
                              f"{dict(sched.counts())}")  # pragma: no cover
        _show(reporter, state, exe.running())
        for out in exe.wait(timeout=0.5):
            state.handle(out)
        # the freed workers start their next jobs before the finished rows are written
        # (a row write is ~20 ms of fsyncs: longer than a warm solve's gap otherwise)
        _submit(exe, sched, state)
        state.flush()
    state.release(sched.drain())
    state.flush()
    # workers that joined during the run (e.g. an adaptive Dask cluster growing)
    state.summary.n_workers = max(state.summary.n_workers, exe.n_workers)


def _submit(exe: Executor, sched: Scheduler, state: _RunState) -> None:
    """Submit what the scheduler offers while the executor has free workers (a
    warm-startable job first, else a cold one), then warm-startable jobs only while the
    executor may queue tasks ahead of its workers (:meth:`Executor.queue_room`: 0 for
    the serial and local executors). Each task is built now, from seeds already solved,
    so a task queued ahead carries its seed's warm start like any other."""
    while exe.capacity() > 0 and sched.has_work():
        nxt = sched.next_task()
        if nxt is None:
            break
        exe.submit(state.task(*nxt))
    while exe.queue_room() > 0:
        nxt = sched.next_task(allow_cold=False)
        if nxt is None:
            break
        exe.submit(state.task(*nxt))


def _show(reporter: Progress, state: _RunState, running: int) -> None:
    s = state.summary
    reporter.update(s.already_ok + s.ok, s.already_failed + s.failed, running,
                    eta_s=state.eta.estimate() if state.eta is not None else None)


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
        #: the remaining-time estimate (set by the run once the executor is known)
        self.eta: RemainingTime | None = None
        #: final outcomes whose rows are not written yet (:meth:`flush`)
        self.pending: list[tuple[str, Outcome, int, str | None]] = []

    def job(self, key: str):
        """The job of ``key``, built from its grid index (no expanded grid needed)."""
        return self.study.job_at(self.sched.index[key])

    def task(self, key: str, seed: str | None) -> Task:
        job = self.job(key)
        warm = traj = None
        if seed is not None:
            warm = self.warm.get(seed)
            if warm is None:
                traj = self._stored_trajectory(seed)
        if seed is not None and warm is None and traj is None:
            self.sched.mark_cold(key)   # nothing to start from: a cold start
        limit = float(job.params["max_wall_s"])
        margin = self.kill_margin_s if self.kill_margin_s is not None else kill_margin(limit)
        self.next_id += 1
        if self.eta is not None:
            self.eta.started(key)
        return Task(self.next_id, key, dict(job.params), warm, traj,
                    seed if (warm is not None or traj is not None) else None, limit + margin,
                    self._extra_starts(key, seed))

    def _extra_starts(self, key: str, seed: str | None) -> tuple:
        """The solutions of the solved nested points of ``key``: warm dicts (a point
        that differs in the mode only with its ``mode``, so the strategy need not solve
        that mode again as a seed), or stored trajectories where the warm data was
        dropped; a point that differs in the mode only and failed as ``{"mode": …}``
        (its seed would fail again)."""
        out = []
        for k, by_mode in self.sched.nested(key):
            if by_mode and self.sched.state.get(k) == DONE_FAILED:
                out.append({"mode": self.job(k).params["mode"]})   # failed here: no seed
            if k not in self.sched.solved:
                continue
            w = self.warm.get(k)
            if w is not None:
                out.append(dict(w, mode=self.job(k).params["mode"]) if by_mode else w)
            elif k != seed and (t := self._stored_trajectory(k)) is not None:
                out.append(t)
        return tuple(out)

    def _stored_trajectory(self, key: str):
        """The trajectory of a solved ``key`` from the writer's unwritten batch or the
        store (a warm start whose in-memory warm data was dropped, e.g. on resume): one
        indexed row-group read, whatever the store's size."""
        try:
            df = self.writer.stored_trajectory(key)
        except Exception:
            return None
        if df is None or df.empty:
            return None
        n = self.job(key).params["n_arms"]
        drop = [c for c in df.columns if c.startswith("arm") and c.endswith("_deg")
                and int(c[3:-4]) > n]
        return df.drop(columns=drop + ["key"])

    def handle(self, out: Outcome) -> None:
        key = out.key
        kinds = self.sched.attempts[key]
        if kinds[-1] == "warm" and not out.warm_used:
            self.sched.mark_cold(key)  # no warm start could be built: a cold attempt
        # a failed solve may succeed from another start; a timeout or crash would cost
        # another time limit: straight to the cold retry
        # a target proven unreachable under the limits: no other start would reach it
        decision = self.sched.report(key, out.ok, fallback=out.kind == "done",
                                     final=proven_infeasible(out))
        if decision.action == "retry":
            fallback = self.sched.state.get(key) == WAIT_WARM
            then = "retried warm from the next nearest solved design" if fallback \
                else "retried cold"
            first = self.first_failure.get(key)
            reason = (f"warm start from {out.warm_from} failed ({out.reason}); {then}")
            self.first_failure[key] = f"{first}; {reason}" if first else reason
            if not fallback:
                self.summary.cold_retries += 1
        elif decision.action == "hold":
            self.first_failure[key] = f"cold start failed ({out.reason}); retried warm"
            self.held[key] = (out, self.first_failure[key])
        else:
            self.held.pop(key, None)
            self._record(key, out, len(kinds), self.first_failure.pop(key, None))
        if self.eta is not None:
            self.eta.attempt(key, out.finished - out.started, out.ok,
                             final=decision.action == "record")
        if out.ok and out.result.warm is not None:
            self.warm[key] = out.result.warm
        self.release(decision.release)
        self._forget_warm(key)

    def release(self, keys: Iterable[str]) -> None:
        for k in keys:
            out, _ = self.held.pop(k)
            self.first_failure.pop(k, None)
            self._record(k, out, len(self.sched.attempts[k]), None)
            if self.eta is not None:
                self.eta.finished(k, False, self.eta.spent.get(k))

    def _record(self, key: str, out: Outcome, attempts: int, reason: str | None) -> None:
        """Queue the job's final outcome; :meth:`flush` writes it."""
        self.pending.append((key, out, attempts, reason))

    def flush(self) -> None:
        """Write the rows of every queued final outcome (in the order they came)."""
        while self.pending:
            self._write(*self.pending.pop(0))
        self.writer.maybe_compact()   # writes the buffered batch when it is due (by time)

    def _write(self, key: str, out: Outcome, attempts: int, reason: str | None) -> None:
        job = self.job(key)  # the job itself: a large study is never expanded in full
        dist = (self.sched.distance(key, out.warm_from)
                if out.warm_used and out.warm_from in self.sched.index else None)
        row, traj = build_row(self.study, job, out, attempts=attempts, retry_reason=reason,
                              warm_distance=dist)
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
            s.failures.append((key, job.label(), row["message"]))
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
