"""Where to solve next: the rule behind ``tradespace refine``, and the command's work.

:func:`propose` picks ``n`` new designs in the normalised design box [0, 1]^d where
they are expected to improve the Pareto front of the designs solved so far the most;
:func:`refine_study` reads a sampled study's solved designs from the store, asks
:func:`propose` and stores the picks as the study's next round
(:mod:`tradespace.store.designs`).

The rule (expected hypervolume improvement with a Kriging-believer batch):

1. Objectives (minimised) are scaled to [0, 1] by their range over the solved designs;
   the hypervolume reference point is 1.1 in each (10 % beyond the worst solved value).
2. One Gaussian process per objective (the surrogate of
   :class:`tradespace.study.surrogate.GaussianProcess`: anisotropic Matérn 5/2 plus white
   noise, hyperparameters by maximum marginal likelihood).
3. Candidates (:func:`default_candidates`): ``max(1024, 128·d)`` scrambled Sobol
   points (seeded), a quarter of them again moved onto a face of the box, and the
   box's corners; or the caller's. Integer dimensions are rounded to their levels; candidates equal to a solved design
   (or to each other) are dropped.
4. For two objectives, the expected hypervolume improvement (EHVI) of each candidate
   in closed form: for the front sorted by the first objective, the region a new point
   y could add splits into vertical strips [l_j, h_j) × (−∞, u_j), and
   HVI(y) = Σ_j (h_j − max(l_j, y1))⁺ (u_j − y2)⁺; with independent Gaussian
   predictions both factors have closed-form expectations (E(a − Y)⁺ = (a − μ)Φ(z) +
   σφ(z), z = (a − μ)/σ), so EHVI = Σ_j [g(h_j) − g(l_j)]₁ g(u_j)₂. For m ≠ 2, the
   improvement is averaged over 256 common posterior draws (Monte Carlo), each with
   the exact :func:`hypervolume`.
5. The best candidate is taken; it is added to the surrogates with its predicted mean
   as if solved (the "Kriging believer": its predictive spread collapses, so the next
   pick goes elsewhere) and to the front; repeat until ``n`` are picked. When no
   candidate improves (EHVI ≈ 0 everywhere, e.g. a converged front), the rest are
   filled by the candidate farthest from every solved and picked design (maximin).

Deterministic for a given seed (Sobol scrambling, GP restarts).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import pyarrow as pa
from scipy.stats import norm, qmc

from ..store import Store
from ..store.designs import include_refined, read_refined, refine_origin, write_refined
from ..store.schema import RUNS_COLUMNS
from ..study.design import from_unit
from ..study.surrogate import GaussianProcess, one_blas_thread

#: Hypervolume reference point in objectives scaled to [0, 1] by the solved range.
REF_SCALED = 1.1
_MC_DRAWS = 256
_EHVI_TINY = 1e-12


# ------------------------------------------------------------------ hypervolume

def non_dominated_mask(Y: np.ndarray) -> np.ndarray:
    """Rows of ``Y`` (k × m, minimised) that no other row dominates (duplicates: the
    first is kept)."""
    Y = np.asarray(Y, dtype=float)
    keep = np.ones(len(Y), dtype=bool)
    for i in range(len(Y)):
        if not keep[i]:
            continue
        dom = np.all(Y <= Y[i], axis=1) & np.any(Y < Y[i], axis=1)
        same = np.all(Y == Y[i], axis=1)
        same[: i + 1] = False
        if dom.any():
            keep[i] = False
        keep[same] = False
    return keep


def _front_2d(Y: np.ndarray, ref) -> np.ndarray:
    """The non-dominated points strictly inside the reference box, by increasing f1."""
    Y = np.asarray(Y, dtype=float).reshape(-1, 2)
    Y = Y[np.all(Y < np.asarray(ref, dtype=float), axis=1)]
    if not len(Y):
        return Y
    Y = Y[non_dominated_mask(Y)]
    return Y[np.argsort(Y[:, 0], kind="stable")]


def hypervolume_2d(Y, ref) -> float:
    """Exact hypervolume (area) dominated by the points ``Y`` (k × 2, minimised) and
    bounded by the reference point ``ref``; points not better than ``ref`` in both
    objectives add nothing."""
    P = _front_2d(Y, ref)
    if not len(P):
        return 0.0
    r1, r2 = float(ref[0]), float(ref[1])
    right = np.append(P[1:, 0], r1)
    return float(np.sum((right - P[:, 0]) * (r2 - P[:, 1])))


def hypervolume(Y, ref) -> float:
    """Exact hypervolume for any number of objectives (slicing along the last one;
    fine for the small fronts of a trade study)."""
    Y = np.asarray(Y, dtype=float)
    ref = np.asarray(ref, dtype=float)
    if Y.ndim == 1:
        Y = Y[None]
    Y = Y[np.all(Y < ref, axis=1)]
    m = len(ref)
    if not len(Y):
        return 0.0
    if m == 1:
        return float(ref[0] - Y[:, 0].min())
    if m == 2:
        return hypervolume_2d(Y, ref)
    Y = Y[non_dominated_mask(Y)]
    Y = Y[np.argsort(Y[:, -1])]
    total = 0.0
    for i in range(len(Y)):
        top = Y[i + 1, -1] if i + 1 < len(Y) else ref[-1]
        total += (top - Y[i, -1]) * hypervolume(Y[: i + 1, :-1], ref[:-1])
    return float(total)


# ------------------------------------------------------------------ EHVI

def _g(a, mu, sd):
    """E[(a − Y)⁺] for Y ~ N(mu, sd²) (a may be ±inf)."""
    a = np.asarray(a, dtype=float)
    sd = np.maximum(sd, 1e-300)
    with np.errstate(invalid="ignore"):
        z = (a - mu) / sd
        out = (a - mu) * norm.cdf(z) + sd * norm.pdf(z)
    out = np.where(np.isneginf(a), 0.0, out)
    return np.where(np.isposinf(a), np.inf, out)


def ehvi_2d(mu: np.ndarray, sd: np.ndarray, front: np.ndarray, ref) -> np.ndarray:
    """Exact expected hypervolume improvement of independent Gaussian predictions
    (``mu``, ``sd``: c × 2) over ``front`` (non-dominated, minimised) w.r.t. ``ref``."""
    P = _front_2d(front, ref)
    r1, r2 = float(ref[0]), float(ref[1])
    lo = np.concatenate([[-np.inf], P[:, 0]])           # strip j: f1 in [lo_j, hi_j)
    hi = np.concatenate([P[:, 0], [r1]])
    up = np.concatenate([[r2], P[:, 1]])                # non-dominated below up_j
    m1, s1 = mu[:, :1], sd[:, :1]
    m2, s2 = mu[:, 1:], sd[:, 1:]
    width = _g(hi[None], m1, s1) - _g(lo[None], m1, s1)
    height = _g(up[None], m2, s2)
    return np.sum(width * height, axis=1)


def _ehvi_mc(mu, sd, front, ref, rng) -> np.ndarray:
    Z = rng.standard_normal((_MC_DRAWS, mu.shape[1]))
    base = hypervolume(front, ref) if len(front) else 0.0
    out = np.empty(len(mu))
    for i in range(len(mu)):
        draws = mu[i] + sd[i] * Z
        out[i] = np.mean([hypervolume(np.vstack([front, y]), ref) - base for y in draws])
    return out


# ------------------------------------------------------------------ propose

def _integer_levels(integer_dims, X: np.ndarray) -> dict[int, np.ndarray]:
    """Dimension → its allowed normalised levels. ``integer_dims``: a mapping (or pairs)
    dimension → number of levels L (levels 0, 1/(L−1), …, 1), or bare dimensions
    (levels: the distinct values of that column of ``X``)."""
    items: Iterable = integer_dims.items() if isinstance(integer_dims, Mapping) else integer_dims
    out = {}
    for it in items:
        if isinstance(it, tuple | list):
            j, L = int(it[0]), int(it[1])
            out[j] = np.linspace(0.0, 1.0, L) if L >= 2 else np.array([0.0])
        else:
            j = int(it)
            out[j] = np.unique(X[:, j])
    return out


def _round(C: np.ndarray, levels: dict[int, np.ndarray]) -> np.ndarray:
    C = C.copy()
    for j, lv in levels.items():
        C[:, j] = lv[np.abs(C[:, j][:, None] - lv[None]).argmin(axis=1)]
    return C


def _distinct_from(C: np.ndarray, X: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Unique rows of ``C`` not within ``tol`` (max-norm) of any row of ``X``."""
    C = np.unique(np.round(C / tol) * tol, axis=0) if len(C) else C
    if len(X) and len(C):
        far = np.ones(len(C), dtype=bool)
        for lo in range(0, len(C), 2048):
            d = np.abs(C[lo:lo + 2048, None, :] - X[None]).max(axis=2)
            far[lo:lo + 2048] = d.min(axis=1) > tol
        C = C[far]
    return C


