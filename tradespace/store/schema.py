"""The results-database schema: one definition of every stored column.

Each column of the two tables of a study's store (``runs`` and ``trajectories``,
described in ``docs/database.md``) is defined once here: name (with its unit in the name,
e.g. ``peak_heat_rate_w_cm2``), Arrow type, unit and description. The Parquet schemas, the
Parquet field metadata (``unit``, ``description``) and ``docs/database.md``
(:mod:`tradespace.docgen`) are all generated from this registry, so they cannot drift
apart. The parameter and effort columns come from the study-parameter registry
(:mod:`tradespace.study.parameters`).

Naming rule (schema 2): a trajectory node quantity is ``Q``, its peak in ``runs`` is
``peak_Q``, its minimum ``min_Q``, and a design-limit parameter on it ``max_Q``. Tables
written by an older schema are brought to this one by :func:`migrate` (the renames are
:data:`RENAMES`).
"""

from __future__ import annotations

from dataclasses import dataclass

import pyarrow as pa
import pyarrow.compute as pc

from ..study.parameters import KINDS, MAX_ARMS, OPTIMIZABLE, PARAMS, optimize_bound_names

#: Version of the table layout; written into the Parquet schema metadata
#: (``tradespace.schema_version``). History: "1" (first layout), "2" (one name per
#: quantity, dictionary-typed choices, failed rows without results, provenance).
SCHEMA_VERSION = "2"


class SchemaError(ValueError):
    """A table this code cannot bring to the current schema: written by a newer schema
    version, or carrying columns this version does not know."""

#: Groups of runs columns, in display order, with a heading for the docs.
GROUPS = {
    "identity": "Identity",
    "parameter": "Job parameters (the canonical parameters the key is computed from)",
    "effort": "Effort limits (recorded, but not part of the key)",
    "solver": "Solver record",
    "result": "Results (null when the job failed; every null result has its reason in "
              "`null_reason`)",
    "diagnostic": "Diagnostics of a failed job: its best iterate (null for ok rows) and the "
                  "largest Δi reachable under its limits",
    "quality": "Quality of a result (the checks after a sweep, docs/studies.md)",
    "provenance": "Provenance",
    "trajectory": "Trajectory columns",
    "setting": "Monte Carlo settings",
    "draw": "Dispersion draws of the case",
    "montecarlo": "Monte Carlo summaries (joined to `runs` when read; null with the "
                  "reason in `null_reason` where no sample succeeded)",
    "flight": "The flown sample (null where the flight gave no value; reason in "
              "`null_reason`)",
}


@dataclass(frozen=True)
class Column:
    """One stored column.

    name : column name; a physical quantity carries its unit as a suffix
        (``_deg``, ``_m``, ``_km``, ``_kg``, ``_s``, ``_mps``, ``_kpa``, ``_w_cm2``,
        ``_kj_cm2``, ``_pct``, ``_g``).
    type : Arrow type.
    unit : unit string written to the Parquet field metadata ("" if none).
    description : what the column means (Parquet field metadata and docs).
    group : one of :data:`GROUPS`.
    """

    name: str
    type: pa.DataType
    unit: str
    description: str
    group: str

    def field(self) -> pa.Field:
        """The Arrow field, with ``unit`` and ``description`` metadata."""
        return pa.field(
            self.name, self.type, nullable=True,
            metadata={"unit": self.unit, "description": self.description},
        )


F64, I32, STR, BOOL = pa.float64(), pa.int32(), pa.string(), pa.bool_()
#: Fixed-choice columns (status, mode, objective, solver_status and every choice
#: parameter): dictionary-encoded strings (pandas reads them as categoricals).
DICT = pa.dictionary(pa.int32(), pa.string())
TIMESTAMP = pa.timestamp("us", tz="UTC")
_ARROW = {"double": F64, "int32": I32, "bool": BOOL, "string": STR, "dictionary": DICT}

#: Order of the parameter and effort columns in stored tables, as first written (so that
#: existing stores keep an equal schema); a parameter added to the registry and not
#: listed here follows these, in registry order.
_STORED_ORDER = (
    "mode", "delta_i_target_deg", "heading_target_deg", "n_arms", "arm_length_m",
    "nose_radius_m", "mass_kg", "mid_alt_min_km", "mid_alt_max_km", "n_intervals",
    "multistart", "arm_band_deg", "alpha_band_deg", "bank_band_deg", "parking_alt_km",
    "objective", "interface_alt_max_km", "max_heat_rate_w_cm2", "max_dynamic_pressure_kpa",
    "max_load_factor_g", "max_heat_load_kj_cm2", "max_iter", "max_wall_s",
)


def _parameter_columns(group: str) -> tuple[Column, ...]:
    """The runs columns of the study parameters (:data:`tradespace.study.parameters.PARAMS`):
    group "parameter" for those in the job key, "effort" for the others."""
    cols = []
    for p in PARAMS.values():
        if ("parameter" if p.in_key else "effort") != group:
            continue
        typ = _ARROW[KINDS[p.kind]]
        named = p.band_columns if p.kind == "band" else ((p.name, p.description),)
        cols += [Column(name, typ, p.unit, desc, group) for name, desc in named]
    rank = {n: i for i, n in enumerate(_STORED_ORDER)}
    return tuple(sorted(cols, key=lambda c: rank.get(c.name, len(rank))))


