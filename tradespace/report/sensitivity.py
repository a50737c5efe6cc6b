"""How much each modelling choice matters, measured: re-solve the study's points that
the paper published (Table 2 vehicle; e.g. case 1 at Δi = 5, 10, 15, 18°) under model
variants and write ``sensitivity.csv`` (and ``aero_reference.csv``, the force
coefficients of the banded max-L/D shape under each variant) for the report to read.

This is the one part of the report that solves anything (about 1 s per solve plus a
few seconds per solver build); ``tradespace report`` only reads the files it writes.

    tradespace report studies/paper_case1.toml --sensitivity
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..model.constants import DEG, K_SUTTON_GRAVES_1971, K_SUTTON_GRAVES_PAPER
from .data import StudyData
from .paper import paper_point_for

SENSITIVITY_FILE = "sensitivity.csv"
AERO_FILE = "aero_reference.csv"


@dataclass(frozen=True)
class Variant:
    name: str
    description: str
    vehicle: dict = field(default_factory=dict)   # MorphingAeroshell fields
    options: dict = field(default_factory=dict)   # SolveOptions fields
    bands: dict = field(default_factory=dict)     # ControlBands fields (max_ld mode)
    heat_scale: float | None = None                # exact rescaling of q̇, no re-solve
    #: the variant's feasible set lies inside the baseline's: a solution of it with a
    #: lower *(28) cost* (not merely a lower total ΔV) shows the baseline is a local optimum
    restricts: bool = False


VARIANTS: tuple[Variant, ...] = (
    Variant("baseline", "the study's own configuration (re-solved from the stored "
            "trajectory; equals the store)"),
    Variant("no_nose", "no nose drag (shell panels only)", vehicle={"nose": False}),
    Variant("cp_max_1.839", "C_p,max = 1.839 (modified Newtonian, γ = 1.4) instead of 2",
            vehicle={"cp_max": 1.83937}),
    Variant("paper_literal", "pressure as eqs. (3)–(5) print it: C_p·(V̂·n̂)²",
            vehicle={"pressure_rule": "paper_literal"}),
    Variant("bank_5deg", "bank held within ±5° of 90° (default ±30°)",
            bands={"bank_deg": 5.0}, restricts=True),
    Variant("objective_sum", "minimise ΔV_deorbit + ΔV_recirc instead of (28)'s sum of "
            "squares", options={"objective": "interface_sum"}),
    Variant("n_intervals_100", "100 shooting intervals instead of 50",
            options={"n_intervals": 100}),
    Variant("k_sutton_graves", "heating constant k = 1.7415e-4 (Sutton & Graves) instead of "
            "the paper's 1.83e-4: q̇ and heat load scale exactly by k",
            heat_scale=K_SUTTON_GRAVES_1971 / K_SUTTON_GRAVES_PAPER),
)

METRICS = ("delta_i_deg", "dv_deorbit_mps", "dv_recirc_mps", "dv_total_mps", "savings_pct",
           "savings_parking_pct", "dv_mission_mps", "peak_dynamic_pressure_kpa", "peak_load_factor_g", "peak_heat_rate_w_cm2",
           "heat_load_kj_cm2", "duration_s")


def sensitivity_points(data: StudyData) -> pd.DataFrame:
    """Rows of the reference design that the paper published (else all its cases)."""
    ref = data.reference
    mask = [paper_point_for(r) is not None for _, r in ref.iterrows()]
    pts = ref[mask]
    return pts if len(pts) else data.case_rows()


def variant_config(params: dict, variant: Variant):
    """The job's configuration (exactly what the pipeline solved, limits and boxes
    included) with the variant's changes."""
    from ..pipeline.config import JobConfig

    return JobConfig.from_params(params).with_changes(
        vehicle=variant.vehicle, options=variant.options, bands=variant.bands)


def aero_reference(variants=VARIANTS, n_arms: int = 8) -> pd.DataFrame:
    """S, C_D, C_L, L/D and the force areas S·C_D, S·√(C_L²+C_D²) of the max-L/D shape
    (side arms 70°, others 18°) at α = 9° and 10°, for each vehicle variant."""
    from ..model.aero import aeroshell_coefficients, max_lift_to_drag_deflections
    from ..pipeline.config import vehicle_from_params

    rows = []
    u = max_lift_to_drag_deflections(n_arms)
    base = vehicle_from_params({"n_arms": n_arms})
    seen = set()
    for v in variants:
        if v.heat_scale is not None or v.bands or v.options:
            continue
        veh = dataclasses.replace(base, **v.vehicle)
        key = (veh.cp_max, veh.pressure_rule, veh.nose)
        if key in seen:
            continue
        seen.add(key)
        for a in (9.0, 10.0):
            c = aeroshell_coefficients(u, a * DEG, arm_length=veh.arm_length_m,
                                       nose_radius=veh.nose_radius_m, cp_max=veh.cp_max,
                                       pressure_rule=veh.pressure_rule, nose=veh.nose)
            cd, cl, s = float(c.CD), float(c.CL), float(c.S)
            rows.append({"variant": v.name, "alpha_deg": a, "S_m2": s, "CD": cd, "CL": cl,
                         "CD_nose": float(c.CD_nose), "LD": cl / cd, "S_CD_m2": s * cd,
                         "S_CR_m2": s * math.hypot(cl, cd),
                         "S_CD_shell_m2": s * (cd - float(c.CD_nose))})
    return pd.DataFrame(rows)


