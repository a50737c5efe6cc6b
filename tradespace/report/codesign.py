"""The report section of a co-design study (``[optimize]``, docs/model.md §11): the
optimal design of every row, whether it lies inside its box or on a bound, against Δi
and against the swept limit, and the gross-mass saving against the best point of a
baseline grid study (``[report] baseline``) at the same arm count, Δi and limit."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..model.sizing import STANDARD_GRAVITY
from ..study import load_study
from ..study.parameters import OPTIMIZABLE, PARAMS, optimize_bound_names
from . import tables as T
from .data import axis_label, fmt_value, short_label
from .document import Heading, Para
from .style import style

#: a value within this fraction of its box width of a bound is "on" it
ON_BOUND = 1e-4
#: the limits a co-design study may sweep (the rows' other axes besides n_arms and Δi)
LIMITS = ("max_heat_rate_w_cm2", "max_dynamic_pressure_kpa", "max_load_factor_g",
          "max_heat_load_kj_cm2")


def optimized(study) -> tuple[str, ...]:
    """The parameters a study optimises (its [optimize] variables), registry order."""
    return tuple(n for n in OPTIMIZABLE
                 if all(study.fixed.get(c) is not None for c in optimize_bound_names(n)))


def where_in_box(value: float, lo: float, hi: float) -> str:
    """"inside", "at lower bound", "at upper bound" (within :data:`ON_BOUND` of the box
    width) or "fixed" (lo = hi)."""
    if hi == lo:
        return "fixed"
    tol = ON_BOUND * (hi - lo)
    if value <= lo + tol:
        return "at lower bound"
    if value >= hi - tol:
        return "at upper bound"
    return "inside"


def _key_axes(study) -> list[str]:
    """The swept axes a row is identified by: arm count, target, swept limits."""
    return [a for a in ("n_arms", "delta_i_target_deg", *LIMITS) if a in study.axes]


def gross_mass_of(rows: pd.DataFrame, isp_s: float) -> pd.Series:
    """The gross mass of sized rows with ``isp_s``: entry_mass_kg · exp(dv_mission_mps /
    (g₀ I_sp)) (what a run with that isp_s stores)."""
    return rows.entry_mass_kg * np.exp(rows.dv_mission_mps / (STANDARD_GRAVITY * isp_s))


def _match(row, base: pd.DataFrame, axes: list[str]) -> pd.DataFrame:
    """The baseline rows at ``row``'s values of ``axes`` (an unset limit matches an unset
    one; a limit the baseline does not have matches only an unset one)."""
    m = pd.Series(True, index=base.index)
    for a in axes:
        v = row[a]
        col = base[a] if a in base else pd.Series(np.nan, index=base.index)
        unset = isinstance(v, float) and math.isnan(v)
        m &= col.isna() if unset else (col.astype(float) == float(v))
    return base[m]


def baseline_comparison(study, rows: pd.DataFrame, store) -> pd.DataFrame | None:
    """Per co-design row: the best (least gross mass) ok point of the baseline grid at
    the same arm count, Δi and limit, its design and the saving; None without a
    ``[report] baseline``."""
    name = study.report.get("baseline")
    if not name:
        return None
    base_study = load_study(Path(study.source).parent / name)
    base = store.read_runs(base_study.name)
    if base.empty:
        return None
    base = base[base.status.astype(str) == "ok"].copy()
    base["gross_base"] = gross_mass_of(base, float(study.fixed["isp_s"]))
    axes, out = _key_axes(study), []
    for _, r in rows.iterrows():
        m = _match(r, base, axes)
        if m.empty:
            out.append({"baseline": "no baseline point", "gross_base": math.nan})
            continue
        best = m.loc[m.gross_base.idxmin()]
        design = ", ".join(f"{PARAMS[a].symbol or a}={fmt_value(float(best[a]))}"
                           for a in OPTIMIZABLE if a in base_study.axes)
        out.append({"baseline": design or "its fixed design", "gross_base": best.gross_base})
    cmp = pd.DataFrame(out, index=rows.index)
    cmp["saving_kg"] = cmp.gross_base - rows.gross_mass_kg
    cmp["saving_pct"] = 100.0 * cmp.saving_kg / cmp.gross_base
    cmp.attrs["study"] = base_study.name
    cmp.attrs["objective"] = base_study.fixed.get("objective", PARAMS["objective"].default)
    return cmp


def design_table(study, rows: pd.DataFrame) -> pd.DataFrame:
    """The optimum of every row with where it lies in its box, its masses and ΔV (a
    swept limit as the study file writes it: its value or "none")."""
    out = rows[_key_axes(study)].copy()
    for a in out.columns.intersection(LIMITS):
        out[a] = [fmt_value(float(v)) for v in out[a]]
    for n in optimized(study):
        lo, hi = (float(study.fixed[c]) for c in optimize_bound_names(n))
        out[f"optimal_{n}"] = rows[f"optimal_{n}"]
        out[f"where_{n}"] = [where_in_box(v, lo, hi) for v in rows[f"optimal_{n}"]]
    for c in ("entry_mass_kg", "propellant_mass_kg", "gross_mass_kg", "dv_mission_mps",
              "peak_heat_rate_w_cm2", "heat_load_kj_cm2"):
        out[c] = rows[c]
    return out


#: display headers and decimals of the table's result columns
_RESULT_COLS = {
    "entry_mass_kg": ("entry mass (kg)", 1), "propellant_mass_kg": ("propellant (kg)", 1),
    "gross_mass_kg": ("gross mass (kg)", 1), "dv_mission_mps": ("ΔV mission (m/s)", 1),
    "peak_heat_rate_w_cm2": ("q̇_max (W/cm²)", 1), "heat_load_kj_cm2": ("heat load (kJ/cm²)", 1),
    "baseline_best": ("baseline best", None),
    "baseline_gross_mass_kg": ("baseline gross mass (kg)", 1),
    "saving_kg": ("saving (kg)", 1), "saving_pct": ("saving (%)", 2),
}


def _columns(table: pd.DataFrame) -> tuple:
    """The table's columns with their Markdown and LaTeX headers."""
    out = []
    for c in table.columns:
        if c in _RESULT_COLS:
            md, dec = _RESULT_COLS[c]
        elif c.startswith("optimal_"):
            md, dec = "optimal " + short_label(c.removeprefix("optimal_")), 3
        elif c.startswith("where_"):
            md, dec = short_label(c.removeprefix("where_")) + " in box", None
        else:
            md, dec = _name(c), None
        out.append(T.Col(c, md, T._tex_escape(md), dec))
    return tuple(out)


