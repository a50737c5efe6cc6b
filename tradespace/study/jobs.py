"""Jobs of a study: keys, the expanded grid crossed with sampled designs, and the grid
neighbours a warm start may come from (:class:`GridNeighbours`).

Each job has a stable key (:func:`job_key`): the first 16 hex digits of the SHA-256
of the canonical JSON of its problem parameters and :data:`MODEL_VERSION`. The
effort limits ``max_iter`` and ``max_wall_s`` are not part of the key, so raising
them and running ``--retry-failed`` re-runs only the failures.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

from ..model.atmosphere import MSIS_KEYS
from .design import Design, round_value
from .parameters import PARAMS, job_params, key_params

#: Version of the physical model and solver formulation. Part of every job key: bump it
#: when a change to the physics or the solver changes results, so that stored results
#: of the old model are not mistaken for current ones (they stay in the store, as rows
#: whose keys are no longer in the study).
MODEL_VERSION = "1"

#: Number of hex digits of a job key (64 bits: collisions are negligible below 10^8 jobs).
KEY_LENGTH = 16

#: Keys of the optional ``[report]`` table: how ``tradespace report`` presents the study
#: (not job parameters: they change no key). ``compare = "paper"`` adds the paper's
#: framing (Fig. 2–4 headings, Table 3, the comparison with Brown & Chou and the measured
#: modelling sensitivities); the default "none" reports the study on its own axes.
REPORT_KEYS = {"compare": ("none", "paper")}

#: The parameters that apply only with ``atmosphere = "nrlmsis"``: in a job of another
#: atmosphere they are unset (:func:`applicable_params`), so they do not enter its key.
MSIS_ONLY = tuple(MSIS_KEYS)

#: Axes along which a neighbour's solution cannot seed a warm start, because the NLP's
#: dimensions differ (number of arm controls, number of intervals).
WARM_INCOMPATIBLE_AXES = frozenset({"n_arms", "n_intervals"})


# ---------------------------------------------------------------- keys

def canonical_json(obj) -> str:
    """``obj`` as JSON with sorted keys and no spaces (NaN refused): the text keys and
    hashes are computed from."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def job_key(params: dict[str, Any], model_version: str = MODEL_VERSION) -> str:
    """Stable key of a job: sha256 of the canonical problem parameters + model version."""
    text = canonical_json({"model_version": model_version, "params": key_params(params)})
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_LENGTH]


# ---------------------------------------------------------------- study and jobs

@dataclass(frozen=True, eq=False)
class Job:
    """One solve: its key, position in the grid and canonical solver parameters."""

    key: str
    index: int
    coords: tuple[int, ...]
    params: dict[str, Any]
    axes: tuple[str, ...] = ()
    #: where the job's design came from: "grid", the ``[design]`` kind ("sobol", …)
    #: or the refinement round ("refine-0001", …)
    origin: str = "grid"

    def label(self) -> str:
        """The job's axis values, e.g. ``delta_i_target_deg=5 n_arms=8``."""
        vals = job_axis_values(self)
        return " ".join(f"{a}={format_value(v)}" for a, v in vals.items()) or "(single job)"


def job_axis_values(job: Job) -> dict[str, Any]:
    out = {}
    for a in job.axes:
        p = PARAMS[a]
        if p.kind == "band":
            lo_col, hi_col = p.columns
            lo = job.params[lo_col]
            out[a] = None if lo is None else (lo, job.params[hi_col])
        else:
            out[a] = job.params[a]
    return out


def format_value(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, tuple):
        return "[" + ",".join(format_value(x) for x in v) + "]"
    if v is None:
        return "none"
    return str(v)


