"""Infeasibility proven, not searched for: a Δi target beyond what a heat-rate limit
allows fails fast with the limit named and the largest reachable Δi, which direct
target solves on either side of it confirm (within 0.1°); in a study the failure is
final (one attempt) and its reason is in ``null_reason`` and ``delta_i_reachable_deg``.

Small real solves: 20 intervals, the banded (max-L/D) mode, a short arm and a small nose
radius, so 90 W/cm² holds the skip well below a 14° plane change."""

from __future__ import annotations

import dataclasses
import math

import pandas as pd
import pytest

from tradespace.model.aero import MorphingAeroshell
from tradespace.ocp import Limits, SkipEntrySolver, SkipProblem, SolveOptions, Target
from tradespace.ocp import reach as R
from tradespace.pipeline.run import run_study
from tradespace.pipeline.status import failure_class, study_status
from tradespace.store import schema
from tradespace.study import loads_study

pytestmark = pytest.mark.end_to_end

N = 20
LIMIT = 90.0
VEHICLE = dict(arm_length_m=3.5, nose_radius_m=0.3)
REASON = f"infeasible: the {LIMIT:g} W/cm² heat-rate limit binds; the largest Δi reachable is "


def options(**kw) -> SolveOptions:
    # as the pipeline solves (tradespace.pipeline.config.options_from_params)
    return SolveOptions(n_intervals=N, warm_duals=True, one_solver=True, **kw)


@pytest.fixture(scope="module")
def solves():
    """A solve at 6° (reachable), then 14° warm from it (beyond the limit)."""
    solver = SkipEntrySolver(MorphingAeroshell(**VEHICLE), options=options(),
                             limits=Limits(heat_rate_w_cm2=LIMIT))
    low = solver.solve(Target("delta_i", 6.0))
    high = solver.solve(Target("delta_i", 14.0), warm=low)
    return solver, low, high


def test_unreachable_target_names_the_limit_and_the_reachable_delta_i(solves):
    _, low, high = solves
    assert low.success and not high.success
    reach = high.reach_delta_i_deg
    assert 6.0 < reach < 14.0
    assert high.message.startswith(REASON + f"{reach:.1f}° (target 14°")
    # the 6° neighbour rides on the limit, so the max-Δi solve comes first and settles
    # it: no target solve, no search over cold starts
    labels = [a[0] for a in high.attempts]
    assert labels == ["reach<-warm start"]
    # the iterate kept is the max-Δi optimum: at the limit, at the reachable Δi
    assert high.delta_i_deg == pytest.approx(reach, abs=1e-6)
    assert max(high.node_loads()["heat_rate_w_m2"]) / 1e4 == pytest.approx(LIMIT, rel=1e-4)


def test_direct_solves_confirm_the_reachable_delta_i(solves):
    """Just below the reach (0.1°) the target is met, under the limit at the nodes; just
    above it the full search (every start, no reach solve) finds no trajectory."""
    solver, low, high = solves
    reach = high.reach_delta_i_deg
    below = solver.solve(Target("delta_i", reach - 0.1), warm=low)
    assert below.success and below.delta_i_deg == pytest.approx(reach - 0.1, abs=1e-3)
    assert max(below.node_loads()["heat_rate_w_m2"]) / 1e4 <= LIMIT * (1 + 1e-6)
    searching = SkipEntrySolver(MorphingAeroshell(**VEHICLE),
                                options=options(prove_infeasible=False),
                                limits=Limits(heat_rate_w_cm2=LIMIT))
    above = searching.solve(Target("delta_i", reach + 0.1), warm=low)
    assert not above.success and math.isnan(above.reach_delta_i_deg)
    assert any(a[0].startswith("sim(") for a in above.attempts)   # it searched


def test_reachable_target_is_solved_not_refused(solves):
    """A target within the reach, beyond a neighbour riding on the limit, is solved."""
    solver, low, high = solves
    problem = SkipProblem(Target("delta_i", high.reach_delta_i_deg - 0.5),
                          MorphingAeroshell(**VEHICLE), limits=Limits(heat_rate_w_cm2=LIMIT))
    sol = solver.solve_problem(problem, warm=low)
    assert sol.success and not sol.message.startswith(R.INFEASIBLE_PREFIX)


