"""The Dask executor: a real LocalCluster run equal to the local executor's, a cluster of
separately started ``dask scheduler`` / ``dask worker`` processes with a worker killed
mid-job, warm starts, per-worker solver caches, resume / --retry-failed, time limits.

Stand-in solve functions live in ``tests/dask_solvers.py``, which the worker processes
import (``tests/`` on their PYTHONPATH; a LocalCluster's workers get this process's
``sys.path``).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from tradespace.cli import app
from tradespace.pipeline.executors.dask import DaskExecutor
from tradespace.pipeline.run import run_study
from tradespace.pipeline.status import study_status
from tradespace.pipeline.tasks import RunnerError, Task
from tradespace.study import WARM_INCOMPATIBLE_AXES, GridNeighbours, load_study, loads_study

distributed = pytest.importorskip("distributed")

TESTS = Path(__file__).resolve().parent
BIN = Path(sys.executable).parent
PAPER_VEHICLE = """[vehicle]
n_arms = 8
arm_length_m = 4.52
nose_radius_m = 0.5
mass_kg = 1250.0
[mission]
mode = "max_ld"
parking_alt_km = 500.0
"""


def study(grid: str, name: str = "t", solver: str = "max_wall_s = 5.0\n"):
    return loads_study(f'name = "{name}"\n[solver]\nn_intervals = 10\n{solver}[grid]\n{grid}',
                       f"{name}.toml")


def runs_of(store: Path, name: str = "t") -> pd.DataFrame:
    return pd.read_parquet(store / name / "runs")


CHAIN = "delta_i_target_deg = {start = 1, stop = 10, step = 1}\n"


# ---------------------------------------------------------------- fixtures

@pytest.fixture(scope="module")
def switch_dir(tmp_path_factory):
    """TRADESPACE_TEST_DIR for the workers of the module's LocalCluster."""
    d = tmp_path_factory.mktemp("switches")
    old = os.environ.get("TRADESPACE_TEST_DIR")
    os.environ["TRADESPACE_TEST_DIR"] = str(d)
    try:
        yield d
    finally:
        if old is None:
            os.environ.pop("TRADESPACE_TEST_DIR", None)
        else:
            os.environ["TRADESPACE_TEST_DIR"] = old


@pytest.fixture(scope="module")
def cluster(switch_dir):
    """A LocalCluster of 2 single-threaded worker processes shared by the cheap tests
    (they connect to it by address, as to a remote cluster)."""
    import logging

    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                 dashboard_address=":0", silence_logs=logging.ERROR)
    try:
        yield c
    finally:
        c.close()


@contextlib.contextmanager
def processes():
    """Popen objects appended to the yielded list are terminated (then killed) at exit."""
    procs: list[subprocess.Popen] = []
    try:
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)


def wait_for(predicate, timeout: float, what: str):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


# ---------------------------------------------------------------- the two main tests

def test_local_cluster_results_equal_the_local_executor(tmp_path, monkeypatch):
    """A real LocalCluster (started by the executor) and the real solver: the same rows
    as the local process pool, to solver tolerance, with warm starts."""
    monkeypatch.delenv("TRADESPACE_SOLVER", raising=False)   # the real solver
    s = loads_study('name = "eq"\n' + PAPER_VEHICLE + "[solver]\nn_intervals = 20\n"
                    "max_wall_s = 60.0\n[grid]\ndelta_i_target_deg = [4, 8, 12, 16]\n",
                    "eq.toml")
    local = run_study(s, tmp_path / "local", executor="local", n_workers=2)
    dask = run_study(s, tmp_path / "dask", executor="dask", n_workers=2)
    assert (local.ok, dask.ok) == (4, 4), (local.format(), dask.format())
    assert dask.executor == "dask" and dask.n_workers == 2 and dask.warm >= 1
    a = runs_of(tmp_path / "local", "eq").set_index("key").sort_index()
    b = runs_of(tmp_path / "dask", "eq").set_index("key").sort_index()
    assert list(a.index) == list(b.index) == sorted(s.by_key)
    assert (b.solve_s > 0).all() and not b.message.str.contains("stand-in").any()
    # IPOPT converges to tol 1e-8 (scaled); warm starts from another neighbour would
    # still land within 1e-6 of the same optimum
    for col in ("dv_total_mps", "dv_deorbit_mps", "dv_recirc_mps", "peak_heat_rate_w_cm2"):
        np.testing.assert_allclose(b[col], a[col], rtol=1e-6, err_msg=col)
    ta = pd.read_parquet(tmp_path / "local" / "eq" / "trajectories")
    tb = pd.read_parquet(tmp_path / "dask" / "eq" / "trajectories")
    assert len(ta) == len(tb) == 4 * 21
    again = run_study(s, tmp_path / "dask", executor="dask", n_workers=2)   # resume
    assert (again.already_ok, again.ok) == (4, 0)


