"""Real solves through the job solver (tradespace.pipeline.jobsolve), each a few seconds:
free mode on the paper's case 2, multistart, the warm start from a stored trajectory,
interface_alt_max_km, and the solution -> columns mappings checked against physics
computed here.

The built NLPs are shared through one module-scoped BuildCache (the per-process
scratch dict the runner gives solve_job), so each vehicle family is built once.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tradespace.model.constants import DEG, EARTH
from tradespace.ocp.cache import DICT_KEY, BuildCache
from tradespace.pipeline.config import JobConfig
from tradespace.pipeline.jobsolve import (
    run_columns,
    solve_job,
    trajectory_columns,
    warm_from_trajectory,
)
from tradespace.pipeline.run import run_study
from tradespace.store import Store
from tradespace.store.schema import RESULT_FIELDS
from tradespace.study import load_study, loads_study

ROOT = Path(__file__).resolve().parent.parent
R = EARTH.radius


@pytest.fixture(scope="module")
def scratch():
    """The per-process scratch dict of the runner, holding the BuildCache."""
    return {DICT_KEY: BuildCache()}


def _case2(**changes) -> dict:
    """The paper's case 2 at Δi = 28.5° (studies/paper_case2.toml), single start."""
    params = dict(load_study(ROOT / "studies" / "paper_case2.toml").jobs[0].params)
    assert params["delta_i_target_deg"] == 28.5 and params["mode"] == "free"
    params.update(multistart=False)
    params.update(changes)
    return params


def _solve(params: dict, scratch: dict, warm=None):
    config = JobConfig.from_params(params)
    return config, config.solve(config.solver(scratch[DICT_KEY]), warm)


@pytest.fixture(scope="module")
def case2_max_ld(scratch):
    return _solve(_case2(mode="max_ld"), scratch)


@pytest.fixture(scope="module")
def case2_free(scratch):
    return _solve(_case2(), scratch)


def _dense_alt_km_at(sol, t) -> float:
    ri = sol.reint
    return float(np.interp(t, ri.t, ri.x[:, 0]) - R) / 1e3


