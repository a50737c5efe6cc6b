"""The quality of stored results: which ok rows a user should not trust.

A local optimum looks like any other converged solve. Three checks over a study's runs
rows find the ones that are implausible against physics or against their neighbours;
each such row is graded ``suspect: REASON`` (the ``quality`` column), every other ok row
``ok``, a failed row null:

* **plane change** — the skip costs more than the propulsive plane change it replaces:
  the objective's ΔV against :func:`~tradespace.model.orbit.plane_change_dv` of the
  achieved Δi, like with like: the interface budget (objectives ``interface`` and
  ``interface_sum``: ``dv_total_mps``, de-orbit + re-circularisation at the 130 km
  interface) against the plane change in the circular orbit at the 130 km interface
  altitude, the mission budget (``mission``: ``dv_mission_mps``, from and back to the
  parking orbit) against the plane change at the study's ``parking_alt_km``;
* **spike** — along a numeric grid axis of at least three levels, a point whose ΔV is
  above the chord through its two grid neighbours (all three ok, every other parameter
  equal) by more than :data:`SPIKE_RISE_FRACTION` of the rise between the neighbours
  and more than :data:`SPIKE_REL` of the chord's value. A ΔV curve of plane-change
  physics hugs its chord: for 2V sin(Δi/2) the chord's error at the middle point is
  h tan(Δi/2)/8 of the rise for a step h [rad] (0.2 % at Δi = 20° in 5° steps), so a
  point off by a quarter of the rise is not on a smooth curve through its neighbours
  (the floor of 2 % of the value keeps a flat curve's noise from counting). Only a
  point *above* its chord counts: a poor local optimum costs more than its neighbours
  say, while a point below the chord is a better answer than its neighbours suggest
  (e.g. the 8-arm shell between 6 and 10 arms in geometry_trade, a real property of
  the faceted shape), which its own solve cannot have made too good;
* **nested** — a row worse than a row whose feasible set lies inside its own, at the
  same point (every other key parameter equal): a nested mode (rigid ⊂ free, max_ld ⊂
  free: :data:`NESTED_MODES`) and/or tighter design limits (each of
  :data:`LIMIT_PARAMS` unset here, or set there and no larger). The nested row's
  solution is feasible here, so the objective here can only be lower; worse by more
  than :data:`NESTED_RTOL` (relative) is a local optimum. Compared on the objective
  (``interface``: √(ΔV_deorbit² + ΔV_recirc²), ``interface_sum``: ΔV_deorbit +
  ΔV_recirc); the mission objective is not comparable from the stored columns and
  is not checked.

:func:`grade` is pure (a DataFrame in, a Series out); the run applies it after a sweep
(:mod:`tradespace.pipeline.safeguards`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from ..model.constants import DEG, INTERFACE_ALT_M
from ..model.orbit import plane_change_dv

OK = "ok"
SUSPECT = "suspect: "
#: Relative tolerance of the nested check: a row worse than a nested one by more.
NESTED_RTOL = 1e-6
#: A spike is off the chord through its neighbours by more than this fraction of the
#: rise between them …
SPIKE_RISE_FRACTION = 0.25
#: … and by more than this fraction of the chord's value.
SPIKE_REL = 0.02
#: Modes whose feasible sets lie inside a mode's (same point, same bands).
NESTED_MODES = {"free": ("rigid", "max_ld")}
#: Design limits: a row with a limit set (or tighter) is nested inside one without.
LIMIT_PARAMS = ("max_heat_rate_w_cm2", "max_dynamic_pressure_kpa", "max_load_factor_g",
                "max_heat_load_kj_cm2", "max_arm_rate_deg_s")


def _objective(row) -> str:
    v = row.get("objective")
    return "interface" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v)


def budget_dv(row) -> float:
    """The ΔV the row's objective minimises, in m/s: ``dv_mission_mps`` for the mission
    objective, the interface budget ``dv_total_mps`` otherwise."""
    col = "dv_mission_mps" if _objective(row) == "mission" else "dv_total_mps"
    v = row.get(col)
    return math.nan if v is None else float(v)


def objective_value(row) -> float:
    """The row's objective as a ΔV [m/s] (monotone in the NLP's cost), NaN for the
    mission objective (not comparable from the stored columns)."""
    obj = _objective(row)
    d0, df = float(row.get("dv_deorbit_mps", math.nan)), float(row.get("dv_recirc_mps", math.nan))
    if obj == "interface":
        return math.hypot(d0, df)
    if obj == "interface_sum":
        return d0 + df
    return math.nan


def objective_name(row) -> str:
    """What :func:`objective_value` is, in words."""
    return "total ΔV" if _objective(row) == "interface_sum" else "√(ΔV_deorbit² + ΔV_recirc²)"


def plane_change_alt_km(row) -> float:
    """Altitude [km] of the propulsive plane change the row's budget is compared with."""
    if _objective(row) == "mission":
        return float(row.get("parking_alt_km", math.nan))
    return INTERFACE_ALT_M / 1e3