def _c(name, type_, unit, description, group) -> Column:
    return Column(name, type_, unit, description, group)


RUNS_COLUMNS: tuple[Column, ...] = (
    # identity
    _c("key", STR, "", "Job key: the first 16 hex digits of the SHA-256 of the canonical JSON "
       "of the job's problem parameters and the model version (`tradespace.study.job_key`). "
       "Exactly one row per key.", "identity"),
    _c("study", STR, "", "Name of the study (the `name` in its TOML file).", "identity"),
    *_parameter_columns("parameter"),
    _c("params_json", STR, "", "All the job's parameters (including effort limits) as "
       "canonical JSON, exactly as passed to the solver.", "parameter"),
    *_parameter_columns("effort"),
    # solver record
    _c("status", DICT, "", "`ok` or `failed`. A failed job is a row, never a missing row; "
       "its result columns are null (its best iterate, where kept, is in the `best_iterate_*` "
       "columns).", "solver"),
    _c("solver_status", DICT, "", "Solver return status (IPOPT's; FATROP's as `fatrop: "
       "SOLVER_RET_SUCCESS` with `nlp_solver = \"fatrop\"`; or `exception`, `timeout`, "
       "`crashed`, `invalid_output` from the runner).", "solver"),
    _c("message", STR, "", "Human-readable outcome; for a failure, its reason.", "solver"),
    _c("null_reason", STR, "", "Why result columns are null, as `columns: reason` parts "
       "joined by `; ` (e.g. `dv_mission_mps, savings_mission_pct: entry conic apoapsis 83.2 "
       "km is below the parking orbit 500.0 km: no coasting arc from it`; for a failed row "
       "`all results: job failed (SOLVER_STATUS): MESSAGE`, or `all results: infeasible: the "
       "90 W/cm² heat-rate limit binds; the largest Δi reachable is 13.6° …` for a target "
       "proven unreachable, see `delta_i_reachable_deg`). Null when no result is null. "
       "The one place a null result's reason is recorded.", "solver"),
    _c("iterations", I32, "", "IPOPT iterations of the recorded solve.", "solver"),
    _c("solve_s", F64, "s", "Wall time of the solve call (solver build excluded).", "solver"),
    _c("build_s", F64, "s", "Wall time spent building the solver for this job (0 when the "
       "worker reused a cached one).", "solver"),
    _c("wall_s", F64, "s", "Wall time of the recorded attempt as seen by the worker (solve, "
       "build and overheads).", "solver"),
    _c("warm_start_from", STR, "", "Key of the solved design whose solution "
       "initialised the recorded solve (a grid neighbour in a grid study, the nearest "
       "solved design of the same arm count in a sampled one); null for a cold start.", "solver"),
    _c("warm_start_distance", F64, "", "Distance from the warm-start source in normalised "
       "parameter space (L1; each grid axis scaled to [0, 1] by value or index, each "
       "sampled parameter by its bounds); null for a cold start.", "solver"),
    _c("design_origin", STR, "", "Where the job's design came from: `grid`, the "
       "`[design]` kind (`sobol`, `lhs`, `random`) or the refinement round "
       "(`refine-0001`, …).", "solver"),
    _c("attempts", I32, "", "Number of solve attempts, at most 3: a failed warm start is "
       "retried from the next nearest solved design, then cold; a failed cold start is "
       "retried warm once a neighbour solves. One more for a row re-solved after the "
       "sweep from a better nested solution (`retry_reason` says so).", "solver"),
    _c("retry_reason", STR, "", "Why the first attempt was not kept (null with one attempt).",
       "solver"),
    _c("worker", STR, "", "Host and process id of the worker that ran the recorded attempt.",
       "solver"),
    # results
    _c("delta_i_deg", F64, "deg", "Achieved inclination change |i_f − i_0| (eqs. 17–25).",
       "result"),
    _c("heading_f_deg", F64, "deg", "Final heading ψ(t_f).", "result"),
    _c("dv_deorbit_mps", F64, "m/s", "De-orbit ΔV at the entry interface (eq. 26).", "result"),
    _c("dv_recirc_mps", F64, "m/s", "Re-circularisation ΔV at the exit interface (eq. 27).",
       "result"),
    _c("dv_total_mps", F64, "m/s", "Total skip-entry ΔV = dv_deorbit_mps + dv_recirc_mps "
       "(interface budget).", "result"),
    _c("plane_change_alt_km", F64, "km", "Altitude of the circular orbit the pure plane "
       "change dv_plane_change_mps is computed at.", "result"),
    _c("dv_plane_change_mps", F64, "m/s", "Pure propulsive plane change 2V sin(Δi/2) at "
       "plane_change_alt_km (130 km).", "result"),
    _c("dv_plane_change_parking_mps", F64, "m/s", "Pure plane change at parking_alt_km.",
       "result"),
    _c("savings_pct", F64, "%", "1 − dv_total_mps / dv_plane_change_mps, in percent.",
       "result"),
    _c("savings_parking_pct", F64, "%", "1 − dv_total_mps / dv_plane_change_parking_mps, in "
       "percent (the paper's comparison).", "result"),
    _c("dv_mission_mps", F64, "m/s", "Mission-level ΔV from and back to the circular parking "
       "orbit (docs/model.md §5).", "result"),
    _c("savings_mission_pct", F64, "%", "1 − dv_mission_mps / dv_plane_change_parking_mps, in "
       "percent.", "result"),
    _c("peak_dynamic_pressure_kpa", F64, "kPa", "Peak dynamic pressure ½ρV² (Table 3), over "
       "the dense re-integration and the stored nodes: never below a trajectory node's "
       "dynamic_pressure_kpa.", "result"),
    _c("peak_load_factor_g", F64, "g", "Peak aerodynamic load factor |L, D, Y| / (m g_SL) "
       "(Table 3), over the dense re-integration (both sides of every control switch) and the "
       "stored nodes: never below a trajectory node's load_factor_g.", "result"),
    _c("peak_heat_rate_w_cm2", F64, "W/cm^2", "Peak Sutton–Graves stagnation-point heat rate "
       "(eq. 29, Table 3), over the dense re-integration and the stored nodes: never below a "
       "trajectory node's heat_rate_w_cm2.", "result"),
    _c("heat_load_kj_cm2", F64, "kJ/cm^2", "Integrated stagnation-point heat load ∫q̇ dt "
       "(Table 3).", "result"),
    _c("duration_s", F64, "s", "Skip duration t_f − t_0 (Table 3).", "result"),
    _c("min_alt_km", F64, "km", "Lowest altitude of the trajectory.", "result"),
    _c("mid_alt_km", F64, "km", "Altitude at the middle node (the midpoint band's node).",
       "result"),
    _c("reint_max_defect", F64, "", "Worst per-interval defect of the independent "
       "re-integration of the controls (CVODES, or SciPy DOP853 where CVODES gives up), "
       "as reported by the solver.",
       "result"),
    _c("reint_end_error", F64, "", "End-state error of the independent re-integration, as "
       "reported by the solver.", "result"),
    _c("entry_mass_kg", F64, "kg", "Entry mass the trajectory was flown with: `mass_kg` "
       "(mass_model fixed), or payload_mass_kg + Σ mass_*_kg exactly (sized, docs/model.md "
       "§9).", "result"),
    _c("payload_fraction", F64, "", "payload_mass_kg / entry_mass_kg (null unless sized).",
       "result"),
    _c("mass_arms_kg", F64, "kg", "Sized mass of the arms N λ_arm L (null unless sized).",
       "result"),
    _c("mass_fabric_kg", F64, "kg", "Sized mass of the flexible heat-shield fabric over the "
       "panels at full extent (null unless sized).", "result"),
    _c("mass_nose_tps_kg", F64, "kg", "Sized mass of the nose heat shield, from the run's own "
       "stagnation heat load (null unless sized).", "result"),
    _c("mass_actuators_kg", F64, "kg", "Sized mass of the arm actuators (null unless sized).",
       "result"),
    _c("sizing_iterations", F64, "", "Solves of the mass ↔ heat-load fixed point (null "
       "unless sized).", "result"),
    _c("gross_mass_kg", F64, "kg", "Gross mass in the parking orbit before the de-orbit "
       "burn, m_entry · exp(dv_mission_mps / (g₀ isp_s)), g₀ = 9.80665 m/s² (the rocket "
       "equation with the propellant of every mission burn carried from the parking orbit; "
       "null unless sized, or without isp_s).", "result"),
    _c("propellant_mass_kg", F64, "kg", "Propellant of the mission burns, gross_mass_kg − "
       "entry_mass_kg exactly (null unless sized, or without isp_s).", "result"),
    _c("optimal_arm_length_m", F64, "m", "Arm length the optimizer chose (`[optimize]` "
       "design variable; null when the arm length was not optimised).", "result"),
    _c("optimal_nose_radius_m", F64, "m", "Nose radius the optimizer chose (`[optimize]` "
       "design variable; null when the nose radius was not optimised).", "result"),
    # diagnostics of a failed job's best iterate
    *(_c(f"best_iterate_{name}", F64, unit, f"Failed job: `{name}` of the best iterate the "
         "solver returned (not a result; null for ok rows and when no iterate was kept).",
         "diagnostic") for name, unit in (
        ("delta_i_deg", "deg"), ("dv_total_mps", "m/s"),
        ("peak_dynamic_pressure_kpa", "kPa"), ("peak_load_factor_g", "g"),
        ("peak_heat_rate_w_cm2", "W/cm^2"), ("heat_load_kj_cm2", "kJ/cm^2"))),
    _c("delta_i_reachable_deg", F64, "deg", "The largest Δi reachable under the job's design "
       "limits: the optimum of a max-Δi solve (the same problem with the Δi target freed) "
       "run when a Δi-target solve under a heat-rate, dynamic-pressure, load-factor or "
       "heat-load limit failed, from the warm start and the best iterate (a local "
       "optimum). Below the target: the job failed as infeasible (`message` and "
       "`null_reason` name the binding limit); null when no such solve ran or none "
       "converged.", "diagnostic"),
    # provenance
    _c("model_version", STR, "", "Model version the key was computed with "
       "(`tradespace.study.MODEL_VERSION`).", "provenance"),
    _c("code_version", STR, "", "Package version and git commit of the code that ran the "
       "job.", "provenance"),
    _c("versions_json", STR, "", "Library versions of the process that solved the job, as "
       "JSON: `tradespace`, `casadi`, `ipopt` (the IPOPT library CasADi loads, from its "
       "`GetIpoptVersion`), `numpy`, `python` (those the solver reports; else those of the "
       "process that recorded the row).", "provenance"),
    _c("solver_options_json", STR, "", "Solver options that shape the answer, as JSON: "
       "transcription (`n_intervals`, `substeps`, `smoothing`), strategy (`multistart`, "
       "`target_tol_deg`, `warm_duals`, `one_solver`, and `prove_infeasible` for a Δi target "
       "under a design limit), the IPOPT options (`tol`, "
       "`acceptable_tol`, `max_iter`, `max_wall_time`, ...) and the re-integration tolerances "
       "(null for a solver that reports none).", "provenance"),
    _c("study_hash", STR, "", "SHA-256 (hex) of the study file the run was started from "
       "(`Study.source_hash`).", "provenance"),
    _c("started_at", TIMESTAMP, "", "UTC time the recorded attempt started.", "provenance"),
    _c("finished_at", TIMESTAMP, "", "UTC time the row was recorded; when two rows share a key "
       "the later one wins.", "provenance"),
    _c("has_trajectory", BOOL, "", "Whether the trajectories table holds this key's nodes.",
       "provenance"),
    _c("extra_json", STR, "", "Result fields the solver returned that this schema has no "
       "column for, as JSON (null if none).", "provenance"),
    # quality (added within schema 2: a file without the column reads it as null)
    _c("quality", STR, "", "`ok`, or `suspect: REASON` for a result still implausible after "
       "the safeguards (`tradespace.pipeline.quality`): it costs more than the propulsive "
       "plane change it replaces, it is a spike off the chord through its two grid "
       "neighbours, or it is worse than a nested problem's result at the same point (a "
       "mode or a tighter limit whose feasible set lies inside this one's). Null for a "
       "failed row and for rows not graded (written before the column existed, or by a "
       "run that stopped before its checks).", "quality"),
)