@dataclass(frozen=True, eq=False)
class Study:
    """A validated study: fixed values, grid axes (each axis sorted) and optionally a
    sampled design (:mod:`tradespace.study.design`).

    ``axes`` are the study's swept parameters, as the reports see them: the grid axes
    and, for a sampled study, each sampled parameter with its distinct sampled values
    (sorted). The job structure is ``grid_axes`` (the ``[grid]`` axes only) crossed with
    the designs: job ``index = design * (grid size) + grid index``, so a grown design
    appends jobs. Without a design ``grid_axes`` equals ``axes``.
    """

    name: str
    fixed: dict[str, Any]
    axes: dict[str, tuple]
    description: str = ""
    source: str = "<study>"
    model_version: str = MODEL_VERSION
    #: the ``[report]`` table (see :data:`REPORT_KEYS`), with defaults filled in
    report: dict = field(default_factory=lambda: {k: v[0] for k, v in REPORT_KEYS.items()})
    #: SHA-256 (hex) of the study file's bytes (of the canonical JSON of the parsed table
    #: when built from a string or dict); recorded as ``runs.study_hash``
    source_hash: str = ""
    #: the sampled design (None: a grid study)
    design: Design | None = None
    #: the ``[grid]`` axes when the study has a design (None: the same as ``axes``)
    grid_axes: dict[str, tuple] | None = None
    #: the Monte Carlo settings (``[dispersions]``, ``[guidance]``; None: no samples), a
    #: :class:`tradespace.study.montecarlo.MonteCarlo`
    montecarlo: Any = None

    @property
    def grid(self) -> dict[str, tuple]:
        """The full-factorial axes (crossed with the designs of a sampled study)."""
        return self.axes if self.grid_axes is None else self.grid_axes

    @property
    def dims(self) -> tuple[str, ...]:
        """Names of the coordinates of a job: ``DESIGN_DIM`` (the design index) first
        for a sampled study, then the grid axes."""
        return ((DESIGN_DIM,) if self.design is not None else ()) + tuple(self.grid)

    @property
    def sampled(self) -> tuple[str, ...]:
        return self.design.names if self.design is not None else ()

    @cached_property
    def jobs(self) -> tuple[Job, ...]:
        """All jobs, in grid order (the last axis varies fastest). Holds every job in
        memory: for small studies and reports; :meth:`iter_jobs` is the lazy form."""
        return expand_grid(self)

    @property
    def n_jobs(self) -> int:
        """Number of distinct jobs (grid points that pose the same problem count once)."""
        return self.grid_size if self._collapsed is None else len(self._collapsed[0])

    @property
    def grid_size(self) -> int:
        """Number of grid points (designs × grid axes): :attr:`n_jobs` or more."""
        return math.prod(self.shape)

    @cached_property
    def _collapsed(self) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
        """None when every grid point is its own job; else, when NRLMSIS inputs are
        crossed with an ``atmosphere`` axis (so the grid points of another atmosphere
        that differ only in them pose one problem), the grid indices of the distinct
        jobs (first occurrences, grid order) and the job index of every grid point."""
        if "atmosphere" not in self.grid or not any(k in self.grid for k in MSIS_ONLY):
            return None
        first: dict[str, int] = {}
        kept, of_grid = [], []
        ranges = [range(n) for n in self.shape]
        for g, coords in enumerate(itertools.product(*ranges)):
            key = _make_job(self, g, coords).key
            if key not in first:
                first[key] = len(kept)
                kept.append(g)
            of_grid.append(first[key])
        return tuple(kept), tuple(of_grid)

    def grid_index(self, index: int) -> int:
        """Grid index of the job at ``index`` (the same unless grid points collapse)."""
        return index if self._collapsed is None else self._collapsed[0][index]

    def job_of_grid(self, grid_index: int) -> int:
        """Index of the job the grid point ``grid_index`` poses."""
        return grid_index if self._collapsed is None else self._collapsed[1][grid_index]

    def grid_indices(self) -> Sequence[int]:
        """Grid index of every job, in job order."""
        return range(self.grid_size) if self._collapsed is None else self._collapsed[0]

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of values of each coordinate (:attr:`dims`)."""
        grid = tuple(len(v) for v in self.grid.values())
        return ((self.design.n_designs,) if self.design is not None else ()) + grid

    def coords_of(self, index: int) -> tuple[int, ...]:
        """Coordinates (:attr:`dims`) of the job at ``index`` (the last varies fastest)."""
        index = self.grid_index(index)
        coords = []
        for n in reversed(self.shape):
            index, c = divmod(index, n)
            coords.append(c)
        return tuple(reversed(coords))

    def job_at(self, index: int) -> Job:
        """The job at grid ``index``, built on demand (no expansion of the grid)."""
        if "jobs" in self.__dict__:
            return self.jobs[index]
        if not 0 <= index < self.n_jobs:
            raise IndexError(f"job index {index} outside the grid of {self.n_jobs} jobs")
        return _make_job(self, index, self.coords_of(index))

    def iter_jobs(self) -> Iterator[Job]:
        """Every job in grid order, one at a time (lazy: never all in memory)."""
        if "jobs" in self.__dict__:
            yield from self.jobs
            return
        if self._collapsed is not None:
            for index in range(self.n_jobs):
                yield _make_job(self, index, self.coords_of(index))
            return
        ranges = [range(n) for n in self.shape]
        for index, coords in enumerate(itertools.product(*ranges)):
            yield _make_job(self, index, coords)

    def iter_keys(self) -> Iterator[str]:
        """Every job key in grid order, lazily."""
        for j in self.iter_jobs():
            yield j.key

    @cached_property
    def _base_params(self) -> dict[str, Any]:
        """``job_params`` of the fixed values (axes at their defaults)."""
        return job_params(self.fixed)

    @cached_property
    def by_key(self) -> dict[str, Job]:
        return {j.key: j for j in self.jobs}

    @cached_property
    def max_n_arms(self) -> int:
        if "n_arms" in self.axes:
            return max(self.axes["n_arms"])
        return job_params(self.fixed)["n_arms"]

    def with_designs(self, rows: Sequence[Sequence], origin: str) -> Study:
        """This study with designs added (values of :attr:`sampled`, in order); designs
        already in the study are skipped. Used for the designs ``tradespace refine``
        stored (:func:`tradespace.store.designs.include_refined`)."""
        if self.design is None:
            raise ValueError(f"{self.source}: study {self.name} has no [design]")
        have = set(self.design.values)
        new = []
        for r in rows:
            t = tuple(round_value(n, v) for n, v in zip(self.design.names, r, strict=True))
            if t not in have:
                have.add(t)
                new.append(t)
        if not new:
            return self
        design = self.design.with_added(new, origin)
        return dataclasses.replace(self, design=design,
                                   axes=swept_axes(self.grid, design))


#: The coordinate of a sampled study's design index (:attr:`Study.dims`).
DESIGN_DIM = "@design"


def swept_axes(grid: dict[str, tuple], design: Design | None) -> dict[str, tuple]:
    """Grid axes and sampled parameters (distinct values, sorted), in registry order."""
    if design is None:
        return grid
    cols = dict(zip(design.names, zip(*design.values, strict=True), strict=True)) \
        if design.values else {n: () for n in design.names}
    out = {}
    for n in PARAMS:
        if n in grid:
            out[n] = grid[n]
        elif n in cols:
            out[n] = tuple(sorted(set(cols[n])))
    return out


def _make_job(study: Study, index: int, coords: tuple[int, ...]) -> Job:
    names = tuple(study.grid)
    # job_params(fixed + axis values), without rebuilding the fixed part for every job
    params = dict(study._base_params)
    origin = "grid"
    design = study.design
    if design is not None:
        d, coords_grid = coords[0], coords[1:]
        params.update(zip(design.names, design.values[d], strict=True))
        origin = design.origins[d]
    else:
        coords_grid = coords
    for a, i in zip(names, coords_grid, strict=True):
        v = study.grid[a][i]
        p = PARAMS[a]
        if p.kind == "band":
            lo_col, hi_col = p.columns
            params[lo_col], params[hi_col] = (None, None) if v is None else v
        else:
            params[a] = v
    params = applicable_params(params)
    return Job(job_key(params, study.model_version), index, coords, params,
               tuple(study.axes), origin)


def applicable_params(params: dict[str, Any]) -> dict[str, Any]:
    """``params`` with the NRLMSIS inputs unset unless ``atmosphere`` is "nrlmsis"
    (they do not apply to another atmosphere, so they must not make its key)."""
    if params.get("atmosphere") == "nrlmsis" or all(params.get(k) is None
                                                    for k in MSIS_ONLY):
        return params
    return {**params, **dict.fromkeys(MSIS_ONLY)}


def expand_grid(study: Study) -> tuple[Job, ...]:
    """Every distinct job (combination of axis values and design), with stable keys."""
    jobs = list(study.iter_jobs())
    keys = [j.key for j in jobs]
    if len(set(keys)) != len(keys):  # pragma: no cover - would need a hash collision
        raise RuntimeError(f"{study.source}: two jobs share a key")
    return tuple(jobs)


class GridNeighbours(Mapping):
    """The grid-neighbour graph of a study: key → the keys of the jobs one step away
    along one grid axis, axis by axis in :attr:`Study.dims` order, the step −1 before
    +1. The axes ``exclude_axes`` are left out, and so is a sampled study's design
    coordinate (designs are not ordered: only jobs of the same design are grid
    neighbours).

    Computed on demand from grid indices by stride arithmetic, never stored: the cost
    does not grow with the study. ``keys`` (the study's keys in grid order) and
    ``index`` (key → grid index) are listed on first use unless the caller has them.
    """

    def __init__(self, study: Study, exclude_axes=(), *, keys: Sequence[str] | None = None,
                 index: dict[str, int] | None = None):
        self.study = study
        exclude = frozenset(exclude_axes)
        shape = study.shape
        strides, stride = [], 1
        for n in reversed(shape):
            strides.append(stride)
            stride *= n
        strides.reverse()
        #: (stride, length) of each axis a neighbour may differ along
        self._steps = [(strides[a], shape[a]) for a, name in enumerate(study.dims)
                       if name not in exclude and name != DESIGN_DIM and shape[a] > 1]
        if keys is not None:
            self.keys = keys
        if index is not None:
            self.index = index

    @cached_property
    def keys(self) -> Sequence[str]:
        """The study's keys in grid order."""
        return list(self.study.iter_keys())

    @cached_property
    def index(self) -> dict[str, int]:
        """Key → grid index."""
        return {k: i for i, k in enumerate(self.keys)}

    def indices(self, index: int) -> list[int]:
        """Indices of the neighbours of the job at ``index``, in graph order (where grid
        points collapse into one job, the jobs of the grid neighbours of its first
        point, itself left out)."""
        g = self.study.grid_index(index)
        out = []
        for stride, n in self._steps:
            c = (g // stride) % n
            if c > 0:
                out.append(g - stride)
            if c < n - 1:
                out.append(g + stride)
        if self.study._collapsed is None:
            return out
        jobs = dict.fromkeys(self.study.job_of_grid(i) for i in out)
        return [j for j in jobs if j != index]

    def __getitem__(self, key: str) -> tuple[str, ...]:
        return tuple(self.keys[i] for i in self.indices(self.index[key]))

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys)

    def __len__(self) -> int:
        return self.study.n_jobs
