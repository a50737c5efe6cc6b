"""One sweep job → one problem-(28) solve → one runs row and one trajectory.

This is the only place where the pipeline (study, runner, store) meets the
optimal-control layer: it maps a job's canonical parameters onto a vehicle, a
target and a solve mode, and the solution back onto the columns of the results
database (:mod:`tradespace.schema`). It never raises for solver trouble: a failed
solve comes back as ``status = "failed"`` with the reason and the best iterate.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .aero import MorphingAeroshell
from .constants import DEG
from .ocp.skip import ControlBands, Limits, SkipBoxes, Target
from .ocp.solve import SkipEntrySolver, SkipSolution, SolveOptions, WarmStart

#: result fields of the runs table this module fills (NaN when a solve failed)
RESULT_FIELDS = (
    "delta_i_deg", "heading_f_deg", "dv_deorbit_mps", "dv_recirc_mps", "dv_total_mps",
    "dv_plane_change_mps", "dv_plane_change_parking_mps", "savings_pct", "savings_parking_pct",
    "dv_mission_mps", "savings_mission_pct", "max_q_kpa", "max_g", "peak_heat_w_cm2",
    "heat_load_kj_cm2", "duration_s", "min_alt_km", "mid_alt_km", "reint_max_defect",
    "reint_end_error",
)


def _get(params, name, default=None):
    v = params.get(name, default)
    return default if v is None else v


def vehicle_from_params(params: dict) -> MorphingAeroshell:
    return MorphingAeroshell(
        n_arms=int(_get(params, "n_arms", 8)),
        arm_length_m=float(_get(params, "arm_length_m", 4.52)),
        nose_radius_m=float(_get(params, "nose_radius_m", 0.5)),
        mass_kg=float(_get(params, "mass_kg", 1250.0)),
    )


def target_from_params(params: dict) -> Target:
    di = params.get("delta_i_target_deg")
    hd = params.get("heading_target_deg")
    if (di is None) == (hd is None):
        raise ValueError("exactly one of delta_i_target_deg / heading_target_deg must be set")
    return Target("delta_i", float(di)) if di is not None else Target("heading", float(hd))


def options_from_params(params: dict) -> SolveOptions:
    ms = params.get("multistart")
    return SolveOptions(
        n_intervals=int(_get(params, "n_intervals", 50)),
        multistart=3 if ms is True else (int(ms) if ms else 1),
        max_iter=int(_get(params, "max_iter", 400)),
        max_wall_s=_get(params, "max_wall_s"),
        parking_alt_m=float(_get(params, "parking_alt_km", 500.0)) * 1e3,
        # primal-dual warm starts from a neighbour: 7 vs 24 IPOPT iterations on a
        # case-1 point (benchmarks/bench_ocp.py)
        warm_duals=True,
        # one IPOPT instance per worker instead of two: halves the per-worker build
        one_solver=True,
        objective=str(_get(params, "objective", "interface")),
    )


def limits_from_params(params: dict) -> Limits:
    return Limits(
        heat_rate_w_cm2=params.get("max_heat_rate_w_cm2"),
        dynamic_pressure_kpa=params.get("max_dynamic_pressure_kpa"),
        load_factor_g=params.get("max_load_factor_g"),
        heat_load_kj_cm2=params.get("max_heat_load_kj_cm2"),
    )


def solver_for(params: dict, cache: dict | None) -> SkipEntrySolver:
    """A solver for this job's vehicle family, kept in the per-process cache."""
    opts = options_from_params(params)
    return SkipEntrySolver(vehicle_from_params(params), options=opts, cache=cache,
                           limits=limits_from_params(params))


def solve_job(params: dict, warm: dict | None = None, *, cache: dict | None = None) -> dict:
    """Solve one job. Returns {"run": {...}, "trajectory": {...} | None, "warm": {...} | None}."""
    t0 = time.perf_counter()
    try:
        vehicle = vehicle_from_params(params)
        target = target_from_params(params)
        new = cache is None or not cache
        solver = solver_for(params, cache)
        built_before = 0.0 if new else getattr(solver.ms, "_build_reported", solver.ms.build_s)
        lo, hi = params.get("mid_alt_min_km"), params.get("mid_alt_max_km")
        band = None if lo is None or hi is None else (float(lo), float(hi))
        bands = ControlBands(
            arm_deg=float(_get(params, "arm_band_deg", 2.0)),
            alpha_deg=float(_get(params, "alpha_band_deg", 1.0)),
            bank_deg=float(_get(params, "bank_band_deg", 30.0)),
        )
        hmax = params.get("interface_alt_max_km")
        boxes = SkipBoxes() if hmax is None else SkipBoxes(interface_alt_max_m=float(hmax) * 1e3)
        sol = solver.solve(target, vehicle=vehicle, mode=str(_get(params, "mode", "max_ld")),
                           mid_band_km=band, bands=bands, boxes=boxes,
                           warm=WarmStart.from_dict(warm) if warm else None)
    except Exception as exc:  # bad parameters or an unexpected error: a failed row
        run = {k: math.nan for k in RESULT_FIELDS}
        run.update(status="failed", solver_status="error", iterations=0,
                   solve_s=time.perf_counter() - t0, build_s=0.0,
                   message=f"{type(exc).__name__}: {exc}")
        return {"run": run, "trajectory": None, "warm": None}
    out = solution_to_job_result(sol)
    # build time this job paid for (0 when the process's cached solver served it)
    out["run"]["build_s"] = float(solver.ms.build_s - built_before)
    solver.ms._build_reported = solver.ms.build_s
    return out


def solution_to_job_result(sol: SkipSolution) -> dict:
    s = sol.summary()
    run = {k: s.get(k, math.nan) for k in RESULT_FIELDS}
    if sol.reint is not None:
        e = sol.reint.end_error
        # end-state error in scaled units, comparable with the per-interval defect
        from .ocp.skip import STATE_SCALE

        run["reint_end_error"] = float(np.max(np.abs(e) / np.asarray(STATE_SCALE)))
    run.update(
        status=s["status"], solver_status=s["solver_status"], iterations=int(s["iterations"]),
        solve_s=float(s["solve_s"]), build_s=float(s["build_s"]), message=s["message"],
    )
    finite = np.all(np.isfinite(sol.X))
    traj = sol.trajectory() if finite else None
    warm = sol.warm.to_dict() if (sol.success and sol.warm is not None) else None
    return {"run": run, "trajectory": traj, "warm": warm}


def warm_from_trajectory(traj) -> dict:
    """Rebuild a warm start from a stored trajectory (pandas DataFrame or dict of columns)."""
    cols = {k: np.asarray(traj[k]) for k in traj.keys()} if not hasattr(traj, "columns") else {
        k: traj[k].to_numpy() for k in traj.columns}
    order = np.argsort(cols["node"])
    cols = {k: v[order] for k, v in cols.items()}
    from .constants import EARTH

    R = EARTH.radius
    X = np.stack([cols["alt_m"] + R, cols["lon_deg"] * DEG, cols["lat_deg"] * DEG,
                  cols["speed_mps"], cols["fpa_deg"] * DEG, cols["heading_deg"] * DEG], 1)
    arms = sorted((k for k in cols if k.startswith("arm") and k.endswith("_deg")),
                  key=lambda k: int(k[3:-4]))
    U = np.stack([cols[a] for a in arms] + [cols["alpha_deg"], cols["bank_deg"]], 1)[:-1] * DEG
    tf = float(cols["t_s"][-1] - cols["t_s"][0])
    return {"X": X.astype(float), "U": U.astype(float), "tf": tf}
