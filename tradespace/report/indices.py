"""Which parameters matter: global sensitivity indices of a study's results.

Sampled studies (a ``[design]`` section: a scrambled Sobol, LHS or random sample)
----------------------------------------------------------------------------------
For each result metric Y and each sampled parameter x_i we estimate the first-order
Sobol index S1_i = Var(E[Y | x_i]) / Var(Y) (the share of Y's variance that x_i explains
alone) and the total index ST_i = E[Var(Y | x_~i)] / Var(Y) (everything x_i takes part
in, interactions included), for x uniform over the sampled box (integer parameters:
uniform over their integer levels). The result is ``tables/sensitivity_indices.csv``,
columns ``metric, parameter, S1, S1_conf, ST, ST_conf``.

How, and why this way. The runs are a *given* space-filling sample, not a Saltelli
design (which would need n·(d + 2) runs laid out in pairs that differ in one
coordinate), so the classical pick-freeze estimators cannot be applied to the runs
themselves. The options were:

(a) SALib's given-data estimators: ``delta`` (Plischke's moment-independent δ and a
    first-order S1) and ``rbd_fast`` give S1 only; ``hdmr`` gives a total index, but
    truncated at interactions of order ≤ 3, needs ≳ 300 runs and is slow. None gives a
    total index from a 32–256-run study, and the total index is what says a parameter
    can be fixed (ST ≈ 0).
(b) A surrogate: fit a Gaussian process (GP) to the runs, then compute the indices of
    the surrogate with a Saltelli design as large as we like (the surrogate costs
    microseconds per point), with :func:`scipy.stats.sobol_indices` (Saltelli 2010 for
    S1, Jansen for ST). Gives S1 and ST, handles integer parameters (their levels are
    the Saltelli design's marginals) and comes with an uncertainty: the GP posterior.

We use (b). The GP (scikit-learn's ``GaussianProcessRegressor``, a dependency for this:
its marginal-likelihood fit with analytic gradients and restarts is what our own code
would otherwise re-implement) has an anisotropic Matérn-5/2 kernel (one length scale
per parameter; Matérn rather than RBF because optimal-control results have kinks where
a constraint becomes active) plus a white-noise term (IPOPT's tolerance and occasional
neighbouring local optima make results slightly noisy), on inputs normalised to [0, 1]
and outputs standardised. The hyperparameters are fitted on at most
:data:`tradespace.study.surrogate.MAX_FIT_ROWS` runs (a seeded subset: the fit is O(k³) per likelihood evaluation),
then the GP is conditioned on all runs with them.

* S1, ST: the indices of the GP posterior mean, from a Saltelli design of
  :data:`N_POINT` base points (Monte-Carlo error ≤ 0.003 for the Ishigami function).
* S1_conf, ST_conf: half-width of a 95 % interval (1.96 standard deviations) of the
  index over :data:`N_REALISATIONS` joint realisations of the GP posterior, drawn at
  the points of a smaller Saltelli design (:data:`N_REAL` base points, the same
  points for every realisation, so the spread is the surrogate's uncertainty given the
  runs, not Monte-Carlo noise). It does not include the uncertainty of the GP's
  hyperparameters: with very few runs (< 10 per parameter) read it as a lower bound.

The box is the range of each parameter in the runs (for a space-filling sample, the
``[design.bounds]`` up to half a sample spacing). A metric constant over the runs has
no indices (not written); so has one with fewer than :func:`min_rows` successful runs.
When the samples are crossed with swept ``[grid]`` axes, the indices are computed at
each grid point separately and the CSV has one leading column per such axis (the
six columns above follow).

Grid studies
------------
On a full-factorial grid the ANOVA decomposition over the grid levels (each level
equally weighted) is exact, with no estimation: the *variance share* of axis i is
Var(E[Y | x_i]) / Var(Y) (the main effect's variance) and 1 − Var(E[Y | x_~i]) / Var(Y)
is its total share; ``tables/variance_shares.csv`` has the same six columns (the
``_conf`` columns empty: nothing is estimated) and one row ``parameter = "interactions"``
per metric with S1 = 1 − Σ S1 (the variance no single axis explains). It is a separate
file because its numbers mean something else: the variance over the grid's levels of
the swept axes (including the target Δi when swept), not over a continuous box. When
some grid points have no successful run, S1 is computed from the means over the
successful runs (as the main-effect figures are) and ST is left empty (null): the
complement's conditional means are then undefined.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.stats import qmc, sobol_indices

from ..study.parameters import PARAMS
from ..study.surrogate import GaussianProcess, one_blas_thread
from .data import axis_label, axis_name
from .effects import KEY_RESULTS
from .style import FULL_WIDTH_IN, plt

#: Result columns whose indices the report computes (those present and not constant).
DEFAULT_METRICS: tuple[str, ...] = tuple(c for c, _ in KEY_RESULTS)
COLUMNS = ("metric", "parameter", "S1", "S1_conf", "ST", "ST_conf")
INDICES_FILE = "sensitivity_indices"
SHARES_FILE = "variance_shares"
#: Saltelli base points for the point estimate (on the GP mean) and for the realisations.
N_POINT = 2**12
N_REAL = 2**8
N_REALISATIONS = 64


def _levels(levels: Mapping[int, int] | None, d: int) -> dict[int, int]:
    return {int(k): int(v) for k, v in (levels or {}).items() if int(v) >= 2 and k < d}


def saltelli_points(d: int, n: int, *, integer_levels: Mapping[int, int] | None = None,
                    seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, B (n × d) and AB (d × n × d, AB[i] = A with column i from B) on [0, 1]^d from
    a scrambled Sobol sample of dimension 2d; a dimension ``j`` in ``integer_levels``
    takes its ``L`` levels 0, 1/(L−1), …, 1 with equal probability."""
    base = qmc.Sobol(2 * d, scramble=True, seed=seed).random(n)
    for j, L in _levels(integer_levels, d).items():
        for col in (j, d + j):
            base[:, col] = np.minimum(np.floor(base[:, col] * L), L - 1) / (L - 1)
    A, B = base[:, :d], base[:, d:]
    AB = np.repeat(A[None], d, axis=0)
    for i in range(d):
        AB[i, :, i] = B[:, i]
    return A, B, AB


