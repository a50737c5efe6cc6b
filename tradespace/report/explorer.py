"""``explorer.html``: one self-contained, offline page to explore a study's results.

Parallel coordinates over the swept parameters and the key results (drag along an axis
to brush a range), a linked scatter with selectable axes, hover text with a run's
parameters and results, a sortable and filterable table of every run (failed runs
included, with their reason), the filtered selection as CSV, and a click on a run (in
the table or the scatter) draws its trajectory (altitude, speed, flight-path angle,
heat rate) and controls (arms, α, σ); a failed run's stored best iterate is drawn too,
marked "best iterate (failed)". A run graded suspect (the ``quality`` column) is
shaded in the table (its reason on hover) and ringed in the scatter.

Each design limit set on the runs adds its margin column (limit − peak,
:func:`~tradespace.report.limits.with_margins`) as a result axis, and the scatter draws
the limit on the axis it bounds (every value of it on the peak's axis, 0 on the
margin's); the heat-rate panel of a run draws that run's own heat-rate limit.

The page embeds Plotly.js from the ``plotly`` Python package (never a CDN), the runs as
columnar JSON, and every stored trajectory (a failed run's best iterate included) quantised to 16 bits per value
(per-channel range; resolution 1/65535 of it) and base64-encoded; studies so large that
the trajectories would exceed :data:`TRAJECTORY_BUDGET_BYTES` keep every k-th node
(first and last always). ``window.tradespaceExplorer`` exposes the page's state for
tests and scripting.
"""

from __future__ import annotations

import base64
import html
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from ..study.parameters import PARAMS
from .limits import NODE_LIMIT_OF, limit_values, set_limits, with_margins

EXPLORER_FILE = "explorer.html"

#: Results shown as parallel-coordinate axes and scatter choices (when present): column,
#: long label, short label (each shown with the column's unit from the schema).
RESULT_DIMENSIONS = (
    ("dv_total_mps", "ΔV total", "ΔV"),
    ("savings_parking_pct", "saving vs parking", "saving"),
    ("dv_mission_mps", "ΔV mission", "ΔV mission"),
    ("peak_heat_rate_w_cm2", "peak heat rate", "q̇ max"),
    ("heat_load_kj_cm2", "heat load", "heat load"),
    ("peak_load_factor_g", "max load factor", "n max"),
    ("peak_dynamic_pressure_kpa", "max q", "q max"),
    ("duration_s", "duration", "duration"),
    ("delta_i_deg", "Δi achieved", "Δi"),
    # the Monte Carlo summaries of a study with [dispersions] (docs/database.md)
    ("dv_total_mps_p50", "ΔV p50 under dispersions", "ΔV p50"),
    ("dv_total_mps_p99", "ΔV p99 under dispersions", "ΔV p99"),
    ("delta_i_miss_deg_p99", "|Δi miss| p99 under dispersions", "miss p99"),
    ("peak_heat_rate_w_cm2_p99", "peak heat rate p99 under dispersions", "q̇ p99"),
    ("peak_load_factor_g_p99", "load factor p99 under dispersions", "n p99"),
)
#: Columns of the runs table (besides the swept parameters and the results above).
TABLE_EXTRA = ("key", "status", "solver_status", "iterations", "solve_s", "message",
               "mc_samples", "mc_failed")
#: Trajectory channels embedded per run (controls are null at the last node).
TRAJ_CHANNELS = ("t_s", "alt_km", "speed_mps", "fpa_deg", "heat_rate_w_cm2", "alpha_deg",
                 "bank_deg")
#: Upper bound on the embedded trajectory data (base64 text) [bytes].
TRAJECTORY_BUDGET_BYTES = 10_000_000

_NAN_CODE = 65535  # quantised value meaning "null"


