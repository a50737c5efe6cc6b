"""The report's "Atmospheres" section, for a study whose runs differ in ``atmosphere``:
per atmosphere (NRLMSIS with its solar activity) and target, the skip's ΔV, its saving
against the propulsive plane change at 130 km, the peak heat rate, the peak load and the
lowest altitude (a table and a figure), and a sentence, from those numbers, on what the
paper's exponential atmosphere changes."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..study.parameters import PARAMS
from . import tables as T
from .data import StudyData, fmt_value, short_label
from .document import Heading, Para
from .style import case_color, style

#: The results of the section: stored column, table column (display), decimals.
RESULTS = (
    ("dv_total_mps", "ΔV total (m/s)", 1),
    ("dv_plane_change_mps", "plane change 130 km (m/s)", 1),
    ("saving_mps", "saving vs 130 km (m/s)", 1),
    ("savings_pct", "saving vs 130 km (%)", 2),
    ("peak_heat_rate_w_cm2", "q̇_max (W/cm²)", 1),
    ("peak_load_factor_g", "n_max (g)", 2),
    ("min_alt_km", "lowest altitude (km)", 2),
)
#: The NRLMSIS inputs (shown for the nrlmsis rows only).
MSIS_COLUMNS = ("f107", "f107a", "ap", "epoch", "entry_lat_deg", "entry_lon_deg")
#: The paper's atmosphere (``atmosphere`` unset).
PAPER_ATMOSPHERE = "exponential"
_NAMES = {"exponential": "exponential (paper)", "us76": "US 1976", "nrlmsis": "NRLMSIS"}


def atmosphere_names(runs: pd.DataFrame) -> pd.Series:
    """Each run's atmosphere by name ("exponential" where the store holds null)."""
    col = runs["atmosphere"] if "atmosphere" in runs else pd.Series(None, index=runs.index)
    return col.astype(object).where(col.notna(), PAPER_ATMOSPHERE)


def has_atmospheres(d: StudyData) -> bool:
    """Whether the section applies: ``atmosphere`` swept, or the runs differ in it."""
    return "atmosphere" in d.study.axes or atmosphere_names(d.ok).nunique() > 1


def _varying_msis(ok: pd.DataFrame) -> list[str]:
    """The NRLMSIS inputs that differ between the study's nrlmsis runs."""
    msis = ok[atmosphere_names(ok) == "nrlmsis"]
    return [c for c in MSIS_COLUMNS if c in msis and msis[c].nunique(dropna=False) > 1]


def _other_axes(d: StudyData) -> list[str]:
    """Stored columns of the swept axes other than the target, the atmosphere and its
    inputs (e.g. the midpoint band), each a level of the table."""
    skip = {d.target, "atmosphere", *MSIS_COLUMNS}
    return [c for a in d.study.axes if a not in skip for c in PARAMS[a].columns]


def atmosphere_frame(d: StudyData) -> pd.DataFrame:
    """One row per successful run: its atmosphere, ``variant`` (the atmosphere with the
    NRLMSIS inputs that vary, e.g. "NRLMSIS F10.7 = 250"), the other swept axes, the
    target and the :data:`RESULTS` (``saving_mps`` = plane change − ΔV), ordered by
    the other axes, target and atmosphere (the paper's first)."""
    ok = d.ok
    out = pd.DataFrame({"atmosphere": atmosphere_names(ok)})
    vary = _varying_msis(ok)
    out["variant"] = [_NAMES[a] + ("" if a != "nrlmsis" or not vary else " " + ", ".join(
        _msis_text(c, ok[c].iloc[i]) for c in vary)) for i, a in enumerate(out.atmosphere)]
    for c in vary:
        out[c] = ok[c].where(out.atmosphere == "nrlmsis")
    for c in _other_axes(d):
        out[c] = ok[c]
    out[d.target] = ok[d.target].astype(float)
    for c, _, _ in RESULTS:
        out[c] = ok[c] if c in ok else np.nan
    out["saving_mps"] = out.dv_plane_change_mps - out.dv_total_mps
    out["key"] = ok.key.to_numpy()
    rank = out.atmosphere.map({a: i for i, a in enumerate(_NAMES)})
    order = [*_other_axes(d), d.target, "_rank", *vary]
    return (out.assign(_rank=rank).sort_values(order, kind="stable")
            .drop(columns="_rank").reset_index(drop=True))


