"""Results against the study's own axes: main effects of every swept parameter,
two-axis interaction maps, design limits with their feasibility boundary, what free
morphing buys against the fixed shapes, the Pareto-front figure of a design trade and
where its front sits in the design space, and failures by reason.

A *main effect* of axis A on a result is the result at each level of A, averaged over
the levels of the other swept axes (classical design-of-experiments main effect); when
another axis is swept, one line is drawn per level of it (the target axis Δi when it is
swept, else the axis with the fewest levels, up to :data:`MAX_LINES` levels) and the
average runs over the rest. Failed runs enter no average; where every run of a point
failed, the point is marked with ×.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..study.jobs import MSIS_ONLY
from ..study.parameters import PARAMS
from .data import StudyData, axis_label, axis_name, fmt_value, plain_strings
from .limits import draw_limits
from .style import FULL_WIDTH_IN, case_color, plt

#: Results drawn against every swept axis: column, label.
KEY_RESULTS = (
    ("dv_total_mps", "ΔV total (m/s)"),
    ("savings_parking_pct", "saving vs parking orbit (%)"),
    ("dv_mission_mps", "ΔV mission (m/s)"),
    ("peak_heat_rate_w_cm2", "peak heat rate (W/cm²)"),
    ("heat_load_kj_cm2", "heat load (kJ/cm²)"),
    ("peak_load_factor_g", "max load factor (g)"),
    ("peak_dynamic_pressure_kpa", "max dynamic pressure (kPa)"),
    ("duration_s", "skip duration (s)"),
)
#: At most this many lines (levels of the line axis) in a main-effect panel.
MAX_LINES = 8
#: At most this many two-axis interaction maps.
MAX_PAIRS = 6
#: Parameters that are design limits (a result against the limit has a feasibility edge).
LIMIT_AXES = tuple(n for n, p in PARAMS.items() if n.startswith("max_") and p.optional)


def swept_axes(data: StudyData) -> list[str]:
    """The study's grid axes and sampled parameters with at least two levels, in
    canonical order."""
    return [a for a in data.study.axes if len(axis_levels(data, a)) >= 2]


#: A sampled parameter is shown in this many equal-width bins of its bounds.
SAMPLE_BINS = 8


def _bins(data: StudyData, axis: str) -> tuple[np.ndarray, tuple] | None:
    """(bin edges, bin centres) of a sampled parameter; None for a grid axis or an
    integer parameter with at most :data:`SAMPLE_BINS` values (shown as themselves)."""
    design = data.study.design
    if design is None or axis not in design.names:
        return None
    lo, hi = design.bounds[design.names.index(axis)]
    if PARAMS[axis].integer and hi - lo + 1 <= SAMPLE_BINS:
        return None
    edges = np.linspace(float(lo), float(hi), SAMPLE_BINS + 1)
    centres = tuple(float(f"{c:.4g}") for c in 0.5 * (edges[:-1] + edges[1:]))
    return edges, centres


def axis_levels(data: StudyData, axis: str) -> tuple:
    """The levels the report shows for an axis: its grid values, or the bin centres of
    a sampled parameter (:data:`SAMPLE_BINS` equal-width bins of its bounds). A grid
    axis some jobs leave unset (an NRLMSIS input beside an atmosphere axis: the other
    atmospheres' jobs) has the level None ("none") after its values."""
    b = _bins(data, axis)
    if b is not None:
        return b[1]
    values = tuple(data.study.axes[axis])
    if (data.study.n_jobs < data.study.grid_size or "atmosphere" in data.study.axes) and any(
            j.params.get(axis) is None for j in data.study.jobs) and None not in values:
        values += (None,)
    return values


def _binned(data: StudyData, axis: str, values: list) -> list:
    """Values of an axis as report levels (a sampled value → its bin centre)."""
    b = _bins(data, axis)
    if b is None:
        return values
    edges, centres = b
    idx = np.clip(np.searchsorted(edges, np.asarray(values, float), side="right") - 1,
                  0, len(centres) - 1)
    return [centres[i] for i in idx]


@dataclass(frozen=True)
class Levels:
    """An axis' levels as plot positions: numeric values where they are numbers, else
    evenly spaced positions with labels (bands, "none", modes)."""

    axis: str
    values: tuple
    positions: tuple[float, ...]
    labels: tuple[str, ...]
    numeric: bool

    def position(self, value) -> float:
        return self.positions[self.values.index(_level(value))]


def _level(v):
    """A level as the study holds it: pandas turns an unset (None) level into NaN."""
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else v


def levels(data: StudyData, axis: str) -> Levels:
    values = axis_levels(data, axis)
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
    positions = tuple(float(v) for v in values) if numeric else tuple(
        float(i) for i in range(len(values)))
    return Levels(axis, values, positions, tuple(level_label(axis, v) for v in values),
                  numeric)


def level_label(axis: str, value) -> str:
    """A level as a tick label: an unset choice by its name (atmosphere: "exponential"),
    an NRLMSIS input the level's atmosphere does not use as "n/a"."""
    if value is None:
        unset = PARAMS[axis].unset_value if axis in PARAMS else None
        if isinstance(unset, str):
            return unset
        if axis in MSIS_ONLY:
            return "n/a"
    return fmt_value(value)


def runs_with_axes(data: StudyData) -> pd.DataFrame:
    """Every stored grid run with one column per swept axis holding its level; a
    successful run graded suspect (``quality``) has the status ``suspect``, so means and
    ranges leave it out like a failure."""
    runs = data.runs.copy()
    if len(data.suspect):
        runs["status"] = runs.status.astype(object).where(
            ~runs.key.isin(data.suspect.key), "suspect")
    for a in data.study.axes:
        runs[f"@{a}"] = _binned(data, a, [
            data.study.by_key[k].params.get(a) if PARAMS[a].kind != "band"
            else _band_value(data.study.by_key[k].params) for k in runs.key])
    return runs


def _band_value(params: dict):
    lo = params.get("mid_alt_min_km")
    return None if lo is None else (lo, params.get("mid_alt_max_km"))


def line_axis(data: StudyData, axis: str) -> str | None:
    """The axis whose levels become the lines of ``axis``' main-effect panels."""
    others = [a for a in swept_axes(data) if a != axis]
    if not others:
        return None
    if data.target in others and len(axis_levels(data, data.target)) <= MAX_LINES:
        return data.target
    fits = [a for a in others if len(axis_levels(data, a)) <= MAX_LINES]
    return min(fits, key=lambda a: len(axis_levels(data, a))) if fits else None


def main_effect_frame(data: StudyData, axis: str, runs: pd.DataFrame | None = None
                      ) -> pd.DataFrame:
    """Per (line level, axis level): mean of each key result over the successful runs,
    the number of runs and of failures. The data of :func:`fig_main_effect`."""
    runs = runs_with_axes(data) if runs is None else runs
    la = line_axis(data, axis)
    keys = [f"@{axis}"] + ([f"@{la}"] if la else [])
    ok = runs[runs.status == "ok"]
    cols = [c for c, _ in KEY_RESULTS if c in runs]
    grouped = runs.groupby(keys, dropna=False, sort=False)
    out = grouped.size().rename("n_runs").to_frame()
    out["n_failed"] = grouped.status.apply(lambda s: int((s != "ok").sum()))
    means = ok.groupby(keys, dropna=False, sort=False)[cols].mean()
    out = out.join(means)
    return out.reset_index()


def _subplots(n: int, ncols: int = 2, height: float = 2.2):
    """n panels on a full-width figure (:data:`FULL_WIDTH_IN`: readable at page width)."""
    ncols = max(1, min(ncols, n))
    nrows = math.ceil(n / ncols)
    fig, axs = plt.subplots(nrows, ncols, figsize=(FULL_WIDTH_IN, height * nrows + 0.7),
                            squeeze=False)
    for ax in axs.flat[n:]:
        ax.set_visible(False)
    return fig, list(axs.flat[:n])


def fig_main_effect(data: StudyData, axis: str, runs: pd.DataFrame | None = None):
    """Each key result against ``axis`` (small multiples), one line per level of the
    line axis; × marks points where every run failed, a hollow marker labelled ok/runs
    a mean over only some of the point's runs; for a design-limit axis the
    feasibility boundary (the tightest limit every line met) is drawn dashed."""
    frame = main_effect_frame(data, axis, runs)
    lv = levels(data, axis)
    la = line_axis(data, axis)
    line_levels = levels(data, la).values if la else (None,)
    results = [(c, lab) for c, lab in KEY_RESULTS if c in frame]
    fig, axs = _subplots(len(results))
    handles = {}
    for ax, (col, lab) in zip(axs, results, strict=True):
        for i, lvl in enumerate(line_levels):
            # compared value by value: Series.map turns an unset level (None) back into
            # NaN in a float column, and NaN equals nothing, which lost the "none" line
            g = frame if la is None else frame[np.array(
                [_level(v) == lvl for v in frame[f"@{la}"]], dtype=bool)]
            g = g.assign(_x=[lv.position(v) for v in g[f"@{axis}"]]).sort_values("_x")
            color = case_color(i)
            label = "mean over the other axes" if la is None else \
                f"{axis_name(la)} = {level_label(la, lvl)}"
            (h,) = ax.plot(g._x, g[col], "-o", color=color, ms=3.5, lw=1.4, label=label)
            handles[label] = h
            _mark_partial(ax, g, col, color, handles)
            dead = g[(g.n_failed == g.n_runs) & (g.n_runs > 0)]
            if len(dead):
                ax.scatter(dead._x, np.zeros(len(dead)), marker="x", color=color, s=28,
                           transform=ax.get_xaxis_transform(), clip_on=False, zorder=5)
                handles.setdefault("every run failed", ax.scatter(
                    [], [], marker="x", color="#444444", s=28))
            edge = _feasibility_edge(g, axis, lv) if axis in LIMIT_AXES else None
            if edge is not None:
                ax.axvline(edge, color=color, ls="--", lw=0.9)
                handles.setdefault("tightest feasible limit", ax.plot(
                    [], [], color="#444444", ls="--", lw=0.9)[0])
        ax.set_title(lab, fontsize=9.5)
        if not lv.numeric:
            ax.set_xticks(lv.positions, lv.labels, rotation=30 if len(lv.values) > 3 else 0)
    for ax in axs[-2:]:
        ax.set_xlabel(axis_label(axis))
    fig.suptitle(f"Results against {axis_label(axis)}", fontsize=11)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncol=min(len(handles), 4), fontsize=8.5, frameon=False)
    return fig