#: The result columns of ``runs`` (the "result" group; solver result fields that map one
#: to one onto float columns): all null in a failed row.
RESULT_FIELDS: tuple[str, ...] = tuple(c.name for c in RUNS_COLUMNS if c.group == "result")
#: Best-iterate diagnostic column → the result it keeps for a failed row.
BEST_ITERATE: dict[str, str] = {c.name: c.name.removeprefix("best_iterate_")
                                for c in RUNS_COLUMNS if c.name.startswith("best_iterate_")}
#: Diagnostic columns the solver reports directly (copied into the row as they come).
SOLVER_DIAGNOSTICS: tuple[str, ...] = ("delta_i_reachable_deg",)
#: Start of the message of a failure whose Δi target was proven unreachable under the
#: limits (as :mod:`tradespace.ocp.reach` writes it); its ``null_reason`` is that message.
INFEASIBLE_PREFIX = "infeasible: "
#: Result columns that are null by design unless the job sizes its mass.
SIZED_ONLY: tuple[str, ...] = ("payload_fraction", "mass_arms_kg", "mass_fabric_kg",
                               "mass_nose_tps_kg", "mass_actuators_kg", "sizing_iterations",
                               "gross_mass_kg", "propellant_mass_kg")
#: Result columns null by design unless the job optimises that parameter ([optimize]):
#: column → the job parameter (its lower bound) set when it does.
OPTIMIZED_ONLY: dict[str, str] = {f"optimal_{n}": optimize_bound_names(n)[0]
                                  for n in OPTIMIZABLE}