def _indices(fA, fB, fAB) -> tuple[np.ndarray, np.ndarray]:
    """Saltelli-2010 S1 and Jansen ST from evaluations (s, n), (s, n), (d, s, n)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = sobol_indices(func={"f_A": fA, "f_B": fB, "f_AB": fAB}, n=fA.shape[-1])
    shape = (fA.shape[0], fAB.shape[0])  # scipy squeezes (s, d)
    return (np.reshape(res.first_order, shape), np.reshape(res.total_order, shape))


@dataclass(frozen=True)
class Indices:
    """Indices of one metric: arrays over the d parameters."""

    S1: np.ndarray
    S1_conf: np.ndarray
    ST: np.ndarray
    ST_conf: np.ndarray


def sobol_from_sample(X, y, *, integer_levels: Mapping[int, int] | None = None,
                      seed: int = 0, n_point: int = N_POINT, n_real: int = N_REAL,
                      n_realisations: int = N_REALISATIONS,
                      gp: GaussianProcess | None = None) -> Indices:
    """First-order and total Sobol indices of ``y`` (k values) on the sample ``X``
    (k × d, normalised to [0, 1]), via a GP surrogate (see the module docstring).
    ``integer_levels``: dimension → number of equally spaced levels."""
    with one_blas_thread():
        return _sobol_from_sample(np.asarray(X, dtype=float), y, integer_levels, seed,
                                  n_point, n_real, n_realisations, gp)


def _sobol_from_sample(X, y, integer_levels, seed, n_point, n_real, n_realisations, gp):
    d = X.shape[1]
    gp = gp if gp is not None else GaussianProcess.fit(X, y, seed=seed)
    A, B, AB = saltelli_points(d, n_point, integer_levels=integer_levels, seed=seed)
    pts = np.vstack([A, B, AB.reshape(-1, d)])
    f = gp.predict(pts)
    n = len(A)
    S1, ST = _indices(f[None, :n], f[None, n:2 * n], f[2 * n:].reshape(d, 1, n))
    A, B, AB = saltelli_points(d, n_real, integer_levels=integer_levels, seed=seed + 1)
    pts = np.vstack([A, B, AB.reshape(-1, d)])
    F = gp.sample(pts, n_realisations, np.random.default_rng(seed))  # (R, N)
    n = len(A)
    fAB = F[:, 2 * n:].reshape(n_realisations, d, n).transpose(1, 0, 2)
    s1, st = _indices(F[:, :n], F[:, n:2 * n], fAB)
    return Indices(S1[0], 1.96 * np.nanstd(s1, axis=0), ST[0], 1.96 * np.nanstd(st, axis=0))


def min_rows(d: int) -> int:
    """Fewest successful runs for which indices are computed: 5 per parameter, ≥ 10."""
    return max(10, 5 * d)


def _integer_levels(frame: pd.DataFrame, params: Sequence[str]) -> dict[int, int]:
    out = {}
    for j, p in enumerate(params):
        if p in PARAMS and PARAMS[p].integer:
            v = frame[p].astype(float)
            out[j] = int(round(v.max() - v.min())) + 1
    return out


def normalise(frame: pd.DataFrame, params: Sequence[str]) -> np.ndarray:
    """The parameter columns mapped to [0, 1] by their range in ``frame``."""
    X = frame[list(params)].to_numpy(dtype=float)
    lo, hi = X.min(axis=0), X.max(axis=0)
    return (X - lo) / np.where(hi > lo, hi - lo, 1.0)


def sensitivity_table(runs: pd.DataFrame, parameters: Sequence[str],
                      metrics: Sequence[str] = DEFAULT_METRICS, *,
                      group_by: Sequence[str] = (), seed: int = 0) -> pd.DataFrame:
    """Sobol indices of each metric w.r.t. each sampled parameter from successful
    ``runs`` (one row per run, parameter and metric columns); one block of rows per
    combination of the ``group_by`` columns (the grid axes crossed with the sample),
    which lead the columns. Parameters that do not vary are left out."""
    group_by = list(group_by)
    rows = []
    groups = runs.groupby(group_by, sort=True, dropna=False) if group_by else [((), runs)]
    for gkey, g in groups:
        gvals = dict(zip(group_by, gkey if isinstance(gkey, tuple) else (gkey,),
                         strict=True))
        params = [p for p in parameters if p in g and g[p].nunique() > 1]
        if not params:
            continue
        for m in metrics:
            if m not in g:
                continue
            sub = g[np.isfinite(g[m].to_numpy(dtype=float))]
            if len(sub) < min_rows(len(params)) or sub[m].nunique() < 2:
                continue
            X = normalise(sub, params)
            ind = sobol_from_sample(X, sub[m].to_numpy(dtype=float), seed=seed,
                                    integer_levels=_integer_levels(sub, params))
            for j, p in enumerate(params):
                rows.append({**gvals, "metric": m, "parameter": p,
                             "S1": float(ind.S1[j]), "S1_conf": float(ind.S1_conf[j]),
                             "ST": float(ind.ST[j]), "ST_conf": float(ind.ST_conf[j])})
    return pd.DataFrame(rows, columns=[*group_by, *COLUMNS])


# ------------------------------------------------------------------ grid variance shares

def grid_shares(values: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """First-order and total variance shares of each axis of a full-factorial grid of
    results (an array with one dimension per axis, NaN where no successful run): the
    exact ANOVA over equally weighted levels. S1_i = Var(E[Y|x_i])/Var(Y); ST_i =
    1 − Var(E[Y|x_~i])/Var(Y), None when a cell is missing (then S1 uses the means of
    the cells present)."""
    Y = np.asarray(values, dtype=float)
    k = Y.ndim
    complete = bool(np.isfinite(Y).all())
    var = float(np.nanvar(Y))
    if var <= 0 or not np.isfinite(var):
        return np.full(k, np.nan), (np.full(k, np.nan) if complete else None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = float(np.nanmean(Y))
        s1 = np.empty(k)
        for i in range(k):
            others = tuple(j for j in range(k) if j != i)
            me = np.nanmean(Y, axis=others) if others else Y
            # weight each level by its number of cells present (equal on a full grid)
            w = np.isfinite(Y).sum(axis=others) if others else np.isfinite(Y).astype(float)
            ok = w > 0
            s1[i] = float(np.sum(w[ok] * (me[ok] - mean) ** 2) / w[ok].sum()) / var
    if not complete:
        return s1, None
    st = np.array([1.0 - float(np.var(Y.mean(axis=i))) / var for i in range(k)])
    return s1, st


def variance_shares_table(runs: pd.DataFrame, coords: Mapping[str, tuple[int, ...]],
                          axes: Sequence[str], shape: Sequence[int],
                          metrics: Sequence[str] = DEFAULT_METRICS) -> pd.DataFrame:
    """Grid variance shares of each metric: ``runs`` are successful rows with a ``key``;
    ``coords`` maps key → the level index on each of ``axes`` (``shape`` levels)."""
    rows = []
    idx = [coords.get(k) for k in runs.key]
    have = np.array([c is not None for c in idx], dtype=bool)
    runs = runs[have]
    idx = np.array([c for c in idx if c is not None], dtype=int).reshape(-1, len(axes))
    for m in metrics:
        if m not in runs:
            continue
        Y = np.full(tuple(shape), np.nan)
        Y[tuple(idx.T)] = runs[m].to_numpy(dtype=float)
        if np.isfinite(Y).sum() < 2 or np.nanvar(Y) <= 0:
            continue
        s1, st = grid_shares(Y)
        for j, a in enumerate(axes):
            rows.append({"metric": m, "parameter": a, "S1": float(s1[j]), "S1_conf": None,
                         "ST": None if st is None else float(st[j]), "ST_conf": None})
        # the remainder 1 − Σ S1 is an interaction share only on a complete grid (an
        # ANOVA); with failed cells the S1 are means over the cells present and their
        # sum may exceed 1: not defined there
        rows.append({"metric": m, "parameter": "interactions",
                     "S1": float(1.0 - s1.sum()) if st is not None else None,
                     "S1_conf": None, "ST": None, "ST_conf": None})
    return pd.DataFrame(rows, columns=list(COLUMNS))


# ------------------------------------------------------------------ figure

def _metric_label(m: str) -> str:
    return dict(KEY_RESULTS).get(m, m)


def _short(p: str) -> str:
    """A parameter's symbol for tick labels (L, r_n, m, N), else its name without unit."""
    return PARAMS[p].symbol if p in PARAMS and PARAMS[p].symbol else axis_name(p)


