"""One sweep job → one problem-(28) solve → one runs row and one trajectory.

This is where the pipeline (study, runner, store) meets the optimal-control layer: a
job's canonical parameters become a :class:`~tradespace.pipeline.config.JobConfig`,
and the solution (physical arrays and metrics, :class:`~tradespace.ocp.SkipSolution`)
is mapped here onto the columns of the results database (:mod:`tradespace.store.schema`).
It never raises for solver trouble: a failed solve comes back as ``status = "failed"``
with the reason and the best iterate (which the row builder moves to the
``best_iterate_*`` diagnostics, :func:`tradespace.store.schema.failed_row_results`). A null
result comes with its reason (``null_reasons``, recorded in the ``null_reason``
column), and each result carries the solver options and library versions it was
computed with (``solver_options_json``, ``versions_json``).

The runner finds the solver as ``tradespace.pipeline.jobsolve:solve_job`` (the default of
``--solver``) and its companion :func:`warm_from_trajectory` in the same module.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np

from ..model.constants import DEG, EARTH, INTERFACE_ALT_M
from ..model.orbit import mission_dv
from ..model.sizing import propellant_mass_kg
from ..ocp.cache import DEFAULT_CACHE, DICT_KEY, BuildCache
from ..ocp.skip import STATE_SCALE
from ..store.schema import NOT_OPTIMIZED, RESULT_FIELDS
from ..study.parameters import OPTIMIZABLE
from .config import JobConfig
from .rows import versions_json
from .tasks import JobResult


def job_build_cache(cache: dict | None) -> BuildCache:
    """The process's cache of built NLPs: kept in the runner's per-process scratch dict
    (one entry of it), or the OCP layer's process-wide default without one."""
    if cache is None:
        return DEFAULT_CACHE
    bc = cache.get(DICT_KEY)
    if not isinstance(bc, BuildCache):
        bc = cache[DICT_KEY] = BuildCache()
    return bc


def solve_job(params: dict, warm: dict | None = None, *,
              cache: dict | None = None, extra_starts=()) -> JobResult:
    """Solve one job: its runs-row fields, its trajectory columns and its warm start.
    ``extra_starts``: warm-start dicts of nested problems' solutions, each tried, the
    best answer kept."""
    t0 = time.perf_counter()
    build_cache = job_build_cache(cache)
    built_before = build_cache.build_s
    options_json = None
    try:
        config = JobConfig.from_params(params)
        options_json = json.dumps(config.solver_options(), sort_keys=True)
        sol = config.solve(config.solver(build_cache), warm, extra_starts)
    except Exception as exc:  # bad parameters or an unexpected error: a failed row
        run = {k: math.nan for k in RESULT_FIELDS}
        run.update(status="failed", solver_status="error", iterations=0,
                   solve_s=time.perf_counter() - t0, build_s=0.0,
                   message=f"{type(exc).__name__}: {exc}", versions_json=versions_json(),
                   solver_options_json=options_json)
        return JobResult(run)
    out = solution_result(sol, config.problem.isp_s)
    # build time this job paid for (0 when the process's cached solver served it)
    out.run["build_s"] = build_cache.build_s - built_before
    out.run["versions_json"] = versions_json()
    out.run["solver_options_json"] = options_json
    return out


# ---------------------------------------------------------------- solution → columns