#: ``gid`` of the hollow markers of effect points averaged over fewer runs than planned.
PARTIAL_GID = "partial-mean"


def _mark_partial(ax, g: pd.DataFrame, col: str, color, handles: dict) -> None:
    """Effect points whose mean is over only some of their runs (the others failed):
    hollow markers labelled ok/runs, so they are not read like the full means beside
    them."""
    part = g[(g.n_failed > 0) & (g.n_failed < g.n_runs) & g[col].notna()]
    if part.empty:
        return
    ax.scatter(part._x, part[col], s=42, facecolor="white", edgecolor=color, linewidth=1.3,
               zorder=4, gid=PARTIAL_GID)
    for x, y, n, f in zip(part._x, part[col], part.n_runs, part.n_failed, strict=True):
        ax.annotate(f"{n - f}/{n}", (x, y), textcoords="offset points", xytext=(4, 4),
                    fontsize=7, color=color)
    handles.setdefault("mean over fewer runs (ok/runs)", ax.scatter(
        [], [], s=42, facecolor="white", edgecolor="#444444", linewidth=1.3))


def _feasibility_edge(g: pd.DataFrame, axis: str, lv: Levels) -> float | None:
    """For one line of a limit axis: the tightest limit with a successful run, when a
    tighter limit made every run fail (else None: the limit never decided feasibility)."""
    col = f"@{axis}"
    numeric = g[g[col].apply(lambda v: _level(v) is not None and isinstance(v, (int, float)))]
    met = numeric[numeric.n_failed < numeric.n_runs]
    dead = numeric[(numeric.n_failed == numeric.n_runs) & (numeric.n_runs > 0)]
    if met.empty or dead.empty or dead[col].min() >= met[col].min():
        return None
    return lv.position(met[col].min())


