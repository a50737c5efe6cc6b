"""The remaining time of a run, from what its jobs cost so far and which are likely to fail.

A run's jobs do not cost the same: a failed job (warm, warm again, cold) costs tens of
times an ok one, and the scheduler solves the easy jobs first (a failure's neighbours
start last, from what is left). The elapsed time per finished job times the jobs left is
then far too low just when the hard jobs are left. :class:`RemainingTime` instead
predicts each unresolved job's cost by its class:

- *likely to fail*: a job one of whose readiness-graph neighbours (see
  :mod:`~tradespace.pipeline.scheduler`) failed, or failed an attempt, with limits at
  least as loose and a target no harder (:func:`no_harder`: the same limit line, or a
  looser one), or a job whose own attempt failed already (it is being retried); it
  costs the median of the failed jobs;
- every other job costs the median of the ok jobs;

less what each unresolved job has spent already (finished attempts and the running
one); a job with a failed attempt still needs at least one more attempt (the median
failed attempt). Before any job failed for good, a failed job costs
:data:`FAILED_ATTEMPTS` median failed attempts. The estimate is that total over the workers, and never less than the longest
remaining job (a job does not split over workers). Stored rows of the study (a resumed
run) count as finished jobs of their class, and their failures mark their neighbours.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping

import numpy as np

from ..study.keytable import KeySet

#: Attempts of a job that fails, before any failed for good: warm, warm from the next
#: nearest solved design, cold (the scheduler's rule).
FAILED_ATTEMPTS = 3
#: The design limits of a job (a larger value, or none, is looser).
LIMIT_PARAMS = ("max_heat_rate_w_cm2", "max_dynamic_pressure_kpa", "max_load_factor_g",
                "max_heat_load_kj_cm2")
#: The targets of a job (a larger value is harder).
TARGET_PARAMS = ("delta_i_target_deg", "heading_target_deg")


def _looseness(value) -> float:
    return math.inf if value is None else float(value)


def no_harder(failed: Mapping, other: Mapping) -> bool:
    """Whether the job of params ``failed`` asks no more than the job of params
    ``other``: each limit of ``failed`` at least as loose (unset = no limit) and each
    target no larger. When it failed, ``other`` is likely to fail too."""
    for name in LIMIT_PARAMS:
        if _looseness(failed.get(name)) < _looseness(other.get(name)):
            return False
    for name in TARGET_PARAMS:
        a, b = failed.get(name), other.get(name)
        if a is not None and b is not None and abs(float(a)) > abs(float(b)):
            return False
    return True


def _median(vals: _Floats) -> float | None:
    n = len(vals)
    if not n:
        return None
    return vals.kth(n // 2) if n % 2 else 0.5 * (vals.kth(n // 2 - 1) + vals.kth(n // 2))


class _Floats:
    """A multiset of floats with the k-th smallest at hand, in numpy arrays: a sorted
    array and a small unsorted buffer, merged into it when full (:data:`BUFFER`). An
    append costs O(1) amortised over the merges, a k-th smallest O(BUFFER log BUFFER):
    the estimate's cost does not grow with the jobs finished."""

    BUFFER = 1024

    def __init__(self):
        self._sorted = np.zeros(0)
        self._buf = np.zeros(self.BUFFER)
        self._nb = 0
        self._buf_sorted: np.ndarray | None = None

    def append(self, x: float) -> None:
        if self._nb == self.BUFFER:
            self._merge()
        self._buf[self._nb] = x
        self._nb += 1
        self._buf_sorted = None

    def _merge(self) -> None:
        u = np.sort(self._buf[:self._nb])
        self._sorted = np.insert(self._sorted, np.searchsorted(self._sorted, u), u)
        self._nb = 0

    def __len__(self) -> int:
        return len(self._sorted) + self._nb

    def kth(self, k: int) -> float:
        """The k-th smallest value (0: the smallest)."""
        if self._buf_sorted is None:
            self._buf_sorted = np.sort(self._buf[:self._nb])
        s, u = self._sorted, self._buf_sorted
        # j of the k + 1 smallest come from u, k + 1 - j from s: the j that orders them
        lo, hi = max(0, k + 1 - len(s)), min(len(u), k + 1)
        while lo < hi:
            j = (lo + hi) // 2
            if u[j] < s[k - j]:   # u[j] is among the k + 1 smallest: take more from u
                lo = j + 1
            else:
                hi = j
        j = lo
        cands = ([float(u[j - 1])] if j else []) + ([float(s[k - j])] if k - j >= 0 else [])
        return max(cands)


