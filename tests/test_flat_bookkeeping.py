"""A run's bookkeeping holds no Python object per job: the study's keys, the scheduler's
state, attempts, seeds, solved flags and started jobs are numpy arrays over the job
index, a few bytes per job, and the containers left are bounded by what is in flight.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from tradespace.pipeline import scheduler as scheduler_mod
from tradespace.pipeline.eta import RemainingTime
from tradespace.pipeline.run import _OK, _stored_rows, run_study
from tradespace.pipeline.scheduler import DONE_OK, MAX_WARM, Scheduler
from tradespace.study import KEY_LENGTH, loads_study
from tradespace.study.keytable import KeySet, KeyTable


def _study(n_di: int, n_arm: int):
    return loads_study(
        f'name = "flat"\n[solver]\nn_intervals = 10\n[grid]\n'
        f"delta_i_target_deg = {{start = 1, stop = {n_di + 0.5}, step = 1}}\n"
        f"arm_length_m = {{start = 1.0, stop = {1.0 + 0.1 * (n_arm - 1) + 0.05}, "
        f"step = 0.1}}\n")


def _sweep(study) -> Scheduler:
    """Every job of ``study`` scheduled and solved, two at a time."""
    sched = Scheduler(study, study.iter_keys())
    running = []
    while sched.has_work():
        while len(running) < 2 and (nxt := sched.next_task()) is not None:
            running.append(nxt[0])
        sched.report(running.pop(0), True)
    return sched


def _containers(obj) -> dict[str, int]:
    """Length of each Python container among ``obj``'s attributes."""
    return {name: len(v) for name, v in vars(obj).items()
            if isinstance(v, (dict, list, set, frozenset, tuple, deque))}


@pytest.mark.parametrize("shape", [(4, 25), (20, 100)])
def test_scheduler_state_is_arrays_of_a_few_bytes_per_job(shape, monkeypatch):
    monkeypatch.setattr(scheduler_mod, "NESTED_CACHE", 16)   # the cache's bound, small
    study = _study(*shape)
    n = study.n_jobs
    assert n == shape[0] * shape[1]
    sched = _sweep(study)
    assert set(sched.state.values()) == {DONE_OK} and len(sched.solved) == n
    # the per-job arrays: the key (KEY_LENGTH bytes) and its sort order (int32), the
    # position (float64 per axis), the group (int64), state, attempt count and warm
    # bits (a byte each), MAX_WARM seed indices (int32), the solved flag (a byte)
    per_job = KEY_LENGTH + 4 + 8 * len(study.grid) + 8 + 3 + 4 * MAX_WARM + 1
    growing = sched._started.nbytes + sched._fresh.nbytes
    assert sched.nbytes - growing == n * per_job
    # the started jobs and those since the last cold pick: one int64 per attempt (one
    # each here), each array at most twice its content
    assert growing <= 2 * 2 * 8 * max(n, 64)
    # no container grows with the jobs: what is left is bounded by the work in flight
    for name, size in _containers(sched).items():
        assert size <= 17, (name, size)


def test_key_table_agrees_with_a_dict_of_the_keys():
    study = _study(6, 7)
    keys = list(study.iter_keys())
    table = KeyTable.of_study(study)
    index = {k: i for i, k in enumerate(keys)}
    assert list(table) == keys and len(table) == len(keys) and table[3] == keys[3]
    assert all(table.index[k] == i for k, i in index.items())
    assert table.index_of("0" * KEY_LENGTH) is None and "x" not in table
    assert table.index_of(keys[0] + "0") is None          # longer than any key
    assert table.index.get("nope", -7) == -7
    with pytest.raises(KeyError):
        table.index["nope"]
    with pytest.raises(ValueError, match="share a key"):
        KeyTable([keys[0], keys[1], keys[0]])
    assert table.nbytes == len(keys) * (KEY_LENGTH + 4)
    s = KeySet(table)
    s.add(keys[5])
    s.add(keys[5])
    s.add(keys[2])
    assert len(s) == 2 and keys[5] in s and keys[4] not in s and set(s) == {keys[2], keys[5]}
    s.discard(keys[5])
    assert list(s) == [keys[2]]


def test_remaining_time_keeps_resolved_jobs_as_flags():
    study = _study(3, 4)
    table = KeyTable.of_study(study)
    eta = RemainingTime(study.n_jobs, {}, lambda k: {}, keys=table)
    for k in list(table)[:5]:
        eta.finished(k, True, 2.0)
    assert isinstance(eta.resolved, KeySet) and len(eta.resolved) == 5
    # median of five 2 s jobs, seven left on one worker
    assert eta.estimate() == pytest.approx(7 * 2.0)


def test_stored_status_arrays_match_the_stored_rows(tmp_path):
    study = _study(3, 4)
    run_study(study, tmp_path, executor="serial",
              solver="tradespace.pipeline.standin:closed_form_solve")
    from tradespace.store import Store

    store = Store(tmp_path)
    table = KeyTable.of_study(study)
    status, walls = _stored_rows(store.read_runs_table(study.name, ["key", "status", "wall_s"]),
                                 table, walls=True)
    by_key = store.status_by_key(study.name)
    runs = store.read_runs_table(study.name, ["key", "wall_s"]).to_pylist()
    assert status.dtype == np.uint8 and walls.dtype == np.float64
    for i, k in enumerate(table):
        assert (status[i] == _OK) == (by_key[k] == "ok")
    assert sorted(walls.tolist()) == sorted(r["wall_s"] for r in runs)


def test_remaining_time_medians_match_the_statistics_module():
    import statistics

    from tradespace.pipeline.eta import _Floats, _median

    rng = np.random.default_rng(7)
    vals, f = [], _Floats()
    # past two merges of the buffer, with ties (whole seconds) and an even count
    for x in rng.integers(0, 40, 2 * _Floats.BUFFER + 10).astype(float).tolist():
        vals.append(x)
        f.append(x)
        if len(vals) % 101 in (0, 1):
            assert _median(f) == statistics.median(vals)
    assert len(f) == len(vals) and _median(f) == statistics.median(vals)
    assert [f.kth(k) for k in (0, 500, len(vals) - 1)] == [sorted(vals)[k]
                                                          for k in (0, 500, len(vals) - 1)]