def interaction_pairs(data: StudyData) -> list[tuple[str, str]]:
    """Pairs of swept axes, pairs of design axes first (the target's own effect is in
    the main effects), at most :data:`MAX_PAIRS`."""
    axes = swept_axes(data)
    pairs = [(a, b) for i, a in enumerate(axes) for b in axes[i + 1:]]
    pairs.sort(key=lambda p: data.target in p)
    return pairs[:MAX_PAIRS]


def interaction_frame(data: StudyData, a: str, b: str, col: str = "dv_total_mps",
                      runs: pd.DataFrame | None = None) -> pd.DataFrame:
    """Mean of ``col`` over the successful runs at each (a, b) level pair (NaN where
    all failed): rows = levels of a, columns = levels of b."""
    runs = runs_with_axes(data) if runs is None else runs
    ok = runs[runs.status == "ok"]
    la, lb = levels(data, a), levels(data, b)
    grid = np.full((len(la.values), len(lb.values)), np.nan)
    for (va, vb), g in ok.groupby([f"@{a}", f"@{b}"], dropna=False):
        va, vb = _level(va), _level(vb)
        if va in la.values and vb in lb.values:
            grid[la.values.index(va), lb.values.index(vb)] = g[col].mean()
    return pd.DataFrame(grid, index=la.labels, columns=lb.labels)


