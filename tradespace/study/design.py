"""Sampled designs: the ``[design]`` section of a study file.

::

    [design]
    kind = "sobol"      # "sobol" | "lhs" | "random" | "grid"
    n = 64              # sampled designs
    seed = 11
    [design.bounds]
    arm_length_m = [3.5, 5.5]
    nose_radius_m = [0.3, 0.8]
    n_arms = [6, 12]    # integer parameters sample integers

The sample is drawn in the unit cube [0, 1)^d (one dimension per bounded parameter, in
the registry's order) and mapped to the bounds: a float parameter linearly, an integer
parameter to ``lo + floor(u (hi - lo + 1))`` (every integer in [lo, hi] equally likely).
Values are rounded to :data:`SAMPLE_DIGITS` significant digits (readable labels; the
key is computed from the rounded values).

- ``sobol``: a scrambled Sobol' sequence (:class:`scipy.stats.qmc.Sobol`, seeded). The
  first ``n`` points of the sequence are taken (drawn as the next power of two and cut,
  so scipy's balance warning does not apply): raising ``n`` keeps the earlier designs.
  Powers of two (16, 32, 64, …) are best balanced.
- ``random``: uniform points from :func:`numpy.random.default_rng` (seed); raising ``n``
  keeps the earlier designs.
- ``lhs``: a Latin hypercube (:class:`scipy.stats.qmc.LatinHypercube`, seeded). A Latin
  hypercube of another size is another design: raising ``n`` draws all points anew
  (the earlier results stay in the store, as rows outside the study). To grow an LHS
  study keep ``n`` and use ``tradespace refine``, or use ``sobol``.
- ``grid``: a full factorial over the bounds with ``k`` levels per parameter, ``n = k^d``
  (e.g. 64 = 4^3 for three parameters); it expands into ordinary ``[grid]`` axes, so its
  jobs and keys equal those of the same ``[grid]`` written by hand.

The samples depend only on the file and on scipy's / numpy's generators for the seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .parameters import PARAMS

#: Kinds of sampled design.
KINDS = ("sobol", "lhs", "random", "grid")
#: Keys of the ``[design]`` table.
DESIGN_KEYS = ("kind", "n", "seed", "bounds")
#: Significant digits kept of each sampled float value.
SAMPLE_DIGITS = 6
#: At most this many sampled designs (``n``): each is a solve, and drawing, keying
#: and checking every design is what ``status`` and ``run --dry-run`` cost.
MAX_SAMPLES = 10_000


@dataclass(frozen=True)
class Design:
    """A validated ``[design]`` table and its samples.

    names : the sampled parameters, in registry order.
    bounds : (lo, hi) of each, same order.
    values : one tuple of parameter values per design (base samples first, then any
        designs added by ``tradespace refine``).
    origins : where each design came from: the kind ("sobol", …) or "refine-0001", ….
    """

    kind: str
    n: int
    seed: int
    names: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    values: tuple[tuple, ...]
    origins: tuple[str, ...]

    @property
    def n_designs(self) -> int:
        return len(self.values)

    def unit(self, values: tuple) -> tuple[float, ...]:
        """A design's values scaled to [0, 1] by the bounds."""
        return tuple(to_unit(v, lo, hi) for v, (lo, hi) in zip(values, self.bounds,
                                                              strict=True))

    def unit_matrix(self) -> np.ndarray:
        """Every design scaled to [0, 1] (n_designs × d)."""
        if not self.values:
            return np.zeros((0, len(self.names)))
        x = np.asarray(self.values, dtype=float)
        lo = np.array([b[0] for b in self.bounds])
        hi = np.array([b[1] for b in self.bounds])
        return (x - lo) / (hi - lo)

    def with_added(self, rows: list[tuple], origin: str) -> Design:
        return Design(self.kind, self.n, self.seed, self.names, self.bounds,
                      self.values + tuple(rows), self.origins + (origin,) * len(rows))

    def integer_dims(self) -> dict[int, int]:
        """Integer parameters: their dimension → number of integer levels in the bounds
        (as :func:`tradespace.pipeline.refine.propose` takes them)."""
        return {i: int(round(hi - lo)) + 1
                for i, (n, (lo, hi)) in enumerate(zip(self.names, self.bounds, strict=True))
                if PARAMS[n].integer}


def to_unit(v, lo, hi) -> float:
    return (float(v) - lo) / (hi - lo)


def round_value(name: str, v: float):
    """A sampled value as stored: an int for integer parameters, else rounded."""
    p = PARAMS[name]
    if p.integer:
        return int(v)
    return float(f"{float(v):.{SAMPLE_DIGITS}g}")


def from_unit(name: str, u: float, lo, hi):
    """The parameter value at unit coordinate ``u`` in [0, 1] (inverse of
    :func:`to_unit` for floats; integers: ``lo + floor(u (hi - lo + 1))``, clipped)."""
    u = min(max(float(u), 0.0), 1.0)
    if PARAMS[name].integer:
        return int(min(hi, lo + math.floor(u * (hi - lo + 1))))
    return round_value(name, lo + u * (hi - lo))


def unit_sample(kind: str, n: int, d: int, seed: int) -> np.ndarray:
    """``n`` points in [0, 1)^d (see the module docstring)."""
    from scipy.stats import qmc

    if kind == "sobol":
        m = max(0, math.ceil(math.log2(n))) if n > 1 else 0
        return qmc.Sobol(d, scramble=True, seed=seed).random_base2(m)[:n]
    if kind == "lhs":
        return qmc.LatinHypercube(d, seed=seed).random(n)
    if kind == "random":
        return np.random.default_rng(seed).random((n, d))
    raise ValueError(f"no unit sample for kind {kind!r}")


def sample_values(kind: str, n: int, seed: int, names, bounds) -> list[tuple]:
    """The ``n`` designs (parameter values) of a sampled design."""
    u = unit_sample(kind, n, len(names), seed)
    return [tuple(from_unit(nm, x, lo, hi) for nm, x, (lo, hi) in zip(names, row, bounds,
                                                                      strict=True))
            for row in u]


def grid_levels(name: str, lo, hi, k: int) -> list[Any]:
    """``k`` evenly spaced levels over [lo, hi] (integers: rounded, duplicates kept
    out by the caller's check)."""
    if k == 1:
        raw = [lo]
    else:
        raw = [lo + (hi - lo) * i / (k - 1) for i in range(k)]
    if PARAMS[name].integer:
        return [int(round(v)) for v in raw]
    return [float(v) for v in raw]


def grid_k(n: int, d: int) -> int | None:
    """The levels per parameter of a ``grid`` design of ``n = k^d`` points, or None."""
    k = round(n ** (1.0 / d))
    for c in (k - 1, k, k + 1):
        if c >= 1 and c ** d == n:
            return c
    return None
