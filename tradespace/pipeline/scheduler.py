"""Which job runs next, and from which solved design it starts (pure: no I/O).

Every job has a position in normalised parameter space: each grid axis scaled to [0, 1]
by value (numeric axes) or by index (the others), each sampled parameter by its
``[design.bounds]``; distances are L1. Jobs that differ in ``n_arms`` or ``n_intervals``
(:data:`~tradespace.study.WARM_INCOMPATIBLE_AXES`: different NLP sizes) are in different
*compatibility groups* and never seed each other; other differences (mode, objective,
limits) do not stop a warm start.

- A job becomes *ready* when a neighbour solves: a grid neighbour (one step along one
  axis) in a grid study, one of its k nearest designs (a symmetric kNN graph within the
  group, made connected) in a sampled study.
- A ready job starts warm (recorded as ``warm_start_from`` with the distance): in a grid
  from the nearest solved grid neighbour (ties: lowest grid index), in a sampled study
  from the nearest solved design of its group (a k-d tree query).
- When a warm start fails (the solver returned a failed solve), the job is retried
  once from the next nearest solved design of its group (if there is one), then cold;
  a warm start that timed out, crashed or raised is retried cold directly.
- When a worker is idle and no job is ready, a cold job as far as possible from the jobs
  already started (and solved before the run); a cold job that fails while some of its
  neighbours are unresolved is held and retried warm once a neighbour solves.

- Nested problems first: among ready jobs, one with an unresolved grid point whose
  mode is nested in its own (rigid ⊂ free, max_ld ⊂ free, at the same point) waits
  behind the others (:meth:`Scheduler.nested_keys`); the solutions of the solved nested
  points (modes and tighter design limits) go with the job as extra starts.

The cost per job does not grow with the study: readiness and seeds use neighbour lists
and k-d trees over the solved designs (a logarithmic set of static trees, rebuilt as in
a binary counter), the state counts are kept up to date, and the cold pick keeps the
distances of a bounded set of candidates (:data:`COLD_CANDIDATES`; all pending jobs in
a study no larger than that, which is exactly the farthest-point rule).
"""

from __future__ import annotations

import heapq
from collections import Counter, OrderedDict, deque
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..study import WARM_INCOMPATIBLE_AXES, GridNeighbours
from ..study.keytable import KeySet, KeyTable

if TYPE_CHECKING:
    from ..study import Study

PENDING, RUNNING, WAIT_COLD, WAIT_WARM, HELD, DONE_OK, DONE_FAILED = (
    "pending", "running", "wait_cold", "wait_warm", "held", "ok", "failed")
_UNRESOLVED = (PENDING, RUNNING, WAIT_COLD, WAIT_WARM)
#: The states by their code in the scheduler's state array (0: not a job to run).
_STATES = (None, PENDING, RUNNING, WAIT_COLD, WAIT_WARM, HELD, DONE_OK, DONE_FAILED)
_CODE = {st: np.uint8(c) for c, st in enumerate(_STATES) if st is not None}
_UNRESOLVED_CODES = frozenset(int(_CODE[s]) for s in _UNRESOLVED)
#: Warm attempts of a job at most (the nearest solved design, then the next nearest).
MAX_WARM = 2
#: Jobs whose nested grid points are cached (recomputed when evicted).
NESTED_CACHE = 4096

#: At most this many pending jobs are kept as candidates of the farthest-point cold
#: pick (with their distance to the started jobs); refilled when they are all started.
COLD_CANDIDATES = 4096
#: Neighbours per design of a sampled study's readiness graph (before symmetrising).
KNN = 8


@dataclass
class Decision:
    """What to do with a finished attempt: ``record`` its row, ``retry`` (warm from the
    next nearest solved design, or cold) or ``hold`` it (a cold failure waiting for a
    neighbour to solve), plus held keys whose failure is now final (``release``)."""

    action: str
    release: list[str] = field(default_factory=list)