def column_unit(name: str) -> str:
    """The unit of a runs column as the page shows it ("W/cm²"; "" for none)."""
    from ..store.schema import RUNS_COLUMNS, SUMMARY_COLUMNS

    unit = next((c.unit for c in RUNS_COLUMNS + SUMMARY_COLUMNS if c.name == name), "")
    return unit.replace("^2", "²")


def _with_unit(text: str, column: str) -> str:
    unit = column_unit(column)
    return f"{text} ({unit})" if unit else text


def _label(name: str) -> str:
    """A runs column's name with its unit ("arm_length_m (m)"): the scatter's titles."""
    return _with_unit(name, name)


def failure_reason(message) -> str:
    """Why a run failed, in one line: the first line of its message, without the log of
    solve attempts the solver appends ("…; attempts: …")."""
    text = str(message or "").strip()
    first = text.splitlines()[0] if text else "no message"
    return first.split("; attempts:")[0].strip()


def _coord_label(column: str) -> str:
    """The parallel-coordinate title of a parameter's runs column: its registry
    ``coord_label`` (a band's edges: "band min", "band max"), else the column's name."""
    for p in PARAMS.values():
        if column in p.columns and p.coord_label:
            if p.kind == "band":
                return _with_unit(
                    f"{p.coord_label} {('min', 'max')[p.columns.index(column)]}", column)
            return _with_unit(p.coord_label, column)
    return _with_unit(column, column)


def swept_columns(study, runs: pd.DataFrame) -> list[str]:
    """Runs columns of the study's swept parameters (a band axis gives its two edges)."""
    cols = []
    for axis in study.axes:
        cols += [c for c in PARAMS[axis].columns if c in runs]
    return cols


def _json_value(v):
    if v is None:
        return None
    if isinstance(v, (float, np.floating)):   # full precision: the CSV is the store's
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, pd.Timestamp):
        return v.isoformat()
    return v if isinstance(v, (int, str)) else str(v)


def _columnar(frame: pd.DataFrame) -> dict[str, list]:
    return {c: [_json_value(v) for v in frame[c].tolist()] for c in frame.columns}


def _encode_trajectories(traj: pd.DataFrame, keys: list[str]) -> dict:
    """Every run's nodes as quantised uint16 channels, one base64 blob per channel."""
    if traj is None or traj.empty or not keys:
        return {"keys": [], "offsets": [0], "channels": {}, "stride": 1}
    traj = traj[traj.key.isin(keys)].sort_values(["key", "node"])
    arms = sorted((c for c in traj.columns if c.startswith("arm") and c.endswith("_deg")),
                  key=lambda c: int(c[3:-4]))
    arms = [c for c in arms if traj[c].notna().any()]
    channels = [c for c in TRAJ_CHANNELS if c in traj.columns] + arms
    n_values = len(traj) * len(channels)
    stride = max(1, math.ceil(n_values * 2 * 4 / 3 / TRAJECTORY_BUDGET_BYTES))
    if stride > 1:
        last = traj.groupby("key").node.transform("max")
        traj = traj[(traj.node % stride == 0) | (traj.node == last)]
    order = {k: i for i, k in enumerate(keys)}
    traj = traj.assign(_o=traj.key.map(order)).sort_values(["_o", "node"])
    counts = traj.groupby("_o", sort=True).size()
    present = [keys[i] for i in counts.index]
    offsets = np.concatenate([[0], np.cumsum(counts.to_numpy())]).tolist()
    enc = {}
    for c in channels:
        x = traj[c].to_numpy(dtype=float)
        finite = np.isfinite(x)
        lo = float(np.min(x[finite])) if finite.any() else 0.0
        hi = float(np.max(x[finite])) if finite.any() else 1.0
        span = hi - lo if hi > lo else 1.0
        q = np.full(x.shape, _NAN_CODE, dtype="<u2")
        q[finite] = np.round((x[finite] - lo) / span * (_NAN_CODE - 1)).astype("<u2")
        enc[c] = {"lo": lo, "span": span, "b64": base64.b64encode(q.tobytes()).decode()}
    return {"keys": present, "offsets": offsets, "channels": enc, "stride": stride,
            "arms": arms}


