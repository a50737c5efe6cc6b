"""Which job runs next, and from which solved neighbour it starts (pure: no I/O).

A job with an already-solved grid neighbour starts warm from it (recorded as
``warm_start_from``); when a worker is idle and no such job exists, a cold job as far as
possible from the jobs already started. A warm-started job that fails is retried cold; a
cold job that fails while some of its neighbours are still unresolved is held and
retried warm once a neighbour solves.
"""

from __future__ import annotations

import heapq
from collections import Counter, deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..study import WARM_INCOMPATIBLE_AXES

if TYPE_CHECKING:
    from ..study import Study

PENDING, RUNNING, WAIT_COLD, HELD, DONE_OK, DONE_FAILED = (
    "pending", "running", "wait_cold", "held", "ok", "failed")
_UNRESOLVED = (PENDING, RUNNING, WAIT_COLD)


@dataclass
class Decision:
    """What to do with a finished attempt: ``record`` its row, ``retry`` (cold) or
    ``hold`` it (a cold failure waiting for a neighbour to solve), plus held keys whose
    failure is now final (``release``)."""

    action: str
    release: list[str] = field(default_factory=list)


class GridNeighbours(Mapping):
    """The neighbour graph of a study's grid (key → keys one step away along one axis,
    ``exclude_axes`` left out), computed from grid coordinates by index arithmetic
    instead of being stored: the same keys, in the same order, as
    :func:`tradespace.study.neighbour_graph`."""

    def __init__(self, study: Study, keys: list[str], index: dict[str, int],
                 exclude_axes=()):
        self.study, self.keys, self.index = study, keys, index
        self.exclude = frozenset(exclude_axes)

    def __getitem__(self, key: str) -> tuple[str, ...]:
        i = self.index[key]
        return tuple(self.keys[n] for n in self.study.neighbour_indices(i, self.exclude))

    def __iter__(self):
        return iter(self.keys)

    def __len__(self) -> int:
        return len(self.keys)


