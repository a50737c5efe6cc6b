"""A study's runs as an :class:`xarray.Dataset`, and the files of ``tradespace export``.

Layout of the dataset (:func:`to_dataset`):

* **Grid studies** (``[grid]`` only): one dimension per axis, in the study's axis order,
  its coordinate the axis values (a band axis such as ``mid_alt_band_km``: labels
  ``"50-60"`` or ``"none"``, with the band edges as coordinates ``mid_alt_min_km`` and
  ``mid_alt_max_km`` along it). Every other runs column is a variable over all
  dimensions; where a job failed its results are NaN, and where a job has no stored
  row every variable is NaN (text: ``""``; ``status``: ``"pending"``).
* **Sampled studies** (with ``[design]``): one dimension ``run`` (the jobs in study
  order); the key and every swept parameter are coordinates along it.
* **Trajectories** (``trajectories=True``): each node column as a variable
  ``trajectory_<column>`` over the run dimensions and ``node``, padded with NaN after a
  run's last node (and all NaN for a failed run); ``trajectory_nodes`` holds each
  run's node count.

Every variable and coordinate carries CF ``units`` (UDUNITS spelling: ``W cm-2``,
``percent``; a load factor in standard gravities as ``1`` with the unit in its
``long_name``) and ``long_name``, from the schema registry (docs/database.md).
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from ..study import PARAMS

FORMATS = {"csv": ".csv", "parquet": ".parquet", "netcdf": ".nc", "zarr": ".zarr"}
#: Schema units → CF (UDUNITS) units; a unit not listed is written as it is.
CF_UNITS = {"": "1", "%": "percent", "W/cm^2": "W cm-2", "kJ/cm^2": "kJ cm-2",
            "m/s": "m s-1", "deg/s": "deg s-1", "g": "1"}
#: The netCDF engine (h5netcdf: HDF5 via h5py, no C library of its own).
NETCDF_ENGINE = "h5netcdf"


def cf_attrs(name: str, unit: str, description: str) -> dict[str, str]:
    """CF ``units`` and ``long_name`` of a column (a load factor in g, which UDUNITS
    would read as grams, is dimensionless with the unit named in its long name)."""
    long_name = description.rstrip(".").split(". ")[0] or name
    if unit == "g":
        long_name += " (in standard gravities, g0 = 9.80665 m/s^2)"
    return {"units": CF_UNITS.get(unit, unit), "long_name": long_name}


def _registry():
    from ..store.schema import RUNS_COLUMNS, trajectory_columns

    cols = {c.name: c for c in RUNS_COLUMNS}
    traj = {c.name: c for c in trajectory_columns(12)}
    return cols, traj


def _axis_coords(study, runs_cols) -> tuple[dict, dict]:
    """Dimension coordinates (name → values) of a grid study's axes, and the band
    edges as extra coordinates along their band's dimension."""
    dims, extra = {}, {}
    for axis, values in study.spec.grid.items():
        p = PARAMS[axis]
        if p.kind == "band":
            dims[axis] = ["none" if v is None else f"{v[0]:g}-{v[1]:g}" for v in values]
            for j, col in enumerate(p.columns):
                extra[col] = (axis, [np.nan if v is None else float(v[j]) for v in values])
        else:
            dims[axis] = list(values)
    return dims, extra


def _column(series: pd.Series, shape, where: np.ndarray, fill_status: bool):
    """One runs column placed on the grid: ``where`` is each row's flat grid index."""
    n = math.prod(shape)
    s = series
    if isinstance(s.dtype, pd.CategoricalDtype) or s.dtype == object:
        out = np.full(n, "pending" if fill_status else "", dtype=object)
        out[where] = s.astype(object).where(s.notna(), "").astype(str).to_numpy()
    elif pd.api.types.is_datetime64_any_dtype(s):
        out = np.full(n, np.datetime64("NaT"), dtype="datetime64[ns]")
        out[where] = s.dt.tz_convert(None).to_numpy(dtype="datetime64[ns]")
    elif pd.api.types.is_bool_dtype(s) and len(where) == n and not s.isna().any():
        out = np.zeros(n, dtype=bool)
        out[where] = s.to_numpy(dtype=bool)
    else:
        out = np.full(n, np.nan)
        out[where] = s.to_numpy(dtype=float, na_value=np.nan)
    return out.reshape(shape)


def _placed(study, runs: pd.DataFrame):
    """The dims, their sizes and each stored row's flat index in the study's job
    order (rows of other keys dropped)."""
    keys = study.keys()
    if study.spec.design is None:
        dims = tuple(study.spec.grid)
        shape = tuple(len(v) for v in study.spec.grid.values())
    else:
        dims, shape = ("run",), (len(keys),)
    index = {k: i for i, k in enumerate(keys)}
    runs = runs[runs.key.isin(index)]
    return dims, shape, runs, runs.key.map(index).to_numpy(dtype=int), keys


