"""Per-design summaries of the Monte Carlo samples, joined to the runs rows when read.

The summaries (:data:`~tradespace.store.schema.SUMMARY_COLUMNS`) are computed from the
``samples`` table each time the runs are read (:meth:`tradespace.store.Store.
read_runs_view`, which ``read_runs``, ``query`` and the reports use), never written into
the runs rows: a run's row stays the row its solve wrote, and a sample added later is
counted at once. Percentiles are over the design's samples whose outcome is ``ok``
(linear interpolation between order statistics, numpy's and pandas' default); the
failure count is over all its samples. A design whose samples all failed has null
percentiles, with the reason appended to its ``null_reason``. The samples summarised are
those of one Monte Carlo setting (``mc_key``): the one given, else the setting of the
most recently stored sample; a study's reads count its first ``n`` samples per design
(:func:`first_samples`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from .schema import SUMMARY_COLUMNS

#: Summary column → (samples column, transform) of its percentile.
PERCENTILES = {
    "dv_total_mps_p50": ("dv_total_mps", 50, None),
    "dv_total_mps_p99": ("dv_total_mps", 99, None),
    "delta_i_miss_deg_p99": ("delta_i_miss_deg", 99, np.abs),
    "peak_heat_rate_w_cm2_p99": ("peak_heat_rate_w_cm2", 99, None),
    "peak_load_factor_g_p99": ("peak_load_factor_g", 99, None),
}
SUMMARY_NAMES = tuple(c.name for c in SUMMARY_COLUMNS)


def latest_mc_key(samples: pa.Table) -> str | None:
    """The ``mc_key`` of the most recently stored sample (None without samples)."""
    if samples.num_rows == 0:
        return None
    i = pc.index(samples.column("finished_at"), pc.max(samples.column("finished_at")))
    return samples.column("mc_key")[max(i.as_py(), 0)].as_py()


def first_samples(samples: pa.Table, n: int | None) -> pa.Table:
    """The samples of index below ``n`` (all when None): a study whose ``n`` was
    lowered after more were flown counts its first ``n`` per design, the samples it
    would have flown (a sample depends only on the seed and its index)."""
    if n is None or samples.num_rows == 0:
        return samples
    return samples.filter(pc.less(samples.column("sample"), int(n)))


def _percentile(values: pd.Series, q: float) -> float:
    v = values.to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    return float(np.percentile(v, q)) if v.size else float("nan")


def design_summaries(samples: pd.DataFrame) -> pd.DataFrame:
    """One row per ``run_key``: the summary columns of its samples."""
    rows = []
    for run_key, g in samples.groupby("run_key", sort=True, observed=True):
        ok = g[g["outcome"].astype(str) == "ok"]
        row = {"key": run_key, "mc_samples": len(g), "mc_failed": len(g) - len(ok)}
        for name, (col, q, fn) in PERCENTILES.items():
            vals = ok[col] if fn is None else fn(ok[col])
            row[name] = _percentile(vals, q)
        fails = g.loc[g["outcome"].astype(str) != "ok", "outcome"].astype(str)
        row["_why"] = None if len(ok) else (
            f"{', '.join(PERCENTILES)}: no sample of the {len(g)} flown succeeded ("
            + ", ".join(f"{o} {n}" for o, n in fails.value_counts().sort_index().items())
            + ")")
        rows.append(row)
    return pd.DataFrame(rows, columns=["key", *SUMMARY_NAMES, "_why"])


def with_summaries(runs: pa.Table, samples: pa.Table) -> pa.Table:
    """``runs`` with the summary columns of ``samples`` (one setting) appended; a
    design without samples gets nulls there (and no reason: it was not flown)."""
    df = design_summaries(samples.select(
        ["run_key", "outcome", *{c for c, _, _ in PERCENTILES.values()}]).to_pandas())
    index = {k: i for i, k in enumerate(df["key"])}
    at = [index.get(k) for k in runs.column("key").to_pylist()]
    for c in SUMMARY_COLUMNS:
        vals = df[c.name].to_numpy()
        col = [None if i is None or pd.isna(vals[i]) else vals[i].item() for i in at]
        runs = runs.append_column(c.field(), pa.array(col, type=c.type))
    why = df["_why"].to_numpy()
    reasons = [r if i is None or why[i] is None else "; ".join(x for x in (r, why[i]) if x)
               for r, i in zip(runs.column("null_reason").to_pylist(), at, strict=True)]
    i = runs.column_names.index("null_reason")
    return runs.set_column(i, runs.field(i), pa.array(reasons, type=pa.string()))
