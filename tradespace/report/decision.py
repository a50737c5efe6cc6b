"""Which design: for each target value (and each level of a swept design limit), the
best feasible design, the runner-up and what separates them, and the designs that are
feasible nowhere. Plain pandas over a study's runs (the report's decision section and
``tradespace best`` print the same tables).

A *design* is one combination of the study's swept parameters other than the target
and the design limits (the grid's design axes, or a sampled study's designs); a design
is *feasible* at a target when its run there is ok (it met the target under the limits).
The best is the feasible design of least ``objective`` (default the total ΔV); ties go
to the first in the study's grid order.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..pipeline.quality import is_suspect
from ..study import Study
from ..study.parameters import PARAMS, TARGETS
from .data import fmt_value
from .limits import LIMITS, LimitSpec

#: The default objective: the skip-entry ΔV total (lower is better).
OBJECTIVE = "dv_total_mps"
#: Parameters that are never design axes: the targets and the design limits.
NOT_DESIGN = (*TARGETS, *(s.param for s in LIMITS))


def design_columns(study: Study) -> list[str]:
    """The runs columns that identify a design: the swept parameters other than the
    target and the limits (a band's two columns each)."""
    return [c for a in study.axes if a not in NOT_DESIGN for c in PARAMS[a].columns]


def group_columns(study: Study) -> list[str]:
    """The columns a decision is made per: the target, then each swept limit."""
    target = next(t for t in TARGETS if t in study.axes or study.fixed.get(t) is not None)
    return [target, *[s.param for s in LIMITS if s.param in study.axes]]


def design_text(row, cols: list[str]) -> str:
    """``L=3.5, r_n=0.3``: a design's swept values (symbols where the registry has one)."""
    if not cols:
        return "the study's vehicle"
    return ", ".join(f"{PARAMS[c].symbol or c if c in PARAMS else c}={fmt_value(row[c])}"
                     for c in cols)


def _limits_of(rows: pd.DataFrame) -> list[LimitSpec]:
    return [s for s in LIMITS if s.param in rows and rows[s.param].notna().any()]


def _margin_text(row, limits: list[LimitSpec]) -> str:
    parts = []
    for s in limits:
        lim, peak = row.get(s.param), row.get(s.peak)
        if lim is None or peak is None or any(isinstance(v, float) and math.isnan(v)
                                              for v in (lim, peak)):
            continue
        parts.append(f"{s.words.removesuffix(' limit')} {float(lim) - float(peak):+.3g} {s.unit}")
    return ", ".join(parts)


def _separation(best, second, cols: list[str], objective: str) -> str:
    """What separates the runner-up from the best: the objective's difference and the
    design values that differ."""
    diff = [f"{PARAMS[c].symbol or c if c in PARAMS else c} {fmt_value(best[c])} vs "
            f"{fmt_value(second[c])}" for c in cols if best[c] != second[c]]
    gap = float(second[objective]) - float(best[objective])
    return f"{objective} +{gap:.4g}" + (f" ({'; '.join(diff)})" if diff else "")


def best_designs(runs: pd.DataFrame, design_cols: list[str], group_cols: list[str],
                 objective: str = OBJECTIVE) -> pd.DataFrame:
    """One row per value of ``group_cols`` (target × swept limits): how many designs
    were run and how many were feasible, the best feasible design (least ``objective``
    among the ok runs not graded suspect, which are listed in ``suspect``; ties: the
    first row) with its objective and margins (limit −
    peak), the runner-up and what separates them. ``runs`` is a study's runs table (in
    grid order)."""
    limits = _limits_of(runs)
    out = []
    for values, g in runs.groupby(group_cols, sort=True, dropna=False, observed=True):
        values = values if isinstance(values, tuple) else (values,)
        sus = _suspect(g)
        ok = g[(g.status.astype(object) == "ok").to_numpy() & ~sus].sort_values(
            objective, kind="stable")
        rec = dict(zip(group_cols, values, strict=True))
        rec.update(designs=len(g), feasible=len(ok),
                   suspect="; ".join(design_text(r, design_cols) for _, r in g[sus].iterrows()))
        if len(ok):
            b = ok.iloc[0]
            rec.update(best=design_text(b, design_cols), best_key=b.key,
                       **{f"best_{objective}": float(b[objective])},
                       best_margins=_margin_text(b, limits))
        if len(ok) > 1:
            r = ok.iloc[1]
            rec.update(runner_up=design_text(r, design_cols), runner_up_key=r.key,
                       **{f"runner_up_{objective}": float(r[objective])},
                       separated_by=_separation(b, r, design_cols, objective))
        bad = g[g.status.astype(object) != "ok"]
        rec["infeasible"] = "; ".join(_failed_text(r, design_cols) for _, r in bad.iterrows())
        out.append(rec)
    cols = [*group_cols, "designs", "feasible", "best", "best_key", f"best_{objective}",
            "best_margins", "runner_up", "runner_up_key", f"runner_up_{objective}",
            "separated_by", "infeasible", "suspect"]
    return pd.DataFrame(out).reindex(columns=cols)


def _suspect(g: pd.DataFrame) -> np.ndarray:
    """Rows graded suspect (the ``quality`` column; none in a store without it)."""
    if "quality" not in g:
        return np.zeros(len(g), bool)
    return (g.status.astype(object) == "ok").to_numpy() & is_suspect(g.quality)


def _failed_text(row, design_cols: list[str]) -> str:
    """A failed design, with the largest Δi reachable under its limits when known."""
    reach = row.get("delta_i_reachable_deg")
    known = reach is not None and not (isinstance(reach, float) and math.isnan(reach))
    return design_text(row, design_cols) + (f" (reaches {float(reach):.1f}°)" if known else "")


def infeasible_everywhere(runs: pd.DataFrame, design_cols: list[str]) -> list[str]:
    """The designs (as :func:`design_text`) with no ok run at any target or limit level,
    in grid order."""
    if not design_cols:
        return [] if (runs.status.astype(object) == "ok").any() else ["the study's vehicle"]
    ok = runs.status.astype(object) == "ok"
    any_ok = ok.groupby([runs[c] for c in design_cols], sort=False, dropna=False).any()
    bad = any_ok[~any_ok]
    rows = [dict(zip(design_cols, k if isinstance(k, tuple) else (k,), strict=True))
            for k in bad.index]
    return [design_text(r, design_cols) for r in rows]


def study_objective(study: Study) -> str:
    """The runs column a design of ``study`` is ranked by: the gross mass
    (``gross_mass_kg``) when every job minimises it (``objective = "gross_mass"``),
    else the total ΔV (:data:`OBJECTIVE`)."""
    objectives = study.axes.get("objective", (study.fixed.get("objective"),))
    return "gross_mass_kg" if set(objectives) == {"gross_mass"} else OBJECTIVE


def decision(study: Study, runs: pd.DataFrame, objective: str | None = None
             ) -> tuple[pd.DataFrame, list[str]]:
    """The best-design table and the designs feasible nowhere of ``study`` from its
    runs (the grid's rows), ranked by ``objective`` (None: :func:`study_objective`)."""
    objective = study_objective(study) if objective is None else objective
    cols = design_columns(study)
    return (best_designs(runs, cols, group_columns(study), objective),
            infeasible_everywhere(runs, cols))


def _group_text(row, group_cols: list[str]) -> str:
    parts = []
    for c in group_cols:
        p = PARAMS.get(c)
        unit = f" {p.unit}" if p is not None and p.unit else ""
        parts.append(f"{c} = {fmt_value(row[c])}{unit}")
    return ", ".join(parts)


def format_decision(table: pd.DataFrame, nowhere: list[str], group_cols: list[str],
                    objective: str = OBJECTIVE) -> str:
    """The decision as text (``tradespace best``): one block per target value."""
    lines = []
    for _, r in table.iterrows():
        lines.append(f"{_group_text(r, group_cols)}: {r.feasible} of {r.designs} designs "
                     "feasible")
        if r.feasible:
            margins = f"; margins {r.best_margins}" if r.best_margins else ""
            lines.append(f"  best       {r.best}  {objective} {r[f'best_{objective}']:.6g}"
                         f"  (key {r.best_key}{margins})")
        if r.feasible > 1:
            lines.append(f"  runner-up  {r.runner_up}  {objective} "
                         f"{r[f'runner_up_{objective}']:.6g}  (key {r.runner_up_key}); "
                         f"{r.separated_by}")
        if isinstance(r.infeasible, str) and r.infeasible:
            lines.append(f"  infeasible {r.infeasible}")
        if isinstance(r.suspect, str) and r.suspect:
            lines.append(f"  suspect    {r.suspect}  (left out: `quality` column)")
    lines.append("feasible nowhere: " + ("; ".join(nowhere) if nowhere else "none"))
    return "\n".join(lines)


__all__ = ["NOT_DESIGN", "OBJECTIVE", "best_designs", "decision", "design_columns",
           "design_text", "format_decision", "group_columns", "infeasible_everywhere"]