def run_columns(sol, isp_s: float | None = None) -> dict:
    """The runs-table result and solver-record columns of a solution (``isp_s``: the
    study's specific impulse of the gross mass, None without)."""
    R = sol.planet.radius
    reint = sol.reint
    run = {
        "delta_i_deg": sol.delta_i_deg,
        "heading_f_deg": sol.heading_f_deg,
        "dv_deorbit_mps": sol.dv_deorbit_mps,
        "dv_recirc_mps": sol.dv_recirc_mps,
        "dv_total_mps": sol.dv_total_mps,
        "plane_change_alt_km": INTERFACE_ALT_M / 1e3,
        "dv_plane_change_mps": sol.dv_plane_change_130_mps,
        "dv_plane_change_parking_mps": sol.dv_plane_change_parking_mps,
        "savings_pct": sol.savings_pct,
        "savings_parking_pct": sol.savings_parking_pct,
        "dv_mission_mps": sol.dv_mission_mps,
        "savings_mission_pct": sol.savings_mission_pct,
        **sol.metrics,
        "duration_s": sol.tf,
        "min_alt_km": float(np.min(sol.X[:, 0]) - R) / 1e3,
        "mid_alt_km": sol.mid_alt_km,
        "reint_max_defect": reint.max_defect if reint is not None else math.nan,
        # end-state error in scaled units, comparable with the per-interval defect
        "reint_end_error": (float(np.max(np.abs(reint.end_error) / np.asarray(STATE_SCALE)))
                            if reint is not None else math.nan),
    }
    run.update(mass_columns(sol))
    design, design_why = design_columns(sol, isp_s)
    run.update(design)
    run["delta_i_reachable_deg"] = sol.reach_delta_i_deg
    run = {k: float(v) for k, v in run.items()}
    run.update(status="ok" if sol.success else "failed", solver_status=sol.status,
               message=sol.message, iterations=int(sol.iterations), solve_s=float(sol.solve_s),
               build_s=float(sol.build_s))
    reasons = {**null_reasons(sol, run), **design_why}
    if reasons:
        run["null_reasons"] = reasons
    return run


_REINT_COLUMNS = ("reint_max_defect", "reint_end_error", "peak_dynamic_pressure_kpa",
                  "peak_load_factor_g", "peak_heat_rate_w_cm2", "heat_load_kj_cm2")


def null_reasons(sol, run: dict) -> dict:
    """Why result columns of a solution are null (NaN): column → reason. The mission
    budget gives its own (e.g. the entry conic's apoapsis below the parking orbit);
    the re-integration's columns say whether it was off or failed."""
    out = {}
    if not math.isfinite(run["dv_mission_mps"]):
        why = "mission budget undefined"
        try:
            mdv = mission_dv(tuple(sol.X[0]), 0.0, tuple(sol.X[-1]), sol.tf, sol.planet,
                             sol.parking_alt_km * 1e3)
            why = mdv.reason or why
        except Exception as exc:  # non-finite states
            why = f"mission budget not computable ({type(exc).__name__}: {exc})"
        out["dv_mission_mps"] = out["savings_mission_pct"] = why
    if not (run["dv_plane_change_parking_mps"] > 0):
        out.setdefault("savings_mission_pct", "no plane change to compare with (Δi = 0)")
        out["savings_parking_pct"] = "no plane change to compare with (Δi = 0)"
    if not (run["dv_plane_change_mps"] > 0):
        out["savings_pct"] = "no plane change to compare with (Δi = 0)"
    if sol.reint is None:
        why = ("re-integration failed (see message)" if "re-integration failed" in
               (sol.message or "") else "re-integration not run (non-finite iterate or off)")
        for c in _REINT_COLUMNS:
            if not math.isfinite(run[c]):
                out[c] = why
    return out


def mass_columns(sol) -> dict:
    """The entry-mass columns: the sized breakdown of a sized vehicle (``sol.sizing``)
    or, for a fixed mass, only ``entry_mass_kg`` = the vehicle's mass (the others null)."""
    if sol.sizing is not None:
        return sol.sizing.columns()
    out = {k: math.nan for k in ("payload_fraction", "mass_arms_kg", "mass_fabric_kg",
                                 "mass_nose_tps_kg", "mass_actuators_kg", "sizing_iterations")}
    out["entry_mass_kg"] = float(getattr(sol.vehicle, "mass_kg", math.nan))
    return out


def design_columns(sol, isp_s: float | None) -> tuple[dict, dict]:
    """(columns, null reasons) of the design results: ``optimal_<name>`` of each
    optimised vehicle field (``sol.design``), and for a sized vehicle the propellant of
    the mission ΔV by the rocket equation with the study's ``isp_s`` and the gross mass
    entry_mass_kg + propellant_mass_kg."""
    cols, why = {}, {}
    for name in OPTIMIZABLE:
        v = sol.design.get(name)
        cols[f"optimal_{name}"] = math.nan if v is None else float(v)
        if v is None:
            why[f"optimal_{name}"] = NOT_OPTIMIZED
    cols["gross_mass_kg"] = cols["propellant_mass_kg"] = math.nan
    if sol.sizing is None:
        return cols, why  # null by design: mass_model fixed (schema.SIZED_ONLY)
    dv = float(sol.dv_mission_mps)
    if isp_s is None or not math.isfinite(dv):
        reason = "no isp_s given" if isp_s is None else "mission budget undefined"
        why["gross_mass_kg"] = why["propellant_mass_kg"] = reason
        return cols, why
    entry = float(sol.sizing.entry_mass_kg)
    cols["propellant_mass_kg"] = prop = propellant_mass_kg(entry, dv, isp_s)
    cols["gross_mass_kg"] = entry + prop
    return cols, why