def _msis_text(col: str, value) -> str:
    label = {"f107": "F10.7", "f107a": "F10.7a", "ap": "Ap"}.get(col, short_label(col))
    return f"{label} = {fmt_value(value)}"


def _levels(frame: pd.DataFrame, d: StudyData) -> list[tuple[str, pd.DataFrame]]:
    """The frame split by the levels of the other swept axes (one group if none)."""
    cols = _other_axes(d)
    if not cols:
        return [("", frame)]
    out = []
    for vals, g in frame.groupby(cols, dropna=False, sort=False):
        vals = vals if isinstance(vals, tuple) else (vals,)
        out.append((", ".join(f"{c} = {fmt_value(v)}" for c, v in zip(cols, vals,
                                                                       strict=True)), g))
    return out


def _changes(frame: pd.DataFrame, target: str) -> list[dict]:
    """For every other variant, its results against the paper's atmosphere at the same
    target (and level of the other axes): the differences, over the targets."""
    base = frame[frame.atmosphere == PAPER_ATMOSPHERE]
    out = []
    for variant, g in frame[frame.atmosphere != PAPER_ATMOSPHERE].groupby("variant",
                                                                          sort=False):
        m = g.merge(base, on=[target], suffixes=("", "_paper"))
        if not len(m):
            continue
        out.append({
            "variant": variant,
            "dv": m.dv_total_mps - m.dv_total_mps_paper,
            "saving": m.savings_pct - m.savings_pct_paper,
            "heat": m.peak_heat_rate_w_cm2 / m.peak_heat_rate_w_cm2_paper,
            "load": m.peak_load_factor_g / m.peak_load_factor_g_paper,
            "alt": m.min_alt_km - m.min_alt_km_paper,
        })
    return out


def _span(values: pd.Series, decimals: int, signed: bool = True) -> str:
    f = f"{{:{'+' if signed else ''}.{decimals}f}}"
    lo, hi = f.format(values.min()), f.format(values.max())
    return lo if lo == hi else f"{lo} to {hi}"


def _msis_spread(frame: pd.DataFrame, target: str) -> str:
    """How far apart the NRLMSIS variants (solar activity) are, at the same target."""
    msis = frame[frame.atmosphere == "nrlmsis"]
    if msis.variant.nunique() < 2:
        return ""
    g = msis.groupby(target)
    dv = (g.dv_total_mps.max() - g.dv_total_mps.min()).max()
    alt = (g.min_alt_km.max() - g.min_alt_km.min()).max()
    return (f" The NRLMSIS runs differ among themselves by at most {dv:.2f} m/s in ΔV and "
            f"{alt:.2f} km in lowest altitude; their lowest altitudes are "
            f"{msis.min_alt_km.min():.1f}–{msis.min_alt_km.max():.1f} km.")


def atmosphere_sentences(frame: pd.DataFrame, target: str, level: str = "") -> str:
    """What the paper's atmosphere changes, from ``frame`` (:func:`atmosphere_frame`,
    one level of the other axes): per other variant the range over the targets of the
    ΔV difference, the saving difference, the peak heat rate and load ratios and the
    lowest-altitude difference; and any run whose skip costs more than the plane change."""
    parts = []
    for c in _changes(frame, target):
        parts.append(
            f"{c['variant']}: ΔV {_span(c['dv'], 1)} m/s, saving {_span(c['saving'], 2)} "
            f"points, peak heat rate ×{_span(c['heat'], 2, False)}, peak load "
            f"×{_span(c['load'], 2, False)}, lowest altitude {_span(c['alt'], 1)} km")
    t = frame[target]
    where = f" ({level})" if level else ""
    text = (f"Against the paper's exponential atmosphere{where}, over "
            f"{short_label(target)} {fmt_value(t.min())}–{fmt_value(t.max())}: "
            + ("; ".join(parts) if parts else "no other atmosphere has a run at the same "
               "target") + ".")
    text += _msis_spread(frame, target)
    worse = frame[frame.saving_mps < 0]
    if len(worse):
        text += (" The skip costs more than the propulsive plane change at 130 km at "
                 + ", ".join(f"{r.variant}, {fmt_value(r[target])}° "
                             f"({r.savings_pct:.1f} %)" for _, r in worse.iterrows()) + ".")
    return text


