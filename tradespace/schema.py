"""The results-database schema: one definition of every stored column.

Each column of the two tables of a study's store (``runs`` and ``trajectories``,
described in ``docs/database.md``) is defined once here: name (with its unit in the name, e.g.
``peak_heat_w_cm2``), Arrow type, unit and description. The Parquet schemas, the
Parquet field metadata (``unit``, ``description``) and ``docs/database.md`` are all
generated from this registry, so they cannot drift apart. The parameter and effort
columns come from the study-parameter registry (:mod:`tradespace.parameters`).

Regenerate the docs with ``python -m tradespace.schema > docs/database.md`` (a test
checks that the committed file equals :func:`database_markdown`).
"""

from __future__ import annotations

from dataclasses import dataclass

import pyarrow as pa

from .parameters import KINDS, MAX_ARMS, PARAMS

#: Version of the table layout; written into the Parquet schema metadata.
SCHEMA_VERSION = "1"

#: Groups of runs columns, in display order, with a heading for the docs.
GROUPS = {
    "identity": "Identity",
    "parameter": "Job parameters (the canonical parameters the key is computed from)",
    "effort": "Effort limits (recorded, but not part of the key)",
    "solver": "Solver record",
    "result": "Results (null when the job failed)",
    "provenance": "Provenance",
    "trajectory": "Trajectory columns",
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
TIMESTAMP = pa.timestamp("us", tz="UTC")
_ARROW = {"double": F64, "int32": I32, "bool": BOOL, "string": STR}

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
    """The runs columns of the study parameters (:data:`tradespace.parameters.PARAMS`):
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
    _c("status", STR, "", "`ok` or `failed`. A failed job is a row, never a missing row.",
       "solver"),
    _c("solver_status", STR, "", "Solver return status (IPOPT's, or `exception`, `timeout`, "
       "`crashed`, `invalid_output` from the runner).", "solver"),
    _c("message", STR, "", "Human-readable outcome; for a failure, its reason.", "solver"),
    _c("iterations", I32, "", "IPOPT iterations of the recorded solve.", "solver"),
    _c("solve_s", F64, "s", "Wall time of the solve call (solver build excluded).", "solver"),
    _c("build_s", F64, "s", "Wall time spent building the solver for this job (0 when the "
       "worker reused a cached one).", "solver"),
    _c("wall_s", F64, "s", "Wall time of the recorded attempt as seen by the worker (solve, "
       "build and overheads).", "solver"),
    _c("warm_start_from", STR, "", "Key of the solved grid neighbour whose solution "
       "initialised the recorded solve; null for a cold start.", "solver"),
    _c("attempts", I32, "", "Number of solve attempts (2 when a warm start failed and the job "
       "was retried cold, or a failed cold start was retried warm).", "solver"),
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
    _c("max_q_kpa", F64, "kPa", "Maximum dynamic pressure ½ρV² (Table 3).", "result"),
    _c("max_g", F64, "g", "Maximum aerodynamic load factor |L, D, Y| / (m g_SL) (Table 3), "
       "over the dense re-integration (both sides of every control switch) and the stored "
       "nodes: never below a trajectory node's g_load.", "result"),
    _c("peak_heat_w_cm2", F64, "W/cm^2", "Peak Sutton–Graves stagnation-point heat rate "
       "(eq. 29, Table 3).", "result"),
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
    # provenance
    _c("model_version", STR, "", "Model version the key was computed with "
       "(`tradespace.study.MODEL_VERSION`).", "provenance"),
    _c("code_version", STR, "", "Package version and git commit of the code that ran the "
       "job.", "provenance"),
    _c("started_at", TIMESTAMP, "", "UTC time the recorded attempt started.", "provenance"),
    _c("finished_at", TIMESTAMP, "", "UTC time the row was recorded; when two rows share a key "
       "the later one wins.", "provenance"),
    _c("has_trajectory", BOOL, "", "Whether the trajectories table holds this key's nodes.",
       "provenance"),
    _c("extra_json", STR, "", "Result fields the solver returned that this schema has no "
       "column for, as JSON (null if none).", "provenance"),
)

#: Solver result fields that map one to one onto float columns of ``runs``.
RESULT_FIELDS: tuple[str, ...] = tuple(c.name for c in RUNS_COLUMNS if c.group == "result")

_TRAJ_HEAD: tuple[Column, ...] = (
    _c("key", STR, "", "Job key (joins `runs.key`).", "trajectory"),
    _c("node", I32, "", "Node index 0 … n_intervals.", "trajectory"),
    _c("t_s", F64, "s", "Time since the entry interface.", "trajectory"),
    _c("alt_m", F64, "m", "Altitude above the spherical Earth r − R.", "trajectory"),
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
    _c("q_kpa", F64, "kPa", "Dynamic pressure ½ρV².", "trajectory"),
    _c("heat_w_cm2", F64, "W/cm^2", "Sutton–Graves stagnation-point heat rate.", "trajectory"),
    _c("g_load", F64, "g", "Aerodynamic load factor |L, D, Y| / (m g_SL).", "trajectory"),
)
_ARM_DESCRIPTION = ("Deflection u_{j} of arm {j} from the shell axis on the interval starting "
                    "at the node (null at the last node, and for arms beyond the job's "
                    "n_arms).")


def arm_column(j: int) -> Column:
    """The column of arm ``j`` (1-based) deflection."""
    return _c(f"arm{j}_deg", F64, "deg", _ARM_DESCRIPTION.format(j=j), "trajectory")


def trajectory_columns(n_arm_columns: int) -> tuple[Column, ...]:
    """Columns of the trajectories table with arm columns arm1_deg … arm{n}_deg."""
    if not 1 <= n_arm_columns <= MAX_ARMS:
        raise ValueError(f"n_arm_columns = {n_arm_columns} must be in [1, {MAX_ARMS}]")
    arms = tuple(arm_column(j) for j in range(1, n_arm_columns + 1))
    return _TRAJ_HEAD + arms + _TRAJ_TAIL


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


class SchemaError(ValueError):  # interface stub: H13B
    """A table this version of the schema cannot read (newer, or unknown columns)."""


def migrate(table: pa.Table, kind: str, from_version: str) -> pa.Table:  # interface stub: H13B
    """``table`` of ``kind`` ("runs" | "trajectories" | "history") written by schema
    ``from_version``, converted to the current schema (identity for version 1)."""
    if int(from_version) > int(SCHEMA_VERSION):
        raise SchemaError(f"schema version {from_version} is newer than {SCHEMA_VERSION}")
    return table


# ---------------------------------------------------------------- docs generator

def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def _md_table(columns) -> list[str]:
    lines = ["| column | type | unit | description |", "|---|---|---|---|"]
    for c in columns:
        unit = c.unit.replace("^2", "²") if c.unit else ""
        lines.append(f"| `{c.name}` | {c.type} | {unit} | {_md_escape(c.description)} |")
    return lines


def database_markdown() -> str:
    """The text of ``docs/database.md``: layout, query examples and every column."""
    out = [
        "# The results database",
        "",
        "<!-- Generated by `python -m tradespace.schema > docs/database.md` from the column",
        "     registry in tradespace/schema.py; do not edit by hand. -->",
        "",
        "A study named NAME is stored under `STORE/NAME/` (`STORE` is `--store`, default",
        "`data/`) as two tables, each a directory of Parquet part files:",
        "",
        "```",
        "STORE/NAME/runs/*.parquet          one row per job key",
        "STORE/NAME/trajectories/*.parquet  one row per (key, node)",
        "STORE/NAME/history/*.parquet       failed rows replaced by `run --retry-failed`",
        "```",
        "",
        "Both tables are read directly by pandas and DuckDB, without this package:",
        "",
        "```python",
        "import pandas as pd",
        "runs = pd.read_parquet(\"data/paper_case1/runs\")",
        "ok = runs[runs.status == \"ok\"].sort_values(\"delta_i_target_deg\")",
        "print(ok[[\"delta_i_deg\", \"dv_total_mps\", \"savings_parking_pct\"]])",
        "traj = pd.read_parquet(\"data/paper_case1/trajectories\",",
        "                       filters=[(\"key\", \"==\", ok.key.iloc[0])])",
        "```",
        "",
        "```sql",
        "-- duckdb",
        "SELECT n_arms, arm_length_m, min(dv_total_mps) AS best_dv_mps, max(peak_heat_w_cm2)",
        "FROM read_parquet('data/geometry_trade/runs/*.parquet')",
        "WHERE status = 'ok' GROUP BY ALL ORDER BY best_dv_mps;",
        "",
        "SELECT r.delta_i_deg, t.t_s, t.alt_m",
        "FROM read_parquet('data/paper_case1/runs/*.parquet') r",
        "JOIN read_parquet('data/paper_case1/trajectories/*.parquet') t USING (key)",
        "WHERE r.status = 'ok' ORDER BY r.delta_i_deg, t.node;",
        "```",
        "",
        "The same filters from the command line: `tradespace query STUDY.toml --where",
        "\"status = 'ok' AND savings_pct > 30\" --columns key,dv_total_mps --csv out.csv`.",
        "",
        "Guarantees: every part file is written to a temporary name (leading `.`, which",
        "readers ignore), flushed to disk and renamed into place, so a reader never sees a",
        "partial file. A job's trajectory is written before its runs row; the runs row is the",
        "commit marker, so a trajectory without a runs row (a job killed in between) is an",
        "orphan that the next run removes. Runs rows are never duplicated: `--retry-failed`",
        "moves the failed rows it re-runs to `history/` before re-running them, and part",
        "files are merged into a few files at the start and end of every run. Missing",
        "values (failed results, controls at the last node) are stored as nulls (NaN in",
        "pandas). Units are in the column names and in each Parquet field's metadata",
        "(`unit`, `description`).",
        "",
        f"Schema version {SCHEMA_VERSION}.",
        "",
        "## `runs`",
        "",
    ]
    for group, title in GROUPS.items():
        cols = [c for c in RUNS_COLUMNS if c.group == group]
        if not cols:
            continue
        out += [f"### {title}", ""] + _md_table(cols) + [""]
    arms = (arm_column(1), arm_column(2))
    out += [
        "## `trajectories`",
        "",
        "Long format, one row per node. Controls are those applied on the interval that",
        "starts at the node (piecewise constant), so they are null at the last node. There",
        "are as many arm columns as the largest `n_arms` of the study; a job with fewer",
        "arms has nulls in the others.",
        "",
    ]
    out += _md_table(_TRAJ_HEAD + arms) + [
        f"| … `armN_deg` | double | deg | {_md_escape(_ARM_DESCRIPTION.format(j='N'))} |"
    ] + _md_table(_TRAJ_TAIL)[2:] + [""]
    return "\n".join(out)


if __name__ == "__main__":  # pragma: no cover
    import sys

    sys.stdout.write(database_markdown())