def explorer_payload(study, runs: pd.DataFrame, trajectories: pd.DataFrame | None) -> dict:
    """The data the page embeds: dimensions, the runs table and the trajectories."""
    return combined_payload([(study, runs, trajectories)])


def _dimensions(studies, runs: pd.DataFrame, results) -> list[dict]:
    swept = list(dict.fromkeys(c for s in studies for c in swept_columns(s, runs)))
    dims = []
    if len(studies) > 1:
        dims.append({"column": "study", "label": "study", "short": "study",
                     "kind": "parameter", "categorical": True})
    for c in swept:
        categorical = runs[c].dtype == object or PARAMS.get(c) is not None and \
            PARAMS[c].kind in ("choice", "bool")
        dims.append({"column": c, "label": _label(c), "short": _coord_label(c),
                     "kind": "parameter", "categorical": bool(categorical)})
    dims += [{"column": c, "label": _with_unit(lab, c), "short": _with_unit(short, c),
              "kind": "result", "categorical": False} for c, lab, short in results]
    return dims


def _margin_dimensions(runs: pd.DataFrame) -> list[dict]:
    """A result axis per limit set on the runs: its margin (limit − peak)."""
    return [{"column": s.margin, "label": f"margin to the {s.words} ({s.unit})",
             "short": f"{s.words.removesuffix(' limit')} margin ({s.unit})",
             "kind": "result", "categorical": False} for s in set_limits(runs)]


def limit_lines(runs: pd.DataFrame) -> list[dict]:
    """What the scatter draws for each limit set on the runs: on the axis of the peak
    it bounds, every value of the limit; on the axis of its margin, 0."""
    out = []
    for s in set_limits(runs):
        vals = limit_values(runs, s)
        out.append({"column": s.peak, "values": vals,
                    "labels": [f"{s.words} {v:g} {s.unit}" for v in vals]})
        out.append({"column": s.margin, "values": [0.0], "labels": [f"{s.words}: margin 0"]})
    return out


def _node_limits(runs: pd.DataFrame) -> dict[str, list]:
    """Each run's own limit on a trajectory channel the page draws (channel → value
    per run, null where unset)."""
    return {node: _columnar(runs[[s.param]])[s.param]
            for node, s in NODE_LIMIT_OF.items()
            if node in TRAJ_CHANNELS and s.param in runs and runs[s.param].notna().any()}


def combined_payload(parts: list[tuple]) -> dict:
    """The page's data for one or several studies, each ``(study, runs, trajectories)``:
    their runs side by side (several studies: a ``study`` column and dimension), every
    run's id (its key; ``study/key`` with several studies) and trajectories."""
    studies = [p[0] for p in parts]
    multi = len(parts) > 1
    runs = pd.concat([p[1].assign(study=p[0].name) if multi else p[1] for p in parts],
                     ignore_index=True)
    runs = with_margins(runs)
    results = [r for r in RESULT_DIMENSIONS if r[0] in runs]
    dims = _dimensions(studies, runs, results) + _margin_dimensions(runs)
    table_cols = list(dict.fromkeys(
        [c for c in ("key", "study" if multi else "", "status", "quality") if c in runs]
        + [d["column"] for d in dims] + [c for c in TABLE_EXTRA[2:] if c in runs]))
    ids = (runs.study.astype(str) + "/" + runs.key) if multi else runs.key
    trajs = [p[2].assign(key=p[0].name + "/" + p[2].key) if multi else p[2]
             for p in parts if p[2] is not None and not p[2].empty]
    return {
        "study": " + ".join(s.name for s in studies),
        "description": "; ".join(s.description for s in studies if s.description),
        "dimensions": dims,
        "columns": table_cols,
        "units": {c: column_unit(c) for c in table_cols},
        "ids": ids.tolist(),
        "reasons": [None if st == "ok" else failure_reason(m)
                    for st, m in zip(runs.status, runs.get("message", [None] * len(runs)),
                                     strict=True)],
        "runs": _columnar(runs[table_cols]),
        "limits": limit_lines(runs),
        "node_limits": _node_limits(runs),
        "trajectories": _encode_trajectories(pd.concat(trajs) if trajs else None,
                                             ids.tolist()),
    }