def interaction_counts(data: StudyData, a: str, b: str, runs: pd.DataFrame | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(ok runs, runs) at each (a, b) level pair, shaped as :func:`interaction_frame`."""
    runs = runs_with_axes(data) if runs is None else runs
    la, lb = levels(data, a), levels(data, b)
    n_ok = np.zeros((len(la.values), len(lb.values)), int)
    n = np.zeros_like(n_ok)
    for (va, vb), g in runs.groupby([f"@{a}", f"@{b}"], dropna=False):
        va, vb = _level(va), _level(vb)
        if va in la.values and vb in lb.values:
            i, j = la.values.index(va), lb.values.index(vb)
            n[i, j], n_ok[i, j] = len(g), int((g.status == "ok").sum())
    return n_ok, n


def _mark_cells(ax, m: np.ndarray, n_ok: np.ndarray, n: np.ndarray) -> None:
    """× on the cells where every run failed, and a dashed outline (gid
    :data:`PARTIAL_GID`) on cells averaged over only some of their runs; with room for
    text, the cells' values (partial ones with ok/runs)."""
    from matplotlib.patches import Rectangle

    dead = np.argwhere((n > 0) & (n_ok == 0))
    if m.size > 42 and len(dead):
        ax.scatter(dead[:, 1], dead[:, 0], marker="x", color="#444444", s=14, zorder=3)
    for i, j in np.argwhere((n_ok > 0) & (n_ok < n)):
        ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ls="--", lw=1.0,
                               edgecolor="white", gid=PARTIAL_GID))
    if m.size > 42:
        return
    vmin, vmax = np.nanmin(m), np.nanmax(m)
    for (i, j), v in np.ndenumerate(m):
        txt = "×" if np.isnan(v) else f"{v:.0f}"
        if 0 < n_ok[i, j] < n[i, j]:
            txt += f"\n{n_ok[i, j]}/{n[i, j]}"
        light = np.isnan(v) or v < vmin + 0.5 * (vmax - vmin)
        ax.text(j, i, txt, ha="center", va="center", fontsize=8,
                color="white" if light else "black")


