"""tradespace: trade studies of shape-morphing aeroshells for skip-entry plane change.

The public API (docs/api.md) is loaded on first use, so ``import tradespace`` stays
cheap::

    import tradespace as ts
    study = ts.Study.load("studies/geometry_trade.toml", store="data")
    runs = study.runs(where="status = 'ok'")

Names: :class:`Study` (a study file with its store: ``run``, ``runs``, ``trajectory``,
``trajectories``, ``to_xarray``, ``export``, ``report``, ``solve``), :func:`solve` (one
point), :func:`load_study` (the validated study file alone), :func:`column_units`,
and the errors :class:`StudyError`, :class:`QueryError` and :class:`StoreError`.
"""

from __future__ import annotations

import importlib

#: Public name → the module that defines it (imported on first use).
_LAZY = {
    "Study": "tradespace.api",
    "solve": "tradespace.api",
    "column_units": "tradespace.api",
    "load_study": "tradespace.study",
    "StudyError": "tradespace.study",
    "QueryError": "tradespace.store",
    "StoreError": "tradespace.store",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'tradespace' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
