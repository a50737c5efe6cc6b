"""The Robustness section of a study with ``[dispersions]``: how each design flies
when the density, the entry state and the aerodynamics are dispersed and the guidance
closes the loop.

- the CDF of the delivered ΔV per design (over its ok samples; one panel per point of
  the other swept parameters, one line per mode where the mode is swept);
- the per-design table: p50 / p99 ΔV, p99 |Δi miss|, p99 peak heat rate and load
  factor, failure rate (the runs' summary columns, :mod:`tradespace.store.summaries`);
- what morphing buys under dispersions: rigid, max_ld (banded) and free compared at
  their p99 ΔV, in m/s and % of the rigid one.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from ..store.summaries import PERCENTILES
from .data import StudyData, value_text
from .document import Heading, Para
from .style import FULL_WIDTH_IN, case_color, style
from .tables import Col

#: The robustness table's columns.
TABLE_COLUMNS = (
    Col("design", "design", "Design"),
    Col("mc_samples", "samples", "Samples", 0),
    Col("failure_pct", "failed (%)", r"Failed (\%)", 1),
    Col("dv_total_mps", "nominal ΔV (m/s)", r"Nominal $\Delta V$ (m/s)", 1),
    Col("dv_total_mps_p50", "ΔV p50 (m/s)", r"$\Delta V$ p50 (m/s)", 1),
    Col("dv_total_mps_p99", "ΔV p99 (m/s)", r"$\Delta V$ p99 (m/s)", 1),
    Col("delta_i_miss_deg_p99", "|Δi miss| p99 (deg)", r"$|\Delta i$ miss$|$ p99 (deg)", 3),
    Col("peak_heat_rate_w_cm2_p99", "q̇ p99 (W/cm²)", r"$\dot{Q}$ p99 (W/cm$^2$)", 1),
    Col("peak_load_factor_g_p99", "n p99 (g)", r"$n$ p99 (g)", 2),
)
#: The modes compared, in the order of "what morphing buys".
MODES = ("rigid", "max_ld", "free")
#: The columns of "what morphing buys under dispersions".
MORPHING_COLUMNS = (
    Col("point", "point", "Point"),
    *(Col(f"{m}_p99_mps", f"{m} ΔV p99 (m/s)", f"{m} p99 (m/s)", 1) for m in MODES),
    *(c for m in MODES[1:] for c in (
        Col(f"{m}_saving_mps", f"{m} saves (m/s)", f"{m} saves (m/s)", 1),
        Col(f"{m}_saving_pct", f"{m} saves (%)", f"{m} saves (\\%)", 2))),
)


def _label(d: StudyData, key: str, skip: tuple[str, ...] = ()) -> str:
    vals = d.study.by_key[key].params
    parts = [value_text(a, vals[a]) if a != "mode" else str(vals[a]) for a in d.study.axes
             if a not in skip]
    return ", ".join(parts) or "the study point"


def robustness_table(d: StudyData) -> pd.DataFrame:
    """One row per flown design: its label, swept values and the summary columns (from
    the runs as read, so equal to the store's) with the failure rate in %."""
    runs = d.ok[d.ok["mc_samples"].notna()] if "mc_samples" in d.ok else d.ok.iloc[:0]
    axes = list(d.study.axes)
    out = runs[["key", *axes, "dv_total_mps", "mc_samples", "mc_failed",
                *PERCENTILES]].copy()
    out.insert(1, "design", [_label(d, k) for k in out.key])
    out["failure_pct"] = 100.0 * out.mc_failed / out.mc_samples
    return out.reset_index(drop=True)


def _groups(d: StudyData, table: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """The table split by the swept values other than the mode (one figure panel,
    one comparison row each)."""
    others = [a for a in d.study.axes if a != "mode"]
    if not others:
        return [("the study point", table)]
    keyed = table.assign(_g=[_label(d, k, skip=("mode",)) for k in table.key])
    return [(g, part.drop(columns="_g")) for g, part in keyed.groupby("_g", sort=False)]


def fig_dv_cdf(d: StudyData, table: pd.DataFrame, samples: pd.DataFrame):
    """The CDF of the delivered ΔV of each design's ok samples: one panel per point of
    the other swept parameters, one step line per design (labelled by its mode where
    the mode is swept)."""
    groups = _groups(d, table)
    n = len(groups)
    cols = min(n, 2)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(FULL_WIDTH_IN, 3.2 * rows + 0.8),
                             squeeze=False)
    ok = samples[samples.outcome.astype(str) == "ok"]
    modes = list(map(str, d.study.axes.get("mode", ())))
    for ax, (title, part) in zip(axes.flat, groups, strict=False):
        for i, (_, row) in enumerate(part.iterrows()):
            v = np.sort(ok.loc[ok.run_key == row.key, "dv_total_mps"].to_numpy(float))
            v = v[np.isfinite(v)]
            if not v.size:
                continue
            label = str(row["mode"]) if modes else row.design
            color = case_color(modes.index(label) if modes else i)
            # the empirical CDF: 0 below the smallest sample, k/n from the k-th on
            ax.step(np.r_[v[0], v], np.arange(v.size + 1) / v.size, where="post",
                    color=color, label=f"{label} ({v.size} ok)")
        ax.set_title(title)
        ax.set_xlabel("delivered ΔV (m/s)")
        ax.set_ylabel("fraction ≤ ΔV")
        ax.set_ylim(0.0, 1.02)
        if ax.get_lines():
            ax.legend(loc="lower right")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle("Delivered ΔV under dispersions (CDF over each design's ok samples)")
    return fig


def morphing_under_dispersions(d: StudyData, table: pd.DataFrame) -> pd.DataFrame:
    """Per point of the other swept parameters: the p99 ΔV of rigid, max_ld and free and
    what max_ld and free save against rigid, in m/s and % (NaN where a mode is missing
    or none of its samples succeeded)."""
    rows = []
    for title, part in _groups(d, table):
        p99 = {str(m): v for m, v in zip(part["mode"], part.dv_total_mps_p99, strict=True)}
        row = {"point": title}
        for m in MODES:
            row[f"{m}_p99_mps"] = p99.get(m, np.nan)
        for m in MODES[1:]:
            row[f"{m}_saving_mps"] = row["rigid_p99_mps"] - row[f"{m}_p99_mps"]
            row[f"{m}_saving_pct"] = 100.0 * row[f"{m}_saving_mps"] / row["rigid_p99_mps"]
        rows.append(row)
    return pd.DataFrame(rows)


def robustness_section(b) -> None:
    """The Robustness section (nothing for a study without [dispersions] or samples)."""
    d = b.data
    mc = d.study.montecarlo
    if mc is None:
        return
    table = robustness_table(d)
    if table.empty:
        return
    samples = d.store.read_samples(d.study.name, mc.key, mc.n)
    b.add(Heading(2, "Robustness"))
    g = mc.guidance
    law = "open-loop (the nominal controls)" if g["kind"] == "open_loop" else (
        f"re-planned every {g['replan_s']:g} s" + (" with a density estimate"
                                                     if g["estimate_density"] else ""))
    b.add(Para(f"Each design flown {mc.n} times with dispersed density, entry state and "
               f"aerodynamics (seed {mc.dispersions['seed']}), guidance {law}. Percentiles "
               "are over the ok samples; a sample fails when it skips out, crashes, "
               "violates a design limit or its guidance fails."))
    with style():
        b.figure(fig_dv_cdf(d, table, samples), "dv_cdf", "CDF of the delivered ΔV "
                 "(de-orbit + re-circularisation of the flown trajectory + the correction "
                 "of the Δi miss) over each design's ok samples.")
    b.table(table, TABLE_COLUMNS, "robustness",
            "Per design under dispersions: p50 / p99 of the delivered ΔV and p99 of |Δi "
            "miss|, peak heat rate and load factor over the ok samples; failures over all")
    if "mode" in d.study.axes and set(MODES) <= set(map(str, d.study.axes["mode"])):
        comp = morphing_under_dispersions(d, table)
        b.add(Heading(3, "What morphing buys under dispersions"))
        b.table(comp, MORPHING_COLUMNS, "morphing_p99", "p99 delivered ΔV of each mode "
                "and what max_ld (banded morphing) and free morphing save against the "
                "rigid shell (m/s and % of rigid)")