#: The reason of a null ``optimal_*`` column of a job that does not optimise it.
NOT_OPTIMIZED = "not an [optimize] variable"

_TRAJ_HEAD: tuple[Column, ...] = (
    _c("key", STR, "", "Job key (joins `runs.key`).", "trajectory"),
    _c("node", I32, "", "Node index 0 … n_intervals.", "trajectory"),
    _c("t_s", F64, "s", "Time since the entry interface.", "trajectory"),
    _c("alt_km", F64, "km", "Altitude above the spherical Earth r − R.", "trajectory"),
    _c("lon_deg", F64, "deg", "Longitude θ.", "trajectory"),
    _c("lat_deg", F64, "deg", "Latitude φ.", "trajectory"),
    _c("speed_mps", F64, "m/s", "Earth-relative speed V.", "trajectory"),
    _c("fpa_deg", F64, "deg", "Flight-path angle γ.", "trajectory"),
    _c("heading_deg", F64, "deg", "Heading ψ, 0 = east, positive toward north.", "trajectory"),
    _c("alpha_deg", F64, "deg", "Angle of attack α on the interval starting at the node (null "
       "at the last node).", "trajectory"),
    _c("bank_deg", F64, "deg", "Bank angle σ on the interval starting at the node (null at the "
       "last node).", "trajectory"),
)
_TRAJ_TAIL: tuple[Column, ...] = (
    _c("dynamic_pressure_kpa", F64, "kPa", "Dynamic pressure ½ρV².", "trajectory"),
    _c("heat_rate_w_cm2", F64, "W/cm^2", "Sutton–Graves stagnation-point heat rate.",
       "trajectory"),
    _c("load_factor_g", F64, "g", "Aerodynamic load factor |L, D, Y| / (m g_SL).",
       "trajectory"),
    _c("density_kg_m3", F64, "kg/m^3", "Free-stream density ρ at the node from the job's "
       "atmosphere (exact table of a tabulated one): ½ρV² and k√(ρ/r_n)V³ give "
       "dynamic_pressure_kpa and heat_rate_w_cm2.", "trajectory"),
)
#: Description of the column of arm ``{j}``.
ARM_DESCRIPTION = ("Deflection u_{j} of arm {j} from the shell axis on the interval starting "
                   "at the node (null at the last node, and for arms beyond the job's "
                   "n_arms).")


