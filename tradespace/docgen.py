"""The generated reference pages: ``docs/studies.md`` from the study-parameter registry
(:data:`tradespace.study.parameters.PARAMS`) and ``docs/database.md`` from the column
registry (:mod:`tradespace.store.schema`).

``python -m tradespace.docgen`` rewrites both files under ``docs/`` of the current
directory (the checkout); ``python -m tradespace.docgen studies`` (or ``database``)
prints one page instead. The tests check that the committed files equal
:func:`studies_markdown` and :func:`database_markdown`.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pyarrow as pa

from .store.schema import (
    ARM_DESCRIPTION,
    GROUPS,
    RENAMES,
    RUNS_COLUMNS,
    SAMPLE_TRAJECTORY_COLUMNS,
    SAMPLES_COLUMNS,
    SCHEMA_VERSION,
    SUMMARY_COLUMNS,
    V1_COLUMNS,
    trajectory_columns,
)
from .study.design import MAX_SAMPLES
from .study.parameters import (
    MC_PARAMS,
    MC_SECTIONS,
    OPTIMIZABLE,
    OPTIMIZE_SECTION,
    PARAMS,
    SECTIONS,
    Param,
)
from .study.studyfile import MAX_KEY_PARTS, MAX_STUDY_BYTES


def _esc(text: str) -> str:
    """``text`` for a Markdown table cell."""
    return text.replace("|", "\\|")


# ---------------------------------------------------------------- docs/studies.md

def _fmt_default(p: Param) -> str:
    if p.default is None:
        return "unset"
    if isinstance(p.default, bool):
        return str(p.default).lower()
    if isinstance(p.default, str):
        return f'`"{p.default}"`'
    if isinstance(p.default, float) and math.isfinite(p.default):
        return f"{p.default:g}"
    return str(p.default)


def _parameter_table(section: str) -> list[str]:
    """The table of the parameters of a study-file section."""
    lines = ["| key | type | unit | default | allowed | in key | description |",
             "|---|---|---|---|---|---|---|"]
    for p in (MC_PARAMS if section in MC_SECTIONS else PARAMS).values():
        if p.section != section:
            continue
        unit = p.unit.replace("^2", "²")
        key = "yes" if p.in_key else "no"
        if p.in_key and not p.key_when_unset:
            key = "when set"
        lines.append(f"| `{p.name}` | {p.kind} | {unit} | {_fmt_default(p)} | "
                     f"{_esc(p.allowed)} | {key} | {_esc(p.description)} |")
    return lines


_SECTION_TITLES = {
    "vehicle": "`[vehicle]`: the aeroshell and its modelling options (docs/model.md §2–§3, "
               "§8)",
    "mission": "`[mission]`: target, mode, objective, limits (docs/model.md §5–§7)",
    "solver": "`[solver]`: transcription, bands and effort (docs/model.md §6)",
    "dispersions": "`[dispersions]`: the Monte Carlo of dispersed flights",
    "guidance": "`[guidance]`: how the dispersed flights are guided",
}

#: docs/studies.md on the Monte Carlo sections (before their tables).
_STUDIES_MONTECARLO = (
    "## Monte Carlo: `[dispersions]` and `[guidance]`",
    "",
    "A study with a `[dispersions]` table flies, after its runs, `n` dispersed copies of",
    "every solved design under the `[guidance]` law (the density, the entry state and",
    "the aerodynamic coefficients dispersed; docs/model.md). Each flight is a task on",
    "the executor of the run (`--executor`, `--jobs`), and is stored as one row of the",
    "`samples` table with its flown nodes (docs/database.md). `tradespace run` resumes",
    "it like the runs: a stored sample never flies again.",
    "",
    "```toml",
    "[dispersions]",
    "n = 200",
    "seed = 1",
    "density_bias_sigma = 0.15",
    "entry_fpa_sigma_deg = 0.05",
    "[guidance]",
    'kind = "replan"        # or "open_loop"',
    "replan_s = 20.0",
    "```",
    "",
    "- These settings are not job parameters: the nominal runs keep the keys they have",
    "  without them, so dispersions can be added to a study that was already run (only",
    "  the samples fly then). `[guidance]` without `[dispersions]` is refused.",
    "- Keys left out take the defaults below, which are dispersions (e.g. a 15 % density",
    "  bias sigma), not zero: an undispersed flight sets every sigma to 0.",
    "- A sized design flies with the entry mass its run was solved with (`entry_mass_kg`).",
    "  A study with `[optimize]` cannot have `[dispersions]` (the replans fly one fixed",
    "  design): fly its optimal designs as a study of their own.",
    "- Sample i of a design is drawn from (`seed`, i) alone: the same samples on any",
    "  number of workers, in any order, and raising `n` keeps the samples flown so far.",
    "- The samples are keyed by (run key, sample index) and the key of every other",
    "  setting (`samples.mc_key`): another sigma or guidance law flies new samples",
    "  beside the old ones, never mixed with them.",
    "- `tradespace status`, `show` and the runs columns `mc_samples`, `mc_failed`,",
    "  `dv_total_mps_p50`, `dv_total_mps_p99`, … summarise them per design; `tradespace",
    "  report` adds a Robustness section.",
    "",
)


#: The study-file reference's fixed text (before the parameter tables and after).
_STUDIES_INTRO = (
    "# Study files",
    "",
    "<!-- Generated by `python -m tradespace.docgen` from the parameter registry in",
    "     tradespace/study/parameters.py; do not edit by hand. -->",
    "",
    "A study is a TOML file (the paper's are in `studies/`). It names the study, fixes",
    "parameter values in three sections and lists grid axes; every combination of axis",
    "values is one job, solved once and stored under `STORE/NAME/` (docs/database.md).",
    "",
    "```toml",
    'name = "nose_trade"               # required: letters, digits, _ - . (the store directory;',
    "                                  # not ending in .)",
    'description = "ΔV against nose radius at Δi = 10°"   # optional',
    "",
    "[vehicle]",
    "n_arms = 8",
    "mass_kg = 1250.0",
    "",
    "[mission]",
    "delta_i_target_deg = 10.0        # exactly one of delta_i_target_deg / heading_target_deg",
    'mode = "max_ld"',
    "",
    "[solver]",
    "n_intervals = 50",
    "",
    "[grid]                           # any parameter may be an axis",
    "nose_radius_m = [0.3, 0.4, 0.5, 0.6]",
    "```",
    "",
    "## Rules",
    "",
    "- Every parameter has a default (tables below); a parameter is given either once in",
    "  its section or as a `[grid]` axis, never both. A key in the wrong section, an",
    "  unknown key (with a did-you-mean hint) or a value out of range is an error that",
    "  names the file, the key, the value and what is allowed.",
    "- Exactly one of `delta_i_target_deg` and `heading_target_deg` is set, in",
    "  `[mission]` or as an axis.",
    "- A grid axis is a list of values (`n_arms = [6, 8, 10]`) or a numeric range",
    "  `{ start, stop, step }` (stop included when it falls on the step) or",
    "  `{ start, stop, num }` (num values, both ends included); at most 100000 values",
    "  per axis, no duplicates. Numeric axes are sorted; `mode` and `objective` axes keep",
    "  the file's order. An axis of midpoint bands is a list of bands:",
    "  `mid_alt_band_km = [[50, 60], [60, 70], \"none\"]`.",
    "- Optional parameters take `\"none\"` for unset.",
    f"- A study file is a regular file of at most {MAX_STUDY_BYTES} bytes of UTF-8 text (a",
    "  device, FIFO or directory is refused without being read); a dotted key or table",
    f"  header has at most {MAX_KEY_PARTS} parts.",
    "- Each job has a stable key: the first 16 hex digits of the SHA-256 of the",
    "  canonical JSON of its key parameters (column *in key* below) and the model",
    "  version. The effort limits `max_iter` and `max_wall_s` are not in the key, so",
    "  raising them and running `tradespace run STUDY.toml --retry-failed` re-runs only",
    "  the failures. Optional parameters added later (*when set*) enter the key only",
    "  when set, so existing keys did not change.",
    "- A job starts warm from the nearest solved job in normalised parameter space",
    "  (each grid axis scaled to [0, 1] by value, or by index for non-numeric axes;",
    "  each sampled parameter by its bounds; L1 distance, recorded as",
    "  `warm_start_distance`): in a grid from a solved neighbour (one step along one",
    "  axis), in a sampled study from the nearest solved design. Jobs that differ in",
    "  `n_arms` or `n_intervals` never seed each other (different NLP sizes). A warm",
    "  start whose solve failed is retried once from the next nearest solved job, then",
    "  cold (one that timed out or crashed: cold at once).",
    "- Nested problems first: a problem whose feasible set lies inside another's at the",
    "  same point (mode rigid or max_ld inside free; a design limit set, or tighter,",
    "  inside the limit unset or looser) is solved first where that costs nothing (a",
    "  free job waits while other jobs are ready), and the solved nested points go with",
    "  the job as extra starts: each is tried and the best answer kept.",
    "- A cold solve under a binding design limit (heat rate, dynamic pressure, load",
    "  factor, heat load) is reached by continuation: the problem without the limits,",
    "  then the limits tightened in 2 steps from the unlimited optimum's peaks (free at",
    "  Δi = 20° under 100 W/cm²: 146 IPOPT iterations instead of 1116,",
    "  `benchmarks/bench_continuation.py`).",
    "",
    "`tradespace run STUDY.toml --dry-run` prints the expanded grid (and the sampled",
    "designs) without solving.",
    "",
    "### Quality of results: the checks after a sweep",
    "",
    "A converged solve can be a poor local optimum. After the sweep, `tradespace run`",
    "checks every row against what the study itself proves possible",
    "(`tradespace.pipeline.safeguards`, rules in `tradespace.pipeline.quality`):",
    "",
    "1. **Re-solve from a better nested solution.** Where a nested problem's stored",
    "   solution at the same point (see above) has a lower objective than a row (or the",
    "   row failed), it is feasible for the row: the row is re-solved from it and the",
    "   better answer kept (`retry_reason` says `safeguard: re-solved from …`).",
    "2. **Grade** every ok row in the `quality` column, `ok` or `suspect: REASON`",
    "   (reasons joined by `; `); a failed row stays null:",
    "   - *plane change*: the skip costs more than the propulsive plane change",
    "     2V sin(Δi/2) it replaces, like with like: the interface budget `dv_total_mps`",
    "     (objectives `interface`, `interface_sum`) against the plane change at the",
    "     130 km interface, the mission budget `dv_mission_mps` (objective `mission`)",
    "     against the plane change at `parking_alt_km`;",
    "   - *spike*: along a numeric grid axis of ≥ 3 levels, a ΔV above the chord through",
    "     its two grid neighbours by more than a quarter of the rise between them and",
    "     more than 2 % of the chord (and more, relative to that threshold, than its",
    "     neighbours are off theirs). The plane change 2V sin(Δi/2) is off its chord by",
    "     h tan(Δi/2)/8 of the rise for a step h (0.2 % at 20° in 5° steps). A point",
    "     below its chord is a better answer than its neighbours suggest, not a poor",
    "     local optimum, and is not flagged;",
    "   - *nested*: worse than a nested problem's result at the same point by more than",
    "     1e-6 (relative) in the objective minimised (`interface_sum`: ΔV_deorbit +",
    "     ΔV_recirc; `interface`: √(ΔV_deorbit² + ΔV_recirc²); not checked for",
    "     `mission`, whose cost is not in the stored columns).",
    "",
    "Reports list suspect rows (*Suspect results*, `tables/suspect.csv`; `quality` in",
    "`results.csv`; in brackets in the modes table) and leave them out of the",
    "headlines, ranges, means, fronts and the decision's best design; the explorer",
    "shades them in its table and rings them in its scatter. A store written before",
    "the column reads `quality` as null (not graded). The checks run at the end of a",
    "run that solved jobs (an interrupted run skips them; run again to finish).",
    "",
)

_STUDIES_DESIGN = (
    "## `[design]`: sampled designs",
    "",
    "Instead of (or crossed with) a full grid, a study may sample its numeric parameters:",
    "",
    "```toml",
    "[design]",
    'kind = "sobol"      # "sobol" | "lhs" | "random" | "grid"',
    f"n = 64              # sampled designs (at most {MAX_SAMPLES})",
    "seed = 11           # default 0",
    "[design.bounds]",
    "arm_length_m = [3.5, 5.5]",
    "nose_radius_m = [0.3, 0.8]",
    "n_arms = [6, 12]    # integer parameters sample integers",
    "```",
    "",
    "- Any float or int parameter of the tables below may have bounds `[lo, hi]`",
    "  (lo < hi, both in its allowed range); a bounded parameter may not also be set in",
    "  its section or be a `[grid]` axis. Choice, bool and band parameters cannot be",
    "  sampled (make them `[grid]` axes).",
    "- The sample is drawn in the unit cube and mapped to the bounds: floats linearly",
    "  (rounded to 6 significant digits), integers to `lo + floor(u (hi - lo + 1))`",
    "  (each integer equally likely). The same file always gives the same designs and",
    "  keys (for the installed scipy / numpy generators).",
    "- `sobol`: a scrambled Sobol' sequence (`scipy.stats.qmc.Sobol`, seeded); the first",
    "  n points, so raising `n` keeps the earlier designs and solves only the new ones.",
    "  Powers of two are best balanced. `random`: uniform points (`numpy`",
    "  `default_rng(seed)`); raising `n` keeps the earlier designs too.",
    "- `lhs`: a Latin hypercube (`scipy.stats.qmc.LatinHypercube`, seeded). A Latin",
    "  hypercube of another size is another design: raising `n` draws every point anew",
    "  (the earlier results stay in the store, outside the study). Keep `n` and use",
    "  `tradespace refine` to add points, or use `sobol` to grow a study.",
    "- `grid`: a full factorial over the bounds with k levels each, `n = k^d` (e.g.",
    "  64 = 4^3 for three parameters); it expands into ordinary grid axes (the same",
    "  keys as the same `[grid]` written by hand).",
    "- Sampled designs are crossed with the `[grid]` axes: every design at every grid",
    "  point (`n × grid size` jobs). Reports treat each sampled parameter as a swept",
    "  parameter whose levels are its sampled values.",
    "",
    "`tradespace refine STUDY.toml --n 16 [--objectives dv_total_mps,peak_heat_rate_w_cm2]`",
    "adds 16 designs where they most improve the front of the objectives (minimised;",
    "with grid axes, a design's objectives are the means over its grid points), stores",
    "them as one round in `STORE/NAME/designs/refine-NNNN.json` (round, designs,",
    "objectives, time) and runs them like `run` (resumable; failures are rows). `run`,",
    "`status` and `query` with that store include the stored designs (a re-run of `run`",
    "adds none); each row's `design_origin` says `sobol`, … or `refine-0001`, ….",
    "The objectives must be numeric runs columns, and `--n` at most the number of",
    "distinct new candidate designs (the error says how many: exit 2). A stored round",
    "is checked whenever it is read: each value must pass its parameter's check and lie",
    "within the study's `[design.bounds]`; a bad round file stops `run`, `status`,",
    "`query`, `report` and `refine` with one line naming the file and the field",
    "(exit 2), and is never changed: move it out of `designs/` to drop the round.",
    "",
    "## `[optimize]`: design variables chosen by the optimizer (co-design)",
    "",
    "Instead of scanning a vehicle parameter, a study may let the optimizer choose it:",
    "the parameters listed become static decision variables of each job's NLP (they",
    "enter every interval like t_f), so every job returns the best design for its point",
    "of the other axes (Δi, limits, mode, arm count) with its trajectory, stored in",
    "`optimal_<parameter>` (e.g. `optimal_arm_length_m`; docs/model.md §11).",
    "",
    "```toml",
    "[optimize]",
    'variables = ["arm_length_m", "nose_radius_m"]   # of ' + str(list(OPTIMIZABLE)),
    "multistart = 3      # optional (default 1): start designs, the box centre then Halton points",
    "[optimize.bounds]",
    "arm_length_m = [3.0, 7.0]                       # lo <= hi; lo = hi fixes it",
    "nose_radius_m = [0.2, 1.0]",
    "```",
    "",
    "- Only the continuous geometry can be optimised; the arm count changes the NLP",
    "  and stays a `[grid]` axis. A variable also set in `[vehicle]`, on a `[grid]`",
    "  axis or in `[design.bounds]`, or bounds outside its allowed range, are refused",
    "  naming `optimize.bounds.<name>` and the range. The bounds and `multistart`",
    "  are the job parameters `optimize_*` below (in the key when set: a study",
    "  without `[optimize]` keeps every key); the parameter column of an optimised",
    "  variable keeps its default, unused (the start is the box centre).",
    '- With `mass_model = "sized"` the objective must be `"gross_mass"`: the entry mass',
    "  is then a decision variable too, tied to the design and the run's heat load by",
    "  the sizing closure inside the NLP. With a fixed mass any other objective.",
    "- The reachable-set proof of an unreachable Δi is not run for such jobs (it is a",
    "  proof for one fixed design).",
    '- `objective = "gross_mass"` needs `mass_model = "sized"` and `isp_s`; it',
    "  minimises m_entry · exp(ΔV_mission / (g₀ I_sp)), ΔV_mission the sum of the",
    "  mission budget's three burn magnitudes (not their squares), with or without",
    "  `[optimize]`. `isp_s` alone adds `gross_mass_kg` and `propellant_mass_kg` to",
    "  every sized run, whatever its objective.",
    "",
    "## `[optimize]` job parameters (set through the table above, never by name)",
    "",
    *_parameter_table(OPTIMIZE_SECTION),
    "",
)

_STUDIES_EXAMPLES = (
    "## `[report]`: how `tradespace report` presents the study",
    "",
    "Not job parameters (they change no key):",
    "",
    "| key | default | allowed | meaning |",
    "|---|---|---|---|",
    '| `compare` | `"none"` | `"none"`, `"paper"` | `"paper"` adds the paper\'s framing: '
    "the Fig. 2–4 headings, Table 3, the comparison with Brown & Chou's published values "
    "and the measured modelling sensitivities (the paper's own studies set it); "
    '`"none"` reports the study on its own swept axes. |',
    '| `baseline` | absent | a study file (`.toml`), relative to this one | a co-design '
    "study (`[optimize]`) compares each optimum with the best (least gross mass) ok point "
    "of that study's grid at the same arm count, Δi and limit, read from the same store "
    "(`studies/codesign.toml` names `sized_trade.toml`). |",
    "",
    "## Worked examples",
    "",
    "The paper's case 1 (`studies/paper_case1.toml`): the reference vehicle, max-L/D",
    "bands, Δi from 1° to 25°:",
    "",
    "```toml",
    'name = "paper_case1"',
    "[mission]",
    'mode = "max_ld"',
    "[grid]",
    "delta_i_target_deg = { start = 1, stop = 25, step = 1 }",
    "```",
    "",
    "A heating-limit trade: ΔV against the allowed peak heat rate at two Δi, the limit",
    "as a grid axis (a job whose limit cannot be met is stored as a failed row with",
    "its reason):",
    "",
    "```toml",
    'name = "heat_limit"',
    "[mission]",
    'objective = "interface_sum"',
    "[grid]",
    "delta_i_target_deg = [10, 15]",
    "max_heat_rate_w_cm2 = [70, 80, 90, 100, 120, \"none\"]",
    "```",
    "",
    "A geometry trade over two design axes and two arm counts:",
    "",
    "```toml",
    'name = "my_geometry"',
    "[mission]",
    "delta_i_target_deg = 10.0",
    "[grid]",
    "n_arms = [6, 8]",
    "arm_length_m = { start = 3.5, stop = 5.5, num = 5 }",
    "mass_kg = [800, 1250, 1700]",
    "```",
    "",
)


def studies_markdown() -> str:
    """The text of ``docs/studies.md``: the study-file reference."""
    out = list(_STUDIES_INTRO)
    for section in SECTIONS:
        out += [f"## {_SECTION_TITLES[section]}", ""] + _parameter_table(section) + [""]
    out += _STUDIES_MONTECARLO
    for section in MC_SECTIONS:
        out += [f"### {_SECTION_TITLES[section]}", ""] + _parameter_table(section) + [""]
    return "\n".join(out + list(_STUDIES_DESIGN) + list(_STUDIES_EXAMPLES))


# ---------------------------------------------------------------- docs/database.md

#: Why each schema-1 name changed (docs/database.md, "Changes in schema 2").
_RENAME_WHY = {
    "max_q_kpa": "a peak in runs is `peak_Q` of its trajectory quantity `Q`; `max_Q` is "
                 "the limit parameter",
    "max_g": "one name per quantity: it was `max_g` here, `g_load` in trajectories and "
             "`max_load_factor_g` as a limit",
    "peak_heat_w_cm2": "the quantity is the heat *rate* (the limit was already "
                       "`max_heat_rate_w_cm2`)",
    "q_kpa": "spelled out like its limit `max_dynamic_pressure_kpa`",
    "heat_w_cm2": "the quantity is the heat rate, as in `max_heat_rate_w_cm2`",
    "g_load": "named like its limit `max_load_factor_g`",
    "alt_m": "altitudes are in km everywhere else (`min_alt_km`, `mid_alt_km`, "
             "`parking_alt_km`); values divided by 1000",
}


def _type_name(t: pa.DataType) -> str:
    if pa.types.is_dictionary(t):
        return f"dictionary<{t.index_type}, {t.value_type}>"
    return str(t)


def _md_table(columns) -> list[str]:
    lines = ["| column | type | unit | description |", "|---|---|---|---|"]
    for c in columns:
        unit = c.unit.replace("^2", "²") if c.unit else ""
        lines.append(f"| `{c.name}` | {_type_name(c.type)} | {unit} | {_esc(c.description)} |")
    return lines


#: docs/database.md before the column tables: the layout, reading the tables without
#: this package, the guarantees, failed rows and provenance.
_DATABASE_INTRO = (
    "# The results database",
    "",
    "<!-- Generated by `python -m tradespace.docgen` from the column registry in",
    "     tradespace/store/schema.py; do not edit by hand. -->",
    "",
    "A study named NAME is stored under `STORE/NAME/` (`STORE` is `--store`, default",
    "`data/`) as tables, each a directory of Parquet part files:",
    "",
    "```",
    "STORE/NAME/runs/*.parquet          one row per job key",
    "STORE/NAME/trajectories/*.parquet  one row per (key, node)",
    "STORE/NAME/history/*.parquet       failed rows replaced by `run --retry-failed`",
    "STORE/NAME/samples/*.parquet       Monte Carlo samples: one row per sample key",
    "STORE/NAME/sample_trajectories/*.parquet  one row per (sample key, point)",
    "```",
    "",
    "The tables are read directly by pandas and DuckDB, without this package:",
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
    "SELECT n_arms, arm_length_m, min(dv_total_mps) AS best_dv_mps,",
    "       max(peak_heat_rate_w_cm2)",
    "FROM read_parquet('data/geometry_trade/runs/*.parquet')",
    "WHERE status = 'ok' GROUP BY ALL ORDER BY best_dv_mps;",
    "",
    "SELECT r.delta_i_deg, t.t_s, t.alt_km",
    "FROM read_parquet('data/paper_case1/runs/*.parquet') r",
    "JOIN read_parquet('data/paper_case1/trajectories/*.parquet') t USING (key)",
    "WHERE r.status = 'ok' ORDER BY r.delta_i_deg, t.node;",
    "```",
    "",
    "The same filters from the command line: `tradespace query STUDY.toml --where",
    "\"status = 'ok' AND savings_pct > 30\" --columns key,dv_total_mps --csv out.csv`.",
    "",
    "Guarantees (details, and how they are kept, in docs/store.md): rows are written",
    "in batches (every 256 jobs or 2 s, and when a run ends or is interrupted), each",
    "file under a temporary name and renamed into place, so a reader never sees a",
    "partial file; `kill -9` loses at most the batch not yet written, whose jobs re-run.",
    "`runs`, `trajectories` and `history` are symlinks into a versioned directory that",
    "a merge of files replaces atomically, so a key is never seen twice. A run merges at",
    "most every 30 s; a plain reader that lists a table just before such a switch can",
    "find a listed file gone (`FileNotFoundError`: read again). To read a version that",
    "stays put while a run writes, resolve the path first, as tradespace does:",
    "`pd.read_parquet(os.path.realpath(\"data/NAME/runs\"))` reads",
    "`data/NAME/versions/vNNNNNN/runs`, whose files are kept 120 s after it is replaced",
    "(it does not see the run's later batches). Only files of the store's own schema",
    "are merged: a foreign Parquet file in a table directory is moved to `quarantine/`.",
    "`tradespace store check STUDY.toml` verifies a store, `tradespace store repair",
    "STUDY.toml` quarantines unreadable and foreign files and re-queues their jobs. Missing",
    "values (failed results, controls at the last node) are stored as nulls (NaN in",
    "pandas). Units are in the column names and in each Parquet field's metadata",
    "(`unit`, `description`).",
    "",
    "Failed rows: a job that failed is a row with `status = 'failed'`, its reason in",
    "`message`, and every result column null; the best iterate the solver returned,",
    "where it kept one, is in the `best_iterate_*` columns (a diagnostic, not a result)",
    "and its trajectory in `trajectories` (reports never plot it). Every null result",
    "carries its reason in `null_reason`, also in ok rows (e.g. `dv_mission_mps` when",
    "no coasting arc joins the parking orbit and the entry state).",
    "",
    "Provenance: each row records the library versions that solved it",
    "(`versions_json`), the solver options that shape the answer",
    "(`solver_options_json`), the modelling options (parameter columns `nose_drag`,",
    "`cp_max`, `pressure_rule`, `heating_constant`; docs/model.md §8), the code",
    "version and the study file's hash (`study_hash`).",
    "",
)

_TRAJECTORIES_INTRO = (
    "## `trajectories`",
    "",
    "Long format, one row per node. Controls are those applied on the interval that",
    "starts at the node (piecewise constant), so they are null at the last node. There",
    "are as many arm columns as the largest `n_arms` of the study; a job with fewer",
    "arms has nulls in the others.",
    "",
)

_MIGRATION = (
    "Migration: `tradespace.store.schema.migrate(table, kind, from_version)` brings a table",
    "written by schema 1 to schema 2 (renames, `alt_m` / 1000 → `alt_km`, dictionary",
    "types, new columns null, failed rows' results moved to `best_iterate_*` and",
    "nulled, `null_reason` filled: a schema-1 ok row's null result gets \"not recorded",
    "(row written by schema 1)\"). The store applies it to older files when it opens or",
    "reads them. A file of a newer schema, or with a column this version does not",
    "know, raises `tradespace.store.schema.SchemaError` and is never rewritten. Old names",
    "given to `tradespace query --where/--sort/--columns` are an error naming the new",
    "name.",
    "",
)


def _runs_section() -> list[str]:
    """A table of the ``runs`` columns per column group."""
    out = ["## `runs`", ""]
    for group, title in GROUPS.items():
        cols = [c for c in RUNS_COLUMNS if c.group == group]
        if cols:
            out += [f"### {title}", ""] + _md_table(cols) + [""]
    return out


def _trajectories_section() -> list[str]:
    """The ``trajectories`` columns, the arm columns shown as arm1, arm2, … armN."""
    cols = trajectory_columns(2)
    first_arm = [c.name for c in cols].index("arm1_deg")
    head, tail = cols[:first_arm + 2], cols[first_arm + 2:]
    etc = f"| … `armN_deg` | double | deg | {_esc(ARM_DESCRIPTION.format(j='N'))} |"
    return list(_TRAJECTORIES_INTRO) + _md_table(head) + [etc] + _md_table(tail)[2:] + [""]


_SAMPLES_INTRO = (
    "## `samples`",
    "",
    "One row per Monte Carlo sample of a study with `[dispersions]` (docs/studies.md):",
    "the dispersed flight of one solved design, keyed by (run key, sample index,",
    "settings). Written in batches with the runs' guarantees: a killed Monte Carlo",
    "loses no stored sample, and a resumed one flies only the samples not stored.",
    "",
    "```sql",
    "SELECT r.mode, s.outcome, count(*), quantile_cont(s.dv_total_mps, 0.99)",
    "FROM read_parquet('data/robustness/samples/*.parquet') s",
    "JOIN read_parquet('data/robustness/runs/*.parquet') r ON r.key = s.run_key",
    "GROUP BY ALL;",
    "```",
    "",
)

_SAMPLE_TRAJECTORIES_INTRO = (
    "## `sample_trajectories`",
    "",
    "The flown trajectory of each sample, one row per stored point (the integrator's",
    "output points, every control switch and re-plan among them): the states and the",
    "controls flown from the point on, enough to re-integrate the flight.",
    "",
)

_SUMMARIES_INTRO = (
    "## Monte Carlo summaries in `runs`",
    "",
    "Read through tradespace (`Store.read_runs`, `tradespace query`, the reports, the",
    "explorer, results.csv), the runs of a study with samples carry these columns per",
    "design. They are computed from `samples` when the runs are read, never stored in",
    "the runs files (a plain Parquet reader of `runs/` does not see them; join",
    "`samples` on `run_key` as above). Percentiles are over the design's samples of",
    "outcome `ok` (linear interpolation between order statistics, numpy's default), the",
    "failure count over all of them; the samples summarised are those of the study's",
    "settings, samples 0 to n − 1 of each design (a study whose `n` was lowered after",
    "more were flown counts the first n; read without the study, e.g. `Store.read_runs`",
    "or `show`: every sample of the latest stored setting). A design whose samples all",
    "failed has null percentiles with the reason in `null_reason`.",
    "",
)


def _montecarlo_sections() -> list[str]:
    """The samples, sample_trajectories and runs-summary sections."""
    out = list(_SAMPLES_INTRO)
    for group in ("identity", "setting", "draw", "flight", "provenance"):
        cols = [c for c in SAMPLES_COLUMNS if c.group == group]
        out += [f"### {GROUPS[group]}", ""] + _md_table(cols) + [""]
    out += list(_SAMPLE_TRAJECTORIES_INTRO) + _md_table(SAMPLE_TRAJECTORY_COLUMNS) + [""]
    return out + list(_SUMMARIES_INTRO) + _md_table(SUMMARY_COLUMNS) + [""]


def _changes_section() -> list[str]:
    """The "Changes in schema 2" section: renames, types, new columns, migration."""
    out = [
        "## Changes in schema 2",
        "",
        "One name per quantity: a trajectory node quantity is `Q`, its peak in `runs` is",
        "`peak_Q`, its minimum `min_Q`, and a design-limit parameter on it `max_Q` (the",
        "limit parameters kept their names, so no job key changed).",
        "",
        "| table | schema 1 | schema 2 | why |",
        "|---|---|---|---|",
    ]
    for kind in ("runs", "trajectories"):
        for old, new in RENAMES[kind].items():
            out.append(f"| {kind} | `{old}` | `{new}` | {_esc(_RENAME_WHY[old])} |")
    choice = [c.name for c in RUNS_COLUMNS if pa.types.is_dictionary(c.type)]
    in_v1 = set(V1_COLUMNS["runs"]) | set(RENAMES["runs"].values())
    new_cols = [c.name for c in RUNS_COLUMNS if c.name not in in_v1]
    out += [
        "",
        "- Fixed-choice columns are `dictionary<int32, string>` (pandas reads them as",
        "  categoricals; compare them with strings as before): " +
        ", ".join(f"`{n}`" for n in choice) + ".",
        "- A failed row's result columns are null. In schema 1 they held the solver's best",
        "  iterate (e.g. `delta_i_deg` 8.46 for a 10° target); its few telling values are",
        "  now in the `best_iterate_*` columns, and `null_reason` says why results are null.",
        "- New columns: " + ", ".join(f"`{n}`" for n in new_cols) + " (in migrated rows",
        "  the migration fills `null_reason` and `best_iterate_*`; the others are null).",
        "",
    ]
    return out + list(_MIGRATION)


def database_markdown() -> str:
    """The text of ``docs/database.md``: layout, query examples and every column."""
    return "\n".join([*_DATABASE_INTRO, f"Schema version {SCHEMA_VERSION}.", "",
                      *_runs_section(), *_trajectories_section(), *_montecarlo_sections(),
                      *_changes_section()])


#: The generated pages: name (the command's argument) → (file in docs/, its generator).
PAGES = {"studies": ("studies.md", studies_markdown),
         "database": ("database.md", database_markdown)}


def main(argv: list[str]) -> int:
    """``python -m tradespace.docgen [PAGE]``: without PAGE, write every page into
    ``docs/`` of the current directory; with PAGE (a key of :data:`PAGES`), print it."""
    if len(argv) > 1 or (argv and argv[0] not in PAGES):
        sys.stderr.write(f"usage: python -m tradespace.docgen [{' | '.join(PAGES)}]\n")
        return 2
    if argv:
        sys.stdout.write(PAGES[argv[0]][1]())
        return 0
    docs = Path("docs")
    if not docs.is_dir():
        sys.stderr.write("docs/ not found: run from the checkout's top directory\n")
        return 2
    for name, text in PAGES.values():
        (docs / name).write_text(text(), encoding="utf-8")
        print(f"wrote {docs / name}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main(sys.argv[1:]))