def _warm_note(d: StudyData) -> str:
    """How many runs started from a neighbour's solution: a local optimum, so a
    difference between atmospheres of a few m/s may be one of optima, not of air."""
    col = d.ok.warm_start_from if "warm_start_from" in d.ok else pd.Series(dtype=object)
    n = int(col.notna().sum())
    if not n:
        return ""
    return (f" {n} of the {len(d.ok)} runs started from a neighbouring run's solution "
            "(warm start): each result is a local optimum, so differences of a few m/s "
            "between atmospheres may be differences between optima.")


def fig_atmospheres(frame: pd.DataFrame, d: StudyData):
    """ΔV (with the plane change at 130 km), saving, peak heat rate, peak load and the
    lowest altitude against the target, one line per variant (and level)."""
    import matplotlib.pyplot as plt

    panels = [("dv_total_mps", "ΔV total (m/s)"), ("savings_pct", "saving vs 130 km (%)"),
              ("peak_heat_rate_w_cm2", "peak q̇ (W/cm²)"),
              ("peak_load_factor_g", "peak load (g)"), ("min_alt_km", "lowest altitude (km)")]
    fig, axs = plt.subplots(2, 3, figsize=(12, 6.6), layout="constrained")
    axs = axs.ravel()
    styles = ("-", "--", ":", "-.")
    variants = list(dict.fromkeys(frame.variant))
    levels = _levels(frame, d)
    for li, (level, g) in enumerate(levels):
        for vi, v in enumerate(variants):
            r = g[g.variant == v].sort_values(d.target)
            label = v + (f" ({level})" if level else "")
            # one level: the line style tells the variants apart where they coincide
            ls = styles[(vi if len(levels) == 1 else li) % len(styles)]
            for ax, (col, _) in zip(axs, panels, strict=False):
                ax.plot(r[d.target], r[col], ls, marker="osD^v"[vi % 5], ms=6 - vi,
                        color=case_color(vi), label=label, mfc="none" if vi % 2 else None)
    pc = frame.drop_duplicates(d.target).sort_values(d.target)
    axs[0].plot(pc[d.target], pc.dv_plane_change_mps, color="0.5", lw=1,
                label="plane change at 130 km")
    for ax, (_, ylabel) in zip(axs, panels, strict=False):
        ax.set_xlabel(short_label(d.target))
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axs[1].axhline(0.0, color="0.5", lw=0.8)
    axs[5].axis("off")
    handles, labels = axs[0].get_legend_handles_labels()
    axs[5].legend(handles, labels, loc="center", frameon=False, fontsize=9)
    return fig


def atmospheres_section(b) -> None:
    """The section (a no-op unless the runs differ in atmosphere): a figure, the table
    (CSV/Markdown/LaTeX) and the sentences."""
    d = b.data
    if not has_atmospheres(d):
        return
    frame = atmosphere_frame(d)
    b.add(Heading(2, "Atmospheres"))
    with style():
        b.figure(fig_atmospheres(frame, d), "atmospheres",
                 "Skip-entry ΔV (grey: the propulsive plane change at 130 km), its saving, "
                 "peak heat rate, peak load factor and lowest altitude against "
                 f"{short_label(d.target)}, one line per atmosphere (docs/model.md §10).")
    levels = _levels(frame, d)
    b.add(Para(" ".join(atmosphere_sentences(g, d.target, level) for level, g in levels)
               + _warm_note(d)))
    lead = [c for c in frame.columns if c not in ("atmosphere", "key", d.target,
                                                  *MSIS_COLUMNS, *(r[0] for r in RESULTS))]
    cols = (*(T.Col(c, short_label(c), short_label(c).replace("%", r"\%"), None)
              for c in lead),
            T.Col(d.target, short_label(d.target), short_label(d.target), None),
            *(T.Col(c, md, md.replace("%", r"\%"), dec) for c, md, dec in RESULTS),
            T.Col("key", "key", "key", None))
    b.table(frame, cols, "atmospheres",
            "Results by atmosphere (full precision in the CSV, with each run's key)")