def arm_column(j: int) -> Column:
    """The column of arm ``j`` (1-based) deflection."""
    return _c(f"arm{j}_deg", F64, "deg", ARM_DESCRIPTION.format(j=j), "trajectory")


def trajectory_columns(n_arm_columns: int) -> tuple[Column, ...]:
    """Columns of the trajectories table with arm columns arm1_deg … arm{n}_deg."""
    if not 1 <= n_arm_columns <= MAX_ARMS:
        raise ValueError(f"n_arm_columns = {n_arm_columns} must be in [1, {MAX_ARMS}]")
    arms = tuple(arm_column(j) for j in range(1, n_arm_columns + 1))
    return _TRAJ_HEAD + arms + _TRAJ_TAIL


# ---------------------------------------------------------------- Monte Carlo samples

#: Outcomes of a dispersed flight (the flight core's ``tradespace.ocp.guidance.OUTCOMES``;
#: a test checks they agree): ``ok`` or the reason it failed.
SAMPLE_OUTCOMES = ("ok", "skip_out", "crash", "limit_violated", "guidance_failed")

#: Draws of a dispersed case (the ``samples`` columns from the case's values).
SAMPLE_DRAWS: tuple[Column, ...] = (
    _c("density_factor", F64, "", "Density bias factor of the case: the flown density is "
       "ρ × density_factor × exp(δ(h)), δ the altitude-correlated perturbation, drawn "
       "again from (seed, sample) alone.", "draw"),
    _c("entry_fpa_offset_deg", F64, "deg", "Offset of the entry flight-path angle from "
       "the nominal's.", "draw"),
    _c("entry_speed_offset_mps", F64, "m/s", "Offset of the entry speed from the "
       "nominal's.", "draw"),
    _c("lift_factor", F64, "", "Factor on the lift coefficient (1 + error).", "draw"),
    _c("drag_factor", F64, "", "Factor on the drag coefficient (1 + error).", "draw"),
)

SAMPLES_COLUMNS: tuple[Column, ...] = (
    _c("key", STR, "", "Sample key: the first 16 hex digits of the SHA-256 of the canonical "
       "JSON of (run key, mc_key, sample). Exactly one row per key.", "identity"),
    _c("run_key", STR, "", "Key of the nominal run the sample disperses (joins `runs.key`).",
       "identity"),
    _c("mc_key", STR, "", "Key of the Monte Carlo settings ([dispersions] but `n`, and "
       "[guidance]): samples of other settings are never mixed with these.", "identity"),
    _c("sample", I32, "", "Index of the sample, 0 … n − 1; drawn from (seed, sample) only.",
       "identity"),
    _c("study", STR, "", "Name of the study.", "identity"),
    _c("mc_json", STR, "", "Every [dispersions] and [guidance] setting, as canonical JSON.",
       "setting"),
    _c("seed", I32, "", "Seed of the draws ([dispersions] seed).", "setting"),
    _c("guidance_kind", DICT, "", "Guidance law: `replan` or `open_loop`.", "setting"),
    _c("replan_s", F64, "s", "Time between re-plans of `replan` guidance.", "setting"),
    _c("estimate_density", BOOL, "", "Whether the guidance estimated the density factor.",
       "setting"),
    *SAMPLE_DRAWS,
    _c("outcome", DICT, "", f"How the flight ended: one of {', '.join(SAMPLE_OUTCOMES)} "
       "or `error` (the flight raised, timed out or crashed its worker; the reason is in "
       "`message`).", "flight"),
    _c("message", STR, "", "Human-readable outcome of the flight.", "flight"),
    _c("null_reason", STR, "", "Why result columns of the sample are null (as in `runs`); "
       "null when none is.", "flight"),
    _c("delta_i_deg", F64, "deg", "Inclination change delivered by the flown trajectory.",
       "flight"),
    _c("delta_i_miss_deg", F64, "deg", "Delivered minus targeted inclination change.",
       "flight"),
    _c("dv_correction_mps", F64, "m/s", "ΔV of the correction burn at the exit interface "
       "that removes the inclination miss.", "flight"),
    _c("dv_total_mps", F64, "m/s", "Delivered ΔV: de-orbit + re-circularisation of the "
       "flown trajectory + the correction burn.", "flight"),
    _c("peak_heat_rate_w_cm2", F64, "W/cm^2", "Peak stagnation-point heat rate of the "
       "flight.", "flight"),
    _c("peak_load_factor_g", F64, "g", "Peak aerodynamic load factor of the flight.",
       "flight"),
    _c("heat_load_kj_cm2", F64, "kJ/cm^2", "Integrated stagnation-point heat load.",
       "flight"),
    _c("peak_dynamic_pressure_kpa", F64, "kPa", "Peak dynamic pressure of the flight.",
       "flight"),
    _c("exit_time_s", F64, "s", "Time of the exit (or of the event that ended the flight).",
       "flight"),
    _c("density_estimate", F64, "", "The last density factor the re-plans used (1 without "
       "estimation).", "flight"),
    _c("replans", I32, "", "Re-plans the guidance ran.", "flight"),
    _c("replan_failures", I32, "", "Re-plans that did not converge (the previous plan was "
       "kept).", "flight"),
    _c("replan_iterations", I32, "", "IPOPT iterations of all re-plans.", "flight"),
    _c("solve_s", F64, "s", "Wall time of the flight (re-plans included).", "flight"),
    _c("worker", STR, "", "Host and process id of the worker that flew the sample.",
       "provenance"),
    _c("code_version", STR, "", "Package version and git commit of the code that flew it.",
       "provenance"),
    _c("started_at", TIMESTAMP, "", "UTC time the flight started.", "provenance"),
    _c("finished_at", TIMESTAMP, "", "UTC time the row was recorded.", "provenance"),
    _c("has_trajectory", BOOL, "", "Whether `sample_trajectories` holds the flown nodes.",
       "provenance"),
)
#: The flight's result columns of ``samples``: null where the flight gave none.
SAMPLE_RESULTS: tuple[str, ...] = ("delta_i_deg", "delta_i_miss_deg", "dv_correction_mps",
                                   "dv_total_mps", "peak_heat_rate_w_cm2",
                                   "peak_load_factor_g", "heat_load_kj_cm2",
                                   "peak_dynamic_pressure_kpa", "exit_time_s")

