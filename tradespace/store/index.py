"""Where each key's trajectory is: an index key → (file, row group) over a trajectories
table's files, for the writer's warm starts. Files are immutable once in place, so each
file's keys are read once; a lookup decodes one row group (the last few are kept), and
its cost does not grow with the number of rows or files in the store."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from .files import TRAJECTORIES, check_file, dedupe_nodes, migrate_file, read_errors
from .schema import SCHEMA_VERSION, align

#: Decoded row groups kept for the next lookups (neighbours are often stored together).
CACHED_GROUPS = 4


class TrajectoryIndex:
    """key → (file, row group) of the files ``list_files()`` returns (the current ones,
    in name order), read as ``schema``. A key found is read from its row group; a key
    not found, or whose file has gone (merged away), re-lists the files and indexes the
    new ones."""

    def __init__(self, list_files: Callable[[], list[Path]], schema: pa.Schema):
        self._list = list_files
        self.schema = schema
        self._where: dict[str, tuple[Path, int]] = {}
        self._keys_of: dict[Path, list[str]] = {}
        self._groups: OrderedDict[tuple[Path, int], pa.Table] = OrderedDict()

    def read(self, key: str) -> pd.DataFrame | None:
        """The nodes of ``key`` sorted by node (the columns of ``schema``), or None if no
        current file holds it."""
        for attempt in range(2):
            if attempt or key not in self._where:
                self._refresh()
            where = self._where.get(key)
            if where is None:
                return None
            try:
                t = self._group(*where)
            except FileNotFoundError:
                continue
            t = dedupe_nodes(t.filter(pc.equal(t.column("key"), key)))
            return t.to_pandas().sort_values("node").reset_index(drop=True)
        return None

    def _refresh(self) -> None:
        """Forget files no longer listed; index the keys of the new ones (a key in a
        later file points there: its newest copy)."""
        files = self._list()
        listed = set(files)
        for p in [p for p in self._keys_of if p not in listed]:
            for k in self._keys_of.pop(p):
                if self._where.get(k, (None,))[0] == p:
                    del self._where[k]
        for p in files:
            if p not in self._keys_of:
                self._index(p)

    def _index(self, p: Path) -> None:
        keys: list[str] = []
        with read_errors(p, TRAJECTORIES):
            f = pq.ParquetFile(p)
            for g in range(f.num_row_groups):
                col = f.read_row_group(g, columns=["key"]).column("key").cast(pa.string())
                for k in pc.unique(col).to_pylist():
                    self._where[k] = (p, g)
                    keys.append(k)
        self._keys_of[p] = keys

    def _group(self, p: Path, g: int) -> pa.Table:
        """Row group ``g`` of file ``p``, migrated and aligned to ``schema`` (cached)."""
        hit = self._groups.get((p, g))
        if hit is not None:
            self._groups.move_to_end((p, g))
            return hit
        version = check_file(p, TRAJECTORIES)[0]
        with read_errors(p, TRAJECTORIES):
            t = pq.ParquetFile(p).read_row_group(g)
        if version != SCHEMA_VERSION:
            t = migrate_file(t, TRAJECTORIES, version, p)
        t = align(t, self.schema)
        self._groups[(p, g)] = t
        while len(self._groups) > CACHED_GROUPS:
            self._groups.popitem(last=False)
        return t
