"""Queue-ahead on Dask: the runner queues warm-startable tasks beyond the free worker
threads, so an adaptive cluster (``cluster.adapt()``) sees pending work and grows; cold
starts still go only to a free thread, and a task queued ahead carries its seed's warm
start.

The stand-in solvers live in ``tests/dask_solvers.py`` (imported by the workers).
"""

from __future__ import annotations

import logging

import pandas as pd
import pytest

from tradespace.pipeline.executors.dask import DaskExecutor
from tradespace.pipeline.run import run_study
from tradespace.study import WARM_INCOMPATIBLE_AXES, GridNeighbours, loads_study

distributed = pytest.importorskip("distributed")

#: a 2-D grid: its frontier of warm-startable jobs grows beyond the worker threads
GRID = ("delta_i_target_deg = {start = 1, stop = 8, step = 1}\n"
        "mass_kg = [800, 1000, 1250]\n")


def study(grid: str = GRID, name: str = "adapt"):
    return loads_study(f'name = "{name}"\n[solver]\nn_intervals = 10\nmax_wall_s = 30\n'
                       f"[grid]\n{grid}", f"{name}.toml")


def check_rows(store, s) -> pd.DataFrame:
    """One ok row per key; every warm-started row got its seed's warm data (the
    closed form reports 8 iterations from a warm start, 30 from a cold one)."""
    runs = pd.read_parquet(store / s.name / "runs")
    assert len(runs) == s.n_jobs and runs.key.is_unique and set(runs.key) == set(s.by_key)
    assert (runs.status == "ok").all()
    warm = runs.warm_start_from.notna()
    warm_neighbours = GridNeighbours(s, WARM_INCOMPATIBLE_AXES)
    for seed, key in zip(runs.warm_start_from[warm], runs.key[warm], strict=True):
        assert seed in warm_neighbours[key]
    assert (runs.iterations[warm] == 8).all() and (runs.iterations[~warm] == 30).all()
    return runs


@pytest.fixture(scope="module")
def cluster():
    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                 dashboard_address=":0", silence_logs=logging.ERROR)
    try:
        yield c
    finally:
        c.close()


def test_adaptive_local_cluster_grows_from_one_to_two_workers(tmp_path, monkeypatch):
    """A LocalCluster of one worker with adapt(minimum=1, maximum=2): the tasks queued
    ahead make Dask start the second worker, which then takes jobs. The solver's second
    and later jobs wait (bounded) until a second worker process has started one, so the
    run cannot end before the cluster grew: no timing decides the outcome."""
    markers = tmp_path / "markers"
    markers.mkdir()
    monkeypatch.setenv("TRADESPACE_TEST_DIR", str(markers))   # inherited by workers
    monkeypatch.setenv("TRADESPACE_TEST_SLEEP", "0.2")
    s = study()
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=logging.ERROR
                                  ) as cluster:
        # target_duration: ask for a worker per 50 ms of queued work (default 5 s)
        cluster.adapt(minimum=1, maximum=2, interval="200ms", target_duration="50ms")
        exe = DaskExecutor("dask_solvers:two_worker_solve", address=cluster)
        summary = run_study(s, tmp_path / "store", executor=exe)
    assert (summary.ok, summary.failed) == (s.n_jobs, 0), summary.format()
    assert summary.n_workers == 2 and exe.n_workers == 2   # the most workers seen
    assert exe.stats["queued_ahead"] > 0
    runs = check_rows(tmp_path / "store", s)
    assert runs.worker.nunique() == 2 and len(list(markers.glob("worker-*"))) == 2


def test_queue_ahead_submits_only_warm_tasks_beyond_the_threads(tmp_path, cluster):
    s = study()
    exe = DaskExecutor("tradespace.pipeline.standin:closed_form_solve", address=cluster)
    summary = run_study(s, tmp_path, executor=exe)
    assert (summary.ok, summary.n_workers) == (s.n_jobs, 2)
    assert exe.queue_limit(2) == DaskExecutor.min_queue_ahead == 8
    # after the corner job: in flight exceeds the 2 threads as soon as the frontier does
    assert exe.stats["queued_ahead"] > 0 and 2 < exe.stats["max_in_flight"] <= 2 + 8
    check_rows(tmp_path, s)


def test_queue_ahead_zero_keeps_one_task_per_thread(tmp_path, cluster):
    s = study()
    exe = DaskExecutor("tradespace.pipeline.standin:closed_form_solve", address=cluster,
                       queue_ahead=0)
    summary = run_study(s, tmp_path, executor=exe)
    assert summary.ok == s.n_jobs
    assert exe.stats["queued_ahead"] == 0 and exe.stats["max_in_flight"] == 2
    check_rows(tmp_path, s)


def test_a_job_cap_bounds_the_queue_too(tmp_path, cluster):
    """With n_workers (``--jobs``) and a cluster address, queued tasks count toward the
    cap: at most n_workers tasks in flight."""
    s = study()
    exe = DaskExecutor("tradespace.pipeline.standin:closed_form_solve", address=cluster,
                       n_workers=3)
    run_study(s, tmp_path, executor=exe)
    assert exe.stats["max_in_flight"] == 3 and exe.stats["queued_ahead"] > 0
    check_rows(tmp_path, s)
    with pytest.raises(ValueError, match="queue_ahead"):
        DaskExecutor("tradespace.pipeline.standin:closed_form_solve", queue_ahead=-1)
