"""Pareto fronts of a design trade: the designs no other design beats in both ΔV and
a cost (peak heat rate, load factor, heat load), at each Δi. All objectives are
minimised."""

from __future__ import annotations

import numpy as np
import pandas as pd

#: (column, axis label, short name) of the costs traded against ΔV.
PARETO_COSTS = (
    ("peak_heat_rate_w_cm2", "peak heat rate $\\dot q_{max}$ (W/cm²)", "peak heat rate"),
    ("peak_load_factor_g", "max load factor $n_{max}$ (g)", "max load factor"),
    ("heat_load_kj_cm2", "heat load (kJ/cm²)", "heat load"),
)
DV = "dv_total_mps"


def non_dominated(points) -> np.ndarray:
    """Boolean mask of the non-dominated rows of ``points`` (n × k, minimised).

    Row a dominates row b if a ≤ b in every objective and a < b in at least one;
    identical rows do not dominate each other (both are kept). Rows with a NaN are
    never non-dominated and dominate nothing.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2:
        raise ValueError("points must be a 2-D array (n points × k objectives)")
    n = p.shape[0]
    finite = np.all(np.isfinite(p), axis=1)
    mask = np.zeros(n, dtype=bool)
    idx = np.flatnonzero(finite)
    if idx.size == 0:
        return mask
    q = p[idx]
    if q.shape[1] == 2:
        # sweep in increasing f1: a point survives iff its f2 is the smallest of its f1
        # group and strictly below every f2 seen at a smaller f1
        order = np.lexsort((q[:, 1], q[:, 0]))
        best = np.inf
        i = 0
        while i < len(order):
            j = i
            f1 = q[order[i], 0]
            while j < len(order) and q[order[j], 0] == f1:
                j += 1
            group = order[i:j]
            gmin = q[group, 1].min()
            if gmin < best:
                mask[idx[group[q[group, 1] == gmin]]] = True
                best = gmin
            i = j
        return mask
    le = np.all(q[:, None, :] <= q[None, :, :], axis=2)    # le[a, b]: a ≤ b everywhere
    lt = np.any(q[:, None, :] < q[None, :, :], axis=2)
    dominated = np.any(le & lt, axis=0)
    mask[idx[~dominated]] = True
    return mask


def pareto_table(ok: pd.DataFrame, designs: pd.DataFrame) -> pd.DataFrame:
    """Long table of the fronts: one row per (case, cost, non-dominated design),
    with the design's parameters and its ΔV and Table 3 metrics, sorted by ΔV."""
    rows = []
    for case, g in ok.groupby("case", sort=True):
        for cost, _, short in PARETO_COSTS:
            m = non_dominated(g[[DV, cost]].to_numpy())
            front = g[m].sort_values(DV)
            for _, r in front.iterrows():
                rows.append({"case": case, "front": f"ΔV vs {short}", "cost": cost,
                             "design": r.design, **designs.loc[r.design].to_dict(),
                             DV: r[DV], "savings_parking_pct": r.savings_parking_pct,
                             "peak_heat_rate_w_cm2": r.peak_heat_rate_w_cm2, "peak_load_factor_g": r.peak_load_factor_g,
                             "heat_load_kj_cm2": r.heat_load_kj_cm2, "key": r.key})
    return pd.DataFrame(rows)
