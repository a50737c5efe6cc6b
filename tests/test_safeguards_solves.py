"""The safeguards with real solves of problem (28) (30 intervals, morphing_value's
vehicle and settings).

* Continuation: the free solve at Δi = 20° under 100 W/cm², cold, reaches the limit
  from the unlimited optimum in at most 200 IPOPT iterations in all (every solve of
  the path counted), where the cold path without it takes over a thousand.
* A sweep of the points of studies/morphing_value.toml that showed local optima (Δi 5°
  and 20°, with and without the limit, all three modes), for the total-ΔV objective
  and the paper's: after the sweep and its checks, free is nowhere worse than a nested
  mode (rigid or banded) at the same point or than itself under the limit (1e-6
  relative, in the objective each minimises), and no row graded ok costs more than the
  propulsive plane change at 130 km, 2 √(μ/r) sin(Δi/2) computed here from μ and R.
* A study that triggers none of this (studies/geometry_trade.toml: one mode, no limit)
  keeps its job keys and numbers: its first job, which its sweep solved cold, gives
  the committed report's ΔV to the last bit.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pandas as pd
import pytest

from tradespace.model.constants import EARTH
from tradespace.ocp.cache import BuildCache
from tradespace.pipeline.config import JobConfig
from tradespace.pipeline.jobsolve import solve_job
from tradespace.pipeline.run import run_study
from tradespace.store import Store
from tradespace.study import load_study, loads_study

ROOT = Path(__file__).resolve().parents[1]
BASE = dict(n_arms=8, arm_length_m=4.52, nose_radius_m=0.5, mass_kg=1250.0,
            parking_alt_km=500.0, objective="interface_sum", n_intervals=30,
            max_wall_s=60.0)


def _solve(limit_continuation: bool, cache: BuildCache):
    params = dict(BASE, mode="free", delta_i_target_deg=20.0, max_heat_rate_w_cm2=100.0)
    cfg = JobConfig.from_params(params)
    cfg = dataclasses.replace(cfg, options=dataclasses.replace(
        cfg.options, limit_continuation=limit_continuation))
    return cfg.solve(cfg.solver(cache))


def test_continuation_reaches_the_heat_limit_in_at_most_200_iterations():
    cache = BuildCache()
    sol = _solve(True, cache)
    assert sol.success
    assert sum(a[3] for a in sol.attempts) == sol.iterations <= 200
    labels = [a[0] for a in sol.attempts]
    assert labels[-1] == "limit@s2" and any(x.startswith("unlimited/") for x in labels)
    # the limit holds at the nodes (the NLP's constraint) and binds
    heat = sol.node_loads()["heat_rate_w_m2"] / 1e4
    assert heat.max() <= 100.0 * (1 + 1e-6)
    assert heat.max() > 99.0
    cold = _solve(False, cache)
    assert cold.iterations > 3 * sol.iterations


STUDY = """
name = "mv_points"
[vehicle]
n_arms = 8
arm_length_m = 4.52
nose_radius_m = 0.5
mass_kg = 1250.0
[mission]
parking_alt_km = 500.0
objective = "{objective}"
[solver]
n_intervals = 30
max_wall_s = 60.0
[grid]
mode = ["rigid", "max_ld", "free"]
delta_i_target_deg = [5.0, 20.0]
max_heat_rate_w_cm2 = ["none", 100.0]
"""


def _objective(row, objective: str) -> float:
    d0, df = row.dv_deorbit_mps, row.dv_recirc_mps
    return d0 + df if objective == "interface_sum" else math.hypot(d0, df)


@pytest.mark.parametrize("objective", ["interface_sum", "interface"])
def test_free_is_never_worse_than_a_nested_problem_after_a_sweep(tmp_path, objective):
    s = loads_study(STUDY.format(objective=objective), "mv_points.toml")
    run_study(s, tmp_path, executor="serial")
    runs = Store(tmp_path).read_runs("mv_points")
    runs["limit"] = runs.max_heat_rate_w_cm2.fillna(math.inf)
    ok = runs[runs.status == "ok"]
    assert ok.quality.notna().all() and runs[runs.status != "ok"].quality.isna().all()
    v130 = math.sqrt(EARTH.mu / (EARTH.radius + 130e3))
    for _, r in ok[ok.quality == "ok"].iterrows():
        assert r.dv_total_mps <= 2 * v130 * math.sin(math.radians(r.delta_i_deg) / 2)
    for _, free in ok[ok["mode"] == "free"].iterrows():
        inner = ok[(ok.delta_i_target_deg == free.delta_i_target_deg)
                   & (ok.limit <= free.limit) & (ok.key != free.key)]
        for _, r in inner.iterrows():
            assert _objective(free, objective) <= _objective(r, objective) * (1 + 1e-6), (
                free["mode"], free.limit, r["mode"], r.limit)
    # the nested point that trapped free at Δi = 5° under the limit is there
    at5 = ok[(ok.delta_i_target_deg == 5.0) & (ok["mode"] == "rigid")]
    assert len(at5) == 2


def test_a_study_without_the_features_keeps_keys_and_numbers():
    study = load_study(ROOT / "studies" / "geometry_trade.toml")
    ref = pd.read_csv(ROOT / "reports" / "geometry_trade" / "tables" / "results.csv")
    assert set(study.iter_keys()) == set(ref.key)
    job = study.job_at(0)   # the sweep's first job: a cold start (scheduler rule)
    out = solve_job(dict(job.params))
    assert out.run["dv_total_mps"] == float(ref.set_index("key").dv_total_mps[job.key])
