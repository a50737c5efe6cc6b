"""The design limits of a study in its report: which are set, how well the stored runs
meet them, the margins (limit − peak) and the limit lines on the figures whose axis a
limit bounds.

A limit is a path constraint at the trajectory nodes (or, for the heat load, on the
trapezoid rule over them: docs/model.md §6), while a stored peak is the largest value
over the dense re-integration and the nodes. The two differ between the nodes, so an ok
run can store a peak a little above its limit: :func:`constraint_lines` says by how
much, per limit, from the runs themselves.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import pandas as pd


@dataclass(frozen=True)
class LimitSpec:
    """One design limit: its parameter, the runs column it bounds, the trajectory
    column of that quantity (None for the heat load, an integral), its words and unit."""

    param: str
    peak: str
    node: str | None
    words: str
    unit: str

    @property
    def margin(self) -> str:
        """The margin column: limit − peak, in the limit's unit (positive: met)."""
        return "margin_" + self.param.removeprefix("max_")


LIMITS = (
    LimitSpec("max_heat_rate_w_cm2", "peak_heat_rate_w_cm2", "heat_rate_w_cm2",
              "heat-rate limit", "W/cm²"),
    LimitSpec("max_dynamic_pressure_kpa", "peak_dynamic_pressure_kpa", "dynamic_pressure_kpa",
              "dynamic-pressure limit", "kPa"),
    LimitSpec("max_load_factor_g", "peak_load_factor_g", "load_factor_g",
              "load-factor limit", "g"),
    LimitSpec("max_heat_load_kj_cm2", "heat_load_kj_cm2", None, "heat-load limit", "kJ/cm²"),
)
#: The limit on each runs column a figure may draw (peak column → limit).
LIMIT_OF = {s.peak: s for s in LIMITS}
#: The limit on each trajectory column (node column → limit).
NODE_LIMIT_OF = {s.node: s for s in LIMITS if s.node}
#: Matplotlib ``gid`` of a drawn limit line: ``limit:`` + the limit parameter.
GID_PREFIX = "limit:"


def limit_values(rows: pd.DataFrame, spec: LimitSpec) -> list[float]:
    """The distinct values of ``spec``'s limit over ``rows`` (unset rows skipped)."""
    if spec.param not in rows:
        return []
    return sorted({float(v) for v in rows[spec.param].dropna()})


def set_limits(rows: pd.DataFrame) -> list[LimitSpec]:
    """The limits set on any of ``rows``."""
    return [s for s in LIMITS if limit_values(rows, s)]


def with_margins(rows: pd.DataFrame) -> pd.DataFrame:
    """``rows`` with a margin column (limit − peak) for each limit set on any of them
    (null where the row has no such limit)."""
    out = rows.copy()
    for s in set_limits(rows):
        out[s.margin] = out[s.param].astype(float) - out[s.peak].astype(float)
    return out


def draw_limits(ax, rows: pd.DataFrame, column: str, axis: str = "y",
                node_column: bool = False) -> list:
    """Draw every value of the limit on ``column`` (a runs peak column, or with
    ``node_column`` a trajectory column) set on ``rows`` as a dashed line across ``ax``
    (``axis`` "y": horizontal, "x": vertical), labelled and tagged with the gid
    ``limit:PARAM``; the lines drawn."""
    spec = (NODE_LIMIT_OF if node_column else LIMIT_OF).get(column)
    if spec is None:
        return []
    lines = []
    for v in limit_values(rows, spec):
        draw = ax.axhline if axis == "y" else ax.axvline
        lines.append(draw(v, color="#B22222", ls="--", lw=1.0, zorder=1.5,
                          gid=GID_PREFIX + spec.param,
                          label=f"{spec.words} {v:g} {spec.unit}"))
    return lines


