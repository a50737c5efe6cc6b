"""The report's tables: numeric frames (written as CSV at full precision, so that they
equal the store) and their display forms (Markdown, LaTeX) with fixed decimals."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..model.constants import EARTH
from .data import short_label
from .paper import PAPER_POINTS, TABLE3_COLUMNS, PaperPoint, paper_point_for


@dataclass(frozen=True)
class Col:
    """A table column: stored name, Markdown header, LaTeX header, decimals."""

    name: str
    md: str
    tex: str
    decimals: int | None = None  # None: shown as is


def _di_col(target: str) -> Col:
    tex = r"$\psi_f$ target (deg)" if target == "heading_target_deg" else r"$\Delta i$ (deg)"
    return Col(target, short_label(target), tex, None)


TABLE3 = (
    Col("peak_dynamic_pressure_kpa", "max-Q (kPa)", r"Max-$Q$ (kPa)", 3),
    Col("peak_load_factor_g", "n_max (g)", r"$n_{\max}$ (g)", 3),
    Col("peak_heat_rate_w_cm2", "q̇_max (W/cm²)", r"$\dot{Q}_{\max}$ (W/cm$^2$)", 2),
    Col("heat_load_kj_cm2", "heat load (kJ/cm²)", r"Heat load (kJ/cm$^2$)", 2),
    Col("duration_s", "duration (s)", r"Duration (s)", 1),
)
DV_TABLE = (
    Col("dv_deorbit_mps", "ΔV de-orbit (m/s)", r"$\Delta V_{\mathrm{deorbit}}$ (m/s)", 1),
    Col("dv_recirc_mps", "ΔV re-circ. (m/s)", r"$\Delta V_{\mathrm{recirc}}$ (m/s)", 1),
    Col("dv_total_mps", "ΔV total (m/s)", r"$\Delta V$ total (m/s)", 1),
    Col("dv_plane_change_mps", "plane change 130 km (m/s)", r"Plane change 130 km (m/s)", 1),
    Col("dv_plane_change_parking_mps", "plane change parking (m/s)",
        r"Plane change parking (m/s)", 1),
    Col("savings_pct", "saving vs 130 km (%)", r"Saving vs 130 km (\%)", 2),
    Col("savings_parking_pct", "saving vs parking (%)", r"Saving vs parking (\%)", 2),
    Col("dv_mission_mps", "ΔV mission (m/s)", r"$\Delta V$ mission (m/s)", 1),
    Col("savings_mission_pct", "mission saving (%)", r"Mission saving (\%)", 2),
)


def fmt(v, decimals: int | None = None) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if decimals is None:
            return f"{float(v):g}"
        return f"{float(v):.{decimals}f}"
    return str(v)


def display(frame: pd.DataFrame, cols: tuple[Col, ...]) -> pd.DataFrame:
    """Markdown/HTML display strings of ``frame``'s ``cols``."""
    return pd.DataFrame({c.md: [fmt(v, c.decimals) for v in frame[c.name]] for c in cols})


def _tex_escape(s: str) -> str:
    return (s.replace("\\", r"\textbackslash{}").replace("&", r"\&").replace("%", r"\%")
            .replace("_", r"\_").replace("#", r"\#"))


