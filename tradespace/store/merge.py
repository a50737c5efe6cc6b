"""Merging a table's files: streamed row group by row group into one file, with the
rows kept once per key (runs, history) or per (key, node) (trajectories), and the tier
of a file. Used by the writer's compactions and by the rebuild of a damaged layout."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from .files import (
    BATCH_ROWS,
    COMPRESSION,
    FANOUT,
    LEVEL_PATTERN,
    RUNS,
    TRAJECTORIES,
    atomic_file,
    check_file,
    file_info,
    keys_of,
    migrate_file,
    read_errors,
)
from .schema import SCHEMA_VERSION, align

#: Bytes (in memory) of the rows a merge buffers for one output row group at most: a
#: runs row is kilobytes (its JSON columns), so 65536 of them would be hundreds of MB.
MERGE_CHUNK_BYTES = 32 * 2**20


def level_of(path: Path, rows: int | None = None) -> int:
    """Tier of a file: 0 for a batch part, N for a file merged at level N (a legacy
    compacted file's level follows from its row count)."""
    m = LEVEL_PATTERN.search(path.name)
    if m and m.group(1) == "p":
        return 0
    if m and m.group(2):
        return int(m.group(2))
    if rows is None:
        rows = file_info(path)[2]
    return max(1, round(math.log(max(rows, 1) / BATCH_ROWS, FANOUT))) if rows else 0


def has_duplicates(keys: pa.Array) -> bool:
    """Whether a key occurs more than once in ``keys``."""
    return len(keys) > 0 and pc.count_distinct(keys).as_py() < len(keys)


def dedupe_masks(files: Sequence[Path], *, exact: bool = False
                 ) -> dict[Path, np.ndarray] | None:
    """file → keep-mask over its rows so that each key is kept once (the latest
    ``finished_at`` wins; ties: the later file/row), or with ``exact`` each (key,
    ``finished_at``) once (history: one row per failed attempt); None if there is no
    duplicate."""
    # the usual case, no key twice, from the arrow key column alone (no Python string
    # per row); a key twice is needed for a (key, finished_at) twice too
    if not has_duplicates(keys_of(files, RUNS)):
        return None
    parts = []
    for i, p in enumerate(files):
        with read_errors(p, RUNS):
            t = pq.read_table(p, columns=["key", "finished_at"])
        fin = t.column("finished_at").cast(pa.int64()).fill_null(np.iinfo(np.int64).min)
        parts.append(pd.DataFrame({"key": t.column("key").cast(pa.string()).to_numpy(
            zero_copy_only=False), "fin": fin.to_numpy(), "f": i,
            "r": np.arange(t.num_rows)}))
    df = pd.concat(parts, ignore_index=True)
    by = ["key", "fin"] if exact else ["key"]
    if not df.duplicated(by).any():
        return None
    keep = np.zeros(len(df), bool)
    keep[df.sort_values(["fin", "f", "r"]).drop_duplicates(by, keep="last").index] = True
    df["keep"] = keep
    return {files[i]: g.sort_values("r").keep.to_numpy() for i, g in df.groupby("f")}


def node_masks(files: Sequence[Path]) -> dict[Path, np.ndarray] | None:
    """file → keep-mask keeping the last copy (file order) of each (key, node); None if
    there is no duplicate."""
    parts = []
    for i, p in enumerate(files):
        with read_errors(p, TRAJECTORIES):
            t = pq.read_table(p, columns=["key", "node"])
        parts.append(pd.DataFrame({"key": t.column("key").cast(pa.string()).to_numpy(
            zero_copy_only=False), "node": t.column("node").to_numpy(), "f": i}))
    df = pd.concat(parts, ignore_index=True)
    keep = ~df.duplicated(["key", "node"], keep="last").to_numpy()
    if keep.all():
        return None
    df["keep"] = keep
    return {files[i]: g.keep.to_numpy() for i, g in df.groupby("f")}


def stream_merge(inputs: Sequence[Path], directory: Path, name: str, schema: pa.Schema, *,
                 kind: str, keep: pa.Array | None = None, drop_keys: pa.Array | None = None,
                 masks: dict[Path, np.ndarray] | None = None, durable: bool = True,
                 chunk_rows: int = 65536, chunk_bytes: int = MERGE_CHUNK_BYTES) -> Path:
    """Merge ``inputs`` into ``directory/name`` row group by row group (bounded memory:
    an output row group holds ``chunk_rows`` rows, or fewer of ``chunk_bytes`` in
    memory), migrated and aligned to ``schema``, optionally filtered (``masks``: input →
    keep-mask over its rows); atomic like :func:`~tradespace.store.files.write_parquet_atomic`:
    on any error or Ctrl-C nothing is left behind and nothing is written later."""
    with atomic_file(directory, name, durable) as f, \
            pq.ParquetWriter(f, schema, compression=COMPRESSION) as writer:
        buf: list[pa.Table] = []
        n = size = 0
        for p in inputs:
            for t in _row_groups(p, kind, schema, None if masks is None else masks.get(p)):
                if keep is not None:
                    t = t.filter(pc.is_in(t.column("key"), value_set=keep))
                if drop_keys is not None:
                    t = t.filter(pc.invert(pc.is_in(t.column("key"), value_set=drop_keys)))
                buf.append(t)
                n += t.num_rows
                size += t.nbytes
                if n >= chunk_rows or size >= chunk_bytes:
                    writer.write_table(pa.concat_tables(buf), row_group_size=n)
                    buf, n, size = [], 0, 0
        if buf:
            writer.write_table(pa.concat_tables(buf), row_group_size=max(n, 1))
    return directory / name


def _row_groups(p: Path, kind: str, schema: pa.Schema, mask: np.ndarray | None):
    """The row groups of file ``p``, migrated and aligned to ``schema``, filtered by
    ``mask`` (over the file's rows)."""
    version = check_file(p, kind)[0]
    with read_errors(p, kind):
        pf = pq.ParquetFile(p)
        offset = 0
        for g in range(pf.num_row_groups):
            t = pf.read_row_group(g)
            rows = t.num_rows
            if version != SCHEMA_VERSION:
                t = migrate_file(t, kind, version, p)
            t = align(t, schema)
            if mask is not None:
                t = t.filter(pa.array(mask[offset: offset + rows]))
            offset += rows
            yield t
