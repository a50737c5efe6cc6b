"""The runs row and trajectory recorded for a job's final outcome, and the code version.

A failed row's results are null (its best iterate in the ``best_iterate_*``
diagnostics) and every null result has its reason in ``null_reason``
(:func:`finish_results`); each row records its provenance (:func:`provenance`)."""

from __future__ import annotations

import datetime as _dt
import json
import subprocess
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..model.constants import INTERFACE_ALT_M
from ..study import Job, Study, canonical_json
from .tasks import Outcome


@lru_cache(maxsize=1)
def code_version() -> str:
    """Package version, plus the git commit when run from a checkout, and ``.dirty``
    when the package's own source (``tradespace/``, ``pyproject.toml``) differs from
    that commit. Changes elsewhere in the checkout (reports being written, studies,
    docs) do not make the code dirty."""
    try:
        from importlib.metadata import version
        v = version("tradespace")
    except Exception:  # pragma: no cover
        v = "unknown"
    here = Path(__file__).resolve().parents[1]  # the package directory
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, timeout=5,
                             capture_output=True, text=True, check=True).stdout.strip()
        top = Path(subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=here, timeout=5,
                                  capture_output=True, text=True, check=True).stdout.strip())
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                str(here), str(top / "pyproject.toml")],
                               cwd=here, timeout=5, capture_output=True, text=True).stdout
        v += f"+g{sha}" + (".dirty" if dirty.strip() else "")
    except Exception:
        pass
    return v


def ipopt_version() -> str:
    """Version of the IPOPT library CasADi's IPOPT plugin loads: from the library's
    ``GetIpoptVersion`` (IPOPT ≥ 3.14), else from CasADi's build record
    (``BUILD_IPOPT_VERSION`` in ``CasadiMeta.feature_list()``), else "unknown"."""
    import ctypes
    import os
    import re

    import casadi

    here = os.path.dirname(casadi.__file__)
    for name in sorted(os.listdir(here)):
        if not re.match(r"(lib)?ipopt(-\d+)?\.(so|dylib|dll)", name):
            continue
        try:
            lib = ctypes.CDLL(os.path.join(here, name))
            v = [ctypes.c_int() for _ in range(3)]
            lib.GetIpoptVersion(*(ctypes.byref(x) for x in v))
            return ".".join(str(x.value) for x in v)
        except (OSError, AttributeError):
            continue
    m = re.search(r"BUILD_IPOPT_VERSION=([\w.\-]+)", casadi.CasadiMeta.feature_list())
    return m.group(1) if m else "unknown"


@lru_cache(maxsize=1)
def versions() -> dict:
    """Library versions of this process: tradespace (with its git commit), CasADi,
    IPOPT, numpy, Python."""
    import platform

    out = {"tradespace": code_version(), "numpy": np.__version__,
           "python": platform.python_version()}
    try:
        import casadi

        out["casadi"] = casadi.__version__
        out["ipopt"] = ipopt_version()
    except Exception:  # pragma: no cover - CasADi is a dependency
        out.setdefault("casadi", "unavailable")
    return out


def versions_json() -> str:
    """:func:`versions` as canonical JSON (the ``versions_json`` column)."""
    return json.dumps(versions(), sort_keys=True)


def _utc(t: float) -> _dt.datetime:
    return _dt.datetime.fromtimestamp(t, _dt.timezone.utc)


def _num(v, cast=float):
    if v is None:
        return None
    try:
        x = cast(v)
    except (TypeError, ValueError):
        return None
    return x


def build_row(study: Study, job: Job | str, outcome: Outcome, *, attempts: int = 1,
              retry_reason: str | None = None, warm_distance: float | None = None
              ) -> tuple[dict, dict | None]:
    """The runs row and the trajectory (or None) recorded for a job's final outcome.

    ``job`` is the :class:`~tradespace.study.Job` (or its key, looked up in the study);
    ``warm_distance`` the normalised L1 distance to the warm-start source (None: cold).
    """
    from ..store.schema import RESULT_FIELDS, RUNS_COLUMNS, SOLVER_DIAGNOSTICS

    if isinstance(job, str):
        job = study.by_key[job]
    key = job.key
    p = job.params
    row: dict[str, Any] = {c.name: p[c.name] for c in RUNS_COLUMNS if c.name in p}
    row.update(key=key, study=study.name, params_json=canonical_json(p),
               model_version=study.model_version, code_version=code_version(),
               attempts=attempts, retry_reason=retry_reason, worker=outcome.worker,
               wall_s=outcome.finished - outcome.started, started_at=_utc(outcome.started),
               finished_at=_dt.datetime.now(_dt.timezone.utc),
               warm_start_from=outcome.warm_from if outcome.warm_used else None,
               warm_start_distance=warm_distance if outcome.warm_used else None,
               design_origin=job.origin)
    trajectory = None
    reasons = None
    run = {}
    if outcome.kind == "done":
        run = dict(outcome.result.run)
        reasons = run.pop("null_reasons", None)
        status = run.pop("status", None)
        row["status"] = status if status in ("ok", "failed") else "failed"
        row["solver_status"] = str(run.pop("solver_status", "") or "")
        row["message"] = str(run.pop("message", "") or "")
        if status not in ("ok", "failed"):
            row["solver_status"] = "invalid_output"
            row["message"] = f"solver returned status {status!r}; {row['message']}"
        row["iterations"] = _num(run.pop("iterations", None), int)
        row["solve_s"] = _num(run.pop("solve_s", None))
        row["build_s"] = _num(run.pop("build_s", None))
        row["plane_change_alt_km"] = INTERFACE_ALT_M / 1e3
        for name in (*RESULT_FIELDS, *SOLVER_DIAGNOSTICS):
            if name in run:
                row[name] = _num(run.pop(name))
        row.update(provenance(study, run))
        extra = {k: v for k, v in run.items() if k not in row}
        if extra:
            row["extra_json"] = json.dumps(extra, default=_jsonable, sort_keys=True)
        trajectory = outcome.result.trajectory
    else:
        row["status"] = "failed"
        row["solver_status"] = outcome.kind
        row["message"] = outcome.error or outcome.kind
        row.update(provenance(study, run))
    finish_results(row, reasons if isinstance(reasons, dict) else None)
    return row, trajectory


def provenance(study: Study, run: dict) -> dict:
    """The provenance columns of a row: the versions and solver options the solver
    reported (popped from ``run``; the versions default to this process's) and the
    study file's hash."""
    out = {"study_hash": getattr(study, "source_hash", "") or None}
    for name in ("versions_json", "solver_options_json"):
        v = run.pop(name, None)
        out[name] = v if isinstance(v, str) or v is None else json.dumps(
            v, default=_jsonable, sort_keys=True)
    if out["versions_json"] is None:
        out["versions_json"] = versions_json()
    return out


def finish_results(row: dict, reasons: dict | None = None) -> dict:
    """The failed-row rule and the null reasons (in place): a failed row's results go
    to the ``best_iterate_*`` diagnostics and are nulled; ``null_reason`` says why each
    null result is null (``reasons``: column → reason, from the solver)."""
    from ..store.schema import failed_row_results, null_reason

    failed_row_results(row)
    row["null_reason"] = null_reason(row, reasons)
    return row


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)