def _name(a: str) -> str:
    """The compact name of an axis: its short label, else its label, else its name."""
    p = PARAMS.get(a)
    return (p.short_label or p.label or a) if p is not None else a


def _series_label(row, axes: list[str]) -> str:
    return ", ".join(f"{_name(a)} {fmt_value(row[a])}" for a in axes)


def fig_optimum(table: pd.DataFrame, variables: tuple[str, ...], x: str, group: list[str]):
    """The optimal design variables and the gross mass against ``x`` (Δi or a limit,
    "none" drawn right of the largest limit), one line per value of ``group``."""
    import matplotlib.pyplot as plt

    ys = [f"optimal_{n}" for n in variables] + ["gross_mass_kg"]
    fig, axes = plt.subplots(len(ys), 1, figsize=(6.4, 2.3 * len(ys)), sharex=True,
                             squeeze=False)
    xv = pd.to_numeric(table[x], errors="coerce")  # a limit: its value, "none" unset
    finite = xv.dropna()
    none_at = (finite.max() + 0.25 * (finite.max() - finite.min() or 1.0)) if len(finite) else 1.0
    xs = xv.fillna(none_at)
    for _, g in table.assign(_x=xs).groupby(group, dropna=False, sort=True):
        g = g.sort_values("_x")
        for ax, y in zip(axes[:, 0], ys, strict=True):
            ax.plot(g._x, g[y], "o-", label=_series_label(g.iloc[0], group))
    for ax, y in zip(axes[:, 0], ys, strict=True):
        ax.set_ylabel(axis_label(y.removeprefix("optimal_")) if y != "gross_mass_kg"
                      else "gross mass (kg)")
        ax.grid(True, alpha=0.3)
    ticks = sorted(set(xs))
    axes[-1, 0].set_xticks(ticks, [fmt_value(v) if v != none_at else "none" for v in ticks])
    axes[-1, 0].set_xlabel(axis_label(x))
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=2,
               fontsize=7)
    return fig