def fig_interactions(data: StudyData, col: str = "dv_total_mps", runs=None):
    """One heat map per pair of swept axes: the mean of ``col`` over the other axes;
    × where every run failed, a dashed outline (and ok/runs) where only some did."""
    pairs = interaction_pairs(data)
    label = dict(KEY_RESULTS).get(col, col)
    fig, axs = _subplots(len(pairs), ncols=2, height=3.0)
    for ax, (a, b) in zip(axs, pairs, strict=True):
        m = interaction_frame(data, a, b, col, runs)
        im = ax.imshow(m.to_numpy(), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(m.shape[1]), m.columns, rotation=30 if m.shape[1] > 4 else 0,
                      fontsize=8.5)
        ax.set_yticks(range(m.shape[0]), m.index, fontsize=8.5)
        ax.set_xlabel(axis_label(b))
        ax.set_ylabel(axis_label(a))
        ax.grid(False)
        _mark_cells(ax, m.to_numpy(), *interaction_counts(data, a, b, runs))
        fig.colorbar(im, ax=ax, shrink=0.85).set_label(label, fontsize=8.5)
    fig.suptitle(f"{label}: interaction of each pair of swept axes (mean over the others; "
                 "× all failed, dashed: over only some runs)", fontsize=10.5)
    return fig


# ---------------------------------------------------------------- Pareto fronts and bounds

def front_bounds(data: StudyData, front_keys) -> pd.DataFrame:
    """For each numeric design axis: how many front entries sit at its lowest and at its
    highest level (a front pressed against a bound says the design space is too small)."""
    rows = []
    ok = data.ok.set_index("key")
    keys = [k for k in front_keys if k in ok.index]
    for a in data.design_axes:
        lv = levels(data, a)
        if not lv.numeric or len(lv.values) < 2:
            continue
        vals = _binned(data, a, [data.study.by_key[k].params.get(a) for k in keys])
        lo, hi = min(lv.values), max(lv.values)
        rows.append({"axis": a, "label": axis_label(a), "low": fmt_value(lo),
                     "high": fmt_value(hi), "n_front": len(keys),
                     "at_low": sum(v == lo for v in vals), "at_high": sum(v == hi for v in vals)})
    return pd.DataFrame(rows)


def bounds_sentence(table: pd.DataFrame) -> str:
    """One sentence saying which bounds the front sits on (empty if none stands out)."""
    parts = []
    for r in table.itertuples():
        for side, n, v in (("lowest", r.at_low, r.low), ("highest", r.at_high, r.high)):
            if r.n_front and n == r.n_front:
                parts.append(f"all {n} at the {side} {axis_name(r.axis)} ({v})")
            elif r.n_front and n >= 0.75 * r.n_front:
                parts.append(f"{n} of {r.n_front} at the {side} {axis_name(r.axis)} ({v})")
    if not parts:
        return ""
    return ("**The front sits on bounds of the design space:** " + "; ".join(parts)
            + ". Designs beyond these bounds may be better; widen those axes to see where "
            "the front turns.")


_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _encoding_axes(data: StudyData) -> tuple[str | None, str | None]:
    """The design axes shown by colour (most levels, ≤ 8) and by marker (next, ≤ 8)."""
    axes = sorted((a for a in data.design_axes if 2 <= len(axis_levels(data, a)) <= 8),
                  key=lambda a: -len(axis_levels(data, a)))
    return (axes[0] if axes else None), (axes[1] if len(axes) > 1 else None)


#: label offsets tried in turn (points), and the label box size (points) assumed
_LABEL_OFFSETS = ((6, 5), (6, -12), (-30, 5), (-30, -12), (6, 16), (6, -23), (-30, 16),
                  (-30, -23))
_LABEL_BOX = (28.0, 9.5)


def _label_points(ax, x, y, labels):
    """Label points with the first offset whose box overlaps no earlier label."""
    fig = ax.figure
    fig.canvas.draw()  # fixes the transforms
    to_px = ax.transData.transform
    scale = fig.dpi / 72.0
    placed = []
    w, h = _LABEL_BOX[0] * scale, _LABEL_BOX[1] * scale
    pts = to_px(np.column_stack([x, y])) if len(x) else np.empty((0, 2))
    for (px, py), label, xi, yi in zip(pts, labels, x, y, strict=True):
        choice = _LABEL_OFFSETS[0]
        for dx, dy in _LABEL_OFFSETS:
            bx, by = px + dx * scale, py + dy * scale
            box = (bx, by, bx + w, by + h)
            hits_label = any(not (box[2] < b[0] or box[0] > b[2] or box[3] < b[1]
                                  or box[1] > b[3]) for b in placed)
            hits_point = any(box[0] - 3 < qx < box[2] + 3 and box[1] - 3 < qy < box[3] + 3
                             for qx, qy in pts)
            if not hits_label and not hits_point:
                choice = (dx, dy)
                break
        bx, by = px + choice[0] * scale, py + choice[1] * scale
        placed.append((bx, by, bx + w, by + h))
        ax.annotate(label, (xi, yi), textcoords="offset points", xytext=choice, fontsize=8,
                    color="#7a2a00")


