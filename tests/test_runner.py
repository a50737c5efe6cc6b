"""The runner: scheduling with neighbour warm starts, failure handling (exceptions,
failed solves, crashes, time-outs), per-worker solver caches, resume and retry.

The solve functions below are deterministic stand-ins with the solver contract
(``solve(params, warm, *, cache)``); the local executor's worker processes import
them from this module by name.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tradespace.pipeline.executors.local import LocalExecutor
from tradespace.pipeline.run import run_study
from tradespace.pipeline.scheduler import DONE_FAILED, DONE_OK, Scheduler
from tradespace.pipeline.standin import closed_form_solve
from tradespace.pipeline.status import plan_text, study_status
from tradespace.pipeline.tasks import JobResult, RunnerError, Task, execute_task
from tradespace.store import Store
from tradespace.study import WARM_INCOMPATIBLE_AXES, GridNeighbours, loads_study


def study(grid: str, name: str = "t", solver: str = "max_wall_s = 1.0\n"):
    return loads_study(f'name = "{name}"\n[solver]\nn_intervals = 10\n{solver}[grid]\n{grid}',
                       f"{name}.toml")


CHAIN = "delta_i_target_deg = {start = 1, stop = 10, step = 1}\n"


def di(params) -> float:
    return params["delta_i_target_deg"]


# ---------------------------------------------------------------- stand-in solvers

def faulty_solve(params, warm=None, *, cache=None):
    """Δi 3 hangs, 5 kills its process, 7 raises, 9 fails to converge; others solve."""
    d = di(params)
    cache["n"] = cache.get("n", 0) + 1
    if d == 3:
        time.sleep(60)
    if d == 5:
        os._exit(7)
    if d == 7:
        raise ValueError("singular Jacobian")
    out = closed_form_solve(params, warm)
    if d == 9:
        out.run.update(status="failed", solver_status="Maximum_Iterations_Exceeded",
                          message="no convergence")
        out.warm = None
    out.run["message"] = f"pid={os.getpid()} n={cache['n']}"
    return out


def picky_solve(params, warm=None, *, cache=None):
    """Δi 4 fails whenever warm-started; Δi 1 fails cold (but solves warm)."""
    out = closed_form_solve(params, warm)
    if (di(params) == 4 and warm is not None) or (di(params) == 1 and warm is None):
        out.run.update(status="failed", solver_status="Infeasible_Problem_Detected")
    return out


picky_solve.warm_from_trajectory = closed_form_solve.warm_from_trajectory


CALLS: list = []


def recording_solve(params, warm=None, *, cache=None):
    CALLS.append((di(params), None if warm is None else dict(warm)))
    return closed_form_solve(params, warm)


def recording_warm_from_trajectory(df):
    return {"from_trajectory": float(df["heading_deg"].iloc[-1]), "nodes": len(df)}


recording_solve.warm_from_trajectory = recording_warm_from_trajectory

FAIL_BELOW = {"value": 0.0}


def flaky_solve(params, warm=None, *, cache=None):
    """Fails for Δi below FAIL_BELOW["value"] (a switch the tests flip)."""
    out = closed_form_solve(params, warm)
    if di(params) < FAIL_BELOW["value"]:
        out.run.update(status="failed", solver_status="Restoration_Failed")
    return out


flaky_solve.warm_from_trajectory = recording_warm_from_trajectory


def interrupting_solve(params, warm=None, *, cache=None):
    """Like Ctrl-C arriving during the solve of Δi 6."""
    if di(params) == 6:
        raise KeyboardInterrupt
    return closed_form_solve(params, warm)


def sleepy_serial_solve(params, warm=None, *, cache=None):
    if di(params) == 2:
        time.sleep(30)
    return closed_form_solve(params, warm)


# ---------------------------------------------------------------- scheduler (pure)

def _drive(sched: Scheduler, ok=lambda key, seed: True, slots: int = 1):
    """Run the scheduler to completion; returns the (key, seed) starts in order."""
    starts, running = [], []
    while sched.has_work():
        while len(running) < slots:
            nxt = sched.next_task()
            if nxt is None:
                break
            starts.append(nxt)
            running.append(nxt)
        key, seed = running.pop(0)
        sched.report(key, ok(key, seed))
    return starts


def test_first_cold_then_farthest_then_neighbours():
    s = study(CHAIN)
    keys = [j.key for j in s.jobs]
    sched = Scheduler(s, keys)
    assert sched.next_task() == (keys[0], None)          # lowest grid index first
    assert sched.next_task() == (keys[9], None)          # idle worker: far from running
    assert sched.next_task() == (keys[4], None)          # a third one: the middle
    sched = Scheduler(s, keys)
    sched.next_task()
    sched.report(keys[0], True)
    assert sched.next_task() == (keys[1], keys[0])       # warm from the solved neighbour


def test_every_warm_seed_is_a_solved_grid_neighbour():
    s = study("n_arms = [6, 8]\narm_length_m = [3, 4, 5]\ndelta_i_target_deg = [2, 4, 6, 8]\n")
    keys = [j.key for j in s.jobs]
    sched = Scheduler(s, keys)
    solved = set()
    warm_neighbours = GridNeighbours(s, WARM_INCOMPATIBLE_AXES)
    for key, seed in _drive(sched, slots=2):
        if seed is not None:
            assert seed in warm_neighbours[key] and seed in sched.solved
        solved.add(key)
    assert solved == set(keys)
    assert all(v == DONE_OK for v in sched.state.values())
    cold = [k for k, kinds in sched.attempts.items() if kinds == ["cold"]]
    assert 2 <= len(cold) <= 4  # one per arm count at least (no warm start across n_arms)


def test_resumed_scheduler_starts_warm_from_stored_neighbours():
    s = study(CHAIN)
    keys = [j.key for j in s.jobs]
    sched = Scheduler(s, keys[5:], solved=keys[:5])
    assert sched.next_task() == (keys[5], keys[4])


def test_warm_failure_is_retried_cold_and_cold_failure_waits_for_a_neighbour():
    s = study(CHAIN)
    keys = [j.key for j in s.jobs]
    sched = Scheduler(s, keys)
    assert sched.next_task() == (keys[0], None)
    assert sched.report(keys[0], False).action == "hold"     # neighbour 2 unresolved
    nxt = sched.next_task()
    assert nxt == (keys[9], None)                            # the far one, cold
    sched.report(keys[9], True)
    assert sched.next_task() == (keys[8], keys[9])
    assert sched.report(keys[8], False).action == "retry"    # warm failed: retry cold
    assert sched.next_task() == (keys[8], None)
    assert sched.report(keys[8], True).action == "record"


@settings(max_examples=40, deadline=None)
@given(fail=st.sets(st.tuples(st.integers(0, 9), st.booleans())), slots=st.integers(1, 3))
def test_scheduler_terminates_with_every_job_resolved(fail, slots):
    """Random failures (by job and warm/cold): every job ends ok or failed, runs at most
    three times (warm, warm from the next nearest solved design, cold), a first warm
    seed is always a solved neighbour and a fallback seed another solved job."""
    s = study(CHAIN)
    keys = [j.key for j in s.jobs]
    bad = {(keys[i], warm) for i, warm in fail}
    sched = Scheduler(s, keys)
    starts = _drive(sched, ok=lambda k, seed: (k, seed is not None) not in bad, slots=slots)
    assert set(sched.state.values()) <= {DONE_OK, DONE_FAILED}
    assert max(Counter(k for k, _ in starts).values()) <= 3
    seen = Counter()
    warm_neighbours = GridNeighbours(s, WARM_INCOMPATIBLE_AXES)
    for k, seed in starts:
        if seed is not None:
            seen[k] += 1
            assert seed in sched.solved
            if seen[k] == 1 and sched.attempts[k][0] == "warm":
                assert seed in warm_neighbours[k]
    for seeds in sched.seeds.values():
        assert len(seeds) == len(set(seeds))   # a fallback never repeats the failed seed


# ---------------------------------------------------------------- execute_task

def test_execute_task_turns_exceptions_into_outcomes():
    s = study("delta_i_target_deg = [7]\n")
    j = s.jobs[0]
    out = execute_task(Task(1, j.key, j.params), faulty_solve, None, {})
    assert out.kind == "exception" and "ValueError: singular Jacobian" in out.error
    assert not out.ok and "test_runner.py" in out.error


# ---------------------------------------------------------------- whole runs

def test_serial_run_stores_every_job_once(tmp_path):
    s = study(CHAIN + "mass_kg = [800, 1250]\n")
    summary = run_study(s, tmp_path, executor="serial", solver=closed_form_solve)
    assert (summary.ok, summary.failed, summary.pending) == (20, 0, 0)
    runs = pd.read_parquet(tmp_path / "t" / "runs")
    assert len(runs) == 20 and runs.key.is_unique and set(runs.key) == set(s.by_key)
    # results are the closed form's, for the job's own parameters
    v = math.sqrt(3.986e14 / (6.378137e6 + 130e3))
    expected = 2 * v * np.sin(np.radians(runs.delta_i_target_deg) / 2)
    np.testing.assert_allclose(runs.dv_plane_change_mps, expected, rtol=1e-12)
    warm = runs[runs.warm_start_from.notna()]
    assert len(warm) == 19 and runs.iterations[runs.warm_start_from.isna()].tolist() == [30]
    neighbours = GridNeighbours(s)
    for key, seed in zip(warm.key, warm.warm_start_from, strict=True):
        assert seed in neighbours[key]
    traj = pd.read_parquet(tmp_path / "t" / "trajectories")
    assert traj.groupby("key").size().eq(11).all() and len(traj) == 220
    # a second run has nothing to do
    again = run_study(s, tmp_path, executor="serial", solver=closed_form_solve)
    assert (again.already_ok, again.ok) == (20, 0)


def test_local_pool_records_failures_and_finishes_the_rest(tmp_path):
    """Exceptions, failed solves, a crashed worker and a hung one each become a failed
    row with its reason; the others finish; each worker reuses its solver cache.

    The hard limit (3 s) is a thousand times a healthy job's time, so a loaded machine
    does not turn a healthy job into a timeout; the hung job would take 60 s."""
    s = study(CHAIN, solver="max_wall_s = 1.0\n")
    summary = run_study(s, tmp_path, executor="local", n_workers=2, solver=faulty_solve,
                        kill_margin_s=2.0, executor_options={"oversubscribe": True})
    runs = pd.read_parquet(tmp_path / "t" / "runs").set_index("delta_i_target_deg")
    assert len(runs) == 10 and runs.key.is_unique
    assert (summary.ok, summary.failed) == (6, 4)
    assert runs.loc[3.0, "solver_status"] == "timeout"
    assert "hard time limit of 3 s" in runs.loc[3.0, "message"]
    assert runs.loc[3.0, "wall_s"] >= 3.0          # killed at the limit, never before
    assert runs.loc[5.0, "solver_status"] == "crashed"
    assert "exit code 7" in runs.loc[5.0, "message"]
    assert runs.loc[7.0, "solver_status"] == "exception"
    assert "ValueError: singular Jacobian" in runs.loc[7.0, "message"]
    assert runs.loc[9.0, "solver_status"] == "Maximum_Iterations_Exceeded"
    assert set(runs.status[runs.index.isin([3, 5, 7, 9])]) == {"failed"}
    assert runs.dv_total_mps.loc[[3.0, 5.0, 7.0]].isna().all()   # no result: null
    ok = runs[runs.status == "ok"]
    assert ok.dv_total_mps.notna().all()
    # a failure is retried (once, with the other start) exactly when it says so; which
    # of them started warm depends on the order the two workers finish in, so the
    # deterministic retry cases are test_warm_failure_retried_cold_and_cold_failure_…
    for d in (3.0, 5.0, 7.0, 9.0):
        r = runs.loc[d]
        assert r.attempts in (1, 2, 3)   # 3: warm, next nearest warm, cold
        assert (r.attempts >= 2) == (isinstance(r.retry_reason, str)
                                     and "retried" in r.retry_reason), (d, r.retry_reason)
    # every worker process kept its cache across jobs: within one pid the job counts are
    # distinct (a cache rebuilt per job would give n = 1 every time)...
    per_pid: dict[str, list[int]] = {}
    for msg in ok.message:
        pid, n = (kv.split("=")[1] for kv in msg.split())
        per_pid.setdefault(pid, []).append(int(n))
    for ns in per_pid.values():
        assert len(set(ns)) == len(ns), per_pid
    # ...and, as at most 4 processes ever run (2 workers, one replaced after the crash
    # of Δi 5, one after the kill of the hung Δi 3), 6 ok jobs must share a process
    assert len(per_pid) <= 4 and sum(map(len, per_pid.values())) == 6
    assert max(max(ns) for ns in per_pid.values()) > 1
    warm_neighbours = GridNeighbours(s, WARM_INCOMPATIBLE_AXES)
    for seed, key in zip(ok.warm_start_from, ok.key, strict=True):
        assert pd.isna(seed) or seed in warm_neighbours[key]
    status = study_status(s, tmp_path)
    assert (status.ok, status.failed, status.pending) == (6, 4, 0)
    assert "timeout" in status.format() and "crashed" in status.format()


def test_warm_failure_retried_cold_and_cold_failure_retried_warm(tmp_path):
    s = study("delta_i_target_deg = [1, 2, 3, 4, 5, 6]\n")
    run_study(s, tmp_path, executor="serial", solver=picky_solve)
    runs = pd.read_parquet(tmp_path / "t" / "runs").set_index("delta_i_target_deg")
    assert (runs.status == "ok").all()
    r4 = runs.loc[4.0]   # its warm start failed, then the one from the next nearest
    # solved design (Δi 2 or 5); the cold retry solved it
    assert r4.status == "ok" and r4.attempts == 3 and pd.isna(r4.warm_start_from)
    assert "retried warm from the next nearest solved design" in r4.retry_reason
    assert r4.retry_reason.count("warm start from") == 2
    assert r4.retry_reason.endswith("retried cold")
    assert pd.isna(r4.warm_start_distance)
    r5 = runs.loc[5.0]
    assert r5.warm_start_from == runs.loc[6.0, "key"] or r5.warm_start_from == \
        runs.loc[4.0, "key"]
    assert r5.warm_start_distance == pytest.approx(1 / 5)   # one step of 5 on [1, 6]
    r1 = runs.loc[1.0]   # cold failed while a neighbour was pending: retried warm
    assert r1.status == "ok" and r1.attempts == 2
    assert r1.warm_start_from == runs.loc[2.0, "key"]
    assert "cold start failed" in r1.retry_reason


def test_interrupt_then_resume(tmp_path):
    s = study(CHAIN)
    first = run_study(s, tmp_path, executor="serial", solver=interrupting_solve)
    assert first.interrupted and first.ok == 5 and first.pending == 5
    assert len(pd.read_parquet(tmp_path / "t" / "runs")) == 5
    second = run_study(s, tmp_path, executor="serial", solver=closed_form_solve)
    assert (second.already_ok, second.ok) == (5, 5)
    runs = pd.read_parquet(tmp_path / "t" / "runs")
    assert len(runs) == 10 and runs.key.is_unique


def test_interrupt_before_the_first_job_still_summarised(tmp_path, monkeypatch):
    """Ctrl-C while the run is still preparing (here: while its scheduler is built)
    returns an interrupted summary with every job pending, like one mid-sweep, and
    leaves the store usable."""
    import tradespace.pipeline.run as run_mod

    s = study(CHAIN)
    run_study(study("delta_i_target_deg = [1, 2]\n"), tmp_path, executor="serial",
              solver=closed_form_solve)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_mod, "Scheduler", interrupted)
    summary = run_study(s, tmp_path, executor="serial", solver=closed_form_solve)
    assert summary.interrupted and (summary.already_ok, summary.pending) == (2, 8)
    assert "interrupted: run again to resume" in summary.format()
    monkeypatch.undo()
    again = run_study(s, tmp_path, executor="serial", solver=closed_form_solve)
    assert (again.already_ok, again.ok, again.pending) == (2, 8, 0)


def test_resume_warm_starts_from_stored_trajectories(tmp_path):
    """A resumed sweep seeds its first jobs from results already in the store."""
    first = study("delta_i_target_deg = [1, 2, 3]\n")
    run_study(first, tmp_path, executor="serial", solver=closed_form_solve)
    grown = study("delta_i_target_deg = [1, 2, 3, 4, 5]\n")
    CALLS.clear()
    run_study(grown, tmp_path, executor="serial", solver=recording_solve)
    assert CALLS[0] == (4.0, {"from_trajectory": 3.0, "nodes": 11})
    runs = pd.read_parquet(tmp_path / "t" / "runs").set_index("delta_i_target_deg")
    assert runs.loc[4.0, "warm_start_from"] == runs.loc[3.0, "key"]
    assert runs.loc[5.0, "warm_start_from"] == runs.loc[4.0, "key"]


def test_retry_failed_reruns_only_failures_with_one_row_per_key(tmp_path):
    s = study(CHAIN)
    FAIL_BELOW["value"] = 4
    try:
        run_study(s, tmp_path, executor="serial", solver=flaky_solve)
    finally:
        FAIL_BELOW["value"] = 0
    st0 = study_status(s, tmp_path)
    assert (st0.ok, st0.failed) == (7, 3)
    plain = run_study(s, tmp_path, executor="serial", solver=flaky_solve)
    assert (plain.ok, plain.failed, plain.already_failed) == (0, 0, 3)   # failures kept
    again = run_study(s, tmp_path, executor="serial", solver=flaky_solve, retry_failed=True)
    assert (again.retried_failed, again.ok) == (3, 3)
    runs = pd.read_parquet(tmp_path / "t" / "runs")
    assert len(runs) == 10 and runs.key.is_unique and (runs.status == "ok").all()
    hist = pd.read_parquet(tmp_path / "t" / "history")
    assert sorted(hist.delta_i_target_deg) == [1.0, 2.0, 3.0]
    # re-run ones are warm-started from their stored neighbours
    seeds = runs.set_index("delta_i_target_deg").warm_start_from
    assert seeds.loc[[1.0, 2.0, 3.0]].notna().all()


def test_serial_time_limit(tmp_path):
    """A job past its hard limit (2 s: a thousand times a healthy job's time, so a
    loaded machine does not fail Δi 1) is stopped there and recorded as a timeout."""
    s = study("delta_i_target_deg = [1, 2]\n", solver="max_wall_s = 0.5\n")
    # without the limit Δi 2 would sleep 30 s and then come back "ok"
    run_study(s, tmp_path, executor="serial", solver=sleepy_serial_solve, kill_margin_s=1.5)
    runs = pd.read_parquet(tmp_path / "t" / "runs").set_index("delta_i_target_deg")
    assert runs.loc[2.0, "solver_status"] == "timeout" and runs.loc[1.0, "status"] == "ok"
    assert "hard time limit of 2 s" in runs.loc[2.0, "message"]
    assert 2.0 <= runs.loc[2.0, "wall_s"] < 30     # stopped at the limit, not before


def test_unloadable_solver_stops_the_run(tmp_path):
    s = study("delta_i_target_deg = [1]\n")
    with pytest.raises(RunnerError, match="cannot load"):
        run_study(s, tmp_path, executor="local", n_workers=1, solver="no_such_module:solve")
    with pytest.raises(RunnerError, match="module:function"):
        run_study(s, tmp_path, executor="serial", solver="no_colon")


def test_local_executor_interface():
    """submit / capacity / wait, as a Dask executor will offer them."""
    s = study("delta_i_target_deg = [1, 2, 3]\n")
    with LocalExecutor("tradespace.pipeline.standin:closed_form_solve", n_workers=2,
                       oversubscribe=True) as exe:
        assert exe.capacity() == 2
        for i, j in enumerate(s.jobs[:2]):
            exe.submit(Task(i, j.key, j.params))
        assert exe.capacity() == 0 and exe.running() == 2
        outs = []
        while len(outs) < 2:
            outs += exe.wait(5)
    assert sorted(o.task_id for o in outs) == [0, 1] and all(o.ok for o in outs)
    # each outcome names the worker process that ran it: host:pid, not this process
    me = f":{os.getpid()}"
    for o in outs:
        host, pid = o.worker.rsplit(":", 1)
        assert host and int(pid) > 0 and not o.worker.endswith(me)


def test_local_executor_at_most_one_worker_per_core():
    """However many workers are asked for, the pool starts at most one per core,
    unless oversubscribing is asked for too (nothing is started here)."""
    cores = len(os.sched_getaffinity(0))
    solver = "tradespace.pipeline.standin:closed_form_solve"
    assert LocalExecutor(solver, n_workers=10_000).n_workers == cores
    assert LocalExecutor(solver).n_workers == cores
    assert LocalExecutor(solver, n_workers=cores + 3, oversubscribe=True).n_workers \
        == cores + 3


def test_plan_text(tmp_path):
    s = study(CHAIN)
    text = plan_text(s, tmp_path)
    assert "10 jobs" in text and "would run 10 jobs" in text and s.jobs[0].key in text
    assert not (Path(tmp_path) / "t").exists()   # a dry run writes nothing


def test_store_locked_by_another_run(tmp_path):
    from tradespace.store import StoreLocked

    s = study("delta_i_target_deg = [1]\n")
    with Store(tmp_path).open("t"), pytest.raises(StoreLocked):
        run_study(s, tmp_path, executor="serial", solver=closed_form_solve)


def odd_output_solve(params, warm=None, *, cache=None):
    """Extra result fields, a ragged trajectory for Δi 2, a bad status for Δi 3."""
    out = closed_form_solve(params, warm)
    out.run["dv_new_metric_mps"] = 12.5
    if di(params) == 2:
        out.trajectory["alt_km"] = out.trajectory["alt_km"][:-1]
    if di(params) == 3:
        out.run["status"] = "converged"
    return out


def test_unusual_solver_output_is_recorded_not_fatal(tmp_path):
    s = study("delta_i_target_deg = [1, 2, 3]\n")
    run_study(s, tmp_path, executor="serial", solver=odd_output_solve)
    runs = pd.read_parquet(tmp_path / "t" / "runs").set_index("delta_i_target_deg")
    assert json_loads(runs.loc[1.0, "extra_json"]) == {"dv_new_metric_mps": 12.5}
    assert runs.loc[2.0, "status"] == "ok" and not runs.loc[2.0, "has_trajectory"]
    assert "trajectory not stored" in runs.loc[2.0, "message"]
    assert runs.loc[3.0, "status"] == "failed"
    assert runs.loc[3.0, "solver_status"] == "invalid_output"
    traj = pd.read_parquet(tmp_path / "t" / "trajectories")
    assert set(traj.key) == {runs.loc[1.0, "key"], runs.loc[3.0, "key"]}


def json_loads(text):
    import json

    return json.loads(text)


# ---------------------------------------------------------------- job results, old paths

def legacy_dict_solve(params, warm=None, *, cache=None):
    """A plugin solver returning the documented dict form instead of a JobResult."""
    out = closed_form_solve(params, warm)
    return {"run": out.run, "trajectory": out.trajectory, "warm": out.warm}


def test_job_result_coerce_accepts_the_dict_form_and_names_what_is_missing():
    r = JobResult({"status": "ok"}, warm={"x": 1})
    assert JobResult.coerce(r) is r
    c = JobResult.coerce({"run": {"status": "ok"}})
    assert (c.run, c.trajectory, c.warm) == ({"status": "ok"}, None, None)
    with pytest.raises(TypeError, match="without a 'run' entry.*'trajectory'"):
        JobResult.coerce({"trajectory": {}})
    with pytest.raises(TypeError, match="'run' is a list"):
        JobResult.coerce({"run": []})
    with pytest.raises(TypeError, match="returned tuple, expected a JobResult"):
        JobResult.coerce(({}, None))
    s = study("delta_i_target_deg = [7]\n")
    j = s.jobs[0]
    out = execute_task(Task(1, j.key, j.params), lambda p, w, cache: [1], None, {})
    assert out.kind == "exception" and "returned list" in out.error


def test_legacy_dict_solver_gives_the_same_rows(tmp_path):
    s = study("delta_i_target_deg = [1, 2, 3]\n")
    run_study(s, tmp_path / "a", executor="serial", solver=closed_form_solve)
    run_study(s, tmp_path / "b", executor="serial", solver=legacy_dict_solve)
    a, b = (pd.read_parquet(tmp_path / d / "t" / "runs").set_index("key").sort_index()
            for d in ("a", "b"))
    same = ["status", "solver_status", "message", "warm_start_from", "attempts",
            "iterations", "dv_total_mps", "plane_change_alt_km", "has_trajectory"]
    pd.testing.assert_frame_equal(a[same], b[same])
    assert (a.plane_change_alt_km == 130.0).all()


def test_pipeline_exports_resolve():
    import tradespace.pipeline as pipeline
    from tradespace.pipeline import standin, tasks

    assert set(pipeline.__all__) == set(pipeline._EXPORTS)
    for name in pipeline.__all__:
        assert getattr(pipeline, name) is not None
    fn, loader = tasks.resolve_solver("tradespace.pipeline.standin:closed_form_solve")
    assert fn is standin.closed_form_solve and loader is not None


def test_executor_registry():
    from tradespace.pipeline.executors import base
    from tradespace.pipeline.executors.serial import SerialExecutor

    assert base.EXECUTORS == ("serial", "local", "dask")
    assert isinstance(base.make_executor("serial"), SerialExecutor)
    with pytest.raises(RunnerError, match="unknown executor 'nope'"):
        base.make_executor("nope")
    try:
        base.register_executor("mine", "tradespace.pipeline.executors.serial:SerialExecutor")
        base.register_executor("broken", "no_such_module:Executor")
        assert "mine" in base.EXECUTORS
        assert isinstance(base.make_executor("mine", n_workers=3), SerialExecutor)
        with pytest.raises(RunnerError, match="cannot load the broken executor"):
            base.make_executor("broken")
    finally:
        for name in ("mine", "broken"):
            base._REGISTRY.pop(name, None)
        base.EXECUTORS = tuple(base._REGISTRY)


def test_warm_start_false_runs_every_job_cold(tmp_path):
    """``warm_start = false``: no job starts from a neighbour, with or without a design;
    it is a study-wide value, refused as an axis."""
    s = study(CHAIN, solver="max_wall_s = 1.0\nwarm_start = false\n")
    assert s.jobs[0].key != study(CHAIN).jobs[0].key                 # another procedure
    assert study(CHAIN, solver="warm_start = true\n").jobs[0].key == study(CHAIN).jobs[0].key
    run_study(s, tmp_path, executor="serial", solver="tradespace.pipeline.standin:closed_form_solve")
    runs = Store(tmp_path).read_runs("t")
    assert len(runs) == 10 and runs.warm_start_from.isna().all()
    assert (runs.iterations == 30).all()                             # the stand-in's cold count
    sampled = loads_study('name = "t"\n[solver]\nn_intervals = 10\nwarm_start = false\n'
                          "[mission]\ndelta_i_target_deg = 5\n[design]\nkind = \"sobol\"\n"
                          "n = 8\nseed = 1\n[design.bounds]\narm_length_m = [3.5, 5.5]\n",
                          "t.toml")
    for sd, warm in ((sampled, False), (dataclasses.replace(sampled, fixed={
            k: v for k, v in sampled.fixed.items() if k != "warm_start"}), True)):
        sched = Scheduler(sd, [j.key for j in sd.jobs])
        seeds = []
        while sched.has_work():
            key, seed = sched.next_task()
            seeds.append(seed)
            sched.report(key, True)
        assert len(seeds) == 8 and any(s is not None for s in seeds) == warm
    with pytest.raises(Exception, match="grid.warm_start.*not an axis"):
        study("warm_start = [true, false]\ndelta_i_target_deg = [1]\n")