def to_dataset(study, *, trajectories: bool = False):
    """The runs of ``study`` (:class:`tradespace.api.Study`) as an xarray Dataset
    (layout: the module's docstring)."""
    import xarray as xr

    cols, _ = _registry()
    runs = study.runs()
    dims, shape, runs, where, keys = _placed(study, runs)
    coords: dict = {}
    if study.spec.design is None:
        axis_values, extra = _axis_coords(study, runs.columns)
        coords.update({a: (a, v) for a, v in axis_values.items()})
        coords.update(extra)
    else:
        coords["key"] = ("run", keys)
        for p in study.axes:
            for c in PARAMS[p].columns:
                coords[c] = ("run", _column(runs[c], shape, where, False))
    skip = set(coords) | (set() if study.spec.design is None else {"key"})
    data = {c: (dims, _column(runs[c], shape, where, c == "status"))
            for c in runs.columns if c not in skip}
    ds = xr.Dataset(data, coords=coords)
    for name in list(ds.variables):
        if name in cols:
            attrs = cf_attrs(name, cols[name].unit, cols[name].description)
            if ds[name].dtype.kind == "M":   # times: xarray writes their CF units
                del attrs["units"]
            ds[name].attrs.update(attrs)
    ds.attrs.update(_global_attrs(study))
    if trajectories:
        ds = ds.merge(_trajectory_vars(study, dims, shape, keys))
    return ds


def _global_attrs(study) -> dict:
    from ..pipeline.rows import code_version

    return {"title": f"tradespace study {study.name}",
            "description": study.spec.description or "",
            "source": f"tradespace {code_version()}", "Conventions": "CF-1.10",
            "study": study.name, "study_hash": study.spec.source_hash or "",
            "layout": "grid: one dimension per axis" if study.spec.design is None
            else "sampled design: one dimension 'run'"}


def _trajectory_vars(study, dims, shape, keys):
    """The trajectory nodes as NaN-padded variables over ``dims`` and ``node``."""
    import xarray as xr

    _, tcols = _registry()
    traj = study.trajectories(keys)
    index = {k: i for i, k in enumerate(keys)}
    counts = traj.groupby("key").size() if len(traj) else pd.Series(dtype=int)
    n_nodes = int(counts.max()) if len(counts) else 0
    flat = traj.key.map(index).to_numpy(dtype=int)
    node = traj.node.to_numpy(dtype=int)
    n_runs = math.prod(shape)
    out = {}
    for c in traj.columns:
        if c in ("key", "node") or not traj[c].notna().any():
            continue
        a = np.full((n_runs, n_nodes), np.nan)
        a[flat, node] = traj[c].to_numpy(dtype=float, na_value=np.nan)
        var = xr.DataArray(a.reshape(*shape, n_nodes), dims=(*dims, "node"))
        col = tcols[c]
        var.attrs.update(cf_attrs(c, col.unit, col.description))
        out[f"trajectory_{c}"] = var
    nodes = np.zeros(n_runs, dtype="int32")
    nodes[counts.index.map(index).to_numpy(dtype=int)] = counts.to_numpy()
    out["trajectory_nodes"] = xr.DataArray(
        nodes.reshape(shape), dims=dims,
        attrs={"units": "1", "long_name": "Number of trajectory nodes of the run "
               "(the trajectory variables are NaN beyond it)"})
    return xr.Dataset(out, coords={"node": np.arange(n_nodes)})


def format_of(out: Path, fmt: str | None) -> str:
    """The export format: ``fmt``, else from the suffix of ``out``."""
    from ..study import StudyError

    if fmt is None:
        by_suffix = {v: k for k, v in FORMATS.items()}
        fmt = by_suffix.get(out.suffix.lower())
        if fmt is None:
            raise StudyError("export", "format", out.suffix or str(out),
                             "one of " + ", ".join(FORMATS) + " (or a path ending in "
                             + ", ".join(FORMATS.values()) + ")")
    if fmt not in FORMATS:
        raise StudyError("export", "format", fmt, "one of " + ", ".join(FORMATS))
    return fmt


def export(study, out: Path, fmt: str | None = None, *, force: bool = False) -> Path:
    """Write ``study``'s runs (this study file's keys) to ``out``: ``csv`` (every
    column, full precision), ``parquet`` (the stored column types and unit metadata),
    ``netcdf`` or ``zarr`` (:func:`to_dataset` with the trajectories). The file (or
    Zarr directory) is written beside ``out`` under a temporary name and renamed into
    place, so a failed export leaves no partial output; an existing ``out`` is
    replaced only with ``force``."""
    from ..study import StudyError

    fmt = format_of(out, fmt)
    if os.path.lexists(out) and not force:
        raise StudyError("export", "out", str(out),
                         "a path that does not exist yet (or force=True, --force)")
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    _remove(tmp)
    try:
        _write(study, tmp, fmt)
        if out.is_dir() and not out.is_symlink():
            shutil.rmtree(out)
        os.replace(tmp, out)
    finally:
        _remove(tmp)
    return out


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif os.path.lexists(path):
        path.unlink()


def _write(study, path: Path, fmt: str) -> None:
    if fmt == "csv":
        study.runs().to_csv(path, index=False)
    elif fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        from ..store.schema import runs_schema

        df = study.runs()
        schema = runs_schema()
        table = pa.Table.from_pandas(df, preserve_index=False)
        table = table.cast(pa.schema([schema.field(c) for c in df.columns],
                                     metadata=schema.metadata))
        pq.write_table(table, path)
    elif fmt == "netcdf":
        study.to_xarray(trajectories=True).to_netcdf(path, engine=NETCDF_ENGINE)
    else:
        # Zarr format 2 with consolidated metadata: readable by every Zarr reader
        study.to_xarray(trajectories=True).to_zarr(path, mode="w", zarr_format=2,
                                                   consolidated=True)