def _overshoot_text(ok: pd.DataFrame, spec: LimitSpec) -> str:
    """How the ok runs' stored peaks compare with the limit they were solved under."""
    rows = ok[ok[spec.param].notna() & ok[spec.peak].notna()] if spec.param in ok else ok[:0]
    if rows.empty:
        return "no ok run to compare"
    over = rows[spec.peak].astype(float) - rows[spec.param].astype(float)
    rel = over / rows[spec.param].astype(float)
    n_over = int((over > 0).sum())
    where = ("the trapezoid rule on the nodes bounds it, the stored value is the dense "
             "integral" if spec.node is None else "imposed at the nodes, the stored peak "
             "is over the dense re-integration")
    if n_over == 0:
        return f"every ok run's stored value is within it (largest {rows[spec.peak].max():.4g})"
    return (f"{n_over} of {len(rows)} ok runs store a value above it, by at most "
            f"{over.max():.3g} {spec.unit} ({100 * rel.max():.2g} %): {where}")


def _tolerances(ok: pd.DataFrame) -> str | None:
    """The solver tolerances the ok runs recorded (``solver_options_json``)."""
    texts = ok.solver_options_json.dropna() if "solver_options_json" in ok else []
    for text in texts:
        try:
            o = json.loads(text)
        except (TypeError, ValueError):
            continue
        ip = o.get("ipopt", {})
        tol = o.get("target_tol_deg")
        parts = [f"IPOPT tol {ip['tol']:g} (acceptable {ip['acceptable_tol']:g})"
                 if "tol" in ip and "acceptable_tol" in ip else "",
                 f"a Δi target met within {10 * tol:g}°, a heading within {tol:g}°"
                 if isinstance(tol, (int, float)) and math.isfinite(tol) else "",
                 f"{o['n_intervals']} intervals (limits at the {o['n_intervals'] + 1} nodes)"
                 if "n_intervals" in o else ""]
        return "Solver tolerances: " + "; ".join(p for p in parts if p) + "."
    return None


def constraint_lines(runs: pd.DataFrame, ok: pd.DataFrame) -> list[str]:
    """The report's constraint bullets: every limit set (its values), how the ok runs
    meet it, the mass model and payload, and the solver tolerances."""
    lines = []
    for s in set_limits(runs):
        vals = ", ".join(f"{v:g}" for v in limit_values(runs, s))
        lines.append(f"Design limit: {s.words} {vals} {s.unit} "
                     f"(`{s.param}`); {_overshoot_text(ok, s)}; margins (limit − peak) "
                     f"in `{s.margin}` of results.csv.")
    if not lines:
        lines.append("Design limits: none (no heat-rate, dynamic-pressure, load-factor or "
                     "heat-load limit is set).")
    sized = runs.mass_model.astype(object).eq("sized") if "mass_model" in runs else None
    if sized is not None and sized.any():
        pay = sorted({float(v) for v in runs.payload_mass_kg[sized].dropna()})
        m = ok.entry_mass_kg[ok.mass_model.astype(object).eq("sized")].dropna()
        rng = f"; entry masses {m.min():.0f}–{m.max():.0f} kg" if len(m) else ""
        lines.append(f"Mass model: sized (docs/model.md §9) from a payload of "
                     f"{', '.join(f'{p:g}' for p in pay)} kg{rng} (`entry_mass_kg`; "
                     "`mass_kg` is ignored).")
    else:
        masses = sorted({float(v) for v in runs.mass_kg.dropna()}) if "mass_kg" in runs else []
        lines.append("Mass model: fixed, m = " + ", ".join(f"{v:g}" for v in masses) + " kg.")
    lines.append(_tolerances(ok) or "Solver tolerances: not recorded by the solver that "
                 "ran these jobs (no `solver_options_json`).")
    return lines


__all__ = ["GID_PREFIX", "LIMITS", "LIMIT_OF", "LimitSpec", "NODE_LIMIT_OF",
           "constraint_lines", "draw_limits", "limit_values", "set_limits", "with_margins"]