class Scheduler:
    """Which job runs next, and from which neighbour it starts (pure logic, no I/O).

    ``todo`` are the keys to run; ``solved`` the keys already solved (status ok), which
    seed warm starts. Positions along each axis are scaled to [0, 1] (by value for
    numeric axes, by index otherwise); distances are L1 over axes.
    """

    def __init__(self, study: Study, todo: Iterable[str], solved: Iterable[str] = (),
                 graph: dict[str, tuple[str, ...]] | None = None,
                 keys: list[str] | None = None):
        self.study = study
        # keys only (given, or computed lazily): jobs are built on demand
        self.keys = keys if keys is not None else list(study.iter_keys())
        self.index = {k: i for i, k in enumerate(self.keys)}
        self.graph = graph if graph is not None else GridNeighbours(
            study, self.keys, self.index, WARM_INCOMPATIBLE_AXES)
        self.pos = self._positions(study)
        self.solved = set(solved)
        self.state: dict[str, str] = {k: PENDING for k in todo}
        self.attempts: dict[str, list[str]] = {}
        self._mindist = np.full(len(self.keys), np.inf)
        self._ready: list[tuple[int, int, str]] = []
        self._seq = 0
        self._cold: deque[str] = deque()
        for k in self.solved:
            if k in self.index:
                self._touch(k)
        for k in self.keys:
            if k in self.state and self._solved_neighbours(k):
                self._push(k)

    @staticmethod
    def _positions(study: Study) -> np.ndarray:
        cols = []
        for values in study.axes.values():
            n = len(values)
            if n == 1:
                scaled = [0.0]
            elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                lo, hi = float(min(values)), float(max(values))
                scaled = [(float(v) - lo) / (hi - lo) for v in values]
            else:
                scaled = [i / (n - 1) for i in range(n)]
            cols.append(scaled)
        out = np.zeros((study.n_jobs, len(cols)))
        if cols:
            coords = np.unravel_index(np.arange(study.n_jobs), study.shape)
            for a, col in enumerate(cols):
                out[:, a] = np.asarray(col, dtype=float)[coords[a]]
        return out

    def _touch(self, key: str) -> None:
        d = np.abs(self.pos - self.pos[self.index[key]]).sum(axis=1)
        np.minimum(self._mindist, d, out=self._mindist)

    def _push(self, key: str) -> None:
        self._seq += 1
        heapq.heappush(self._ready, (self._seq, self.index[key], key))

    def _solved_neighbours(self, key: str) -> list[str]:
        return [n for n in self.graph.get(key, ()) if n in self.solved]

    def best_seed(self, key: str) -> str | None:
        """The solved neighbour closest in parameter space (ties: lowest grid index)."""
        p = self.pos[self.index[key]]
        cands = self._solved_neighbours(key)
        if not cands:
            return None
        return min(cands, key=lambda n: (float(np.abs(self.pos[self.index[n]] - p).sum()),
                                         self.index[n]))

    def next_task(self, allow_cold: bool = True) -> tuple[str, str | None] | None:
        """(key, seed key or None for a cold start), or None if nothing can start now.

        With ``allow_cold=False`` only a warm-startable job (or None)."""
        # interface stub: H12a (allow_cold)
        while allow_cold and self._cold:
            k = self._cold.popleft()
            if self.state.get(k) == WAIT_COLD:
                return self._start(k, None)
        while self._ready:
            _, _, k = heapq.heappop(self._ready)
            st = self.state.get(k)
            if st == PENDING or (st == HELD and "warm" not in self.attempts.get(k, [])):
                seed = self.best_seed(k)
                if seed is not None:
                    return self._start(k, seed)
        if not allow_cold:   # interface stub: H12a
            return None
        pending = [self.index[k] for k, s in self.state.items() if s == PENDING]
        if not pending:
            return None
        pending.sort()
        idx = np.asarray(pending)
        best = idx[int(np.argmax(self._mindist[idx]))]   # first max: lowest index
        return self._start(self.keys[best], None)

    def _start(self, key: str, seed: str | None) -> tuple[str, str | None]:
        self.state[key] = RUNNING
        self.attempts.setdefault(key, []).append("warm" if seed else "cold")
        self._touch(key)
        return key, seed

    def report(self, key: str, ok: bool) -> Decision:
        """Record the outcome of the running attempt of ``key``."""
        kinds = self.attempts[key]
        if ok:
            self.state[key] = DONE_OK
            self.solved.add(key)
            for n in self.graph.get(key, ()):
                st = self.state.get(n)
                if st == PENDING or (st == HELD and "warm" not in self.attempts.get(n, [])):
                    self._push(n)
            return Decision("record")
        if kinds[-1] == "warm" and "cold" not in kinds:
            self.state[key] = WAIT_COLD
            self._cold.append(key)
            return Decision("retry")
        if kinds[-1] == "cold" and "warm" not in kinds and any(
                self.state.get(n) in _UNRESOLVED for n in self.graph.get(key, ())):
            self.state[key] = HELD
            return Decision("hold", self._releasable(key))
        self.state[key] = DONE_FAILED
        return Decision("record", self._releasable(key))

    def _releasable(self, key: str) -> list[str]:
        """Held neighbours of ``key`` that can no longer get a solved neighbour."""
        out = []
        for h in self.graph.get(key, ()):
            if self.state.get(h) == HELD and not any(
                    self.state.get(n) in _UNRESOLVED for n in self.graph.get(h, ())):
                self.state[h] = DONE_FAILED
                out.append(h)
        return out

    def drain(self) -> list[str]:
        """Finalise every held job (end of the sweep, or interruption)."""
        held = [k for k, s in self.state.items() if s == HELD]
        for k in held:
            self.state[k] = DONE_FAILED
        return held

    def has_work(self) -> bool:
        return any(s in _UNRESOLVED for s in self.state.values()) or any(
            self.state.get(k) == HELD and "warm" not in self.attempts.get(k, [])
            for _, _, k in self._ready)

    def counts(self) -> Counter:
        return Counter(self.state.values())