def _control_column(name: str) -> str:
    if name == "alpha":
        return "alpha_deg"
    if name.startswith("u") and name[1:].isdigit():
        return f"arm{name[1:]}_deg"
    return f"{name}_ctl"


def trajectory_columns(sol) -> dict:
    """Node-wise columns of the trajectories table (controls null at the last node)."""
    R = sol.planet.radius
    X, U = sol.X, sol.U
    Ue = np.vstack([U, np.full((1, U.shape[1]), np.nan)])
    cols = {
        "node": np.arange(X.shape[0]),
        "t_s": sol.t,
        "alt_km": (X[:, 0] - R) / 1e3,
        "lon_deg": X[:, 1] / DEG,
        "lat_deg": X[:, 2] / DEG,
        "speed_mps": X[:, 3],
        "fpa_deg": X[:, 4] / DEG,
        "heading_deg": X[:, 5] / DEG,
    }
    for i, name in enumerate(sol.vehicle.control_names):
        col = _control_column(name)
        cols[col] = Ue[:, i] / DEG if col.endswith("_deg") else Ue[:, i]
    cols["bank_deg"] = Ue[:, -1] / DEG
    loads = sol.node_loads()
    cols["dynamic_pressure_kpa"] = loads["q_pa"] / 1e3
    cols["heat_rate_w_cm2"] = loads["heat_rate_w_m2"] / 1e4
    cols["load_factor_g"] = loads["load_factor_g"]
    cols["density_kg_m3"] = loads["density_kg_m3"]
    return cols


#: Stored peaks and the trajectory column each must not fall below.
_PEAK_OF = {"peak_dynamic_pressure_kpa": "dynamic_pressure_kpa",
            "peak_heat_rate_w_cm2": "heat_rate_w_cm2", "peak_load_factor_g": "load_factor_g"}


def solution_result(sol, isp_s: float | None = None) -> JobResult:
    """The job result of a solution: runs columns (``isp_s`` as for :func:`run_columns`),
    trajectory (when finite), warm start.

    A stored peak is the largest value over the dense re-integration and the stored
    nodes, so it is never below any node of the stored trajectory (the two differ by
    the re-integration's defect, ~1e-6 relative)."""
    run = run_columns(sol, isp_s)
    traj = trajectory_columns(sol) if np.all(np.isfinite(sol.X)) else None
    if traj is not None:
        for peak, col in _PEAK_OF.items():
            node_max = float(np.nanmax(traj[col]))
            if math.isfinite(run[peak]) and node_max > run[peak]:
                run[peak] = node_max
    warm = sol.warm.to_dict() if (sol.success and sol.warm is not None) else None
    return JobResult(run, traj, warm)


def warm_from_trajectory(traj) -> dict:
    """Rebuild a warm start from a stored trajectory (pandas DataFrame or dict of columns)."""
    names = traj.columns if hasattr(traj, "columns") else traj.keys()
    cols = {k: np.asarray(traj[k]) for k in names}
    order = np.argsort(cols["node"])
    cols = {k: v[order] for k, v in cols.items()}
    R = EARTH.radius
    alt_m = cols["alt_km"] * 1e3 if "alt_km" in cols else cols["alt_m"]   # schema 2 / 1
    X = np.stack([alt_m + R, cols["lon_deg"] * DEG, cols["lat_deg"] * DEG,
                  cols["speed_mps"], cols["fpa_deg"] * DEG, cols["heading_deg"] * DEG], 1)
    arms = sorted((k for k in cols if k.startswith("arm") and k.endswith("_deg")),
                  key=lambda k: int(k[3:-4]))
    U = np.stack([cols[a] for a in arms] + [cols["alpha_deg"], cols["bank_deg"]], 1)[:-1] * DEG
    tf = float(cols["t_s"][-1] - cols["t_s"][0])
    return {"X": X.astype(float), "U": U.astype(float), "tf": tf}

