"""Warm starts: which solved neighbour seeds a job, and that the seed is really used.

The scheduler's rule (tradespace.pipeline.scheduler): a grid job starts from its solved
grid neighbour nearest in normalised parameter space (each axis scaled to [0, 1] by
value), ties broken by the lowest grid index. The grids here space their values
unevenly, so "some solved neighbour" and "the nearest one" differ, and the distances
are written out by hand. Then the seed must reach the solver: through a whole run
with the stand-in solver (which reports 8 iterations from a warm start, 30 cold), and
through real solves of problem (28), whose iteration counts show the warm start (and
its IPOPT multipliers) at work.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tradespace.ocp.cache import DICT_KEY, BuildCache
from tradespace.pipeline.config import JobConfig
from tradespace.pipeline.jobsolve import solve_job
from tradespace.pipeline.run import run_study
from tradespace.pipeline.scheduler import Scheduler
from tradespace.pipeline.standin import closed_form_solve
from tradespace.study import loads_study


def _study(grid: str, name: str = "w", solver: str = "n_intervals = 10\n"):
    return loads_study(f'name = "{name}"\n[mission]\nmode = "max_ld"\n[solver]\n{solver}'
                       f"[grid]\n{grid}", f"{name}.toml")


def _key(study, **values) -> str:
    """The key of the study's job with these parameter values."""
    hits = [j.key for j in study.jobs
            if all(j.params[k] == pytest.approx(v) for k, v in values.items())]
    assert len(hits) == 1, values
    return hits[0]


def _seed_of(study, job: dict, solved: list[dict]) -> str | None:
    """The seed the scheduler gives ``job`` when the ``solved`` jobs are solved."""
    key = _key(study, **job)
    sched = Scheduler(study, [key], solved=[_key(study, **s) for s in solved])
    task = sched.next_task(allow_cold=False)
    assert task is not None and task[0] == key
    return task[1]


# ---------------------------------------------------------------- which seed

@pytest.mark.property
def test_nearest_solved_neighbour_seeds_the_job():
    """Δi ∈ {1, 2, 10}: Δi = 2 is 1/9 from Δi = 1 and 8/9 from Δi = 10 (range 9); with
    both solved it starts from Δi = 1. Mirrored, Δi ∈ {1, 9, 10}: from Δi = 10, the
    nearer one, though it has the higher grid index."""
    s = _study("delta_i_target_deg = [1, 2, 10]\n")
    sched = Scheduler(s, [_key(s, delta_i_target_deg=2)])
    assert sched.distance(_key(s, delta_i_target_deg=2),
                          _key(s, delta_i_target_deg=1)) == pytest.approx(1 / 9)
    assert _seed_of(s, {"delta_i_target_deg": 2},
                    [{"delta_i_target_deg": 1}, {"delta_i_target_deg": 10}]) == \
        _key(s, delta_i_target_deg=1)
    m = _study("delta_i_target_deg = [1, 9, 10]\n")
    assert _seed_of(m, {"delta_i_target_deg": 9},
                    [{"delta_i_target_deg": 1}, {"delta_i_target_deg": 10}]) == \
        _key(m, delta_i_target_deg=10)


@pytest.mark.property
def test_nearest_along_the_finer_axis_of_a_two_axis_grid():
    """arm_length_m ∈ {3, 5} (one step = 1 normalised), Δi ∈ {1, …, 5} (one step = 1/4).
    The job (3 m, 3°) with its neighbours (5 m, 3°) at distance 1 and (3 m, 4°) at 1/4
    solved starts from (3 m, 4°), whichever of the two comes first in the grid."""
    for order in ("arm_length_m = [3, 5]\ndelta_i_target_deg = [1, 2, 3, 4, 5]\n",
                  "delta_i_target_deg = [1, 2, 3, 4, 5]\narm_length_m = [3, 5]\n"):
        s = _study(order)
        seed = _seed_of(s, {"arm_length_m": 3, "delta_i_target_deg": 3},
                        [{"arm_length_m": 5, "delta_i_target_deg": 3},
                         {"arm_length_m": 3, "delta_i_target_deg": 4}])
        assert seed == _key(s, arm_length_m=3, delta_i_target_deg=4)