def _err(t: pd.DataFrame, col: str):
    e = pd.to_numeric(t[col], errors="coerce").to_numpy(dtype=float)
    return None if np.all(np.isnan(e)) else np.nan_to_num(e)


def fig_indices(table: pd.DataFrame, title: str | None = None, *, total: bool = True):
    """One panel per metric: S1 (filled) and ST (hatched) per parameter, with the 95 %
    intervals as error bars."""
    metrics = list(dict.fromkeys(table.metric))
    ncol = min(4, max(1, len(metrics)))
    nrow = math.ceil(len(metrics) / ncol)
    params = list(dict.fromkeys(table.parameter))
    fig, axs = plt.subplots(nrow, ncol, figsize=(FULL_WIDTH_IN, 0.6 + 2.3 * nrow),
                            squeeze=False, sharey=True)
    x = np.arange(len(params))
    w = 0.38 if total else 0.7
    labels = [_short(p) for p in params]
    rotate = max(len(lb) for lb in labels) * len(params) > 18
    for ax, m in zip(axs.flat, metrics, strict=False):
        t = table[table.metric == m].set_index("parameter").reindex(params)
        s1 = pd.to_numeric(t.S1, errors="coerce").to_numpy(dtype=float)
        ax.bar(x - (w / 2 if total else 0), s1, w, yerr=_err(t, "S1_conf"), color="#0072B2",
               label="S1 (alone)", capsize=2, error_kw={"linewidth": 0.8})
        if total:
            st = pd.to_numeric(t.ST, errors="coerce").to_numpy(dtype=float)
            ax.bar(x + w / 2, st, w, yerr=_err(t, "ST_conf"), color="#E69F00", hatch="//",
                   edgecolor="white", label="ST (with interactions)", capsize=2,
                   error_kw={"linewidth": 0.8})
        ax.set_title(_metric_label(m), fontsize=9)
        ax.set_xticks(x, labels, rotation=30 if rotate else 0,
                      ha="right" if rotate else "center", fontsize=8)
        ax.set_ylim(0, 1.15)
        ax.tick_params(axis="y", labelsize=8)
    for ax in list(axs.flat)[len(metrics):]:
        ax.set_visible(False)
    for r in range(nrow):
        axs[r, 0].set_ylabel("share of variance", fontsize=9)
    handles, names = axs.flat[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside upper center", ncol=2, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


# ------------------------------------------------------------------ report section

def _swept(study, exclude=()) -> list[str]:
    return [a for a, v in study.axes.items() if len(v) >= 2 and a not in exclude]


def _job_value(job, axis):
    from ..study import job_axis_values

    if axis in job.axes:
        return job_axis_values(job)[axis]
    return job.params.get(axis)


def grid_coords(study, axes: Sequence[str]) -> tuple[dict[str, tuple[int, ...]], list[int]]:
    """Key → level index on each axis, and the number of levels of each axis, from the
    study's jobs (levels in order of first appearance)."""
    levels: list[dict] = [{} for _ in axes]
    coords = {}
    for job in study.jobs:
        c = []
        for lv, a in zip(levels, axes, strict=True):
            v = _job_value(job, a)
            c.append(lv.setdefault(v, len(lv)))
        coords[job.key] = tuple(c)
    return coords, [len(lv) for lv in levels]


def _sampled(study) -> tuple[str, ...]:
    """The sampled parameters of a study with a space-filling ``[design]``, else ()."""
    return tuple(study.sampled)


def _metrics(frame: pd.DataFrame) -> list[str]:
    return [m for m in DEFAULT_METRICS if m in frame
            and pd.to_numeric(frame[m], errors="coerce").nunique() > 1]


def _cols(group_by: Sequence[str], conf: bool):
    from .tables import Col

    cols = [Col(g, axis_label(g), axis_label(g), None) for g in group_by]
    cols += [Col("metric", "result", "result", None), Col("parameter", "parameter",
                                                          "parameter", None)]
    for c in ("S1", "ST"):
        cols.append(Col(c, c, c, 3))
        if conf:
            cols.append(Col(f"{c}_conf", f"± ({c}, 95 %)", f"$\\pm$ ({c}, 95\\%)", 3))
    return tuple(cols)


def _summary(table: pd.DataFrame) -> str:
    """One sentence per metric: the dominant parameter and those that can be fixed."""
    out = []
    for m, g in table.groupby("metric", sort=False):
        st = pd.to_numeric(g.ST, errors="coerce")
        key = st if st.notna().any() else g.S1
        top = g.parameter.iloc[int(np.nanargmax(key.to_numpy(dtype=float)))]
        small = [axis_name(p) for p, v in zip(g.parameter, st, strict=True)
                 if p != "interactions" and np.isfinite(v) and v < 0.05]
        out.append(f"{_metric_label(m).split(' (')[0]}: mostly {axis_name(top)}"
                   + (f"; {', '.join(small)} barely matter{'s' if len(small) == 1 else ''}"
                      " (ST < 0.05)" if small else ""))
    return "; ".join(out) + "."


#: A 95 % half-width below this is shown as "n/a": the surrogate's posterior spread is
#: nil there (it interpolates the runs), which says nothing of the sample's own
#: uncertainty, so no confidence is claimed ("± 0.000" would claim one).
CONF_NA_BELOW = 5e-4


def conf_display(conf: pd.Series) -> pd.Series:
    """95 % half-widths as shown: the value, or "n/a" where it is below
    :data:`CONF_NA_BELOW` (not estimable from the surrogate) or missing."""
    v = pd.to_numeric(conf, errors="coerce")
    return pd.Series([x if np.isfinite(x) and x >= CONF_NA_BELOW else "n/a"
                      for x in v.to_numpy(dtype=float)], index=conf.index, dtype=object)


def _display(table: pd.DataFrame, cols) -> pd.DataFrame:
    """Display strings: labels for results and parameters, |S| < 0.0005 shown as 0, a
    half-width too small to be estimated as "n/a" (:func:`conf_display`)."""
    from .tables import display

    t = table.copy()
    for c in ("S1", "ST"):
        v = pd.to_numeric(t[c], errors="coerce")
        t[c] = v.where(~(v.abs() < 5e-4), 0.0)
    for c in ("S1_conf", "ST_conf"):
        t[c] = conf_display(t[c])
    t["metric"] = [_metric_label(m) for m in t.metric]
    t["parameter"] = [axis_label(p) for p in t.parameter]
    return display(t, cols)


def _sobol_section(b, sampled: tuple[str, ...]) -> None:
    """Sobol indices of each result over a sampled study's box (at each level of its
    swept grid axes), with the table and the figure of the first grid point."""
    from .document import Heading, Para
    from .style import style

    d = b.data
    study = d.study
    group_by = _swept(study, exclude=sampled)
    table = sensitivity_table(d.ok, sampled, _metrics(d.ok), group_by=group_by)
    if table.empty:
        return
    b.add(Heading(2, "Which parameters matter"))
    b.add(Para(
        f"First-order (S1: what a parameter explains alone) and total (ST: including "
        f"its interactions) Sobol indices of each result over the sampled box of "
        f"{', '.join(axis_label(p) for p in sampled)}, from the {len(d.ok)} successful "
        f"runs of the {study.design.kind} sample: a Gaussian-process surrogate is fitted "
        "to the runs and its indices computed with a Saltelli design (docs/analysis.md)."
        " ± is the half-width of a 95 % interval over realisations of the surrogate's "
        "posterior; n/a where that posterior is too narrow to give one (the surrogate "
        "interpolates the runs: the interval would say nothing of the sample's own "
        "uncertainty). ST ≈ 0: the parameter can be fixed; ST − S1: interactions."
        + (f" Computed at each level of {', '.join(axis_label(g) for g in group_by)}."
           if group_by else "") + " " + _summary(table)))
    b.table(table, _cols(group_by, True), INDICES_FILE,
            "Sobol indices of each result with respect to each sampled parameter",
            display=_display(table, _cols(group_by, True)))
    first = table
    if group_by:
        k0 = table[group_by].iloc[0]
        first = table[(table[group_by] == k0).all(axis=1)]
    with style():
        b.figure(fig_indices(first), "sensitivity_indices",
                 "S1 (filled) and ST (hatched) per sampled parameter, with 95 % "
                 "intervals" + (" at " + ", ".join(f"{axis_label(g)} = {k0[g]:g}"
                                                  for g in group_by) if group_by else "")
                 + ".")


def _shares_section(b) -> None:
    """Variance shares of each result over a grid with at least two swept axes."""
    from .document import Heading, Para
    from .style import style

    d = b.data
    axes = _swept(d.study)
    if len(axes) < 2:
        return
    coords, shape = grid_coords(d.study, axes)
    table = variance_shares_table(d.ok, coords, axes, shape, _metrics(d.ok))
    if table.empty:
        return
    b.add(Heading(2, "Which parameters matter"))
    b.add(Para(
        "Share of each result's variance over the grid explained by each swept axis alone "
        "(S1 = Var(E[Y | axis]) / Var(Y), the variance of its main effect), its total share "
        "with interactions (ST = 1 − Var(E[Y | other axes]) / Var(Y)) and the interaction "
        "remainder 1 − Σ S1: an exact ANOVA over the grid's levels, each equally weighted "
        "(docs/analysis.md). Where some runs failed the grid is incomplete: S1 is then "
        "over the cells present, and ST and the interaction remainder are not defined "
        "(left empty, not drawn). " + _summary(table)))
    cols = _cols((), True)  # the CSV keeps the six columns; the display drops the empty ±
    b.table(table, cols, SHARES_FILE,
            "Variance shares of each result over the grid's swept axes",
            display=_display(table, _cols((), False)))
    total = bool(table.ST.notna().any())
    with style():
        b.figure(fig_indices(table[table.parameter != "interactions"], total=total),
                 "variance_shares",
                 "Variance share of each swept axis alone (S1, filled)"
                 + (" and with its interactions (ST, hatched)" if total else
                    "; ST is not drawn: some runs failed, so it is not defined")
                 + " for each result.")


def which_parameters_matter(b) -> None:
    """The report's "Which parameters matter" section (``b``: the report builder):
    Sobol indices for a sampled study, variance shares for a grid with ≥ 2 swept axes."""
    sampled = _sampled(b.data.study)
    if sampled:
        _sobol_section(b, sampled)
    else:
        _shares_section(b)