def measure_sensitivity(data: StudyData, out_dir: Path, variants=VARIANTS,
                        log=print) -> pd.DataFrame:
    """Re-solve the paper's points of the study under each variant; write the CSVs.

    Each variant's solve at a Δi starts from the baseline solution at the same Δi,
    which starts from the stored trajectory (so the baseline reproduces the store).
    A variant with a ``heat_scale`` is the baseline's rows with the heat columns scaled.
    """
    from ..pipeline.rows import code_version

    t_all = time.perf_counter()
    pts = sensitivity_points(data).sort_values("case")
    frame = pd.DataFrame(resolved_rows(data, pts, variants, log))
    frame = with_heat_scaled_variants(frame, variants)
    frame["study"] = data.study.name
    frame["code_version"] = code_version()
    frame["created_at"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    out_dir.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out_dir / SENSITIVITY_FILE, index=False)
    aero_reference(variants, int(pts.n_arms.iloc[0])).to_csv(out_dir / AERO_FILE, index=False)
    log(f"wrote {out_dir / SENSITIVITY_FILE} ({len(frame)} rows, "
        f"{time.perf_counter() - t_all:.0f} s)")
    return frame


def stored_warm_starts(data: StudyData, keys) -> dict:
    """The warm starts of the stored trajectories of ``keys`` (those stored), by key."""
    from ..ocp import WarmStart
    from ..pipeline.jobsolve import warm_from_trajectory

    stored = data.store.read_trajectories(data.study.name, list(keys))
    return {k: WarmStart.from_dict(warm_from_trajectory(g)) for k, g in stored.groupby("key")}


def resolved_rows(data: StudyData, pts: pd.DataFrame, variants, log) -> list[dict]:
    """One row per re-solved (variant, point): the variant's :data:`METRICS` (NaN for a
    failed solve), success, status and the solve's wall time. The bands variants are
    skipped on points not in max-L/D mode (the bands exist only there)."""
    from ..ocp import BuildCache

    warm_of = stored_warm_starts(data, pts.key)
    cache = BuildCache()  # built NLPs, shared by the variants of one vehicle family
    rows = []
    for variant in variants:
        if variant.heat_scale is not None:
            continue
        for _, r in pts.iterrows():
            params = dict(data.study.by_key[r.key].params)
            if variant.bands and params.get("mode") != "max_ld":
                continue
            row, sol = resolved_row(variant, r, variant_config(params, variant),
                                    warm_of.get(r.key), cache)
            if variant.name == "baseline" and sol.success:
                warm_of[r.key] = sol
            rows.append(row)
            log(f"  {variant.name:<18} Δi = {r.case:g}°: "
                + (f"ΔV {row['dv_total_mps']:.1f} m/s, saving {row['savings_parking_pct']:.2f} %"
                   if sol.success else f"failed ({sol.status})") + f"  [{row['solve_s']:.1f} s]")
    return rows


def resolved_row(variant: Variant, r, config, warm, cache) -> tuple[dict, object]:
    """(row, solution) of one re-solve of point ``r`` under ``variant``."""
    from ..pipeline.jobsolve import run_columns

    t0 = time.perf_counter()
    sol = config.solve(config.solver(cache), warm)
    dt = time.perf_counter() - t0
    s = run_columns(sol)
    row = {"variant": variant.name, "description": variant.description,
           "delta_i_target_deg": r.case, "key": r.key, "success": bool(sol.success),
           "solver_status": str(sol.status), "solve_s": dt}
    row.update({m: float(s.get(m, math.nan)) if sol.success else math.nan for m in METRICS})
    return row, sol


def with_heat_scaled_variants(frame: pd.DataFrame, variants) -> pd.DataFrame:
    """``frame`` with, for each variant with a ``heat_scale``, the baseline's rows with
    the heat-rate and heat-load columns multiplied by it (exact: q̇ ∝ k)."""
    for variant in variants:
        if variant.heat_scale is None:
            continue
        scaled = frame[frame.variant == "baseline"].copy()
        scaled["variant"], scaled["description"] = variant.name, variant.description
        for c in ("peak_heat_rate_w_cm2", "heat_load_kj_cm2"):
            scaled[c] = scaled[c] * variant.heat_scale
        scaled["solve_s"] = 0.0
        frame = pd.concat([frame, scaled], ignore_index=True)
    return frame