class TooFewCandidates(ValueError):
    """Fewer distinct new candidate points than designs asked for (``available``)."""

    def __init__(self, available: int, n: int):
        self.available, self.n = available, n
        super().__init__(f"only {available} distinct new candidate points for n = {n}")


def propose(X, Y, n: int, *, integer_dims=(), seed: int = 0, candidates=None) -> np.ndarray:
    """``n`` new points (n × d, in [0, 1]^d) where they most improve the Pareto front.

    ``X`` (k × d): normalised designs that solved; ``Y`` (k × m): their objectives, all
    minimised. ``integer_dims``: see :func:`_integer_levels`. ``candidates`` (c × d):
    the points to choose from (default: a seeded scrambled Sobol set). The rule is in
    the module docstring. Raises :class:`TooFewCandidates` (a ValueError) when fewer
    than ``n`` distinct new candidates exist.
    """
    with one_blas_thread():
        return _propose(X, Y, n, integer_dims, seed, candidates)


def _propose(X, Y, n, integer_dims, seed, candidates) -> np.ndarray:
    X = np.atleast_2d(np.asarray(X, dtype=float))
    Y = np.asarray(Y, dtype=float).reshape(len(X), -1)
    k, d = X.shape
    m = Y.shape[1]
    if n <= 0:
        return np.empty((0, d))
    ok = np.all(np.isfinite(Y), axis=1)
    X, Y = X[ok], Y[ok]
    levels = _integer_levels(integer_dims, X)
    if candidates is None:
        candidates = default_candidates(d, seed)
    C = _round(np.clip(np.asarray(candidates, dtype=float), 0.0, 1.0), levels)
    C = _distinct_from(C, X)
    if len(C) < n:
        raise TooFewCandidates(len(C), n)
    if len(X) < 2:  # no surrogate: space-filling choice
        return _maximin(C, X, n)
    lo, hi = Y.min(axis=0), Y.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    Ys = (Y - lo) / span
    ref = np.full(m, REF_SCALED)
    gps = [GaussianProcess.fit(X, Ys[:, j], seed=seed) for j in range(m)]
    front = Ys[non_dominated_mask(Ys)]
    rng = np.random.default_rng(seed)
    picked: list[np.ndarray] = []
    alive = np.ones(len(C), dtype=bool)
    for _ in range(n):
        preds = [gp.predict(C, return_std=True) for gp in gps]
        mu = np.column_stack([p[0] for p in preds])
        sd = np.column_stack([p[1] for p in preds])
        score = (ehvi_2d(mu, sd, front, ref) if m == 2 else _ehvi_mc(mu, sd, front, ref, rng))
        score = np.where(alive, score, -np.inf)
        i = int(np.argmax(score))
        if not score[i] > _EHVI_TINY:
            rest = _maximin(C[alive], np.vstack([X, *picked]) if picked else X,
                            n - len(picked))
            return np.vstack([*picked, rest]) if picked else rest
        x, y = C[i], mu[i]
        picked.append(x)
        alive[i] = False
        gps = [gp.with_points(x[None], y[j]) for j, gp in enumerate(gps)]
        both = np.vstack([front, y])
        front = both[non_dominated_mask(both)]
    return np.array(picked)