def _figures(b, study, table: pd.DataFrame, variables) -> None:
    axes = _key_axes(study)
    limits = [a for a in axes if a in LIMITS]
    with style():
        b.figure(fig_optimum(table, variables, "delta_i_target_deg",
                             [a for a in axes if a != "delta_i_target_deg"]),
                 "optimal_design_vs_di", "The optimal design (the optimizer's choice in "
                 "its box) and the gross mass against Δi, one line per arm count and limit.")
        for lim in limits:
            b.figure(fig_optimum(table, variables, lim, [a for a in axes if a != lim]),
                     f"optimal_design_vs_{lim}", "The optimal design and the gross mass "
                     f"against the {axis_label(lim)} (none: no limit), one line per arm "
                     "count and Δi.")


def _summary(study, table: pd.DataFrame, cmp: pd.DataFrame | None) -> str:
    parts = []
    for n in optimized(study):
        w = table[f"where_{n}"].value_counts()
        parts.append(f"{short_label(n)}: " + ", ".join(f"{k} in {v} of {len(table)}"
                                                       for k, v in w.items()))
    text = "Where the optimum lies in its box: " + "; ".join(parts) + "."
    if cmp is not None and cmp.saving_kg.notna().any():
        s = cmp.saving_pct.dropna()
        text += (f" Against the best point of {cmp.attrs['study']}'s grid at the same arm "
                 f"count, Δi and limit ({len(s)} rows have one), the co-design saves "
                 f"{s.min():.1f} % to {s.max():.1f} % of the gross mass. The baseline's "
                 "gross mass is its rows' entry mass and mission ΔV through the rocket "
                 "equation with the same I_sp; its runs minimised their own objective ("
                 f"{cmp.attrs['objective']}), so part of the saving is the objective "
                 "itself (the trajectory flown for the mission budget), part the design.")
    return text


def codesign_section(b) -> None:
    """The co-design section (studies with [optimize] only)."""
    d, study = b.data, b.data.study
    variables = optimized(study)
    if not variables or d.ok.empty:
        return
    rows = d.ok.sort_values(_key_axes(study)).reset_index(drop=True)
    table = design_table(study, rows)
    cmp = baseline_comparison(study, rows, d.store)
    if cmp is not None:
        table = table.assign(baseline_best=cmp.baseline, baseline_gross_mass_kg=cmp.gross_base,
                             saving_kg=cmp.saving_kg, saving_pct=cmp.saving_pct)
    boxes = "; ".join(f"{axis_label(n)} in [" + ", ".join(
        fmt_value(float(study.fixed[c])) for c in optimize_bound_names(n)) + "]"
        for n in variables)
    b.add(Heading(2, "Co-design: the optimal design"))
    b.add(Para(f"Each job chose {', '.join(axis_label(n) for n in variables)} with its "
               f"trajectory ({boxes}; {study.fixed.get('optimize_multistart')} start "
               "design(s) per job), minimising "
               + ("the gross mass in the parking orbit, the entry mass sized in the NLP "
                  f"(I_sp {fmt_value(float(study.fixed['isp_s']))} s)"
                  if study.fixed.get("objective") == "gross_mass" else
                  f"the objective {study.fixed.get('objective', 'interface')}")
               + " (docs/model.md §11). " + _summary(study, table, cmp)))
    _figures(b, study, table, variables)
    cols = _columns(table)
    b.table(table, cols, "codesign", "The optimal design of every row: where it lies in "
            "its box, its masses and mission ΔV"
            + (", and the best point of the baseline grid with the saving" if cmp is not None
               else ""))


__all__ = ["baseline_comparison", "codesign_section", "design_table", "fig_optimum",
           "gross_mass_of", "optimized", "where_in_box"]