def fig_pareto_designs(data: StudyData, case: float, costs):
    """ΔV against each cost at one target value: dominated designs grey; the front's
    designs coloured by one design axis and shaped by another, labelled by design id."""
    g = data.ok[data.ok.case == case]
    c_axis, m_axis = _encoding_axes(data)
    c_lv = levels(data, c_axis).values if c_axis else (None,)
    m_lv = levels(data, m_axis).values if m_axis else (None,)
    param = {k: data.study.by_key[k].params for k in g.key}
    fig, axs = plt.subplots(1, len(costs), figsize=(FULL_WIDTH_IN, 4.4), squeeze=False)
    handles = {}
    for ax, (cost, xlabel, short) in zip(axs[0], costs, strict=True):
        from .pareto import non_dominated

        m = non_dominated(g[["dv_total_mps", cost]].to_numpy())
        rest, front = g[~m], g[m].sort_values(cost)
        h = ax.scatter(rest[cost], rest.dv_total_mps, s=14, color="#B8B8B8", zorder=2)
        handles.setdefault("dominated", h)
        ax.step(front[cost], front.dv_total_mps, where="post", color="#777777", lw=0.8,
                zorder=3)
        for _, r in front.iterrows():
            p = param[r.key]
            ci = c_lv.index(_binned(data, c_axis, [p[c_axis]])[0]) if c_axis else 0
            mi = m_lv.index(_binned(data, m_axis, [p[m_axis]])[0]) if m_axis else 0
            ax.scatter([r[cost]], [r.dv_total_mps], s=40, color=case_color(ci),
                       marker=_MARKERS[mi % len(_MARKERS)], edgecolor="black", linewidth=0.5,
                       zorder=4)
        _label_points(ax, front[cost].to_numpy(), front.dv_total_mps.to_numpy(),
                      front.design.tolist())
        for line in draw_limits(ax, g, cost, axis="x"):
            handles.setdefault(line.get_label(), line)
        ax.set_xlabel(xlabel)
        ax.set_title(f"ΔV vs {short}", fontsize=10)
    axs[0][0].set_ylabel("skip-entry ΔV total (m/s)")
    if c_axis:
        for i, v in enumerate(c_lv):
            handles[f"{axis_name(c_axis)} = {level_label(c_axis, v)}"] = axs[0][0].scatter(
                [], [], s=40, color=case_color(i), edgecolor="black", linewidth=0.5)
    if m_axis:
        for i, v in enumerate(m_lv):
            handles[f"{axis_name(m_axis)} = {level_label(m_axis, v)}"] = axs[0][0].scatter(
                [], [], s=40, color="white", marker=_MARKERS[i % len(_MARKERS)],
                edgecolor="black", linewidth=0.7)
    fig.suptitle(f"Pareto fronts at {data.case_label(case)}: {len(g)} designs (both axes "
                 "minimised; front labelled by design id)", fontsize=10.5)
    # as many columns as fit the figure's width (≈ 0.075 in per character at 8.5 pt)
    widest = max(len(label) for label in handles)
    ncol = max(1, min(len(handles), 6, int(FULL_WIDTH_IN // (0.35 + 0.075 * widest))))
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncol=ncol, fontsize=8.5, frameon=False)
    return fig


# ---------------------------------------------------------------- failures

def failure_reasons(runs: pd.DataFrame, width: int = 90) -> pd.DataFrame:
    """Failed runs grouped by solver status and the start of their message."""
    runs = plain_strings(runs)
    failed = runs[runs.status != "ok"]
    if failed.empty:
        return pd.DataFrame(columns=["solver_status", "reason", "n", "example_key"])
    reason = failed.message.fillna("").str.split(";").str[0].str.slice(0, width)
    g = failed.assign(reason=reason).groupby(["solver_status", "reason"], dropna=False)
    out = g.key.agg(["size", "first"]).reset_index().rename(
        columns={"size": "n", "first": "example_key"})
    return out.sort_values("n", ascending=False, kind="stable").reset_index(drop=True)


# ---------------------------------------------------------------- what morphing buys

def mode_comparison(data: StudyData, runs: pd.DataFrame | None = None) -> pd.DataFrame:
    """When ``mode`` is swept with ``free`` among its levels: at each combination of the
    other swept axes, the total ΔV of each mode (NaN where it failed or its result is
    suspect; a suspect result in ``dv_MODE_suspect_mps``) and what free morphing saves
    against the best of the other modes, in m/s and %, from the results that are not
    suspect. Free's feasible set contains the others', so a negative saving is a local
    optimum of free (graded suspect by the checks after a sweep)."""
    modes = data.study.axes.get("mode", ())
    if "free" not in modes or len(modes) < 2:
        return pd.DataFrame()
    runs = runs_with_axes(data) if runs is None else runs
    others = [f"@{a}" for a in swept_axes(data) if a != "mode"]
    rows = []
    groups = runs.groupby(others, dropna=False, sort=False) if others else [((), runs)]
    for levels_, g in groups:
        levels_ = levels_ if isinstance(levels_, tuple) else (levels_,)
        row = {c[1:]: _level(v) for c, v in zip(others, levels_, strict=True)}
        for m in modes:
            ok = g[(g["@mode"] == m) & (g.status == "ok")]
            row[f"dv_{m}_mps"] = float(ok.dv_total_mps.min()) if len(ok) else math.nan
            bad = g[(g["@mode"] == m) & (g.status == "suspect")]
            row[f"dv_{m}_suspect_mps"] = float(bad.dv_total_mps.min()) if len(bad) else math.nan
        best = min((row[f"dv_{m}_mps"] for m in modes if m != "free"
                    if not math.isnan(row[f"dv_{m}_mps"])), default=math.nan)
        row["best_fixed_mps"] = best
        row["saving_mps"] = best - row["dv_free_mps"]
        row["saving_pct"] = 100.0 * row["saving_mps"] / best if best == best else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def morphing_sentence(frame: pd.DataFrame) -> str:
    """What the comparison says, in one or two sentences."""
    both = frame.dropna(subset=["saving_mps"])
    only_free = frame[frame.best_fixed_mps.isna() & frame.dv_free_mps.notna()]
    parts = []
    if len(both):
        s, p = both.saving_mps, both.saving_pct
        i = int(np.argmax(s.to_numpy()))
        best = both.iloc[i]
        where = ", ".join(f"{axis_name(c)} = {level_label(c, _level(best[c]))}"
                          for c in frame.columns if c in PARAMS)
        def num(x, d):
            return f"{0.0 if abs(x) < 0.5 * 10 ** -d else x:.{d}f}"

        parts.append(f"Free morphing saves {num(s.min(), 1)} to {num(s.max(), 1)} m/s "
                     f"({num(p.min(), 2)} to {num(p.max(), 2)} %; median {num(s.median(), 1)} "
                     f"m/s, {num(p.median(), 2)} %) against the best fixed-shape mode where "
                     f"both solved; most at {where or 'the study point'}.")
        worse = both[both.saving_mps < -1e-6 * both.best_fixed_mps]
        if len(worse):
            parts.append(f"At {_points(len(worse))} free morphing found a worse optimum "
                         "than a mode its feasible set contains (a local optimum of free).")
    if len(only_free):
        parts.append(f"At {_points(len(only_free))} only free morphing found a solution "
                     "(the fixed shapes failed, e.g. infeasible under a limit).")
    n_bad = int(sum(frame[c].notna().sum() for c in frame.columns
                    if c.endswith("_suspect_mps")))
    if n_bad:
        parts.append(f"{n_bad} suspect result{' is' if n_bad == 1 else 's are'} (in "
                     "brackets in the table) left out of these numbers.")
    return " ".join(parts)


def _points(n: int) -> str:
    return f"{n} point" + ("" if n == 1 else "s")
