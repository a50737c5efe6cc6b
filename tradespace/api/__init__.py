"""The Python front door: a study file, its runs and its results, from a notebook.

    import tradespace as ts
    study = ts.Study.load("studies/geometry_trade.toml", store="data")
    study.run(jobs=2)                        # the resumable run of `tradespace run`
    runs = study.runs(where="status = 'ok'") # this study file's keys only, typed
    ds = study.to_xarray()                   # grid studies: one dimension per axis
    sol = ts.solve(delta_i_target_deg=10.0, n_intervals=20)

The calls are the ones the command line makes (``tradespace run``, ``query``,
``report``, ``export``), so a notebook and a shell see the same rows. docs/api.md
describes every call with examples.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..pipeline.run import RunSummary
from ..store import Store, StoreError
from ..study import PARAMS
from ..study import Study as StudySpec

__all__ = ["Study", "column_units", "point_job", "solve"]


def column_units(columns: Iterable[str]) -> dict[str, str]:
    """Unit of each runs column among ``columns`` ("" for none), from the schema."""
    from ..store.schema import RUNS_COLUMNS

    units = {c.name: c.unit for c in RUNS_COLUMNS}
    return {c: units[c] for c in columns if c in units}


def _typed(df, columns):
    """``df`` with the stored column types (a filter's result comes back from DuckDB)
    and the units and descriptions of its columns in ``df.attrs``."""
    from ..store.schema import RUNS_COLUMNS

    by_name = {c.name: c for c in RUNS_COLUMNS}
    for c in df.columns:
        col = by_name.get(c)
        if col is not None and str(col.type).startswith("dictionary"):
            df[c] = df[c].astype("category")
    df.attrs["units"] = column_units(df.columns)
    df.attrs["descriptions"] = {c: by_name[c].description for c in df.columns
                                if c in by_name}
    return df


class Study:
    """A study file together with the store its results live in.

    Use :meth:`load`. ``spec`` is the validated study (:class:`tradespace.study.Study`:
    name, axes, jobs and keys); every reading call sees only the keys of this study
    file (plus the designs ``tradespace refine`` stored for it), never rows a changed
    study file left behind.
    """

    def __init__(self, spec: StudySpec, store: Store | str | os.PathLike = "data",
                 path: Path | None = None):
        from ..store.designs import include_refined

        self.store = store if isinstance(store, Store) else Store(store)
        self.spec = include_refined(spec, self.store) if self.store.root.is_dir() else spec
        self.path = path

    @classmethod
    def load(cls, path: str | os.PathLike, store: str | os.PathLike | Store = "data", *,
             max_jobs: int | None = None) -> Study:
        """The study of the TOML file ``path``, its results in ``store`` (a directory;
        it need not exist until :meth:`run`). Bad input raises
        :class:`tradespace.study.StudyError` naming the field and its allowed range."""
        from ..study import MAX_JOBS, load_study

        spec = load_study(path, max_jobs=max_jobs or MAX_JOBS)
        return cls(spec, store, Path(path))

    def __repr__(self) -> str:
        return (f"<tradespace.Study {self.name!r}: {self.n_jobs} jobs, axes "
                f"{list(self.axes)}, store {str(self.store.root)!r}>")

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def axes(self) -> dict[str, tuple]:
        """The swept parameters and their values (sampled ones: their distinct values)."""
        return self.spec.axes

    @property
    def n_jobs(self) -> int:
        return self.spec.n_jobs

    def keys(self) -> list[str]:
        """The job keys of this study file, in grid order."""
        return list(self.spec.iter_keys())

    def _refresh(self) -> None:
        from ..store.designs import include_refined

        self.spec = include_refined(self.spec, self.store)

    def run(self, jobs: int | None = None, *, executor: str = "local",
            retry_failed: bool = False, progress: bool = True, solver=None,
            oversubscribe: bool = False) -> RunSummary:
        """Run the jobs not stored yet, as ``tradespace run`` does (resumable: an
        interrupted run keeps what finished; run again to continue). ``jobs``: worker
        processes (default: all cores; at most the cores unless ``oversubscribe``).
        ``progress``: a progress line on stderr. Returns the run's
        :class:`~tradespace.pipeline.run.RunSummary` (``summary.format()`` is the CLI's
        text); the results are then in :meth:`runs`."""
        from ..pipeline.executors.local import worker_count
        from ..pipeline.run import run_study

        n = None if jobs is None else worker_count(jobs, oversubscribe=oversubscribe)
        summary = run_study(self.spec, self.store, executor=executor, n_workers=n,
                            retry_failed=retry_failed, solver=solver,
                            progress="auto" if progress else False,
                            executor_options={"oversubscribe": True} if oversubscribe
                            else None)
        self._refresh()
        return summary

    def status(self):
        """Done / failed / pending counts and the failures' reasons
        (:class:`~tradespace.pipeline.status.StudyStatus`, as ``tradespace status``)."""
        from ..pipeline.status import study_status

        self.store.check_readable()
        return study_status(self.spec, self.store)

    def runs(self, where: str | None = None, *, columns: Iterable[str] | None = None,
             sort: str | None = None, limit: int | None = None,
             all_rows: bool = False, timeout_s: float | None = None):
        """The runs rows of this study file's keys as a DataFrame, in grid order.

        where : a DuckDB filter over the runs columns (``"status = 'ok' AND
            savings_pct > 30"``), run in the sandbox of ``tradespace query``; a refused
            filter raises :class:`tradespace.store.QueryError` naming the problem.
        columns, sort, limit : as ``query --columns``, ``--sort``, ``--limit``.
        all_rows : also stored rows whose keys are not in this study file.
        timeout_s : the query's time limit (default 60 s, as ``query --timeout``).

        Choice columns are categoricals, as pandas reads the store;
        ``df.attrs["units"]`` and ``df.attrs["descriptions"]`` hold each column's unit
        and meaning (docs/database.md)."""
        from ..store import query_runs

        self.store.check_readable()
        grid = self.keys()
        extra = {} if timeout_s is None else {"timeout_s": timeout_s}
        df = query_runs(self.store, self.name, where=where,
                        columns=list(columns) if columns else None,
                        keys=None if all_rows else grid, order_by=sort, limit=limit,
                        grid_order=grid, montecarlo=self.spec.montecarlo, **extra)
        return _typed(df, df.columns)

    def _key(self, key: str) -> str:
        """The full key of this study that ``key`` is (or uniquely starts)."""
        from ..study import StudyError

        found = [k for k in self.keys() if k.startswith(key)] if key else []
        if len(found) != 1:
            why = "matches no job" if not found else f"matches {len(found)} jobs"
            raise StudyError(str(self.path or self.name), "key", key,
                             f"a key (or unique prefix) of the study's jobs; it {why}")
        return found[0]

    def trajectory(self, key: str):
        """One run's trajectory nodes (a unique key prefix is enough); empty for a
        failed run. ``df.attrs["units"]`` holds the units."""
        return self.trajectories([self._key(key)])

    def trajectories(self, keys: Iterable[str] | None = None):
        """The trajectory nodes of ``keys`` (default: every run of this study file),
        sorted by key and node; units in ``df.attrs["units"]``."""
        from ..store.schema import trajectory_columns

        self.store.check_readable()
        keys = self.keys() if keys is None else [self._key(k) for k in keys]
        df = self.store.read_trajectories(self.name, keys).reset_index(drop=True)
        units = {c.name: c.unit for c in trajectory_columns(len(df.columns))}
        df.attrs["units"] = {c: units[c] for c in df.columns if c in units}
        return df

    def to_xarray(self, *, trajectories: bool = False):
        """The runs as an :class:`xarray.Dataset` (:func:`tradespace.api.dataset.to_dataset`):
        a grid study has one dimension per axis, NaN (or "", or NaT) where a job failed
        or has not run; a sampled study has one dimension ``run``. Every variable carries
        CF ``units`` and ``long_name``. ``trajectories``: also the nodes, padded with
        NaN along a ``node`` dimension."""
        from .dataset import to_dataset

        self.store.check_readable()
        return to_dataset(self, trajectories=trajectories)

    def export(self, out: str | os.PathLike, format: str | None = None, *,
               force: bool = False) -> Path:
        """Write the runs to ``out`` as csv, parquet, netcdf or zarr (default: from the
        suffix: .csv, .parquet, .nc, .zarr), as ``tradespace export`` does."""
        from .dataset import export

        return export(self, Path(out), format, force=force)

    def report(self, out: str | os.PathLike | None = None):
        """Build the report of ``tradespace report`` in ``out`` (default
        ``reports/NAME``); returns its :class:`~tradespace.report.ReportResult`."""
        from ..report import build_report

        out_dir = Path(out) if out is not None else Path("reports") / self.name
        out_dir.mkdir(parents=True, exist_ok=True)
        return build_report(self.spec, self.store, out_dir)

    def _job(self, key: str):
        full = self._key(key)
        return next(j for j in self.spec.iter_jobs() if j.key == full)

    def params(self, key: str) -> dict[str, Any]:
        """One job's parameters by their study-file names: the study's fixed values
        and the job's axis values (a band as its ``(min, max)``)."""
        from ..study import job_axis_values

        return {**self.spec.fixed, **job_axis_values(self._job(key))}

    def solve(self, key: str, *, warm_from: str | None = None, **changes):
        """Re-solve one job of this study, optionally with parameters changed (e.g.
        ``study.solve(key, n_intervals=40)``; see :func:`solve`). Cold by default;
        ``warm_from``: the key of a stored run whose trajectory starts the solve (the
        job's own key, or its ``warm_start_from``, repeats the stored solve: a cold
        start may end in another local optimum than the stored warm-started one)."""
        warm = None
        if warm_from is not None:
            from ..pipeline.jobsolve import warm_from_trajectory

            nodes = self.trajectory(warm_from)
            if nodes.empty:
                raise StoreError(f"run {warm_from} of {self.name} has no stored "
                                 "trajectory to start from (failed or not run)")
            n = int(self.params(warm_from).get("n_arms") or PARAMS["n_arms"].default)
            arms = [c for c in nodes if c.startswith("arm") and c.endswith("_deg")
                    and int(c[3:-4]) > n]
            warm = warm_from_trajectory(nodes.drop(columns=[*arms, "key"]))
        return solve(**{**self.params(key), **changes}, warm=warm)


def solve(problem=None, *, options=None, warm=None, **params):
    """Solve one point and return its :class:`~tradespace.ocp.SkipSolution`.

    Either ``solve(problem, options=None)`` with a :class:`~tradespace.ocp.SkipProblem`
    and optionally :class:`~tradespace.ocp.SolveOptions` (as
    ``SkipEntrySolver.solve_problem``, README "Solving one point"), or
    ``solve(**params)`` with study parameters by their study-file names
    (docs/studies.md), e.g. ``solve(delta_i_target_deg=10, n_arms=8,
    n_intervals=20)``: unset ones take their defaults, and the point is solved exactly
    as a job of a study with these values. A bad name or value raises
    :class:`tradespace.study.StudyError` naming it and the allowed range. ``warm``: a
    warm start (a SkipSolution, a WarmStart or its dict form); default cold."""
    if problem is not None:
        if params:
            raise TypeError("solve: give a SkipProblem or study parameters, not both")
        from ..ocp import SkipEntrySolver

        return SkipEntrySolver(problem.vehicle, options=options,
                               limits=problem.limits).solve_problem(problem, warm)
    if options is not None:
        raise TypeError("solve: options go with a SkipProblem; give study parameters "
                        "such as n_intervals instead")
    from ..pipeline.config import JobConfig

    config = JobConfig.from_params(point_job(**params).params)
    return config.solve(config.solver(), warm)


def point_job(**params):
    """The one job (:class:`tradespace.study.Job`: key and canonical parameters) of a
    study that fixes ``params``; its key is the key a study job with these values has."""
    from ..study import parse_study

    return parse_study(_as_study_table(params), "solve()").jobs[0]


def _as_study_table(params: dict[str, Any]) -> dict:
    """``params`` (study parameters by name) as the sections of a one-job study file."""
    from ..study import PARAMS, StudyError

    table: dict[str, Any] = {"name": "solve"}
    for name, value in params.items():
        p = PARAMS.get(name)
        if p is None:
            raise StudyError("solve()", name, value,
                             f"a study parameter ({', '.join(sorted(PARAMS))})")
        if value is not None:
            value = list(value) if isinstance(value, tuple) else value
            table.setdefault(p.section, {})[name] = value
    return table