def to_latex(frame: pd.DataFrame, cols: tuple[Col, ...], caption: str, label: str) -> str:
    """A booktabs table (needs ``\\usepackage{booktabs}``)."""
    spec = "l" + "r" * (len(cols) - 1)
    lines = [r"\begin{table}[htbp]", r"\centering", f"\\caption{{{_tex_escape(caption)}}}",
             f"\\label{{{label}}}", f"\\begin{{tabular}}{{{spec}}}", r"\toprule",
             " & ".join(c.tex for c in cols) + r" \\", r"\midrule"]
    for _, r in frame.iterrows():
        cells = [fmt(r[c.name], c.decimals).replace("—", "--") for c in cols]
        lines.append(" & ".join(_tex_escape(x) if not x.startswith("$") else x
                                for x in cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]
    return "\n".join(lines)


def write_table(frame: pd.DataFrame, cols: tuple[Col, ...], out: Path, name: str,
                caption: str, label: str | None = None) -> dict[str, str]:
    """``NAME.csv`` (full precision), ``NAME.md`` and ``NAME.tex``; returns the files."""
    out.mkdir(parents=True, exist_ok=True)
    frame[[c.name for c in cols]].to_csv(out / f"{name}.csv", index=False)
    from .document import markdown_table

    (out / f"{name}.md").write_text(f"{caption}\n\n{markdown_table(display(frame, cols))}\n",
                                    encoding="utf-8")
    (out / f"{name}.tex").write_text(to_latex(frame, cols, caption, label or f"tab:{name}"),
                                     encoding="utf-8")
    return {"CSV": f"tables/{name}.csv", "Markdown": f"tables/{name}.md",
            "LaTeX": f"tables/{name}.tex"}


def table3_columns(target: str) -> tuple[Col, ...]:
    first = (_di_col(target),)
    if target == "heading_target_deg":
        first += (Col("delta_i_deg", "Δi (deg)", r"$\Delta i$ (deg)", 3),)
    return first + TABLE3


def dv_columns(target: str) -> tuple[Col, ...]:
    first = (_di_col(target),)
    if target == "heading_target_deg":
        first += (Col("delta_i_deg", "Δi (deg)", r"$\Delta i$ (deg)", 3),)
    return first + DV_TABLE


# ---------------------------------------------------------------- paper comparison

COMPARISON_COLS = (
    Col("delta_i_target_deg", "Δi (deg)", r"$\Delta i$ (deg)", None),
    Col("label", "quantity", "Quantity", None),
    Col("ours", "ours", "Ours", None),
    Col("paper", "paper", "Paper", None),
    Col("difference", "ours − paper", "Ours $-$ paper", None),
    Col("difference_pct", "difference (%)", r"Difference (\%)", 1),
)

_QUANTITY_LABELS = {
    "savings_parking_pct": ("ΔV saving vs pure plane change at 500 km (%)", 2),
    "savings_pct": ("ΔV saving vs pure plane change at 130 km (%)", 2),
    "dv_total_mps": ("skip-entry ΔV total (m/s)", 1),
    "dv_plane_change_parking_mps": ("pure plane change at 500 km (m/s)", 1),
    "peak_dynamic_pressure_kpa": ("max-Q (kPa)", 3),
    "peak_load_factor_g": ("n_max (g)", 3),
    "peak_heat_rate_w_cm2": ("q̇_max (W/cm²)", 2),
    "heat_load_kj_cm2": ("heat load (kJ/cm²)", 2),
    "duration_s": ("skip duration (s)", 1),
}


def paper_quantities(p: PaperPoint) -> dict[str, float]:
    """The paper's value of every quantity it publishes at this point."""
    q: dict[str, float] = {}
    if p.case == 1:
        q["savings_parking_pct"] = p.savings_pct
        q["savings_pct"] = p.savings_pct
    else:
        q["dv_total_mps"] = p.dv_total_mps
        q["dv_plane_change_parking_mps"] = p.dv_plane_change_parking_mps
        q["savings_parking_pct"] = p.savings_from_dv_pct
    q.update(p.table3)
    return q


def comparison_frame(rows: pd.DataFrame) -> pd.DataFrame:
    """Ours vs the paper for every stored row that has a paper counterpart (long format:
    one row per Δi and quantity; ``ours`` is the stored value, unrounded)."""
    out = []
    for _, r in rows.iterrows():
        p = paper_point_for(r)
        if p is None:
            continue
        for name, paper in paper_quantities(p).items():
            ours = float(r[name])
            label, dec = _QUANTITY_LABELS[name]
            out.append({"delta_i_target_deg": r.delta_i_target_deg, "case": p.case,
                        "quantity": name, "label": label, "ours_value": ours,
                        "paper_value": paper, "difference_value": ours - paper,
                        "difference_pct": 100.0 * (ours - paper) / paper,
                        "ours": fmt(ours, dec), "paper": f"{round(paper, dec):g}",
                        "difference": fmt(ours - paper, dec), "key": r.key})
    return pd.DataFrame(out)


def write_comparison(frame: pd.DataFrame, out: Path) -> dict[str, str]:
    out.mkdir(parents=True, exist_ok=True)
    csv_cols = ["delta_i_target_deg", "case", "quantity", "ours_value", "paper_value",
                "difference_value", "difference_pct", "key"]
    frame[csv_cols].rename(columns={"ours_value": "ours", "paper_value": "paper",
                                    "difference_value": "difference"}).to_csv(
        out / "comparison.csv", index=False)
    from .document import markdown_table

    caption = "Ours vs the paper (Brown & Chou §IV and Table 3)"
    (out / "comparison.md").write_text(
        f"{caption}\n\n{markdown_table(display(frame, COMPARISON_COLS))}\n", encoding="utf-8")
    (out / "comparison.tex").write_text(
        to_latex(frame, COMPARISON_COLS, caption, "tab:comparison"), encoding="utf-8")
    return {"CSV": "tables/comparison.csv", "Markdown": "tables/comparison.md",
            "LaTeX": "tables/comparison.tex"}


def load_factor_check(rows: pd.DataFrame) -> pd.DataFrame:
    """n_max · m · g_SL / max-Q for ours and the paper's Table 3: the force area S·C_R
    (m²) each pair (n_max, max-Q) implies. A banded (near-fixed-shape) skip has both
    peaks at the bottom of the dip, so the ratio is close to S·C_R of the flown shape."""
    out = []
    for _, r in rows.iterrows():
        p = paper_point_for(r)
        if p is None:
            continue
        g, m = EARTH.g_sl, float(r.mass_kg)
        ours = r.peak_load_factor_g * m * g / (r.peak_dynamic_pressure_kpa * 1e3)
        paper = p.table3["peak_load_factor_g"] * m * g / (p.table3["peak_dynamic_pressure_kpa"] * 1e3)
        out.append({"delta_i_target_deg": r.delta_i_target_deg, "case": p.case,
                    "mass_kg": m, "ours_peak_dynamic_pressure_kpa": r.peak_dynamic_pressure_kpa, "ours_peak_load_factor_g": r.peak_load_factor_g,
                    "ours_force_area_m2": ours,
                    "paper_peak_dynamic_pressure_kpa": p.table3["peak_dynamic_pressure_kpa"], "paper_peak_load_factor_g": p.table3["peak_load_factor_g"],
                    "paper_force_area_m2": paper})
    return pd.DataFrame(out)


LOAD_CHECK_COLS = (
    Col("delta_i_target_deg", "Δi (deg)", r"$\Delta i$ (deg)", None),
    Col("ours_peak_dynamic_pressure_kpa", "ours max-Q (kPa)", r"Ours max-$Q$ (kPa)", 3),
    Col("ours_peak_load_factor_g", "ours n_max (g)", r"Ours $n_{\max}$ (g)", 3),
    Col("ours_force_area_m2", "ours n·m·g/Q (m²)", r"Ours $n m g/Q$ (m$^2$)", 2),
    Col("paper_peak_dynamic_pressure_kpa", "paper max-Q (kPa)", r"Paper max-$Q$ (kPa)", 3),
    Col("paper_peak_load_factor_g", "paper n_max (g)", r"Paper $n_{\max}$ (g)", 3),
    Col("paper_force_area_m2", "paper n·m·g/Q (m²)", r"Paper $n m g/Q$ (m$^2$)", 2),
)


# ---------------------------------------------------------------- sensitivity

SENSITIVITY_METRICS = ("dv_total_mps", "savings_parking_pct") + TABLE3_COLUMNS

SENS_LONG_COLS = (
    Col("variant", "variant", "Variant", None),
    Col("delta_i_target_deg", "Δi (deg)", r"$\Delta i$ (deg)", None),
    Col("dv_total_mps", "ΔV (m/s)", r"$\Delta V$ (m/s)", 1),
    Col("savings_parking_pct", "saving vs 500 km (%)", r"Saving vs 500 km (\%)", 2),
) + TABLE3


def sensitivity_summary(sens: pd.DataFrame) -> pd.DataFrame:
    """Per variant: savings at each Δi, the mean relative change of each Table 3 metric
    against the re-solved baseline, and the mean |ours − paper| over the paper's
    published numbers at the same points."""
    base = sens[sens.variant == "baseline"].set_index("delta_i_target_deg")
    paper = {p.delta_i_deg: p for p in PAPER_POINTS}
    rows = []
    for variant, g in sens.groupby("variant", sort=False):
        g = g.set_index("delta_i_target_deg").sort_index()
        row = {"variant": variant, "change": g.description.iloc[0],
               "savings": " / ".join(fmt(v, 1) for v in g.savings_parking_pct)}
        for c in TABLE3_COLUMNS:
            common = g.index.intersection(base.index)
            rel = 100.0 * (g.loc[common, c] / base.loc[common, c] - 1.0)
            row[c] = float(rel.mean()) if len(common) else math.nan
        errs = []
        for di, r in g.iterrows():
            p = paper.get(float(di))
            if p is None:
                continue
            for name, pv in paper_quantities(p).items():
                if name == "savings_pct" or name not in r or pv is None:
                    continue
                errs.append(abs(float(r[name]) - pv) / abs(pv) * 100.0)
        row["paper_mean_abs_diff_pct"] = float(np.nanmean(errs)) if errs else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


SENS_SUMMARY_COLS = (
    Col("variant", "variant", "Variant", None),
    Col("change", "what changes", "Change", None),
    Col("savings", "saving vs 500 km (%) at each Δi", r"Saving (\%)", None),
    Col("peak_dynamic_pressure_kpa", "max-Q (Δ%)", r"Max-$Q$ ($\Delta$\%)", 1),
    Col("peak_load_factor_g", "n_max (Δ%)", r"$n_{\max}$ ($\Delta$\%)", 1),
    Col("peak_heat_rate_w_cm2", "q̇_max (Δ%)", r"$\dot{Q}_{\max}$ ($\Delta$\%)", 1),
    Col("heat_load_kj_cm2", "heat load (Δ%)", r"Heat load ($\Delta$\%)", 1),
    Col("duration_s", "duration (Δ%)", r"Duration ($\Delta$\%)", 1),
    Col("paper_mean_abs_diff_pct", "mean |ours − paper| (%)", r"Mean $|\cdot|$ vs paper (\%)",
        1),
)