class IndexGraph(Mapping):
    """A graph stored as CSR arrays over job indices (key → neighbour keys)."""

    def __init__(self, keys: list[str], index: dict[str, int], indptr: np.ndarray,
                 indices: np.ndarray):
        self.keys, self.index, self.indptr, self.indices = keys, index, indptr, indices

    def __getitem__(self, key: str) -> tuple[str, ...]:
        i = self.index[key]
        return tuple(self.keys[n] for n in
                     self.indices[self.indptr[i]:self.indptr[i + 1]].tolist())

    def __iter__(self):
        return iter(self.keys)

    def __len__(self) -> int:
        return len(self.keys)


def knn_graph(pos: np.ndarray, group: np.ndarray, k: int = KNN
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A symmetric k-nearest-neighbour graph (L1) within each group, with components
    joined by their closest pair so that each group is connected: CSR arrays, and each
    job's own k nearest (n × k, nearest first, -1 where the group is smaller)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n = len(pos)
    rows, cols = [], []
    near = np.full((n, k), -1, dtype=np.int64)
    for g in np.unique(group):
        members = np.flatnonzero(group == g)
        m = len(members)
        if m < 2:
            continue
        tree = cKDTree(pos[members])
        kk = min(k + 1, m)
        _, nb = tree.query(pos[members], k=kk, p=1)
        nb = np.asarray(nb).reshape(m, kk)
        # each row without the point itself (the first entry, unless a tie moved it)
        mask = nb != np.arange(m)[:, None]
        has_self = ~mask.all(axis=1)
        own = nb[:, :kk - 1].copy()
        own[has_self] = nb[has_self][mask[has_self]].reshape(-1, kk - 1)
        near[members, :kk - 1] = members[own]
        src = np.repeat(np.arange(m), kk)
        dst = nb.ravel()
        keep = src != dst
        src, dst = src[keep], dst[keep]
        # join the components of this group (closest pair between a component and the rest)
        while True:
            adj = coo_matrix((np.ones(len(src)), (src, dst)), shape=(m, m))
            nc, labels = connected_components(adj, directed=False)
            if nc <= 1:
                break
            sizes = np.bincount(labels)
            c = int(np.argmin(sizes))
            inside = np.flatnonzero(labels == c)
            outside = np.flatnonzero(labels != c)
            d, j = cKDTree(pos[members[outside]]).query(pos[members[inside]], k=1, p=1)
            b = int(np.argmin(d))
            src = np.append(src, inside[b])
            dst = np.append(dst, outside[j[b]])
        rows.append(members[src])
        cols.append(members[dst])
    if rows:
        r = np.concatenate(rows + cols)
        c = np.concatenate(cols + rows)
    else:
        r = c = np.zeros(0, dtype=np.int64)
    adj = coo_matrix((np.ones(len(r)), (r, c)), shape=(n, n)).tocsr()
    adj.sum_duplicates()
    adj.sort_indices()
    return adj.indptr, adj.indices, near


class SolvedIndex:
    """Nearest solved design (L1) among points added over time: static k-d trees of
    sizes ``BUFFER · 2^j`` merged as in a binary counter (Bentley–Saxe), plus a small
    buffer searched by brute force. Adding is amortised O(log² n), a query
    O(log² n)."""

    BUFFER = 32

    def __init__(self, pos: np.ndarray):
        self.pos = pos
        self.levels: list[tuple[np.ndarray, object] | None] = []
        self.buffer: list[int] = []
        self.n = 0
        self._later = _Ints()   # added, not yet in the structure (no query since)

    def add(self, i: int) -> None:
        """Add a point (O(1): the trees are updated at the next query)."""
        self.n += 1
        self._later.append(i)

    def _insert(self, i: int) -> None:
        from scipy.spatial import cKDTree

        self.buffer.append(i)
        if len(self.buffer) < self.BUFFER:
            return
        carry = np.asarray(self.buffer, dtype=np.int64)
        self.buffer = []
        j = 0
        while j < len(self.levels) and self.levels[j] is not None:
            carry = np.concatenate([self.levels[j][0], carry])
            self.levels[j] = None
            j += 1
        if j == len(self.levels):
            self.levels.append(None)
        self.levels[j] = (carry, cKDTree(self.pos[carry]))

    def nearest(self, p: np.ndarray, exclude=frozenset()) -> tuple[int, float] | None:
        """(index, distance) of the nearest added point not in ``exclude`` (ties: the
        lowest index), or None."""
        if len(self._later):
            for i in self._later.array().tolist():
                self._insert(i)
            self._later.clear()
        best: tuple[float, int] | None = None
        if self.buffer:
            b = np.asarray(self.buffer)
            d = np.abs(self.pos[b] - p).sum(axis=1)
            for dist, i in zip(d.tolist(), b.tolist(), strict=True):
                if i not in exclude and (best is None or (dist, i) < best):
                    best = (dist, i)
        for level in self.levels:
            if level is None:
                continue
            idx, tree = level
            kk = min(len(idx), 1 + len(exclude))
            d, j = tree.query(p, k=kk, p=1)
            d, j = np.atleast_1d(d), np.atleast_1d(j)
            for dist, jj in zip(d.tolist(), j.tolist(), strict=True):
                i = int(idx[jj])
                if i not in exclude and (best is None or (dist, i) < best):
                    best = (dist, i)
                    break
        if best is None:
            return None
        # the tree's distance and a direct sum may differ in the last bit: report the sum
        return best[1], float(np.abs(self.pos[best[1]] - p).sum())


class Scheduler:
    """Which job runs next, and from which solved design it starts (pure logic, no I/O).

    ``todo`` are the keys to run; ``solved`` the keys already solved (status ok), which
    seed warm starts (either also as an integer array of job indices); ``keys`` the study's keys in grid order, when the caller has them
    (a :class:`~tradespace.study.keytable.KeyTable` or a list).
    ``graph`` is the readiness graph: the grid neighbours
    (:class:`~tradespace.study.GridNeighbours`) of a grid study, the kNN graph
    (:func:`knn_graph`) of a sampled one. See the module docstring for the rules.

    The bookkeeping per job is held in numpy arrays over the job index (the state, the
    attempts, the seeds, the solved flags, the started jobs): a few bytes per job, no
    Python object per key. ``state``, ``attempts``, ``seeds`` and ``solved`` are
    read-only views of them keyed by job key.
    """

    def __init__(self, study: Study, todo: Iterable[str], solved: Iterable[str] = (),
                 keys: Sequence[str] | None = None):
        self.study = study
        # keys only (given, or computed one job at a time): jobs are built on demand
        self.keys = keys if isinstance(keys, KeyTable) else (
            KeyTable.of_study(study) if keys is None else KeyTable(keys))
        self.index = self.keys.index
        n = len(self.keys)
        self.pos = self._positions(study)
        self.group = self._groups(study)
        self.sampled = study.design is not None
        self._near = None
        if self.sampled:
            indptr, indices, self._near = knn_graph(self.pos, self.group)
            if study.fixed.get("warm_start") is False:
                indptr = np.zeros_like(indptr)
            self.graph = IndexGraph(self.keys, self.index, indptr, indices)
        else:
            # warm_start = false: no neighbours, so no job is ever ready warm (all cold)
            exclude = study.dims if study.fixed.get("warm_start") is False \
                else WARM_INCOMPATIBLE_AXES
            self.graph = GridNeighbours(study, exclude, keys=self.keys, index=self.index)
        self._st = np.zeros(n, dtype=np.uint8)          # state code (0: not to run)
        self._n_att = np.zeros(n, dtype=np.uint8)       # attempts started
        self._warm_att = np.zeros(n, dtype=np.uint8)    # bit j: attempt j was warm
        self._seed = np.full((n, MAX_WARM), -1, dtype=_index_dtype(n))
        self.solved = KeySet(self.keys)
        self.state = _StateView(self)
        self.attempts = _AttemptsView(self)
        #: seeds tried by each job's warm attempts (in order)
        self.seeds = _SeedsView(self)
        self._init_queues(todo)
        for i in self._indices(solved).tolist():
            if i >= 0:
                self._add_solved(i)
                self._started.append(i)
        if len(self.solved):   # pending neighbours of stored solutions, in grid order
            ready = {j for i in np.flatnonzero(self.solved.mask).tolist()
                     for j in self._neighbours(i) if self._st[j] == _CODE[PENDING]}
            for j in sorted(ready):
                self._push(j)

    def _init_queues(self, todo: Iterable[str]) -> None:
        """The jobs to run (pending) and the empty queues of a new schedule."""
        self._solved_index: dict[int, SolvedIndex] = {}
        self._counts: Counter = Counter()
        idx = self._indices(todo)
        if (idx < 0).any():
            raise KeyError(f"job key not in the study: {self._first_unknown(idx, todo)}")
        uniq, first = np.unique(idx, return_index=True)
        self._st[uniq] = _CODE[PENDING]
        self._counts[PENDING] = len(uniq)
        # the order of the held jobs a drain finalises: that of ``todo`` (grid order
        # unless given otherwise)
        order = idx[np.sort(first)]
        self._todo = None if (np.diff(order) > 0).all() else order
        self._fallback: dict[str, str] = {}
        self._ready: list[tuple[int, int, int]] = []
        self._nested: OrderedDict[int, list[tuple[str, bool]]] = OrderedDict()
        self._seq = 0
        self._cold: deque[str] = deque()
        self._warm_retry: deque[str] = deque()
        # the cold pick: candidates and their distance to started (or solved) jobs
        self._started = _Ints()        # every started or pre-solved job index
        self._fresh = _Ints()          # started since the candidates were updated
        self._cand = np.zeros(0, dtype=np.int64)
        self._cand_d = np.zeros(0)

    def _indices(self, keys: Iterable[str] | np.ndarray) -> np.ndarray:
        """Job indices of ``keys`` (-1: not a job of the study); an integer array is
        taken as the indices themselves."""
        if isinstance(keys, np.ndarray) and keys.dtype.kind in "iu":
            return keys.astype(np.int64, copy=False)
        return self.keys.indices_of(keys)

    @staticmethod
    def _first_unknown(idx: np.ndarray, todo) -> str:
        return str(list(todo)[int(np.flatnonzero(idx < 0)[0])]) \
            if isinstance(todo, Sequence) else "(a key of todo)"

    @property
    def nbytes(self) -> int:
        """Bytes of the per-job arrays of the schedule (keys, positions, groups, state,
        attempts, seeds, solved flags, started jobs)."""
        return (self.keys.nbytes + self.pos.nbytes + self.group.nbytes + self._st.nbytes
                + self._n_att.nbytes + self._warm_att.nbytes + self._seed.nbytes
                + self.solved.mask.nbytes + self._started.nbytes + self._fresh.nbytes)

    # ------------------------------------------------------------ positions, groups

    @staticmethod
    def _positions(study: Study) -> np.ndarray:
        cols = []
        if study.design is not None:
            u = study.design.unit_matrix()
            cols += [u[:, a] for a in range(u.shape[1])]
        for values in study.grid.values():
            n = len(values)
            if n == 1:
                scaled = [0.0]
            elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                lo, hi = float(min(values)), float(max(values))
                scaled = [(float(v) - lo) / (hi - lo) for v in values]
            else:
                scaled = [i / (n - 1) for i in range(n)]
            cols.append(np.asarray(scaled, dtype=float))
        out = np.zeros((study.n_jobs, len(cols)))
        if cols:
            coords = np.unravel_index(np.asarray(study.grid_indices()), study.shape)
            if study.design is not None:   # the design coordinate indexes every sampled col
                coords = (coords[0],) * study.design.unit_matrix().shape[1] + coords[1:]
            for a, col in enumerate(cols):
                out[:, a] = col[coords[a]]
        return out

    @staticmethod
    def _groups(study: Study) -> np.ndarray:
        """Compatibility group of each job (same values of the warm-incompatible
        parameters)."""
        n = study.n_jobs
        parts = []
        coords = None
        for a, name in enumerate(study.dims):
            if name in WARM_INCOMPATIBLE_AXES:
                coords = coords if coords is not None else np.unravel_index(
                    np.asarray(study.grid_indices()), study.shape)
                parts.append(coords[a])
        if study.design is not None:
            for a, name in enumerate(study.design.names):
                if name in WARM_INCOMPATIBLE_AXES:
                    coords = coords if coords is not None else np.unravel_index(
                        np.asarray(study.grid_indices()), study.shape)
                    vals = np.asarray([v[a] for v in study.design.values])
                    parts.append(vals[coords[0]])
        if not parts:
            return np.zeros(n, dtype=np.int64)
        _, inv = np.unique(np.stack(parts, axis=1), axis=0, return_inverse=True)
        return np.asarray(inv, dtype=np.int64).ravel()

    def distance(self, key: str, other: str) -> float:
        """Normalised L1 distance between two jobs."""
        return float(np.abs(self.pos[self.index[key]] - self.pos[self.index[other]]).sum())

    # ------------------------------------------------------------ state

    def _set(self, i: int, st: str) -> None:
        old = self._st[i]
        if old:
            self._counts[_STATES[old]] -= 1
        self._st[i] = _CODE[st]
        self._counts[st] += 1

    def _state_of(self, i: int) -> str | None:
        return _STATES[self._st[i]]

    def _kinds(self, i: int) -> list[str]:
        """The kinds ("warm", "cold") of job ``i``'s attempts, in order."""
        bits = int(self._warm_att[i])
        return ["warm" if bits >> j & 1 else "cold" for j in range(int(self._n_att[i]))]

    def mark_cold(self, key: str) -> None:
        """The last attempt of ``key`` was a cold start after all (no warm start could
        be built for it)."""
        i = self.index[key]
        if self._n_att[i]:
            self._warm_att[i] &= ~np.uint8(1 << (int(self._n_att[i]) - 1))

    def _neighbours(self, i: int) -> list[int]:
        """Indices of job ``i``'s readiness-graph neighbours, in graph order."""
        if self.sampled:
            g = self.graph
            return g.indices[g.indptr[i]:g.indptr[i + 1]].tolist()
        return self.graph.indices(i)

    def _unresolved(self, i: int) -> bool:
        return self._st[i] in _UNRESOLVED_CODES

    def _add_solved(self, i: int) -> None:
        self.solved.add_index(i)
        g = int(self.group[i])
        idx = self._solved_index.get(g)
        if idx is None:
            idx = self._solved_index[g] = SolvedIndex(self.pos)
        idx.add(i)

    def _push(self, i: int) -> None:
        self._seq += 1
        later = any(self._unresolved(self.index[n])
                    for n in self.nested_keys(self.keys[i], True))
        heapq.heappush(self._ready, (int(later), self._seq, i))

    def nested_keys(self, key: str, modes_only: bool = False) -> list[str]:
        """The grid points at ``key``'s point whose problems are nested in its own (a
        nested mode and/or tighter design limits, :mod:`tradespace.pipeline.quality`;
        ``modes_only``: those that differ in the mode only); none in a sampled study."""
        return [k for k, by_mode in self.nested(key) if by_mode or not modes_only]

    def nested(self, key: str) -> list[tuple[str, bool]]:
        """:meth:`nested_keys` with, for each, whether it differs in the mode only."""
        if self.sampled:
            return []
        i = self.index[key]
        hit = self._nested.get(i)
        if hit is None:
            hit = self._nested[i] = _nested_grid_keys(self.study, self.keys, i)
            if len(self._nested) > NESTED_CACHE:   # a bounded cache: recomputed if needed
                self._nested.popitem(last=False)
        return hit

    def _startable_warm(self, i: int) -> bool:
        st = self._st[i]
        return st == _CODE[PENDING] or (st == _CODE[HELD] and not self._warm_att[i])

    # ------------------------------------------------------------ seeds

    def nearest_solved(self, key: str, exclude=()) -> tuple[str, float] | None:
        """The nearest solved job of ``key``'s compatibility group not in ``exclude``,
        with its distance (ties: lowest grid index), or None."""
        i = self.index[key]
        idx = self._solved_index.get(int(self.group[i]))
        if idx is None:
            return None
        ex = frozenset(self.index[k] for k in exclude)
        if self._near is not None and not ex:
            # a solved design among the job's own k nearest is the nearest solved one
            p = self.pos[i]
            best = None
            for j in self._near[i].tolist():
                if j < 0:
                    break
                if self.solved.has_index(j):
                    d = float(np.abs(self.pos[j] - p).sum())
                    if best is None or (d, j) < best:
                        best = (d, j)
            if best is not None:
                return self.keys[best[1]], best[0]
        hit = idx.nearest(self.pos[i], ex)
        return None if hit is None else (self.keys[hit[0]], hit[1])

    def best_seed(self, key: str) -> str | None:
        """The seed of a warm start: in a grid the solved grid neighbour closest in
        parameter space (ties: lowest grid index); in a sampled study the nearest
        solved design of the group."""
        if self.sampled:
            hit = self.nearest_solved(key)
            return None if hit is None else hit[0]
        i = self.index[key]
        idx = [j for j in self._neighbours(i) if self.solved.has_index(j)]
        if len(idx) <= 1:
            return self.keys[idx[0]] if idx else None
        d = np.abs(self.pos[idx] - self.pos[i]).sum(axis=1).tolist()
        return self.keys[min(zip(d, idx, strict=True))[1]]

    # ------------------------------------------------------------ next task

    def next_task(self, allow_cold: bool = True) -> tuple[str, str | None] | None:
        """(key, seed key or None for a cold start), or None if nothing can start now.
        With ``allow_cold=False`` only a warm start is returned (or None)."""
        while self._warm_retry:
            k = self._warm_retry.popleft()
            if self.state.get(k) == WAIT_WARM:
                seed = self._fallback.pop(k)
                if seed in self.solved:
                    return self._start(k, seed)
                self._set(self.index[k], WAIT_COLD)   # pragma: no cover - solved stays
                self._cold.append(k)
        while self._ready:
            *_, i = heapq.heappop(self._ready)
            if self._startable_warm(i):
                k = self.keys[i]
                seed = self.best_seed(k)
                if seed is not None:
                    return self._start(k, seed)
        if not allow_cold:
            return None
        while self._cold:
            k = self._cold.popleft()
            if self.state.get(k) == WAIT_COLD:
                return self._start(k, None)
        if not self._counts[PENDING]:
            return None
        best = self._cold_pick()
        return self._start(self.keys[best], None)

    def _cold_pick(self) -> int:
        """The pending candidate farthest (L1) from every started or pre-solved job
        (ties: the lowest grid index)."""
        if len(self._cand):
            alive = self._st[self._cand] == _CODE[PENDING]
            self._cand, self._cand_d = self._cand[alive], self._cand_d[alive]
        if not len(self._cand):
            pend = np.flatnonzero(self._st == _CODE[PENDING]).astype(np.int64)
            if len(pend) > COLD_CANDIDATES:
                pend = pend[np.linspace(0, len(pend) - 1, COLD_CANDIDATES).astype(np.int64)]
            self._cand = pend
            self._cand_d = _min_distance(self.pos, pend, self._started.array())
        elif len(self._fresh):
            np.minimum(self._cand_d, _min_distance(self.pos, self._cand,
                                                   self._fresh.array()), out=self._cand_d)
        self._fresh.clear()
        return int(self._cand[int(np.argmax(self._cand_d))])   # first max: lowest index

    def _start(self, key: str, seed: str | None) -> tuple[str, str | None]:
        i = self.index[key]
        self._set(i, RUNNING)
        n = int(self._n_att[i])
        if n >= 8:
            raise RuntimeError(f"job {key}: more than 8 attempts")  # pragma: no cover
        self._n_att[i] = n + 1
        if seed:
            self._warm_att[i] |= np.uint8(1 << n)
            slot = int((self._seed[i] >= 0).sum())
            if slot >= MAX_WARM:
                raise RuntimeError(f"job {key}: more than {MAX_WARM} warm attempts"
                                   )  # pragma: no cover - the rules allow two
            self._seed[i, slot] = self.index[seed]
        self._started.append(i)
        self._fresh.append(i)
        if len(self._fresh) > 4 * COLD_CANDIDATES and len(self._cand):
            np.minimum(self._cand_d, _min_distance(self.pos, self._cand,
                                                   self._fresh.array()), out=self._cand_d)
            self._fresh.clear()
        return key, seed

    # ------------------------------------------------------------ outcomes

    def report(self, key: str, ok: bool, *, fallback: bool = True,
               final: bool = False) -> Decision:
        """Record the outcome of the running attempt of ``key``. ``fallback=False``:
        a failed warm start goes straight to the cold retry (the run passes it for
        timeouts and crashes, which another warm start would likely repeat at the
        cost of another time limit). ``final``: a failure no other start can mend (the
        run passes it for a target proven unreachable under the limits): recorded now,
        never retried or held."""
        i = self.index[key]
        kinds = self._kinds(i)
        if final and not ok:
            self._set(i, DONE_FAILED)
            return Decision("record", self._releasable(i))
        if ok:
            self._set(i, DONE_OK)
            self._add_solved(i)
            for n in self._neighbours(i):
                if self._startable_warm(n):
                    self._push(n)
            return Decision("record")
        if fallback and kinds[-1] == "warm" and kinds.count("warm") == 1 \
                and "cold" not in kinds:
            nxt = self.nearest_solved(key, exclude=self.seeds.get(key, ()))
            if nxt is not None:
                self._set(i, WAIT_WARM)
                self._fallback[key] = nxt[0]
                self._warm_retry.append(key)
                return Decision("retry")
        if kinds[-1] == "warm" and "cold" not in kinds:
            self._set(i, WAIT_COLD)
            self._cold.append(key)
            return Decision("retry")
        if kinds[-1] == "cold" and "warm" not in kinds and any(
                self._unresolved(n) for n in self._neighbours(i)):
            self._set(i, HELD)
            return Decision("hold", self._releasable(i))
        self._set(i, DONE_FAILED)
        return Decision("record", self._releasable(i))

    def _releasable(self, i: int) -> list[str]:
        """Held neighbours of job ``i`` that can no longer get a solved neighbour."""
        out = []
        for h in self._neighbours(i):
            if self._st[h] == _CODE[HELD] and not any(
                    self._unresolved(n) for n in self._neighbours(h)):
                self._set(h, DONE_FAILED)
                out.append(self.keys[h])
        return out

    def drain(self) -> list[str]:
        """Finalise every held job (end of the sweep, or interruption)."""
        if not self._counts[HELD]:
            return []
        if self._todo is None:
            held = np.flatnonzero(self._st == _CODE[HELD])
        else:
            held = self._todo[self._st[self._todo] == _CODE[HELD]]
        for i in held.tolist():
            self._set(i, DONE_FAILED)
        return [self.keys[i] for i in held.tolist()]

    def has_work(self) -> bool:
        if any(self._counts[s] for s in _UNRESOLVED):
            return True
        # only held jobs a solved neighbour may still retry warm
        while self._ready and not self._startable_warm(self._ready[0][-1]):
            heapq.heappop(self._ready)
        return bool(self._ready)

    def counts(self) -> Counter:
        return Counter({s: n for s, n in self._counts.items() if n})


class _StateView(Mapping):
    """key → state of the jobs to run (a view of the scheduler's state array)."""

    def __init__(self, sched: Scheduler):
        self._s = sched

    def get(self, key, default=None):
        i = self._s.index.get(key)
        st = None if i is None else _STATES[self._s._st[i]]
        return default if st is None else st

    def __getitem__(self, key) -> str:
        st = self.get(key)
        if st is None:
            raise KeyError(key)
        return st

    def __contains__(self, key) -> bool:
        return self.get(key) is not None

    def _indices(self) -> np.ndarray:
        s = self._s
        return np.flatnonzero(s._st) if s._todo is None else s._todo

    def __iter__(self) -> Iterator[str]:
        return (self._s.keys[i] for i in self._indices().tolist())

    def __len__(self) -> int:
        return len(self._indices())


class _AttemptsView(Mapping):
    """key → the kinds ("warm", "cold") of its attempts, for every job started."""

    def __init__(self, sched: Scheduler):
        self._s = sched

    def __getitem__(self, key) -> list[str]:
        i = self._s.index.get(key)
        if i is None or not self._s._n_att[i]:
            raise KeyError(key)
        return self._s._kinds(i)

    def __iter__(self) -> Iterator[str]:
        return (self._s.keys[i] for i in np.flatnonzero(self._s._n_att).tolist())

    def __len__(self) -> int:
        return int(np.count_nonzero(self._s._n_att))


class _SeedsView(Mapping):
    """key → the seed keys of its warm attempts (in order), for every job started warm."""

    def __init__(self, sched: Scheduler):
        self._s = sched

    def __getitem__(self, key) -> list[str]:
        i = self._s.index.get(key)
        if i is None or self._s._seed[i, 0] < 0:
            raise KeyError(key)
        return [self._s.keys[j] for j in self._s._seed[i].tolist() if j >= 0]

    def __iter__(self) -> Iterator[str]:
        return (self._s.keys[i] for i in np.flatnonzero(self._s._seed[:, 0] >= 0).tolist())

    def __len__(self) -> int:
        return int(np.count_nonzero(self._s._seed[:, 0] >= 0))


class _Ints:
    """A growing list of job indices in one int64 array (doubled when full)."""

    def __init__(self):
        self._a = np.zeros(64, dtype=np.int64)
        self._n = 0

    def append(self, i: int) -> None:
        if self._n == len(self._a):
            self._a = np.concatenate([self._a, np.zeros(len(self._a), dtype=np.int64)])
        self._a[self._n] = i
        self._n += 1

    def array(self) -> np.ndarray:
        return self._a[:self._n]

    def clear(self) -> None:
        self._n = 0

    def __len__(self) -> int:
        return self._n

    @property
    def nbytes(self) -> int:
        return self._a.nbytes


def _index_dtype(n: int):
    return np.int32 if n < 2**31 else np.int64


def _nested_grid_keys(study: Study, keys: Sequence[str], i: int) -> list[tuple[str, bool]]:
    """(key, whether only the mode differs) of each grid point at job ``i``'s point
    whose problem is nested in job ``i``'s: every coordinate equal except the mode axis
    (a nested mode, :data:`~tradespace.pipeline.quality.NESTED_MODES`) and the
    design-limit axes (:data:`~tradespace.pipeline.quality.LIMIT_PARAMS`: set, and no
    larger than here)."""
    import itertools

    from .quality import LIMIT_PARAMS, NESTED_MODES

    coords = study.coords_of(i)
    choices = []
    for a, (name, levels) in enumerate(study.grid.items()):
        here = levels[coords[a]]
        if name == "mode":
            ok = [j for j, v in enumerate(levels) if v == here or v in NESTED_MODES.get(here, ())]
        elif name in LIMIT_PARAMS:
            ok = [j for j, v in enumerate(levels) if v == here or (
                v is not None and (here is None or float(v) <= float(here)))]
        else:
            ok = [coords[a]]
        choices.append(ok)
    out = []
    names = list(study.grid)
    for c in itertools.product(*choices):
        if c == tuple(coords):
            continue
        g = int(np.ravel_multi_index(c, study.shape))
        j = study.job_of_grid(g)
        if j != i and j < len(keys):
            by_mode = all(c[a] == coords[a] for a, n in enumerate(names) if n != "mode")
            out.append((keys[j], by_mode))
    return out


def _min_distance(pos: np.ndarray, cand: np.ndarray, others) -> np.ndarray:
    """For each candidate index, the L1 distance to the nearest of ``others`` (inf if
    none)."""
    out = np.full(len(cand), np.inf)
    if not len(others) or not len(cand):
        return out
    others_a = np.asarray(others, dtype=np.int64)
    if len(others_a) * len(cand) <= 4_000_000:
        for chunk in np.array_split(others_a, max(1, len(others_a) // 256)):
            d = np.abs(pos[cand][:, None, :] - pos[chunk][None, :, :]).sum(axis=2)
            np.minimum(out, d.min(axis=1), out=out)
        return out
    from scipy.spatial import cKDTree

    d, _ = cKDTree(pos[np.unique(others_a)]).query(pos[cand], k=1, p=1)
    return np.minimum(out, d)
