"""A study's stored results, arranged for the report: the grid's runs rows, designs
(combinations of the non-target grid axes), the reference design, the cases whose
trajectories are plotted, and their trajectory nodes. Reads only the store
(:class:`tradespace.store.Store`, which de-duplicates rows by key).

Also the parameters' names as every report prints them (:func:`axis_label`,
:func:`short_label`, :func:`value_text`), from the labels of the parameter registry
(:class:`tradespace.study.parameters.Param`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..pipeline.quality import is_suspect
from ..store import Store
from ..study import Study, job_axis_values
from ..study.jobs import MSIS_ONLY
from ..study.parameters import PARAMS, TARGETS
from .paper import PAPER_VEHICLE

#: The Δi values of the paper's figures 3–4 (trajectory plots), preferred when present.
PAPER_TRAJECTORY_DI = (5.0, 10.0, 15.0, 18.0)
MAX_CASES = 6


class ReportError(RuntimeError):
    """The report cannot be made (e.g. no successful runs); the message says why."""


def fmt_value(v) -> str:
    """A parameter value as text; unset (None, or NaN as a float column reads it) is
    "none", as the study file writes it."""
    if isinstance(v, float):
        return "none" if math.isnan(v) else f"{v:g}"
    if isinstance(v, tuple):
        return "–".join(fmt_value(x) for x in v)
    if v is None:
        return "none"
    return str(v)


def axis_label(name: str) -> str:
    """What figures, captions and prose call a parameter, with its unit ("arm length L
    (m)"): its registry label, else its name with the unit; a column that is no
    parameter keeps its name."""
    p = PARAMS.get(name)
    if p is None:
        return name
    if p.label:
        return p.label
    unit = p.unit.replace("^2", "²")
    return f"{name} ({unit})" if unit else name


def axis_name(name: str) -> str:
    """:func:`axis_label` without the unit ("arm length L")."""
    return axis_label(name).split(" (")[0] if name in PARAMS else name


def short_label(name: str) -> str:
    """The compact form of table headers, design descriptions and comparisons ("L (m)"):
    the registry's short label, else the name (no unit)."""
    p = PARAMS.get(name)
    return p.short_label if p is not None and p.short_label else name


def value_text(name: str, value) -> str:
    """A parameter's short label with a value, the unit after the value ("L = 4.52 m")."""
    label = short_label(name)
    if "(" not in label:
        return f"{label} = {fmt_value(value)}"
    return f"{label.split(' (')[0]} = {fmt_value(value)} {label[label.find('(') + 1:-1]}"


@dataclass
class StudyData:
    study: Study
    store: Store
    runs: pd.DataFrame            # grid rows in the store (all statuses), grid order
    ok: pd.DataFrame              # successful rows, with `design`, `case`, `case_label`
    n_jobs: int
    n_failed: int
    n_pending: int
    n_outside_grid: int
    target: str                   # "delta_i_target_deg" or "heading_target_deg"
    design_axes: tuple[str, ...]
    designs: pd.DataFrame         # design id → axis values (display strings + raw)
    reference_design: str
    cases: list[float]            # target values whose trajectories are plotted
    trajectories: dict[str, pd.DataFrame] = field(default_factory=dict)  # key → nodes
    #: successful rows graded suspect (``quality``), with `design` and `case`: left out
    #: of ``ok`` (headlines, ranges, fronts, the decision), listed in the tables
    suspect: pd.DataFrame = field(default_factory=pd.DataFrame)

    @property
    def has_designs(self) -> bool:
        return len(self.designs) > 1

    @property
    def reference(self) -> pd.DataFrame:
        """Successful rows of the reference design, by increasing target."""
        r = self.ok[self.ok.design == self.reference_design]
        return r.sort_values("case").reset_index(drop=True)

    def case_rows(self) -> pd.DataFrame:
        r = self.reference
        return r[r.case.isin(self.cases)].sort_values("case").reset_index(drop=True)

    def design_label(self, design: str, short: bool = False) -> str:
        """The design's axis values: "L = 4.52 m, ..." (``short``: "L=4.52, ..." for the
        axes with a symbol)."""
        row = self.designs.loc[design]
        parts = []
        for a in self.design_axes:
            v = row[a]
            if v is None or (isinstance(v, float) and math.isnan(v)):
                if a in MSIS_ONLY:      # does not apply to this design's atmosphere
                    continue
                if a in PARAMS and isinstance(PARAMS[a].unset_value, str):
                    v = PARAMS[a].unset_value      # e.g. atmosphere: "exponential"
            symbol = PARAMS[a].symbol if a in PARAMS else ""
            parts.append(f"{symbol}={fmt_value(v)}" if short and symbol
                         else value_text(a, v))
        return ", ".join(parts) if parts else "the study's vehicle"

    def case_label(self, value: float) -> str:
        if self.target == "delta_i_target_deg":
            return f"Δi = {value:g}°"
        return f"ψ_f = {value:g}°"


def plain_strings(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with its categorical columns (the store's dictionary-typed choices:
    status, mode, objective, solver_status, ...) as plain object columns, None for null,
    so string operations and fills work on them."""
    cats = [c for c in df.columns if isinstance(df[c].dtype, pd.CategoricalDtype)]
    if not cats:
        return df
    df = df.copy()
    for c in cats:
        col = df[c].astype(object)
        df[c] = col.where(col.notna(), None)
    return df


def _failure_summary(runs: pd.DataFrame, limit: int = 3) -> str:
    failed = runs[runs.status != "ok"]
    if failed.empty:
        return ""
    counts = (failed.solver_status.fillna("?") + ": " + failed.message.fillna("")
              .str.slice(0, 80)).value_counts()
    lines = [f"  {n} × {reason}" for reason, n in counts.head(limit).items()]
    more = len(counts) - limit
    return "\n".join(lines + ([f"  … and {more} other reasons"] if more > 0 else []))


def _pick_cases(values: list[float], target: str) -> list[float]:
    values = sorted(values)
    if len(values) <= MAX_CASES:
        return values
    if target == "delta_i_target_deg":
        preferred = [v for v in PAPER_TRAJECTORY_DI
                     if any(math.isclose(v, x, abs_tol=1e-9) for x in values)]
        if len(preferred) >= 2:
            return preferred
    idx = np.unique(np.round(np.linspace(0, len(values) - 1, 4)).astype(int))
    return [values[i] for i in idx]


def _reference_design(designs: pd.DataFrame, axes, ok: pd.DataFrame) -> str:
    """The Table 2 vehicle if it is one of the designs, else the design with most
    successful runs (the first in grid order on a tie)."""
    counts = ok.design.value_counts()
    candidates = [d for d in designs.index if counts.get(d, 0) > 0]
    for d in candidates:
        row = designs.loc[d]
        if all(a not in PAPER_VEHICLE or math.isclose(float(row[a]), PAPER_VEHICLE[a])
               for a in axes):
            if any(a in PAPER_VEHICLE for a in axes):
                return d
    return max(candidates, key=lambda d: (counts.get(d, 0), -list(designs.index).index(d)))


def _grid_runs(study: Study, store: Store) -> tuple[pd.DataFrame, int]:
    """The stored rows of the study's grid (all statuses) in grid order, and the number
    of stored rows of other keys (e.g. an older model version)."""
    mc_key = study.montecarlo.key if study.montecarlo is not None else None
    mc_n = study.montecarlo.n if study.montecarlo is not None else None
    all_runs = plain_strings(store.read_runs_view(study.name, mc_key, mc_n).to_pandas())
    order = {k: i for i, k in enumerate(study.by_key)}
    in_grid = all_runs.key.isin(order) if len(all_runs) else pd.Series([], dtype=bool)
    runs = all_runs[in_grid].copy()
    runs["_order"] = runs.key.map(order)
    runs = runs.sort_values("_order").drop(columns="_order").reset_index(drop=True)
    return runs, int(len(all_runs) - len(runs))


def _no_success(study: Study, store: Store, runs: pd.DataFrame, n_outside: int) -> ReportError:
    """Why the store holds no successful run of the study's grid, and what to run."""
    where = f"{store.root}/{study.name}"
    if len(runs) + n_outside == 0:
        return ReportError(f"no results for study {study.name!r} in {where}: the store is "
                           f"empty. Run `tradespace run {study.source}` first.")
    if len(runs) == 0:
        return ReportError(
            f"no results of study {study.name!r}'s current grid in {where} ({n_outside} "
            f"stored rows belong to other keys, e.g. an older model version). Run "
            f"`tradespace run {study.source}` first.")
    return ReportError(f"study {study.name!r} has no successful runs in {where}: "
                       f"{len(runs)} of {study.n_jobs} jobs stored, all failed:\n"
                       + _failure_summary(runs)
                       + f"\nRetry with `tradespace run {study.source} --retry-failed`.")


def _designs(study: Study, design_axes: tuple[str, ...]) -> tuple[pd.DataFrame, dict]:
    """The designs (ids D1, D2, ... in grid order of first appearance) with their values
    of the design axes, and each job key's design id."""
    design_of, design_vals = {}, {}
    for job in study.jobs:
        vals = job_axis_values(job)
        dv = tuple(vals[a] for a in design_axes)
        if dv not in design_vals:
            design_vals[dv] = f"D{len(design_vals) + 1}"
        design_of[job.key] = design_vals[dv]
    designs = pd.DataFrame([dict(zip(design_axes, dv, strict=True), design=d)
                            for dv, d in design_vals.items()]).set_index("design")
    return designs, design_of


def load_study_data(study: Study, store: Store | str) -> StudyData:
    """Read a study's runs (and the plotted trajectories) from the store.

    Raises :class:`~tradespace.store.StoreError` when the store directory is missing or
    not a directory, :class:`ReportError` when it holds no successful run of the study's
    grid (nothing stored, all failed, or only rows of another model version).
    """
    from ..store.designs import include_refined

    store = store if isinstance(store, Store) else Store(store)
    store.check_readable()
    study = include_refined(study, store)   # the designs `tradespace refine` added
    runs, n_outside = _grid_runs(study, store)
    if not len(runs) or not (runs.status == "ok").any():
        raise _no_success(study, store, runs, n_outside)
    if "quality" not in runs:     # a store written before the column: not graded
        runs["quality"] = None
    suspect = (runs.status == "ok").to_numpy() & is_suspect(runs.quality)
    if suspect.sum() == (runs.status == "ok").sum():
        raise ReportError(f"every successful run of study {study.name!r} is graded suspect "
                          f"(the `quality` column), e.g. {runs.quality[suspect].iloc[0]}")

    target = ("delta_i_target_deg" if study.jobs[0].params.get("delta_i_target_deg")
              is not None else "heading_target_deg")
    design_axes = tuple(a for a in study.axes if a not in TARGETS)
    designs, design_of = _designs(study, design_axes)
    ok = runs[(runs.status == "ok").to_numpy() & ~suspect].copy()
    ok["design"] = ok.key.map(design_of)
    ok["case"] = ok[target].astype(float)
    ok = ok.reset_index(drop=True)
    bad = runs[suspect].copy()
    bad["design"] = bad.key.map(design_of)
    bad["case"] = bad[target].astype(float)
    ref = _reference_design(designs, design_axes, ok)
    ref_cases = sorted(ok.loc[ok.design == ref, "case"].unique().tolist())

    data = StudyData(
        study=study, store=store, runs=runs, ok=ok, n_jobs=study.n_jobs,
        n_failed=int((runs.status != "ok").sum()), n_pending=study.n_jobs - len(runs),
        n_outside_grid=n_outside, target=target, design_axes=design_axes, designs=designs,
        reference_design=ref, cases=_pick_cases(ref_cases, target),
        suspect=bad.reset_index(drop=True),
    )
    keys = data.case_rows().key.tolist()
    if keys:
        traj = store.read_trajectories(study.name, keys)
        data.trajectories = {k: g.reset_index(drop=True) for k, g in traj.groupby("key")}
    return data
