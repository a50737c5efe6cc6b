"""A study's job keys held compactly: a fixed-width bytes array in grid order and its
sort order, so that a run of 10⁶ jobs keeps no Python object per key.

:class:`KeyTable` is a read-only sequence (index → key) and mapping (key → index) at
once: ``table[i]`` is the key of job ``i``, ``table.index_of(key)`` (or
``table.index[key]``) its job index, ``key in table`` a membership test. Each key costs
its width in bytes plus 4 (or 8) bytes of sort order; a lookup is a binary search
(recent ones are remembered, :data:`RECENT`).
:class:`KeySet` is a set of a table's keys held as one byte per job.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence

import numpy as np

#: Lookups remembered by a :class:`KeyTable` (the jobs a run is working on come back
#: often); the cache is emptied when full, so its size stays bounded.
RECENT = 1 << 14


class KeyTable(Sequence):
    """Keys in job order (each an ASCII string, all distinct) with a key → index lookup."""

    def __init__(self, keys: Iterable[str] | np.ndarray, n: int | None = None):
        """``keys`` in job order (``n``: how many, when ``keys`` is an iterator), or a
        fixed-width bytes array of them."""
        if isinstance(keys, np.ndarray):
            arr = keys
        else:
            keys = keys if n is not None else list(keys)
            arr = _encoded(keys, len(keys) if n is None else n)
        if len(arr) and (arr == b"").any():
            raise ValueError("a job key is empty")
        self._arr = arr
        self._order = np.argsort(arr, kind="stable").astype(
            np.int32 if len(arr) < 2**31 else np.int64)
        s = arr[self._order]
        if len(s) > 1 and (s[1:] == s[:-1]).any():
            raise ValueError("two jobs share a key")
        #: key → job index (a read-only mapping over this table)
        self.index = KeyIndex(self)
        self._recent: dict[str, int] = {}   # a bounded cache of recent lookups

    @classmethod
    def of_study(cls, study) -> KeyTable:
        """The keys of ``study``'s jobs in grid order (computed one job at a time)."""
        return cls(_encoded(study.iter_keys(), study.n_jobs))

    # ------------------------------------------------------------ sequence

    def __len__(self) -> int:
        return len(self._arr)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [b.decode("ascii") for b in self._arr[i].tolist()]
        return self._arr[i].decode("ascii")

    def __iter__(self) -> Iterator[str]:
        for b in self._arr.tolist():
            yield b.decode("ascii")

    def __contains__(self, key) -> bool:
        return self.index_of(key) is not None

    @property
    def nbytes(self) -> int:
        """Bytes held by the table's arrays."""
        return self._arr.nbytes + self._order.nbytes

    # ------------------------------------------------------------ lookup

    def index_of(self, key) -> int | None:
        """The job index of ``key``, or None when it is not in the table."""
        hit = self._recent.get(key) if isinstance(key, str) else None
        if hit is not None:
            return hit
        if not isinstance(key, str):
            return None
        try:
            b = key.encode("ascii")
        except UnicodeEncodeError:
            return None
        if not b or len(b) > self._arr.dtype.itemsize or b.endswith(b"\0"):
            return None
        s = self._arr
        pos = int(np.searchsorted(s, b, sorter=self._order))
        if pos < len(s):
            i = int(self._order[pos])
            if s[i] == b:
                if len(self._recent) >= RECENT:
                    self._recent.clear()
                self._recent[key] = i
                return i
        return None

    def indices_of(self, keys: Iterable[str]) -> np.ndarray:
        """Job indices of ``keys`` (-1 for a key not in the table), as an int64 array."""
        return np.fromiter((-1 if (i := self.index_of(k)) is None else i for k in keys),
                           np.int64)


class KeyIndex(Mapping):
    """key → job index of a :class:`KeyTable` (a read-only mapping, no dict)."""

    def __init__(self, table: KeyTable):
        self._table = table

    def __getitem__(self, key) -> int:
        i = self._table.index_of(key)
        if i is None:
            raise KeyError(key)
        return i

    def get(self, key, default=None):
        i = self._table.index_of(key)
        return default if i is None else i

    def __contains__(self, key) -> bool:
        return self._table.index_of(key) is not None

    def __iter__(self) -> Iterator[str]:
        return iter(self._table)

    def __len__(self) -> int:
        return len(self._table)


class KeySet:
    """A set of the keys of a :class:`KeyTable`: one byte per job of the table."""

    def __init__(self, table: KeyTable):
        self.table = table
        self.mask = np.zeros(len(table), dtype=bool)
        self._n = 0

    def add(self, key: str) -> None:
        self.add_index(self.table.index[key])

    def add_index(self, i: int) -> None:
        if not self.mask[i]:
            self.mask[i] = True
            self._n += 1

    def discard(self, key: str) -> None:
        i = self.table.index_of(key)
        if i is not None and self.mask[i]:
            self.mask[i] = False
            self._n -= 1

    def __contains__(self, key) -> bool:
        i = self.table.index_of(key)
        return i is not None and bool(self.mask[i])

    def has_index(self, i: int) -> bool:
        return bool(self.mask[i])

    def __len__(self) -> int:
        return self._n

    def __iter__(self) -> Iterator[str]:
        for i in np.flatnonzero(self.mask).tolist():
            yield self.table[i]

    def __eq__(self, other) -> bool:
        if isinstance(other, KeySet):
            return set(self) == set(other)
        if isinstance(other, (set, frozenset)):
            return set(self) == other
        return NotImplemented

    __hash__ = None

    def __repr__(self) -> str:
        return f"KeySet({sorted(self)!r})"


def _encoded(keys: Iterable[str], n: int) -> np.ndarray:
    """``n`` ASCII keys into a fixed-width bytes array, one key at a time (no list of
    the keys as Python strings)."""
    out = None
    count = 0
    for k in keys:
        b = k.encode("ascii")
        if out is None:
            out = np.zeros(n, dtype=f"S{max(len(b), 1)}")
        if len(b) > out.dtype.itemsize:   # a wider key: widen the array
            out = out.astype(f"S{len(b)}")
        if count >= n:
            raise ValueError(f"expected {n} job keys, got more")
        out[count] = b
        count += 1
    if count != n:
        raise ValueError(f"expected {n} job keys, got {count}")
    return out if out is not None else np.zeros(0, dtype="S1")