def plane_change_reason(row) -> str | None:
    """Why an ok row costs more than the propulsive plane change it replaces, or None."""
    dv, di = budget_dv(row), float(row.get("delta_i_deg", math.nan))
    alt = plane_change_alt_km(row)
    if not (math.isfinite(dv) and math.isfinite(di) and math.isfinite(alt)):
        return None
    ref = float(plane_change_dv(di * DEG, alt * 1e3))
    if dv <= ref:
        return None
    return (f"costs more than the propulsive plane change it replaces ({dv:.1f} > "
            f"{ref:.1f} m/s at {alt:g} km)")


def _same_except(df: pd.DataFrame, params: Sequence[str], but: Sequence[str]) -> pd.Series:
    """A group label per row: the values of ``params`` other than ``but``, as text (so
    that unset values group together)."""
    rest = [p for p in params if p not in but and p in df.columns]
    if not rest:
        return pd.Series("", index=df.index)
    return df[rest].astype(str).agg("|".join, axis=1)


def _chord_offsets(ys: list, xs: list) -> list:
    """For each interior point of a polyline: (offset from the chord through its two
    neighbours, that offset over its threshold), or None where a value is missing."""
    out = []
    for k in range(1, len(xs) - 1):
        ya, yb, yc = ys[k - 1], ys[k], ys[k + 1]
        if any(y is None or not math.isfinite(y) for y in (ya, yb, yc)):
            out.append(None)
            continue
        chord = ya + (yc - ya) * (xs[k] - xs[k - 1]) / (xs[k + 1] - xs[k - 1])
        limit = max(SPIKE_RISE_FRACTION * abs(yc - ya), SPIKE_REL * abs(chord))
        out.append((yb - chord, abs(yb - chord) / limit if limit > 0 else math.inf, chord))
    return out


def spike_reasons(df: pd.DataFrame, axes: dict, params: Sequence[str]) -> dict:
    """Row index → spike reason, along each numeric grid axis of ≥ 3 levels (``axes``:
    name → levels). A point is a spike when it is above its chord beyond the threshold
    and by more (relative to the threshold) than its neighbours along the axis are off
    theirs: one spike also moves its neighbours' chords, and only the spike itself is
    flagged."""
    out: dict = {}
    ok = df["status"].astype(str) == "ok"
    for name, levels in axes.items():
        xs = sorted({float(v) for v in levels if isinstance(v, (int, float))
                     and not isinstance(v, bool) and math.isfinite(float(v))})
        if len(xs) < 3 or name not in df.columns:
            continue
        groups = _same_except(df, params, (name,))
        for _, g in df[ok].groupby(groups[ok]):
            at = {float(v): i for i, v in g[name].items() if pd.notna(v)}
            ys = [budget_dv(df.loc[at[x]]) if x in at else None for x in xs]
            offs = _chord_offsets(ys, xs)
            for k, o in enumerate(offs):
                near = [offs[j][1] for j in (k - 1, k + 1)
                        if 0 <= j < len(offs) and offs[j] is not None]
                if o is None or o[0] <= 0 or o[1] <= 1 or any(r > o[1] for r in near):
                    continue
                x = xs[k + 1]
                out.setdefault(at[x], []).append(
                    f"spike along {name}: {ys[k + 1]:.1f} m/s is {o[0]:+.1f} off the chord "
                    f"{o[2]:.1f} through {name} = {xs[k]:g} and {xs[k + 2]:g}")
    return out