def test_applies_only_to_delta_i_targets_under_a_limit():
    veh = MorphingAeroshell(**VEHICLE)
    lim = Limits(heat_rate_w_cm2=LIMIT)
    on = options()
    assert R.applies(SkipProblem(Target("delta_i", 5.0), veh, limits=lim), on)
    assert not R.applies(SkipProblem(Target("delta_i", 5.0), veh), on)
    assert not R.applies(SkipProblem(Target("heading", 5.0), veh, limits=lim), on)
    assert not R.applies(SkipProblem(Target("delta_i", 5.0), veh, limits=lim),
                         dataclasses.replace(on, prove_infeasible=False))
    # the store layer spells the prefix the same way (it cannot import the OCP layer)
    assert schema.INFEASIBLE_PREFIX == R.INFEASIBLE_PREFIX


STUDY = f"""name = "heat_limited"
[vehicle]
arm_length_m = {VEHICLE['arm_length_m']}
nose_radius_m = {VEHICLE['nose_radius_m']}
[mission]
max_heat_rate_w_cm2 = {LIMIT}
[solver]
n_intervals = {N}
[grid]
delta_i_target_deg = [6, 14]
"""


def test_study_records_the_infeasible_job_once_with_its_reason(solves, tmp_path):
    _, _, high = solves
    study = loads_study(STUDY, "heat_limited.toml")
    run_study(study, tmp_path, executor="serial")
    runs = pd.read_parquet(tmp_path / "heat_limited" / "runs").set_index("delta_i_target_deg")
    ok, bad = runs.loc[6.0], runs.loc[14.0]
    assert ok.status == "ok" and math.isnan(ok.delta_i_reachable_deg)
    assert bad.status == "failed" and bad.attempts == 1        # final: not retried
    assert bad.delta_i_reachable_deg == pytest.approx(high.reach_delta_i_deg, abs=1e-6)
    assert bad.null_reason.startswith("all results: " + REASON)
    assert bad.best_iterate_delta_i_deg == pytest.approx(bad.delta_i_reachable_deg, abs=1e-6)
    assert bad.best_iterate_peak_heat_rate_w_cm2 == pytest.approx(LIMIT, rel=0.02)
    text = study_status(study, tmp_path).format()
    assert f"1 × infeasible: the {LIMIT:g} W/cm² heat-rate limit binds\n" in text
    assert failure_class("Maximum_Iterations_Exceeded", bad.message) == failure_class(
        "Infeasible_Problem_Detected", bad.message)


def test_limit_values_at_a_trajectory_are_its_node_loads(solves):
    """The limit values the reach-first check reads off a neighbour's solution equal
    the node loads of that solution (an independent evaluation of the same physics)."""
    from tradespace.ocp.skip import vehicle_params
    from tradespace.ocp.strategy import SolveJob

    solver, low, _ = solves
    problem = SkipProblem(Target("delta_i", 14.0), low.vehicle,
                          limits=Limits(heat_rate_w_cm2=LIMIT))
    job = SolveJob(problem, solver.bounds(problem), vehicle_params(low.vehicle))
    values = R.limit_values_at(solver.ms, job, low.X, low.U, low.tf)
    peak = max(low.node_loads()["heat_rate_w_m2"]) / 1e4
    assert values["heat_rate_w_cm2"] == pytest.approx(peak, rel=1e-9)
    assert R.rides_on_a_limit(solver.ms, job, low.warm, solver.planet)
    lower = dataclasses.replace(problem, target=Target("delta_i", 5.0))
    job5 = SolveJob(lower, solver.bounds(lower), job.params)
    assert not R.rides_on_a_limit(solver.ms, job5, low.warm, solver.planet)  # below it
    same = dataclasses.replace(problem, target=Target("delta_i", 6.0))
    job6 = SolveJob(same, solver.bounds(same), job.params)
    assert not R.rides_on_a_limit(solver.ms, job6, low.warm, solver.planet)  # its own target


def test_solver_options_record_the_proof_only_where_it_acts():
    """``solver_options_json`` gains ``prove_infeasible`` for a Δi target under a limit;
    a study without a limit records exactly the options it did before."""
    from tradespace.pipeline.config import JobConfig

    limited = loads_study(STUDY, "heat_limited.toml").jobs[0].params
    free = loads_study(STUDY.replace(f"max_heat_rate_w_cm2 = {LIMIT}\n", ""),
                       "free.toml").jobs[0].params
    assert JobConfig.from_params(limited).solver_options()["prove_infeasible"] is True
    assert "prove_infeasible" not in JobConfig.from_params(free).solver_options()