SAMPLE_TRAJECTORY_COLUMNS: tuple[Column, ...] = (
    _c("key", STR, "", "Sample key (joins `samples.key`).", "trajectory"),
    _c("node", I32, "", "Index of the stored point of the flown trajectory.", "trajectory"),
    *_TRAJ_HEAD[2:9],
    _c("controls_deg", pa.list_(F64), "deg", "The controls flown from this point to the "
       "next (arm deflections u_1 … u_N, then α and σ). With the states they "
       "re-integrate the flight.", "trajectory"),
    _c("plan", I32, "", "The plan whose controls were flown there: −1 the nominal, k the "
       "k-th re-plan.", "trajectory"),
)


#: The per-design Monte Carlo summaries users see as columns of ``runs``: joined to the
#: stored runs rows when read (:mod:`tradespace.store.summaries`), never stored there.
SUMMARY_COLUMNS: tuple[Column, ...] = (
    _c("mc_samples", I32, "", "Monte Carlo samples of the design counted (every outcome; a study's first n).",
       "montecarlo"),
    _c("mc_failed", I32, "", "Samples whose outcome is not `ok` (skip-out, crash, limit "
       "violated, guidance failed, error).", "montecarlo"),
    _c("dv_total_mps_p50", F64, "m/s", "Median of the delivered ΔV `samples.dv_total_mps` "
       "over the design's ok samples.", "montecarlo"),
    _c("dv_total_mps_p99", F64, "m/s", "99th percentile of the delivered ΔV over the ok "
       "samples.", "montecarlo"),
    _c("delta_i_miss_deg_p99", F64, "deg", "99th percentile of |Δi miss| over the ok "
       "samples.", "montecarlo"),
    _c("peak_heat_rate_w_cm2_p99", F64, "W/cm^2", "99th percentile of the peak heat rate "
       "over the ok samples.", "montecarlo"),
    _c("peak_load_factor_g_p99", F64, "g", "99th percentile of the peak load factor over the "
       "ok samples.", "montecarlo"),
)


def samples_schema() -> pa.Schema:
    """Arrow schema of the ``samples`` table."""
    return _schema(SAMPLES_COLUMNS, "samples")


def sample_trajectory_schema() -> pa.Schema:
    """Arrow schema of the ``sample_trajectories`` table."""
    return _schema(SAMPLE_TRAJECTORY_COLUMNS, "sample_trajectories")


#: Tables added in schema 2 after its first release: never written by schema 1.
SCHEMA2_TABLES: dict[str, object] = {"samples": samples_schema,
                                     "sample_trajectories": sample_trajectory_schema}


def table_schema(kind: str, n_arm_columns: int = MAX_ARMS) -> pa.Schema:
    """The Arrow schema of table ``kind`` (trajectories with ``n_arm_columns`` arms)."""
    if kind in SCHEMA2_TABLES:
        return SCHEMA2_TABLES[kind]()
    return trajectory_schema(n_arm_columns) if kind == "trajectories" else runs_schema()


def _schema(columns, table: str) -> pa.Schema:
    return pa.schema(
        [c.field() for c in columns],
        metadata={"tradespace.table": table, "tradespace.schema_version": SCHEMA_VERSION},
    )


def runs_schema() -> pa.Schema:
    """Arrow schema of the ``runs`` table (field metadata: unit, description)."""
    return _schema(RUNS_COLUMNS, "runs")


def trajectory_schema(n_arm_columns: int) -> pa.Schema:
    """Arrow schema of the ``trajectories`` table with ``n_arm_columns`` arm columns."""
    return _schema(trajectory_columns(n_arm_columns), "trajectories")


def n_arm_columns_of(schema: pa.Schema) -> int:
    """How many arm columns a trajectories schema has."""
    return sum(1 for n in schema.names if n.startswith("arm") and n.endswith("_deg"))


# ---------------------------------------------------------------- failed rows, null reasons

def _is_null(v) -> bool:
    return v is None or (isinstance(v, float) and v != v)