def test_worker_killed_mid_job_on_a_separate_process_cluster(tmp_path):
    """`dask scheduler` + two `dask worker` processes on loopback; the CLI runs a study
    against them; one worker is SIGKILLed while it is inside a job. Its job is re-run
    on the other worker and the store gets exactly one row per key."""
    markers = tmp_path / "markers"
    markers.mkdir()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(TESTS), *filter(None, [os.environ.get("PYTHONPATH")])]),
        TRADESPACE_TEST_DIR=str(markers), TRADESPACE_TEST_SLEEP="0.3")
    env.pop("TRADESPACE_TEST_HANG_AT", None)
    sched_file = tmp_path / "scheduler.json"
    with processes() as procs:
        procs.append(subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(sched_file)],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        address = wait_for(lambda: sched_file.exists() and json.loads(
            sched_file.read_text() or "{}").get("address"), 60, "the scheduler")
        assert address.startswith("tcp://127.0.0.1:")
        workers = {}
        for name, extra in (("healthy", {}), ("victim", {"TRADESPACE_TEST_HANG_AT": "2"})):
            workers[name] = subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
                 "--no-nanny", "--host", "127.0.0.1", "--no-dashboard", "--name", name,
                 "--local-directory", str(tmp_path / name)],
                env=dict(env, **extra), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            procs.append(workers[name])
        with distributed.Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        toml = tmp_path / "kill.toml"
        toml.write_text('name = "kill"\n[solver]\nn_intervals = 10\nmax_wall_s = 30\n'
                        "[grid]\n" + CHAIN)
        run = subprocess.Popen(
            [str(BIN / "tradespace"), "run", str(toml), "--store", str(tmp_path / "store"),
             "--executor", "dask", "--scheduler", address,
             "--solver", "dask_solvers:slow_solve", "--no-progress"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(run)
        hang = wait_for(lambda: list(markers.glob("hang-*")), 60, "the victim's 2nd job")[0]
        pid = int(hang.name.split("-")[1])
        hung_di = float(hang.read_text())
        assert pid == workers["victim"].pid     # --no-nanny: the worker is that process
        os.kill(pid, signal.SIGKILL)
        out, err = run.communicate(timeout=90)
        assert run.returncode == 0, err
        assert workers["victim"].wait(5) == -signal.SIGKILL
    assert "10 ok, 0 failed" in out
    s = load_study(toml)
    runs = runs_of(tmp_path / "store", "kill")
    assert len(runs) == 10 and runs.key.is_unique and set(runs.key) == set(s.by_key)
    assert (runs.status == "ok").all() and (runs.attempts == 1).all()
    by_di = runs.set_index("delta_i_target_deg")
    healthy_pid = workers["healthy"].pid
    # the killed job was started on both workers, and stored once, from the survivor
    starts = sorted(int(m.name.split("-")[2]) for m in markers.glob(f"start-{hung_di:g}-*"))
    assert starts == sorted([pid, healthy_pid])
    assert by_di.loc[hung_di, "worker"].endswith(f":{healthy_pid}")
    # the victim's first job, finished before the kill, was kept
    assert runs.worker.str.endswith(f":{pid}").sum() == 1
    assert runs.warm_start_from.notna().sum() >= 8
    st = study_status(s, tmp_path / "store")
    assert (st.ok, st.failed, st.pending) == (10, 0, 0)


# ---------------------------------------------------------------- behaviour

def test_warm_starts_and_one_solver_cache_per_worker(tmp_path, cluster):
    s = study(CHAIN + "mass_kg = [800, 1250]\n")
    exe = DaskExecutor("dask_solvers:probe_solve", address=cluster)
    summary = run_study(s, tmp_path, executor=exe)
    assert (summary.ok, summary.failed, summary.n_workers) == (20, 0, 2)
    assert exe.stats["submitted"] == 20 and exe.stats["timeouts"] == 0
    runs = runs_of(tmp_path)
    assert len(runs) == 20 and runs.key.is_unique and set(runs.key) == set(s.by_key)
    warm_neighbours = GridNeighbours(s, WARM_INCOMPATIBLE_AXES)
    for seed, key in zip(runs.warm_start_from, runs.key, strict=True):
        assert pd.isna(seed) or seed in warm_neighbours[key]
    assert runs.warm_start_from.notna().sum() >= 16
    per_pid: dict[str, list[int]] = {}
    for msg in runs.message:
        pid, n = (kv.split("=")[1] for kv in msg.split())
        per_pid.setdefault(pid, []).append(int(n))
    assert len(per_pid) == 2    # both workers took jobs, each counting in its own cache
    assert sorted(n for ns in per_pid.values() for n in ns) == sorted(
        n for ns in per_pid.values() for n in range(1, len(ns) + 1))


def test_resume_and_retry_failed_keep_one_row_per_key(tmp_path, cluster, switch_dir):
    s = study(CHAIN)
    (switch_dir / "fail").write_text("")
    try:
        first = run_study(s, tmp_path, executor=DaskExecutor(
            "dask_solvers:switch_solve", address=cluster.scheduler_address))
    finally:
        (switch_dir / "fail").unlink()
    assert (first.ok, first.failed) == (7, 3)
    plain = run_study(s, tmp_path, executor=DaskExecutor(
        "dask_solvers:switch_solve", address=cluster.scheduler_address))
    assert (plain.ok, plain.already_ok, plain.already_failed) == (0, 7, 3)
    again = run_study(s, tmp_path, retry_failed=True, executor=DaskExecutor(
        "dask_solvers:switch_solve", address=cluster.scheduler_address))
    assert (again.retried_failed, again.ok) == (3, 3)
    runs = runs_of(tmp_path)
    assert len(runs) == 10 and runs.key.is_unique and (runs.status == "ok").all()
    # the first re-run job starts warm from a row stored by the first run
    by_di = runs.set_index("delta_i_target_deg")
    assert by_di.loc[3.0, "warm_start_from"] == by_di.loc[4.0, "key"]


def test_executor_interface_and_concurrency_cap(cluster):
    s = study("delta_i_target_deg = [1, 2, 3]\n")
    with DaskExecutor("tradespace.pipeline.standin:closed_form_solve", address=cluster,
                      n_workers=1) as exe:
        assert exe.capacity() == 1          # capped below the cluster's 2 threads
        exe.submit(Task(7, s.jobs[0].key, s.jobs[0].params, time_limit_s=30))
        assert exe.capacity() == 0 and exe.running() == 1
        outs = []
        while not outs:
            outs += exe.wait(5)
        assert exe.running() == 0 and exe.capacity() == 1
    assert [(o.task_id, o.ok) for o in outs] == [(7, True)]
    with DaskExecutor("tradespace.pipeline.standin:closed_form_solve", address=cluster) as exe:
        assert exe.capacity() == 2 and exe.n_workers == 2


def test_unloadable_solver_stops_the_run(tmp_path, cluster):
    s = study("delta_i_target_deg = [1]\n")
    with pytest.raises(RunnerError, match="cannot load the solver on Dask worker"):
        run_study(s, tmp_path, executor=DaskExecutor("no_such_module:solve",
                                                     address=cluster))


def test_unreachable_scheduler_is_a_clean_error(tmp_path):
    s = study("delta_i_target_deg = [1]\n")
    exe = DaskExecutor("tradespace.pipeline.standin:closed_form_solve", address="tcp://127.0.0.1:9",
                       startup_timeout_s=2)
    with pytest.raises(RunnerError, match="cannot connect to the Dask scheduler"):
        run_study(s, tmp_path, executor=exe)


def test_cli_scheduler_option(tmp_path, cluster):
    f = tmp_path / "c.toml"
    f.write_text('name = "c"\n[solver]\nn_intervals = 10\nmax_wall_s = 5\n[grid]\n'
                 "delta_i_target_deg = [1, 2, 3]\n")
    cli = CliRunner()
    res = cli.invoke(app, ["run", str(f), "--store", str(tmp_path), "--scheduler",
                           cluster.scheduler_address], catch_exceptions=False)
    assert res.exit_code == 2 and "--scheduler needs --executor dask" in res.output
    res = cli.invoke(app, ["run", str(f), "--store", str(tmp_path), "-e", "dask",
                           "--scheduler", cluster.scheduler_address, "--no-progress",
                           "--solver", "tradespace.pipeline.standin:closed_form_solve"],
                     catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "3 ok, 0 failed" in res.output and "2 dask worker(s)" in res.output
    assert len(runs_of(tmp_path, "c")) == 3
    res = cli.invoke(app, ["run", str(f), "--store", str(tmp_path / "q"), "--queue-ahead",
                           "4"], catch_exceptions=False)
    assert res.exit_code == 2 and "--queue-ahead needs --executor dask" in res.output
    res = cli.invoke(app, ["run", str(f), "--store", str(tmp_path / "q"), "-e", "dask",
                           "--scheduler", cluster.scheduler_address, "--queue-ahead", "0",
                           "--no-progress", "--solver", "tradespace.pipeline.standin:closed_form_solve"],
                     catch_exceptions=False)
    assert res.exit_code == 0 and "3 ok, 0 failed" in res.output, res.output


def test_hard_time_limit_cancels_the_job_and_restarts_its_worker(tmp_path):
    """Δi 2 hangs: after max_wall_s + margin it is a timeout row, its worker is
    restarted by its nanny, and the other jobs finish. The hard limit (3 s) is far
    above a healthy job's time with Dask's overhead, so a loaded machine does not turn
    a healthy job into a timeout."""
    s = study("delta_i_target_deg = [1, 2, 3, 4, 5, 6]\n", solver="max_wall_s = 0.5\n")
    exe = DaskExecutor("dask_solvers:hanging_solve", n_workers=2)
    # without the limit the hang (60 s) would end and Δi 2 would be an "ok" row
    summary = run_study(s, tmp_path, executor=exe, kill_margin_s=2.5)
    runs = runs_of(tmp_path).set_index("delta_i_target_deg")
    assert len(runs) == 6 and runs.key.is_unique
    r = runs.loc[2.0]
    assert r.status == "failed" and r.solver_status == "timeout"
    assert "exceeded the hard time limit of 3 s" in r.message
    assert r.wall_s >= 3.0                         # cancelled at the limit, never before
    assert (runs.drop(index=2.0).status == "ok").all()
    assert summary.failed == 1 and r.attempts == 2 and exe.stats["timeouts"] == 2


def test_a_job_that_kills_its_workers_becomes_a_crashed_row(tmp_path):
    """Dask re-runs a lost worker's job up to `allowed-failures` times; a job that keeps
    killing its worker is recorded as crashed (here after its second death) and the
    nannies replace the workers. (A job sent to a worker just as it dies counts a
    death too: with allowed-failures 0 an innocent job could be failed.)"""
    import dask

    s = study("delta_i_target_deg = [1, 2, 3, 4, 5, 6]\n")
    exe = DaskExecutor("dask_solvers:crashing_solve", n_workers=2)
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        summary = run_study(s, tmp_path, executor=exe)
    runs = runs_of(tmp_path).set_index("delta_i_target_deg")
    assert len(runs) == 6 and runs.key.is_unique
    r = runs.loc[5.0]
    assert r.status == "failed" and r.solver_status == "crashed"
    assert "worker processes died" in r.message and "KilledWorker" in r.message
    assert (runs.drop(index=5.0).status == "ok").all()
    assert summary.failed == 1 and exe.stats["crashed"] >= r.attempts == 2
