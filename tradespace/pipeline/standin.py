"""A deterministic stand-in solver for pipeline tests, demos and solver plugins.

``--solver tradespace.pipeline.standin:closed_form_solve`` (or ``TRADESPACE_SOLVER``) runs the
whole pipeline without CasADi; the old path ``tradespace.runner:closed_form_solve``
still works.
"""

from __future__ import annotations

import math

import numpy as np

from ..model.constants import EARTH, INTERFACE_ALT_M
from .tasks import JobResult


def closed_form_solve(params: dict, warm: dict | None = None, *, cache: dict | None = None
                      ) -> JobResult:
    """A deterministic stand-in for the real solver, with the same contract.

    Not physics: the "skip-entry" ΔV is a fixed fraction of the pure plane change
    2V sin(Δi/2) at 130 km, nudged by the geometry, so results are checkable in closed
    form. For pipeline tests, demos (``--solver tradespace.pipeline.standin:closed_form_solve``)
    and as a template for solver plugins.
    """
    if cache is not None:
        cache["jobs"] = cache.get("jobs", 0) + 1
    di = params.get("delta_i_target_deg")
    if di is None:
        di = abs(params["heading_target_deg"])
    return JobResult(run=_closed_form_run(params, di, warm),
                     trajectory=_closed_form_trajectory(params, di),
                     warm={"delta_i_deg": np.array([di])})


def as_failure(result: JobResult, message: str,
               solver_status: str = "Infeasible_Problem_Detected", *,
               keep_trajectory: bool = False, **best_iterate: float) -> JobResult:
    """``result`` turned into a failed solve (in place, and returned), as a solver
    reports one: every result field NaN except the ``best_iterate`` values given (the
    best iterate's, e.g. ``delta_i_deg=8.1``), status ``failed`` with ``solver_status``
    and ``message``; the trajectory dropped unless ``keep_trajectory``."""
    from ..store.schema import RESULT_FIELDS

    result.run.update({k: math.nan for k in RESULT_FIELDS if k in result.run})
    result.run.update(best_iterate)
    result.run.update(status="failed", solver_status=solver_status, message=message)
    if not keep_trajectory:
        result.trajectory = None
    return result


def _closed_form_run(params: dict, di: float, warm: dict | None) -> dict:
    """The runs-row fields of the stand-in."""
    v130 = math.sqrt(EARTH.mu / (EARTH.radius + INTERFACE_ALT_M))
    vpark = math.sqrt(EARTH.mu / (EARTH.radius + 1e3 * params["parking_alt_km"]))
    dv_pc = 2 * v130 * math.sin(math.radians(di) / 2)
    dv_pc_park = 2 * vpark * math.sin(math.radians(di) / 2)
    fraction = 0.6 + 0.01 * (params["n_arms"] - 8) ** 2 / 8 + 0.02 * abs(
        params["arm_length_m"] - 4.52)
    dv = fraction * dv_pc
    return dict(status="ok", solver_status="Solve_Succeeded", iterations=8 if warm else 30,
                solve_s=0.0, build_s=0.0, message="closed-form stand-in",
                delta_i_deg=float(di), heading_f_deg=float(di), dv_deorbit_mps=dv / 2,
                dv_recirc_mps=dv / 2, dv_total_mps=dv, dv_plane_change_mps=dv_pc,
                dv_plane_change_parking_mps=dv_pc_park, savings_pct=100 * (1 - dv / dv_pc),
                savings_parking_pct=100 * (1 - dv / dv_pc_park), dv_mission_mps=dv * 1.1,
                savings_mission_pct=100 * (1 - 1.1 * dv / dv_pc_park), peak_dynamic_pressure_kpa=10.0,
                peak_load_factor_g=2.0, peak_heat_rate_w_cm2=100.0, heat_load_kj_cm2=20.0, duration_s=400.0,
                min_alt_km=70.0, mid_alt_km=70.0, reint_max_defect=0.0, reint_end_error=0.0)


def _closed_form_trajectory(params: dict, di: float) -> dict:
    """A trajectory of the right shape (n_intervals + 1 nodes, one column per arm)."""
    n = params["n_intervals"] + 1
    t = np.linspace(0.0, 400.0, n)
    traj = {"node": np.arange(n), "t_s": t, "alt_km": 130.0 - 60.0 * np.sin(np.pi * t / 400),
            "lon_deg": t / 20, "lat_deg": di * t / 400, "speed_mps": np.full(n, 7800.0),
            "fpa_deg": np.cos(np.pi * t / 400), "heading_deg": di * t / 400,
            "alpha_deg": np.append(np.full(n - 1, 9.0), np.nan),
            "bank_deg": np.append(np.full(n - 1, 90.0), np.nan),
            "dynamic_pressure_kpa": np.full(n, 10.0), "heat_rate_w_cm2": np.full(n, 100.0),
            "load_factor_g": np.full(n, 2.0)}
    for j in range(1, params["n_arms"] + 1):
        traj[f"arm{j}_deg"] = np.append(np.full(n - 1, 70.0 if j % 4 in (1, 3) else 18.0),
                                        np.nan)
    return traj


def _closed_form_warm(traj_df) -> dict:
    return {"delta_i_deg": np.array([float(traj_df["heading_deg"].iloc[-1])])}


closed_form_solve.warm_from_trajectory = _closed_form_warm