class RemainingTime:
    """The expected remaining wall time of a run (see the module docstring).

    n_jobs : the study's jobs (resolved before the run or not).
    neighbours : key → the keys of its readiness-graph neighbours.
    params : key → the job's parameters (only read when a job fails).
    n_workers : workers running jobs in parallel.
    clock : seconds (the elapsed time of running attempts; default ``time.time``).
    keys : the study's keys (a :class:`~tradespace.study.keytable.KeyTable`): the
        resolved jobs are then one byte per job, not a set of keys.
    """

    def __init__(self, n_jobs: int, neighbours: Mapping[str, Iterable[str]],
                 params: Callable[[str], Mapping], n_workers: int = 1,
                 clock: Callable[[], float] | None = None, keys=None):
        self.n_jobs, self.neighbours, self.params = n_jobs, neighbours, params
        self.n_workers = max(1, int(n_workers))
        self.clock = clock or time.time
        self.costs = {True: _Floats(), False: _Floats()}   # job costs by outcome [s]
        self.failed_attempts = _Floats()   # the cost of each failed attempt [s]
        self.resolved = KeySet(keys) if keys is not None else set()
        self.likely_failed: set[str] = set()
        self.spent: dict[str, float] = {}      # finished attempts of unresolved jobs [s]
        self.running: dict[str, float] = {}    # key → start of its running attempt

    def stored(self, key: str, ok: bool, cost_s: float | None) -> None:
        """A job resolved before this run (its stored row's wall time, if any)."""
        self.finished(key, ok, cost_s)

    def started(self, key: str) -> None:
        """An attempt of ``key`` started now."""
        self.running[key] = self.clock()

    def attempt(self, key: str, cost_s: float, ok: bool, final: bool) -> None:
        """An attempt of ``key`` that took ``cost_s`` ended (``final``: the job is
        resolved, ``ok`` or failed; else it is retried)."""
        self.running.pop(key, None)
        spent = self.spent.pop(key, 0.0) + max(0.0, cost_s)
        if not ok:
            self.failed_attempts.append(max(0.0, cost_s))
        if final:
            self.finished(key, ok, spent)
        else:
            self.spent[key] = spent
            self.likely_failed.add(key)
            self._mark_neighbours(key)

    def finished(self, key: str, ok: bool, cost_s: float | None) -> None:
        """``key`` is resolved at the total cost ``cost_s`` (None: unknown)."""
        self.running.pop(key, None)
        self.spent.pop(key, None)
        self.likely_failed.discard(key)
        self.resolved.add(key)
        if cost_s is not None and math.isfinite(cost_s) and cost_s >= 0:
            self.costs[ok].append(float(cost_s))
        if not ok:
            self._mark_neighbours(key)

    def _mark_neighbours(self, key: str) -> None:
        failed = None
        for n in self.neighbours.get(key, ()):
            if n in self.resolved or n in self.likely_failed:
                continue
            failed = failed if failed is not None else self.params(key)
            if no_harder(failed, self.params(n)):
                self.likely_failed.add(n)

    def class_costs(self) -> tuple[float, float, float] | None:
        """(ok, failed) median job cost and the median failed attempt [s]: a failed
        job costs :data:`FAILED_ATTEMPTS` median failed attempts while no job failed
        for good, a class without data takes the other's; None before any job or
        attempt finished."""
        ok, bad = _median(self.costs[True]), _median(self.costs[False])
        one = _median(self.failed_attempts)
        if bad is None and one is not None:
            bad = FAILED_ATTEMPTS * one
        if ok is None and bad is None:
            return None
        ok, bad = (ok if ok is not None else bad), (bad if bad is not None else ok)
        return ok, bad, (one if one is not None else bad)

    def estimate(self) -> float | None:
        """The expected remaining wall time [s] of the unresolved jobs (None before any
        job finished)."""
        costs = self.class_costs()
        if costs is None:
            return None
        ok_cost, failed_cost, again = costs
        begun = set(self.spent) | set(self.running)
        n_left = max(0, self.n_jobs - len(self.resolved))
        n_fail = len(self.likely_failed)
        total = (n_left - n_fail) * ok_cost + n_fail * failed_cost
        longest = max([failed_cost] * bool(self.likely_failed - begun)
                      + [ok_cost] * (n_left - len(self.likely_failed | begun) > 0) + [0.0])
        now = self.clock()
        for key in begun:
            cost = failed_cost if key in self.likely_failed else ok_cost
            spent = self.spent.get(key, 0.0) + (now - self.running[key]
                                                if key in self.running else 0.0)
            # a job with a failed attempt needs one more at least
            floor = 0.0 if key not in self.spent else max(
                0.0, again - (now - self.running[key] if key in self.running else 0.0))
            left = max(cost - spent, floor)
            total += left - cost
            longest = max(longest, left)
        return max(total / self.n_workers, longest)