def test_free_mode_case2(case2_free, case2_max_ld):
    """Case 2 is solved in free mode (the full control box): it converges on target,
    its middle node sits in the 50-60 km band (IPOPT's constraint tolerance: 1e-6 of
    the 10 km scale, 1 cm) on the NLP's nodes and on the DOP853 re-integration, and its
    cost is at most the max-L/D-banded optimum's: the banded problem's feasible set is
    a subset of the free one's, and free mode starts from the banded optimum."""
    config, free = case2_free
    _, banded = case2_max_ld
    assert config.problem.mode == "free" and config.problem.mid_band_km == (50.0, 60.0)
    assert free.success, free.message
    assert banded.success, banded.message
    assert free.delta_i_deg == pytest.approx(28.5, abs=1e-6)
    N = free.U.shape[0]
    t_mid = free.t[N // 2]
    assert t_mid == pytest.approx(free.tf / 2, rel=1e-12)
    mid_nodes = (free.X[N // 2, 0] - R) / 1e3
    mid_dense = _dense_alt_km_at(free, t_mid)
    for h in (mid_nodes, mid_dense, free.mid_alt_km):
        assert 50.0 - 1e-5 <= h <= 60.0 + 1e-5, h
    # the continuous re-integration from the entry reaches the middle node within the
    # RK4 error accumulated over half the skip: measured 2.8 m; 10 m as in test_ocp
    assert abs(mid_dense - mid_nodes) < 10e-3
    assert free.objective <= banded.objective * (1 + 1e-9)
    assert free.dv_total_mps < banded.dv_total_mps
    # the free controls leave the max-L/D bands somewhere (otherwise free = banded)
    U = free.U / DEG
    assert np.any(U[:, 0] < 68.0 - 1e-3) or np.any(U[:, [1, 2, 3]] > 20.0 + 1e-3)


def test_multistart_keeps_the_best_of_its_guesses(scratch, case2_max_ld):
    """multistart = true tries MULTISTART_GUESSES simulated guesses (the single start's
    guess is the first of them) and keeps the best solution: its cost is at most the
    single start's."""
    from tradespace.pipeline.config import MULTISTART_GUESSES

    _, single = case2_max_ld
    config, multi = _solve(_case2(mode="max_ld", multistart=True), scratch)
    assert config.options.multistart == MULTISTART_GUESSES == 3
    assert multi.success, multi.message
    sims = [a for a in multi.attempts if a[0].startswith("sim(")]
    assert len(sims) == MULTISTART_GUESSES
    assert [a[0] for a in single.attempts if a[0].startswith("sim(")] == [sims[0][0]]
    assert multi.objective <= single.objective * (1 + 1e-9)
    assert multi.objective == pytest.approx(min(a[2] for a in sims if
                                                a[1] == "Solve_Succeeded"), rel=1e-9)


def test_warm_start_from_a_stored_trajectory(tmp_path, scratch):
    """A job solved and stored by run_study, its trajectory read back from the store:
    warm_from_trajectory reproduces the solution's nodes and controls to 1e-9 (the
    store keeps float64), and the re-solve from it lands on the same optimum with fewer
    IPOPT iterations than the cold solve.

    Same optimum: ΔV to 1e-7 relative. The stored trajectory carries no multipliers,
    so IPOPT restarts its barrier from the primal optimum and stops within its
    tolerance (1e-8, scaled) again: measured 1.1e-8 (case 1, Δi = 1°) and 4.4e-8
    (case 2 banded); 1e-9 is below what IPOPT's stopping test resolves.
    """
    s = loads_study('name = "w"\n[mission]\nmode = "max_ld"\n[solver]\nn_intervals = 50\n'
                    "max_wall_s = 60\n[grid]\ndelta_i_target_deg = [10]\n", "w.toml")

    def solver(params, warm=None, *, cache=None):   # the module's built NLPs
        return solve_job(params, warm, cache=scratch)

    summary = run_study(s, tmp_path, executor="serial", solver=solver)
    assert summary.ok == 1
    store = Store(tmp_path)
    row = store.read_runs("w").iloc[0]
    traj = store.read_trajectory("w", row.key).sort_values("node")
    assert len(traj) == 51
    # the stored peaks are never below a stored node
    assert row.peak_load_factor_g >= traj.load_factor_g.max() and row.peak_dynamic_pressure_kpa >= traj.dynamic_pressure_kpa.max()
    assert row.peak_heat_rate_w_cm2 >= traj.heat_rate_w_cm2.max()
    params = dict(s.jobs[0].params)
    # the mapping back is lossless: the nodes and controls, rebuilt here from the
    # stored columns (degrees, altitude above R)
    w = warm_from_trajectory(traj)
    X = np.column_stack([traj.alt_km * 1e3 + R, np.radians(traj.lon_deg), np.radians(traj.lat_deg),
                         traj.speed_mps, np.radians(traj.fpa_deg),
                         np.radians(traj.heading_deg)])
    U = np.radians(np.column_stack([traj[f"arm{j}_deg"] for j in range(1, 9)]
                                   + [traj.alpha_deg, traj.bank_deg]))[:-1]
    np.testing.assert_allclose(w["X"], X, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(w["U"], U, rtol=1e-9, atol=1e-12)
    assert w["tf"] == pytest.approx(row.duration_s, rel=1e-9)
    # the re-solve from it
    warm = solve_job(params, w, cache=scratch)
    assert warm.run["status"] == "ok", warm.run["message"]
    assert warm.run["dv_total_mps"] == pytest.approx(row.dv_total_mps, rel=1e-7)
    assert warm.run["delta_i_deg"] == pytest.approx(10.0, abs=1e-6)
    assert 0 < warm.run["iterations"] < row.iterations
    np.testing.assert_allclose(warm.trajectory["alt_km"], traj["alt_km"], atol=1e-3)  # 1 m


def test_interface_alt_max_km_bounds_entry_and_exit(scratch):
    """interface_alt_max_km caps the entry and exit interface altitudes (docs/model.md
    §6: they are free in [130 km, max]); at 130 km both are pinned to the interface."""
    from tradespace.ocp.skip import make_bounds

    params = _case2(mode="max_ld", mid_alt_min_km=None, mid_alt_max_km=None,
                    delta_i_target_deg=10.0, interface_alt_max_km=130.0)
    config = JobConfig.from_params(params)
    assert config.problem.boxes.interface_alt_max_m == 130e3
    b = make_bounds(config.problem.vehicle, 50, config.problem.target, mode=config.problem.mode, bands=config.problem.bands,
                    boxes=config.problem.boxes)
    for k in (0, 50):
        assert np.asarray(b.x_ub)[k, 0] == pytest.approx(R + 130e3, abs=1e-6)
        assert np.asarray(b.x_lb)[k, 0] == pytest.approx(R + 130e3, abs=1e-6)
    assert JobConfig.from_params(dict(params, interface_alt_max_km=None)).problem.boxes \
        .interface_alt_max_m == 300e3   # the default box
    _, sol = _solve(params, scratch)
    assert sol.success, sol.message
    for k in (0, -1):
        assert (sol.X[k, 0] - R) == pytest.approx(130e3, abs=0.01)   # 1 cm: IPOPT bound tol


def test_run_and_trajectory_columns_are_the_physics(case2_free):
    """The runs-row and trajectory columns of a solution, recomputed here from its
    states, controls and constants: unit conversions, the plane-change baselines
    2 V_c sin(Δi/2) at 130 and 500 km, the savings, q = ½ρV², Sutton-Graves with the
    paper's k = 1.83e-4, and controls null at the last node."""
    _, sol = case2_free
    run = run_columns(sol)
    assert set(RESULT_FIELDS) <= set(run) | {"build_s"}
    di = math.radians(run["delta_i_deg"])
    assert run["delta_i_deg"] == pytest.approx(28.5, abs=1e-6)
    pc130 = 2 * math.sqrt(EARTH.mu / (R + 130e3)) * math.sin(di / 2)
    pc500 = 2 * math.sqrt(EARTH.mu / (R + 500e3)) * math.sin(di / 2)
    assert run["plane_change_alt_km"] == 130.0
    assert run["dv_plane_change_mps"] == pytest.approx(pc130, rel=1e-9)
    assert run["dv_plane_change_parking_mps"] == pytest.approx(pc500, rel=1e-9)
    assert run["savings_pct"] == pytest.approx(100 * (1 - run["dv_total_mps"] / pc130),
                                               rel=1e-9)
    assert run["savings_parking_pct"] == pytest.approx(
        100 * (1 - run["dv_total_mps"] / pc500), rel=1e-9)
    assert run["dv_total_mps"] == pytest.approx(run["dv_deorbit_mps"] + run["dv_recirc_mps"],
                                                rel=1e-12)
    assert run["duration_s"] == pytest.approx(sol.tf) and run["status"] == "ok"
    assert run["min_alt_km"] == pytest.approx((sol.X[:, 0].min() - R) / 1e3, rel=1e-12)
    assert run["mid_alt_km"] == pytest.approx((sol.X[25, 0] - R) / 1e3, rel=1e-12)
    assert isinstance(run["iterations"], int) and run["iterations"] == sol.iterations

    tr = trajectory_columns(sol)
    n = sol.X.shape[0]
    assert all(len(v) == n for v in tr.values())
    np.testing.assert_array_equal(tr["node"], np.arange(n))
    np.testing.assert_allclose(tr["alt_km"], (sol.X[:, 0] - R) / 1e3, rtol=1e-15)
    np.testing.assert_allclose(tr["heading_deg"], np.degrees(sol.X[:, 5]), rtol=1e-12)
    np.testing.assert_allclose(tr["fpa_deg"], np.degrees(sol.X[:, 4]), rtol=1e-12)
    for j in range(8):
        np.testing.assert_allclose(tr[f"arm{j + 1}_deg"][:-1], np.degrees(sol.U[:, j]),
                                   rtol=1e-12)
    np.testing.assert_allclose(tr["alpha_deg"][:-1], np.degrees(sol.U[:, 8]), rtol=1e-12)
    np.testing.assert_allclose(tr["bank_deg"][:-1], np.degrees(sol.U[:, 9]), rtol=1e-12)
    for c in ("alpha_deg", "bank_deg", "arm1_deg", "arm8_deg"):
        assert math.isnan(tr[c][-1])
    rho = EARTH.rho_sl * np.exp(-(sol.X[:, 0] - R) / EARTH.scale_height)
    v = sol.X[:, 3]
    np.testing.assert_allclose(tr["dynamic_pressure_kpa"], 0.5 * rho * v**2 / 1e3, rtol=1e-12)
    np.testing.assert_allclose(tr["heat_rate_w_cm2"],
                               1.83e-4 * np.sqrt(rho / 0.5) * v**3 / 1e4, rtol=1e-12)
    # the warm start of the row is the solution itself
    w = warm_from_trajectory(pd.DataFrame(tr))
    np.testing.assert_allclose(w["X"], sol.X, rtol=1e-12)


def test_solve_job_failures_become_failed_rows(scratch):
    """Bad parameters and a solve that cannot converge come back as failed rows with
    the reason, never as an exception."""
    bad = solve_job(_case2(delta_i_target_deg=None), cache=scratch)
    assert bad.run["status"] == "failed" and bad.run["solver_status"] == "error"
    assert "ValueError" in bad.run["message"] and "exactly one of" in bad.run["message"]
    assert bad.trajectory is None and bad.warm is None
    assert all(math.isnan(bad.run[k]) for k in ("dv_total_mps", "peak_load_factor_g", "savings_pct"))
    short = solve_job(_case2(mode="max_ld", max_iter=3, n_intervals=10), cache=scratch)
    assert short.run["status"] == "failed"
    assert short.run["solver_status"] != "Solve_Succeeded"
    assert short.warm is None   # a failed solve seeds nobody