def nested_inside(inner, outer) -> bool:
    """Whether row ``inner``'s feasible set lies inside row ``outer``'s (same point
    assumed): its mode is ``outer``'s or nested in it, and each design limit is unset in
    ``outer`` or set in ``inner`` and no larger; not the same problem."""
    mi, mo = str(inner.get("mode")), str(outer.get("mode"))
    if mi != mo and mi not in NESTED_MODES.get(mo, ()):
        return False
    same = mi == mo
    for p in LIMIT_PARAMS:
        li, lo = inner.get(p), outer.get(p)
        li = math.nan if li is None else float(li)
        lo = math.nan if lo is None else float(lo)
        if math.isnan(lo):
            same = same and math.isnan(li)
            continue
        if math.isnan(li) or li > lo:
            return False
        same = same and li == lo
    return not same


def nested_differences(inner, outer) -> str:
    """What makes ``inner`` the nested problem (``mode rigid``, ``max_heat_rate_w_cm2 =
    100``)."""
    parts = []
    if str(inner.get("mode")) != str(outer.get("mode")):
        parts.append(f"mode {inner.get('mode')}")
    for p in LIMIT_PARAMS:
        li, lo = inner.get(p), outer.get(p)
        if li is not None and not (isinstance(li, float) and math.isnan(li)) and li != lo:
            parts.append(f"{p} = {float(li):g}")
    return ", ".join(parts)


def nested_better(df: pd.DataFrame, params: Sequence[str]) -> dict:
    """Row index → [(index of a nested row with a better objective, its objective)],
    best first, for every row (ok or failed) with an ok nested row better than it by
    more than :data:`NESTED_RTOL`: the nested row's solution is a feasible start."""
    groups = _same_except(df, params, ("mode", *LIMIT_PARAMS))
    ok = df["status"].astype(str) == "ok"
    out: dict = {}
    for _, g in df.groupby(groups):
        rows = {i: df.loc[i] for i in g.index}
        obj = {i: objective_value(r) if ok[i] else math.inf for i, r in rows.items()}
        for i, outer in rows.items():
            better = [(obj[j], j) for j, inner in rows.items()
                      if j != i and ok[j] and math.isfinite(obj[j])
                      and obj[j] < obj[i] * (1 - NESTED_RTOL) and nested_inside(inner, outer)]
            if better:
                out[i] = [(j, v) for v, j in sorted(better)]
    return out


def grade(df: pd.DataFrame, axes: dict | None = None,
          params: Sequence[str] | None = None) -> pd.Series:
    """The ``quality`` of each row of ``df`` (runs columns): ``ok``, ``suspect: …`` (the
    reasons joined by ``; ``) or None for a failed row. ``axes``: the grid axes (name →
    levels) the spike check runs along (none: no spike check); ``params``: the key
    parameter columns (default: those of the schema)."""
    params = list(key_parameters() if params is None else params)
    reasons: dict = {i: [] for i in df.index}
    ok = df["status"].astype(str) == "ok"
    for i in df.index[ok]:
        r = plane_change_reason(df.loc[i])
        if r:
            reasons[i].append(r)
    for i, rs in spike_reasons(df, axes or {}, params).items():
        reasons[i] += rs
    for i, better in nested_better(df, params).items():
        if ok[i]:
            j, v = better[0]
            inner = df.loc[j]
            reasons[i].append(
                f"worse than the nested problem with {nested_differences(inner, df.loc[i])} "
                f"({objective_name(df.loc[i])} {objective_value(df.loc[i]):.2f} vs "
                f"{v:.2f} m/s)")
    out = pd.Series([None] * len(df), index=df.index, dtype=object)
    for i in df.index[ok]:
        out[i] = SUSPECT + "; ".join(reasons[i]) if reasons[i] else OK
    return out


def key_parameters() -> list[str]:
    """The runs columns of the key parameters (schema group "parameter")."""
    from ..store.schema import RUNS_COLUMNS

    return [c.name for c in RUNS_COLUMNS if c.group == "parameter" and c.name != "params_json"]


def is_suspect(quality) -> np.ndarray:
    """Whether each ``quality`` value marks a suspect row (a null is not)."""
    q = pd.Series(quality, dtype=object)
    return q.fillna("").astype(str).str.startswith(SUSPECT).to_numpy()


__all__ = ["LIMIT_PARAMS", "NESTED_MODES", "NESTED_RTOL", "OK", "SPIKE_REL",
           "SPIKE_RISE_FRACTION", "SUSPECT", "budget_dv", "grade", "is_suspect",
           "key_parameters", "nested_better", "nested_differences", "nested_inside",
           "objective_name", "objective_value", "plane_change_alt_km", "plane_change_reason",
           "spike_reasons"]