def _asset(name: str) -> str:
    return resources.files("tradespace.report").joinpath(name).read_text(encoding="utf-8")


def _plotly_js() -> str:
    """Plotly.js from the ``plotly`` package. Its minified code uses the property name
    ``dirty`` (as ``.dirty``) some 135 times; written ``.dir\\u0074y`` (a Unicode escape,
    the same name to JavaScript in identifiers, strings and regular expressions) a
    search of the committed reports for a ``.dirty`` code version finds only real ones."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs().replace(".dirty", ".dir\\u0074y")


#: Characters written as JSON escapes inside the data ``<script>``: with no ``<`` the
#: block holds no ``</script>``, ``<!--`` or ``<script`` whatever the text of a study
#: or a solver message (which would end the block early or hide its end tag).
_SCRIPT_JSON_ESCAPES = {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026",
                        "\u2028": "\\u2028", "\u2029": "\\u2029"}


def script_json(value) -> str:
    """``value`` as JSON that is safe as the content of a ``<script>`` element and
    parses (``JSON.parse``) back to the same value."""
    text = json.dumps(value, allow_nan=False, separators=(",", ":"))
    for char, escape in _SCRIPT_JSON_ESCAPES.items():
        text = text.replace(char, escape)
    return text


def explorer_html(study, runs: pd.DataFrame, trajectories: pd.DataFrame | None) -> str:
    """The self-contained page (Plotly.js, data and the explorer's own script inline)."""
    return _page(explorer_payload(study, runs, trajectories))


def _page(data: dict) -> str:
    payload = script_json(data)
    title = f"Explorer: {data['study']}"
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
        f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
        f"<title>{html.escape(title)}</title>\n<style>{_asset('explorer.css')}</style>\n"
        f"<script>{_plotly_js()}</script>\n</head><body>\n"
        f"<script id=\"tradespace-data\" type=\"application/json\">{payload}</script>\n"
        f"{_asset('explorer_body.html')}\n"
        f"<script>{_asset('explorer.js')}</script>\n</body></html>\n"
    )


def write_explorer(data, out: Path) -> Path:
    """Write ``out/explorer.html`` for a loaded study (:class:`StudyData`)."""
    keys = data.runs.key.tolist()
    traj = data.store.read_trajectories(data.study.name, keys) if keys else None
    path = Path(out) / EXPLORER_FILE
    path.write_text(explorer_html(data.study, data.runs, traj), encoding="utf-8")
    return path


def write_explorer_of(studies, store, out: Path) -> int:
    """Write one explorer page ``out`` for the studies' stored runs (each study's grid
    keys only; ``tradespace explore``); returns the number of runs on it."""
    from ..store.designs import include_refined
    from .data import plain_strings

    parts = []
    for study in studies:
        study = include_refined(study, store)
        order = {k: i for i, k in enumerate(study.iter_keys())}
        mc_key = study.montecarlo.key if study.montecarlo is not None else None
        mc_n = study.montecarlo.n if study.montecarlo is not None else None
        runs = plain_strings(store.read_runs_view(study.name, mc_key, mc_n).to_pandas())
        runs = runs[runs.key.isin(order)].sort_values("key", key=lambda k: k.map(order))
        keys = runs.key.tolist()
        traj = store.read_trajectories(study.name, keys) if keys else None
        parts.append((study, runs.reset_index(drop=True), traj))
    Path(out).write_text(_page(combined_payload(parts)), encoding="utf-8")
    return sum(len(p[1]) for p in parts)