def default_candidates(d: int, seed: int = 0) -> np.ndarray:
    """Candidate points of :func:`propose` on [0, 1]^d: a scrambled Sobol' set of at
    least max(1024, 128 d) points, a quarter of them again with one coordinate moved
    onto a face of the box, and the box's corners (d ≤ 10). The front of a design trade
    often sits on bounds of the design space (e.g. the longest arms and the lightest
    vehicle), where interior space-filling points never reach."""
    base = qmc.Sobol(d, scramble=True, seed=seed).random(
        1 << int(np.ceil(np.log2(max(1024, 128 * d)))))
    rng = np.random.default_rng(seed)
    faces = base[: len(base) // 4].copy()
    faces[np.arange(len(faces)), rng.integers(d, size=len(faces))] = \
        rng.integers(2, size=len(faces)).astype(float)
    parts = [base, faces]
    if d <= 10:
        parts.append(np.array(list(itertools.product((0.0, 1.0), repeat=d))))
    return np.vstack(parts)


def _maximin(C: np.ndarray, X: np.ndarray, n: int) -> np.ndarray:
    """Greedy maximin: each pick is the candidate farthest from the solved and picked."""
    C = C.copy()
    dist = (np.full(len(C), np.inf) if not len(X) else
            np.min(np.linalg.norm(C[:, None] - X[None], axis=2), axis=1))
    out = []
    for _ in range(n):
        i = int(np.argmax(dist))
        out.append(C[i])
        dist = np.minimum(dist, np.linalg.norm(C - C[i], axis=1))
        dist[i] = -np.inf
    return np.array(out)


# ---------------------------------------------------------------- the refine command

#: Objectives ``tradespace refine`` minimises by default (runs columns).
DEFAULT_OBJECTIVES = ("dv_total_mps", "peak_heat_rate_w_cm2")


class RefineError(ValueError):
    """``tradespace refine`` cannot propose designs (nothing solved yet, …)."""


class RefineInputError(RefineError):
    """``tradespace refine`` was given bad input (a study without ``[design]``, objectives
    that are not numeric runs columns, more designs than there are new candidates):
    the message names the option or section and what is allowed."""


def numeric_runs_columns(group: str | None = None) -> list[str]:
    """The runs columns that can be minimised (float or integer), in schema order; of
    one schema group (e.g. "result") if given."""
    return [c.name for c in RUNS_COLUMNS if (group is None or c.group == group)
            and (pa.types.is_floating(c.type) or pa.types.is_integer(c.type))]


def check_objectives(objectives) -> tuple[str, ...]:
    """``objectives`` if each is a numeric runs column (once), else a
    :class:`RefineInputError` naming them and the allowed columns."""
    objectives = tuple(objectives)
    allowed = set(numeric_runs_columns())
    bad = [o for o in objectives if o not in allowed]
    if bad or not objectives or len(set(objectives)) < len(objectives):
        why = (f"{', '.join(bad)} {'is' if len(bad) == 1 else 'are'} not numeric runs "
               "column(s)" if bad else "each objective once")
        raise RefineInputError(
            f"--objectives {','.join(objectives)} is not allowed: {why}; objectives must be "
            f"numeric runs columns, e.g. the results {', '.join(numeric_runs_columns('result'))}"
            " (or a numeric parameter or solver column: docs/database.md)")
    return objectives


def refine_study(study, store, n: int, objectives=DEFAULT_OBJECTIVES, *,
                 rule=None) -> tuple[Any, str | None, int]:
    """Add ``n`` designs to a sampled study: read its ok rows, scale their sampled
    parameters to [0, 1], ask the refinement rule (:func:`propose`) for ``n`` points and
    store them as the next round (``designs/refine-NNNN.json``).

    With grid axes crossed with the designs, a design's objectives are the means over
    its ok grid points. Returns (the study with the new designs, the round's file,
    the number of designs added: ``n`` unless some proposals fell on designs the study
    already has, e.g. when only integer parameters are sampled).
    """
    import datetime as _dt

    store = store if isinstance(store, Store) else Store(store)
    objectives = check_objectives(objectives)
    if study.design is None:
        raise RefineInputError(f"{study.source}: study {study.name} has no [design] "
                               "section: refine adds sampled designs (give [design] with "
                               "kind, n and [design.bounds])")
    study = include_refined(study, store)
    d = study.design
    runs = store.read_runs(study.name) if store.study_dir(study.name).exists() else None
    if runs is None or not len(runs):
        raise RefineError(f"no results of study {study.name} in {store.root}: run "
                          f"`tradespace run {study.source}` first")
    missing = [c for c in (*objectives, *d.names) if c not in runs.columns]
    if missing:
        raise RefineError(f"the stored runs of {study.name} lack the column(s) "
                          f"{', '.join(missing)}: run `tradespace run {study.source}` first")
    keys = set(study.iter_keys())
    ok = runs[(runs.status == "ok") & runs.key.isin(keys)]
    ok = ok.dropna(subset=list(objectives))
    if not len(ok):
        raise RefineError(f"study {study.name} has no successful run with "
                          f"{', '.join(objectives)} in {store.root}")
    per_design = ok.groupby(list(d.names), sort=True)[list(objectives)].mean().reset_index()
    X = np.column_stack([(per_design[c].to_numpy(float) - lo) / (hi - lo)
                         for c, (lo, hi) in zip(d.names, d.bounds, strict=True)])
    Y = per_design[list(objectives)].to_numpy(float)
    rule = propose if rule is None else rule
    round_ = 1 + max((int(r["round"]) for r in read_refined(store, study.name)), default=0)
    try:
        U = np.asarray(rule(X, Y, n, integer_dims=d.integer_dims(), seed=d.seed + round_),
                       dtype=float).reshape(-1, len(d.names))
    except TooFewCandidates as exc:
        if not exc.available:
            raise RefineError(f"no new design of {study.name} is left to propose "
                              "(every candidate point is in the study already)") from None
        raise RefineInputError(f"--n {n} is not allowed: must be in [1, {exc.available}] "
                               f"(the distinct new designs among the candidate points of "
                               f"{study.name}'s [design.bounds])") from None
    have = set(d.values)
    rows = []
    for u in U:
        t = tuple(from_unit(nm, x, lo, hi) for nm, x, (lo, hi) in zip(d.names, u, d.bounds,
                                                                      strict=True))
        if t not in have:
            have.add(t)
            rows.append(t)
    if not rows:
        return study, None, 0
    record = dict(round=round_, study=study.name, parameters=list(d.names),
                  designs=[list(r) for r in rows], objectives=list(objectives),
                  n_requested=n, n_solved_designs=len(per_design),
                  created_at=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))
    path = write_refined(store, study.name, record)
    return study.with_designs(rows, refine_origin(round_)), path, len(rows)
