"""A sampled study's continuous parameters in the report: each key result against the
parameter as a scatter of the runs, with the partial-dependence curve of the study's
Gaussian-process surrogate (:class:`~tradespace.study.surrogate.GaussianProcess`),
instead of binned levels.

The partial dependence of a result on input j at value v is the surrogate's prediction
averaged over the other inputs as the successful runs hold them (Friedman's partial
dependence): PD_j(v) = mean over runs r of GP(x_r with input j set to v), over at most
:data:`PD_MAX_RUNS` runs. The
surrogate's inputs are the sampled parameters and the numeric grid axes, each scaled to
[0, 1] by its range over the runs (:func:`~tradespace.report.indices.normalise`); one
surrogate is fitted per result. With a line axis (a numeric grid axis, e.g. the Δi
target) one curve is drawn per level of it, that input set to the level too, and the
runs are coloured by it. Designs the refinement added (``design_origin``
``refine-…``) are hollow diamonds, apart from the sample's dots; failed runs are × on
the axis at their parameter value.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..study.parameters import PARAMS
from ..study.surrogate import GaussianProcess, one_blas_thread
from .data import StudyData, axis_label, axis_name
from .effects import KEY_RESULTS, _bins, _subplots, level_label, line_axis
from .indices import normalise
from .limits import draw_limits
from .style import case_color

#: Points of a partial-dependence curve over the parameter's range.
PD_POINTS = 41
#: The average over the runs' other inputs uses at most this many runs (a seeded
#: subset: a Monte-Carlo average, so a large study's curves stay cheap).
PD_MAX_RUNS = 256
#: ``gid`` of the drawn pieces (read back by tests): curve, sample, refine designs, failures.
PD_GID, SAMPLE_GID, REFINE_GID, FAILED_GID = ("partial-dependence", "sample-designs",
                                              "refine-designs", "failed-runs")


def continuous_axes(data: StudyData) -> list[str]:
    """The sampled parameters the report draws as continuous (those it would bin)."""
    design = data.study.design
    return [] if design is None else [a for a in design.names if _bins(data, a) is not None]


def surrogate_inputs(data: StudyData, ok: pd.DataFrame) -> list[str]:
    """The surrogate's inputs: the sampled parameters and the numeric grid axes that
    vary over the successful runs."""
    names = list(data.study.design.names) + [
        a for a in data.study.grid if a in PARAMS and PARAMS[a].kind in ("float", "int")]
    return [a for a in dict.fromkeys(names) if a in ok and ok[a].nunique() > 1]


class Surrogates:
    """One fitted surrogate per result over ``inputs`` (fitted when first asked)."""

    def __init__(self, ok: pd.DataFrame, inputs: list[str]):
        self.ok, self.inputs = ok, inputs
        self._fits: dict[str, tuple | None] = {}

    def fit(self, col: str) -> tuple[GaussianProcess, pd.DataFrame, np.ndarray] | None:
        """(surrogate, its runs, their scaled inputs) of ``col``; None when the runs are
        too few (fewer than 5 per input, at least 10) or the result does not vary."""
        if col not in self._fits:
            sub = self.ok[np.isfinite(self.ok[col].to_numpy(dtype=float))] \
                if col in self.ok else self.ok.iloc[:0]
            if len(sub) < max(10, 5 * len(self.inputs)) or sub[col].nunique() < 2:
                self._fits[col] = None
            else:
                X = normalise(sub, self.inputs)
                with one_blas_thread():
                    gp = GaussianProcess.fit(X, sub[col].to_numpy(dtype=float), seed=0)
                self._fits[col] = (gp, sub, X)
        return self._fits[col]

    def curve(self, col: str, axis: str, fixed: dict | None = None):
        """(values of ``axis``, partial dependence of ``col``) over the runs' range of
        ``axis``, with the inputs in ``fixed`` (name → value) set too; None without a
        surrogate."""
        fit = self.fit(col)
        if fit is None:
            return None
        gp, sub, X = fit
        if len(X) > PD_MAX_RUNS:
            X = X[np.sort(np.random.default_rng(0).choice(len(X), PD_MAX_RUNS,
                                                         replace=False))]
        v = np.linspace(float(sub[axis].min()), float(sub[axis].max()), PD_POINTS)
        Xs = np.repeat(X[None, :, :], len(v), axis=0)
        for name, value in {axis: v, **(fixed or {})}.items():
            lo, hi = float(sub[name].min()), float(sub[name].max())
            Xs[:, :, self.inputs.index(name)] = ((np.asarray(value, dtype=float) - lo)
                                                 / (hi - lo)).reshape(-1, 1)
        with one_blas_thread():
            pred = gp.predict(Xs.reshape(-1, X.shape[1]))
        return v, pred.reshape(len(v), len(X)).mean(axis=1)


def _line_levels(data: StudyData, axis: str, inputs: list[str]) -> tuple[str | None, list]:
    """The ``[grid]`` axis whose levels give one curve each (a sampled parameter never
    does: its values are the samples, each its own level), and those levels."""
    la = line_axis(data, axis)
    if la is None or la not in inputs or la not in data.study.grid:
        return None, [None]
    return la, sorted(v for v in data.study.grid[la] if v is not None)


def partial_dependence_frame(data: StudyData, axis: str, surrogates: Surrogates
                             ) -> pd.DataFrame:
    """The curves drawn: one row per (line level, value of ``axis``), a column per key
    result (``effects_AXIS.csv`` of a continuous sampled parameter)."""
    la, lines = _line_levels(data, axis, surrogates.inputs)
    parts = []
    for lvl in lines:
        fixed = {} if la is None else {la: lvl}
        part = {}
        for col, _ in KEY_RESULTS:
            c = surrogates.curve(col, axis, fixed)
            if c is not None:
                part[axis], part[col] = c
        if part:
            frame = pd.DataFrame(part)
            parts.append(frame if la is None else frame.assign(**{la: lvl}))
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame({axis: []})


def fig_sampled_effect(data: StudyData, axis: str, runs: pd.DataFrame,
                       surrogates: Surrogates):
    """Each key result against a continuous sampled ``axis``: the runs as a scatter
    (refine designs hollow diamonds, failures × on the axis) and the surrogate's
    partial-dependence curve (one per level of the line axis)."""
    la, lines = _line_levels(data, axis, surrogates.inputs)
    ok, failed = runs[runs.status == "ok"], runs[runs.status != "ok"]
    results = [(c, lab) for c, lab in KEY_RESULTS
               if c in ok and np.isfinite(ok[c].to_numpy(dtype=float)).any()]
    fig, axs = _subplots(len(results))
    handles = {}
    for ax, (col, lab) in zip(axs, results, strict=True):
        for i, lvl in enumerate(lines):
            rows = ok if la is None else ok[ok[la] == lvl]
            color = case_color(i)
            name = "" if la is None else f"{axis_name(la)} = {level_label(la, lvl)}: "
            _scatter(ax, rows, axis, col, color, name, handles)
            c = surrogates.curve(col, axis, {} if la is None else {la: lvl})
            if c is not None:
                (h,) = ax.plot(*c, color=color, lw=1.6, gid=PD_GID)
                handles[f"{name}partial dependence (surrogate)"] = h
        if len(failed):
            handles["failed run"] = ax.scatter(
                failed[axis], np.zeros(len(failed)), marker="x", color="#444444", s=24,
                transform=ax.get_xaxis_transform(), clip_on=False, zorder=5, gid=FAILED_GID)
        draw_limits(ax, ok, col)
        ax.set_title(lab, fontsize=9.5)
    for ax in axs[-2:]:
        ax.set_xlabel(axis_label(axis))
    fig.suptitle(f"Results against {axis_label(axis)} (runs and partial dependence)",
                 fontsize=11)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncol=min(len(handles), 3), fontsize=8, frameon=False)
    return fig


def _scatter(ax, rows: pd.DataFrame, axis: str, col: str, color, name: str,
             handles: dict) -> None:
    """The runs of one line: the sample's designs as dots, refine designs as hollow
    diamonds."""
    origin = rows["design_origin"].astype(str) if "design_origin" in rows \
        else pd.Series("", index=rows.index)
    refine = origin.str.startswith("refine")
    s, r = rows[~refine], rows[refine]
    handles[f"{name}run ({data_kind(origin)})"] = ax.scatter(
        s[axis], s[col], s=12, color=color, alpha=0.7, lw=0, gid=SAMPLE_GID)
    if len(r):
        handles[f"{name}refine design"] = ax.scatter(
            r[axis], r[col], s=30, marker="D", facecolor="white", edgecolor=color,
            linewidth=1.2, zorder=4, gid=REFINE_GID)


def data_kind(origin: pd.Series) -> str:
    """What the sample's designs are called in the legend (their ``design_origin``)."""
    kinds = sorted({o for o in origin if o and not o.startswith("refine")})
    return ", ".join(kinds) if kinds else "sample"