@pytest.mark.property
def test_equally_near_neighbours_tie_on_the_lowest_grid_index():
    """Δi ∈ {1, 2, 3}: Δi = 2 is 1/2 from both; the seed is Δi = 1 (grid index 0)."""
    s = _study("delta_i_target_deg = [1, 2, 3]\n")
    assert s.jobs[0].params["delta_i_target_deg"] == 1
    assert _seed_of(s, {"delta_i_target_deg": 2},
                    [{"delta_i_target_deg": 3}, {"delta_i_target_deg": 1}]) == s.jobs[0].key


@pytest.mark.end_to_end
def test_a_resumed_run_seeds_from_the_nearest_stored_neighbour(tmp_path):
    """Δi = 1 and 10 solved and stored; the grid grown to {1, 2, 10}: the new job's row
    records the warm start from Δi = 1 at distance 1/9, and the solver got the seed
    (the stand-in's warm solve takes 8 iterations, the cold first job's 30)."""
    first = _study("delta_i_target_deg = [1, 10]\n")
    run_study(first, tmp_path, executor="serial", solver=closed_form_solve)
    grown = _study("delta_i_target_deg = [1, 2, 10]\n")
    summary = run_study(grown, tmp_path, executor="serial", solver=closed_form_solve)
    assert (summary.already_ok, summary.ok) == (2, 1)
    runs = pd.read_parquet(tmp_path / "w" / "runs").set_index("delta_i_target_deg")
    row = runs.loc[2.0]
    assert row.warm_start_from == runs.loc[1.0, "key"]
    assert row.warm_start_distance == pytest.approx(1 / 9)
    assert row.attempts == 1 and row.iterations == 8
    assert pd.isna(runs.loc[1.0, "warm_start_from"]) and runs.loc[1.0, "iterations"] == 30


# ---------------------------------------------------------------- the seed is used

@pytest.fixture(scope="module")
def solved():
    """A small real problem (N = 20, max-L/D mode): Δi = 5° cold, its built NLP kept."""
    s = _study("delta_i_target_deg = [5, 5.5]\n", solver="n_intervals = 20\n")
    scratch = {DICT_KEY: BuildCache()}
    cold = solve_job(dict(s.jobs[0].params), cache=scratch)
    assert cold.run["status"] == "ok", cold.run["message"]
    return s, scratch, cold


@pytest.mark.end_to_end
def test_a_job_resolved_from_its_own_optimum_converges_at_once(solved):
    """Re-solving Δi = 5° from its own solution (states, controls and IPOPT's
    multipliers): the starting point already meets IPOPT's tolerance, a few iterations
    at most against the cold solve's ~20; without the warm start (or without its
    multipliers, which restarts the barrier) it takes as many as cold."""
    s, scratch, cold = solved
    again = solve_job(dict(s.jobs[0].params), cold.warm, cache=scratch)
    assert again.run["status"] == "ok"
    assert cold.run["iterations"] >= 10
    assert again.run["iterations"] <= 3
    assert again.run["dv_total_mps"] == pytest.approx(cold.run["dv_total_mps"], rel=1e-6)


@pytest.mark.end_to_end
def test_a_neighbour_starts_warm_and_succeeds_there(solved):
    """Δi = 5.5° from the Δi = 5° solution: the one attempt is the warm one and it
    succeeds; through the job solver it takes well under half the iterations of the
    same job solved cold."""
    s, scratch, cold = solved
    params = dict(s.jobs[1].params)
    config = JobConfig.from_params(params)
    sol = config.solve(config.solver(scratch[DICT_KEY]), cold.warm)
    assert [a[:2] for a in sol.attempts] == [("warm", "Solve_Succeeded")]
    assert sol.delta_i_deg == pytest.approx(5.5, abs=1e-6)
    warm = solve_job(params, cold.warm, cache=scratch)
    fresh = solve_job(params, cache=scratch)
    assert warm.run["status"] == fresh.run["status"] == "ok"
    assert warm.run["iterations"] < 0.5 * fresh.run["iterations"]
    np.testing.assert_allclose(warm.run["dv_total_mps"], fresh.run["dv_total_mps"], rtol=1e-4)