def failed_row_results(row: dict) -> dict:
    """Apply the failed-row rule to a runs row (in place, and returned): a row whose
    ``status`` is not ``ok`` keeps its best iterate only in the ``best_iterate_*``
    diagnostic columns (:data:`BEST_ITERATE`), and every result column is null."""
    if row.get("status") == "ok":
        return row
    for diag, src in BEST_ITERATE.items():
        v = row.get(src)
        row[diag] = None if _is_null(v) else float(v)
    for name in RESULT_FIELDS:
        row[name] = None
    return row


#: Reason of a null result that the solver did not explain.
UNEXPLAINED = "not reported by the solver"


def null_reason(row, reasons=None, *, unexplained: str = UNEXPLAINED) -> str | None:
    """The ``null_reason`` of a runs row (a mapping of column → value).

    A failed row: ``all results: job failed (SOLVER_STATUS): MESSAGE``, or ``all results:
    MESSAGE`` when the message says the target is infeasible (:data:`INFEASIBLE_PREFIX`,
    e.g. ``all results: infeasible: the 90 W/cm² heat-rate limit binds; …``). An ok row: one
    ``columns: reason`` part per distinct reason of its null result columns, the reason
    from ``reasons`` (column → text, as the solver gives it), else ``mass_model is
    fixed (not sized)`` for the sizing columns, else ``unexplained``. None when no
    result column is null."""
    if row.get("status") != "ok":
        status = row.get("solver_status") or "unknown"
        message = row.get("message") or "no message"
        if message.startswith(INFEASIBLE_PREFIX):
            return f"all results: {message}"
        return f"all results: job failed ({status}): {message}"
    reasons = reasons or {}
    sized = row.get("mass_model") == "sized"
    parts: dict[str, list[str]] = {}
    for name in RESULT_FIELDS:
        if not _is_null(row.get(name)):
            continue
        why = reasons.get(name)
        if not why:
            why = ("mass_model is fixed (not sized)" if name in SIZED_ONLY and not sized
                   else NOT_OPTIMIZED if name in OPTIMIZED_ONLY
                   and _is_null(row.get(OPTIMIZED_ONLY[name])) else unexplained)
        parts.setdefault(why, []).append(name)
    if not parts:
        return None
    return "; ".join(f"{', '.join(cols)}: {why}" for why, cols in parts.items())


# ---------------------------------------------------------------- migration

#: Column renames from schema 1 to schema 2, by table kind (old → new).
RENAMES: dict[str, dict[str, str]] = {
    "runs": {"max_q_kpa": "peak_dynamic_pressure_kpa", "max_g": "peak_load_factor_g",
             "peak_heat_w_cm2": "peak_heat_rate_w_cm2"},
    "trajectories": {"q_kpa": "dynamic_pressure_kpa", "heat_w_cm2": "heat_rate_w_cm2",
                     "g_load": "load_factor_g", "alt_m": "alt_km"},
}
RENAMES["history"] = RENAMES["runs"]

#: Columns a schema-1 table may hold (arm columns ``armN_deg`` besides, for trajectories).
V1_COLUMNS: dict[str, tuple[str, ...]] = {
    "runs": (
        "key", "study", "mode", "delta_i_target_deg", "heading_target_deg", "n_arms",
        "arm_length_m", "nose_radius_m", "mass_kg", "mid_alt_min_km", "mid_alt_max_km",
        "n_intervals", "multistart", "arm_band_deg", "alpha_band_deg", "bank_band_deg",
        "parking_alt_km", "objective", "interface_alt_max_km", "max_heat_rate_w_cm2",
        "max_dynamic_pressure_kpa", "max_load_factor_g", "max_heat_load_kj_cm2",
        "mass_model", "payload_mass_kg", "max_arm_rate_deg_s", "params_json", "max_iter",
        "max_wall_s", "status", "solver_status", "message", "iterations", "solve_s",
        "build_s", "wall_s", "warm_start_from", "attempts", "retry_reason", "worker",
        "delta_i_deg", "heading_f_deg", "dv_deorbit_mps", "dv_recirc_mps", "dv_total_mps",
        "plane_change_alt_km", "dv_plane_change_mps", "dv_plane_change_parking_mps",
        "savings_pct", "savings_parking_pct", "dv_mission_mps", "savings_mission_pct",
        "max_q_kpa", "max_g", "peak_heat_w_cm2", "heat_load_kj_cm2", "duration_s",
        "min_alt_km", "mid_alt_km", "reint_max_defect", "reint_end_error", "entry_mass_kg",
        "payload_fraction", "mass_arms_kg", "mass_fabric_kg", "mass_nose_tps_kg",
        "mass_actuators_kg", "sizing_iterations", "model_version", "code_version",
        "started_at", "finished_at", "has_trajectory", "extra_json"),
    "trajectories": (
        "key", "node", "t_s", "alt_m", "lon_deg", "lat_deg", "speed_mps", "fpa_deg",
        "heading_deg", "alpha_deg", "bank_deg", "q_kpa", "heat_w_cm2", "g_load"),
}
V1_COLUMNS["history"] = V1_COLUMNS["runs"]

def _is_arm(name: str) -> bool:
    return name.startswith("arm") and name.endswith("_deg") and name[3:-4].isdigit()


