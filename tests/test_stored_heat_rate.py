"""The stored heat rates of a real solve are the vehicle's and the study's, not the
defaults'.

One small problem (28) solved through the job solver inside a run (N = 20 intervals,
Δi = 5°, max-L/D mode) with a nose radius of 1.2 m (default 0.5 m) and the heating
constant ``sutton_graves_1971`` (default ``paper``), read back from the store. Every
stored node's heat rate must be the Sutton–Graves flux recomputed here from the stored
altitude and speed,

    q̇ = k √(ρ/r_n) V³,  ρ = 1.225 exp(−h / 8500 m),  k = 1.7415e-4 kg^0.5/m,

converted from W/m² to W/cm²; the stored peak and heat load, which come from the dense
re-integration between the nodes, must agree with the same formula on the nodes to the
accuracy of the node sampling. With either default instead the values are off by
√(1.2/0.5) = 1.55 (nose) or 1.83/1.7415 = 1.051 (constant).
"""

from __future__ import annotations

import numpy as np
import pytest

from tradespace.ocp.cache import DICT_KEY, BuildCache
from tradespace.pipeline.jobsolve import solve_job
from tradespace.pipeline.run import run_study
from tradespace.store import Store
from tradespace.study import loads_study

pytestmark = pytest.mark.end_to_end

NOSE_M = 1.2
K_1971 = 1.7415e-4   # Sutton & Graves (1971), Earth air [kg^0.5/m]

STUDY = f"""
name = "heat"
[vehicle]
nose_radius_m = {NOSE_M}
heating_constant = "sutton_graves_1971"
[mission]
mode = "max_ld"
delta_i_target_deg = 5.0
[solver]
n_intervals = 20
"""


@pytest.fixture(scope="module")
def scratch():
    """The runner's per-process scratch dict: one built NLP for the module."""
    return {DICT_KEY: BuildCache()}


@pytest.fixture(scope="module")
def stored(tmp_path_factory, scratch):
    """The study solved by run_study with the real job solver; its row and nodes."""
    root = tmp_path_factory.mktemp("store")
    study = loads_study(STUDY, "heat.toml")

    def solver(params, warm=None, *, cache=None):
        return solve_job(params, warm, cache=scratch)

    summary = run_study(study, root, executor="serial", solver=solver)
    assert summary.ok == 1
    store = Store(root)
    row = store.read_runs("heat").iloc[0]
    nodes = store.read_trajectory("heat", row.key).sort_values("node")
    return row, nodes


def _sutton_graves_w_cm2(nodes) -> np.ndarray:
    return _q_w_cm2(nodes.alt_km.to_numpy() * 1e3, nodes.speed_mps.to_numpy())


def _q_w_cm2(h_m, v_mps) -> np.ndarray:
    rho = 1.225 * np.exp(-np.asarray(h_m) / 8500.0)
    return K_1971 * np.sqrt(rho / NOSE_M) * np.asarray(v_mps) ** 3 / 1e4


def test_the_row_is_the_study_s_vehicle(stored):
    row, nodes = stored
    assert row.status == "ok" and row.nose_radius_m == NOSE_M
    assert row.heating_constant == "sutton_graves_1971"
    assert len(nodes) == 21


def test_stored_node_heat_rates_are_sutton_graves_with_the_vehicle_s_nose(stored):
    _, nodes = stored
    expected = _sutton_graves_w_cm2(nodes)
    assert expected.max() > 10.0            # a real entry: tens of W/cm²
    np.testing.assert_allclose(nodes.heat_rate_w_cm2.to_numpy(), expected, rtol=1e-9)


def test_stored_peak_and_heat_load_are_the_same_physics_between_the_nodes(stored):
    """The peak over the dense re-integration is at least the largest node value and
    exceeds it by less than 2 % (measured 0.16 %: the nodes are 20 s apart around a
    smooth maximum); the heat load, ∫ q̇ dt, agrees with the trapezoid rule on the 21
    nodes to 1 % (measured 0.06 %). Both far below the 5 % and 55 % a default constant
    or nose radius would make."""
    row, nodes = stored
    q = _sutton_graves_w_cm2(nodes)
    assert q.max() <= row.peak_heat_rate_w_cm2 <= 1.02 * q.max()
    t = nodes.t_s.to_numpy()
    load_kj_cm2 = float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(t))) / 1e3   # W/cm² s → kJ/cm²
    assert row.heat_load_kj_cm2 == pytest.approx(load_kj_cm2, rel=0.01)


def test_stored_peak_and_heat_load_are_those_of_the_dense_states(scratch):
    """The same job solved directly and mapped onto its row: the row's peak heat rate is
    the largest q̇ over the re-integration's dense states and the nodes, and its heat
    load the trapezoid rule over the dense samples (kJ/cm²), both recomputed here."""
    from tradespace.model.constants import EARTH
    from tradespace.pipeline.config import JobConfig
    from tradespace.pipeline.jobsolve import solution_result

    params = dict(loads_study(STUDY, "heat.toml").jobs[0].params)
    config = JobConfig.from_params(params)
    sol = config.solve(config.solver(scratch[DICT_KEY]))
    assert sol.success, sol.message
    run = solution_result(sol).run
    ri = sol.reint
    dense = _q_w_cm2(ri.x[:, 0] - EARTH.radius, ri.x[:, 3])
    nodes = _q_w_cm2(sol.X[:, 0] - EARTH.radius, sol.X[:, 3])
    assert dense.max() > nodes.max()            # the pulse peaks between two nodes
    assert run["peak_heat_rate_w_cm2"] == pytest.approx(max(dense.max(), nodes.max()),
                                                        rel=1e-9)
    load = float(np.sum(0.5 * (dense[1:] + dense[:-1]) * np.diff(ri.t))) / 1e3
    assert run["heat_load_kj_cm2"] == pytest.approx(load, rel=1e-9)
