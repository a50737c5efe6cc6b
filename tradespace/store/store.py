"""The store as readers see it: :class:`Store`, a directory of studies."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from . import layout as L
from .files import (
    DEFAULT_STORE,
    FANOUT,
    RUNS,
    SAMPLE_TRAJECTORIES,
    SAMPLES,
    TRAJECTORIES,
    StoreError,
    StoreIOError,
    dedupe_nodes,
    dedupe_runs,
    io_error,
    live_and_replaced,
    read_errors,
    read_table,
    refuse_escapes,
    retry_if_vanished,
)
from .schema import (
    MAX_ARMS,
    n_arm_columns_of,
    runs_schema,
    table_schema,
    trajectory_schema,
)
from .summaries import SUMMARY_NAMES, first_samples, latest_mc_key, with_summaries
from .writer import StudyWriter

# ---------------------------------------------------------------- store

class Store:
    """A directory of studies (``--store DIR``)."""

    def __init__(self, root: str | os.PathLike = DEFAULT_STORE, *, durable: bool = True):
        self.root = Path(root)
        self.durable = durable

    def __repr__(self) -> str:
        return f"Store({str(self.root)!r})"

    def study_dir(self, study: str) -> Path:
        return self.root / study

    def check_readable(self) -> None:
        """Raise :class:`StoreIOError` if the store directory does not exist or is not a
        directory (readers would otherwise see an empty store)."""
        if not self.root.exists():
            raise StoreIOError(f"store {self.root} does not exist: give the results "
                               "directory with --store DIR (run a study to create it)")
        if not self.root.is_dir():
            raise StoreIOError(f"store {self.root} is not a directory: give the results "
                               "directory with --store DIR")

    def check_writable_root(self) -> None:
        """Raise :class:`StoreIOError` if the store path exists but is not a directory."""
        if self.root.exists() and not self.root.is_dir():
            raise StoreIOError(f"store {self.root} is not a directory: give the results "
                               "directory with --store DIR")

    def studies(self) -> list[str]:
        """Names of the studies that have a runs table."""
        if not self.root.is_dir():
            return []
        return sorted(p.name for p in self.root.iterdir() if (p / RUNS).is_dir())

    def check_layout(self, study: str) -> None:
        """Raise a one-line :class:`StoreError` (saying how to fix it) if the study's
        layout cannot be read as it is: an entry that resolves outside the study
        directory (nothing is read through it), or a broken ``current`` pointer (which
        ``tradespace store repair`` rebuilds from the versions present)."""
        sdir = self.study_dir(study)
        refuse_escapes(sdir)
        problem = L.pointer_problem(sdir)
        if problem is not None:
            raise StoreError(f"study {study!r} in {self.root}: {problem}; `tradespace store "
                             "repair STUDY.toml` rebuilds its current version from the "
                             "versions present (no row is lost)")

    def live_files(self, study: str, table: str) -> list[Path]:
        """The data files of a table now (symlinks resolved: every listed file stays
        readable for the layout's grace period), after :meth:`check_layout`."""
        sdir = self.study_dir(study)
        self.check_layout(study)
        d = L.resolved_table_dir(sdir, table)
        if L.current_version(sdir) is not None:
            try:
                return L.table_files(d)
            except PermissionError as exc:
                raise io_error(exc, d) from None
        return live_and_replaced(d)[0]

    # -- reading
    def read_runs_table(self, study: str, columns: Sequence[str] | None = None) -> pa.Table:
        """The runs table of a study as Arrow, one row per key (empty if none)."""
        schema = runs_schema()
        if columns:
            need = list(dict.fromkeys([*columns, "key", "finished_at"]))
            schema = pa.schema([schema.field(c) for c in need if c in schema.names],
                               metadata=schema.metadata)

        def read():
            files = self.live_files(study, RUNS)
            return dedupe_runs(read_table(files, schema, kind=RUNS))

        table = retry_if_vanished(read)
        return table.select(list(columns)) if columns else table

    def read_runs_view(self, study: str, mc_key: str | None = None,
                       mc_n: int | None = None) -> pa.Table:
        """The runs table as users see it: the stored rows with the per-design Monte
        Carlo summaries joined (:mod:`tradespace.store.summaries`: of the samples of
        ``mc_key``, else of the latest stored setting, and of those the first ``mc_n``
        of each design when given: the study's ``n``, which may be fewer than were
        flown) when the study has samples."""
        runs = self.read_runs_table(study)
        samples = self.read_samples_table(study)
        if samples.num_rows == 0:
            return runs
        mc_key = mc_key or latest_mc_key(samples)
        samples = samples.filter(pc.equal(samples.column("mc_key"), mc_key))
        return with_summaries(runs, first_samples(samples, mc_n))

    def read_runs(self, study: str, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """The runs table of a study as a DataFrame, one row per key, with the Monte
        Carlo summaries of a study with samples (:meth:`read_runs_view`)."""
        if columns is None or any(c in SUMMARY_NAMES for c in columns):
            t = self.read_runs_view(study)
            return (t.select(list(columns)) if columns else t).to_pandas()
        return self.read_runs_table(study, columns).to_pandas()

    def status_by_key(self, study: str) -> dict[str, str]:
        """key → status ("ok" or "failed") of every stored run."""
        t = self.read_runs_table(study, ["key", "status"])
        return dict(zip(t.column("key").to_pylist(), t.column("status").to_pylist(),
                        strict=True))

    def trajectory_schema(self, study: str) -> pa.Schema:
        """The widest trajectories schema among the study's files (8 arms if none)."""
        width = 0
        for p in self.live_files(study, TRAJECTORIES):
            with contextlib.suppress(FileNotFoundError), read_errors(p):
                width = max(width, n_arm_columns_of(pq.read_schema(p)))
        return trajectory_schema(min(max(width, 1), MAX_ARMS) if width else 8)

    def read_trajectories(self, study: str, keys: Iterable[str] | None = None) -> pd.DataFrame:
        """Trajectory nodes of committed runs (orphans dropped), sorted by key and node."""
        keys = None if keys is None else list(keys)
        committed = self.read_runs_table(study, ["key"]).column("key").cast(pa.string())
        if keys is not None:
            committed = pc.filter(committed, pc.is_in(committed, value_set=pa.array(
                keys, type=pa.string())))
        schema = self.trajectory_schema(study)

        def read():
            if keys == []:
                return schema.empty_table()
            flt = None if keys is None else pc.field("key").isin(keys)
            return dedupe_nodes(read_table(self.live_files(study, TRAJECTORIES), schema,
                                            filter=flt, kind=TRAJECTORIES))

        t = retry_if_vanished(read)
        t = t.filter(pc.is_in(t.column("key"), value_set=committed))
        return t.sort_by([("key", "ascending"), ("node", "ascending")]).to_pandas()

    def read_trajectory(self, study: str, key: str) -> pd.DataFrame:
        """The nodes of one run (empty if it has none)."""
        return self.read_trajectories(study, [key]).reset_index(drop=True)

    def read_samples_table(self, study: str, mc_key: str | None = None,
                           columns: Sequence[str] | None = None) -> pa.Table:
        """The Monte Carlo samples of a study as Arrow, one row per sample key (of the
        settings ``mc_key`` only, when given; empty if none)."""
        schema = table_schema(SAMPLES)

        def read():
            flt = None if mc_key is None else pc.field("mc_key") == mc_key
            return dedupe_runs(read_table(self.live_files(study, SAMPLES), schema,
                                          filter=flt, kind=SAMPLES))

        table = retry_if_vanished(read)
        return table.select(list(columns)) if columns else table

    def read_samples(self, study: str, mc_key: str | None = None,
                     n: int | None = None) -> pd.DataFrame:
        """The Monte Carlo samples of a study (the first ``n`` of each design when
        given), sorted by run key and sample index."""
        t = first_samples(self.read_samples_table(study, mc_key), n)
        return t.sort_by([("run_key", "ascending"), ("sample", "ascending")]).to_pandas()

    def read_sample_trajectories(self, study: str,
                                 keys: Iterable[str] | None = None) -> pd.DataFrame:
        """Flown nodes of committed samples (of sample ``keys``, or all), by key and node."""
        committed = self.read_samples_table(study, columns=["key"]).column("key")
        schema = table_schema(SAMPLE_TRAJECTORIES)
        keys = None if keys is None else list(keys)

        def read():
            flt = None if keys is None else pc.field("key").isin(keys)
            return dedupe_nodes(read_table(self.live_files(study, SAMPLE_TRAJECTORIES),
                                           schema, filter=flt, kind=SAMPLE_TRAJECTORIES))

        t = retry_if_vanished(read)
        t = t.filter(pc.is_in(t.column("key"), value_set=committed.cast(pa.string())))
        return t.sort_by([("key", "ascending"), ("node", "ascending")]).to_pandas()

    def find(self, key_prefix: str, study: str | None = None
             ) -> list[tuple[str, pd.Series]]:
        """Runs whose key starts with ``key_prefix``, in every study (or in ``study``):
        [(study, row)]."""
        out = []
        for name in ([study] if study is not None else self.studies()):
            t = self.read_runs_view(name)
            mask = pc.starts_with(t.column("key"), key_prefix)
            for _, row in t.filter(mask).to_pandas().iterrows():
                out.append((name, row))
        return out

    # -- writing
    def open(self, study: str, *, n_arm_columns: int = 8, batch_rows: int | None = None,
             batch_s: float | None = None, fanout: int = FANOUT,
             merge_s: float | None = None) -> StudyWriter:
        """Open a study for writing: lock it and repair it (see :class:`StudyWriter`)."""
        return StudyWriter(self, study, n_arm_columns=n_arm_columns, batch_rows=batch_rows,
                           batch_s=batch_s, fanout=fanout, merge_s=merge_s)