def _target_schema(kind: str, table: pa.Table) -> pa.Schema:
    if kind in SCHEMA2_TABLES:
        return table_schema(kind)
    if kind in ("runs", "history"):
        return runs_schema()
    n = sum(1 for c in table.column_names if _is_arm(c))
    return trajectory_schema(min(max(n, 1), MAX_ARMS))


def align(table: pa.Table, schema: pa.Schema) -> pa.Table:
    """``table`` with exactly ``schema``'s columns (missing ones null, types cast)."""
    cols = []
    for f in schema:
        if f.name not in table.column_names:
            cols.append(pa.nulls(table.num_rows, f.type))
            continue
        col = table.column(f.name)
        if col.type != f.type:
            if pa.types.is_dictionary(f.type) and not pa.types.is_dictionary(col.type):
                col = col.cast(f.type.value_type).dictionary_encode()
            col = col.cast(f.type)
        cols.append(col)
    return pa.Table.from_arrays(cols, schema=schema)


def _version(from_version) -> int:
    text = from_version.decode() if isinstance(from_version, bytes) else str(from_version)
    if not text.isdigit() or int(text) < 1:
        raise SchemaError(f"schema version {text!r} is not one this code knows "
                          f"(1 … {SCHEMA_VERSION})")
    v = int(text)
    if v > int(SCHEMA_VERSION):
        raise SchemaError(f"written by schema version {v}, newer than this code's "
                          f"{SCHEMA_VERSION}: upgrade tradespace to read or write it")
    return v


def migrate(table: pa.Table, kind: str, from_version) -> pa.Table:
    """A table of ``kind`` ("runs", "trajectories" or "history") written by schema
    ``from_version``, brought to the current schema (:data:`SCHEMA_VERSION`).

    From schema 1: the renames of :data:`RENAMES` (``alt_m`` → ``alt_km`` divided by
    1000), choice columns dictionary-encoded, the new columns null, and failed rows'
    result values moved to the ``best_iterate_*`` columns and nulled
    (:func:`failed_row_results`), with their ``null_reason``. A table of the current
    version is only checked and aligned (columns in schema order, types cast).

    Raises :class:`SchemaError` for a version newer than this code's, or for a column
    this code does not know (never drops one silently).
    """
    if kind not in RENAMES and kind not in SCHEMA2_TABLES:
        raise ValueError(f"kind = {kind!r}: must be one of "
                         f"{sorted([*RENAMES, *SCHEMA2_TABLES])}")
    v = _version(from_version)
    if v == 1 and kind in SCHEMA2_TABLES:
        raise SchemaError(f"a {kind} table of schema 1: schema 1 had no {kind} table")
    if v == 1:
        known = set(V1_COLUMNS[kind])
        unknown = [c for c in table.column_names if c not in known and not
                   (kind == "trajectories" and _is_arm(c))]
        if unknown:
            raise SchemaError(f"{kind} table of schema 1 has columns this code does not know: "
                              f"{', '.join(unknown)}")
        table = _v1_to_v2(table, kind)
    target = _target_schema(kind, table)
    unknown = [c for c in table.column_names if c not in target.names]
    if unknown:
        raise SchemaError(f"{kind} table of schema {v} has columns this code does not know: "
                          f"{', '.join(unknown)} (written by a newer version?)")
    return align(table, target)


def _v1_to_v2(table: pa.Table, kind: str) -> pa.Table:
    renames = RENAMES[kind]
    table = table.rename_columns([renames.get(c, c) for c in table.column_names])
    if kind == "trajectories":
        if "alt_km" in table.column_names:
            i = table.column_names.index("alt_km")
            alt = pc.divide(table.column(i).cast(F64), 1000.0)
            table = table.set_column(i, pa.field("alt_km", F64), alt)
        return table
    if "status" not in table.column_names or table.num_rows == 0:
        return table
    status = table.column("status").cast(STR)
    failed = pc.fill_null(pc.not_equal(status, "ok"), True)
    for diag, src in BEST_ITERATE.items():
        if src in table.column_names:
            best = pc.if_else(failed, table.column(src).cast(F64), pa.scalar(None, F64))
            table = table.append_column(diag, best)
    for name in RESULT_FIELDS:
        if name in table.column_names:
            i = table.column_names.index(name)
            col = table.column(i)
            table = table.set_column(i, table.field(i),
                                     pc.if_else(failed, pa.scalar(None, col.type), col))
    need = [c for c in ("status", "solver_status", "message", "mass_model", *RESULT_FIELDS)
            if c in table.column_names]
    reasons = [null_reason(r, unexplained="not recorded (row written by schema 1)")
               for r in table.select(need).to_pylist()]
    return table.append_column("null_reason", pa.array(reasons, type=STR))


#: Runs columns of schema 1 → their schema-2 names (for errors on old names).
OLD_RUNS_NAMES: dict[str, str] = dict(RENAMES["runs"])


def renamed_columns_in(text: str) -> list[tuple[str, str]]:
    """(old, new) for each schema-1 runs column name used as an identifier in ``text``
    (a SQL filter or sort list; quoted string literals are ignored)."""
    import re

    code = re.sub(r"'(?:[^']|'')*'", "''", text or "")
    return [(old, new) for old, new in OLD_RUNS_NAMES.items()
            if re.search(rf"(?<![\w.]){re.escape(old)}(?!\w)", code)]
