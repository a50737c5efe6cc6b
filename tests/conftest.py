"""The kind of each test, as a marker (``pytest -m published``, ``--collect-only``).

Every test has exactly one kind, by what its expected values come from:

- ``closed_form``: an analytic result computed in the test (Newtonian flat plate,
  circular orbit, Hohmann burns, 2 V_c sin(Δi/2), ...);
- ``published``: a number from the literature, cited where it is used (Betts' optima,
  the paper's tables, Anderson's cone values, ...);
- ``property``: an invariant or relation that must hold whatever the numbers are
  (symmetries, conservation laws, bounds, round trips, schemas, input errors);
- ``end_to_end``: a command or pipeline run through its public entry point with the
  outcome checked (CLI, run_study, reports, real solves through the job solver);
- ``fault``: an injected failure (a killed or hung worker, a signal, a torn file) and
  what the system does about it.

A test marked explicitly keeps its mark; the others get the kind of their module in
``MODULE_KIND`` below (a module's tests are mostly of one kind). ``pytest
--collect-only -q -m KIND`` counts them.
"""

from __future__ import annotations

import pytest

KINDS = {
    "closed_form": "expected values from an analytic result computed in the test",
    "published": "expected values from a cited publication",
    "property": "an invariant, symmetry, bound, round trip or input check",
    "end_to_end": "a command or pipeline run through its public entry point",
    "fault": "an injected failure (kill, hang, signal, torn file) and the recovery",
}

MODULE_KIND = {
    "test_aero": "closed_form",
    "test_betts": "published",
    "test_cli": "end_to_end",
    "test_dask": "fault",
    "test_dynamics": "closed_form",
    "test_heating": "closed_form",
    "test_imports": "property",
    "test_limits_mission": "property",
    "test_ocp": "property",
    "test_orbit": "closed_form",
    "test_parameters": "property",
    "test_report": "end_to_end",
    "test_runner": "end_to_end",
    "test_schema_store": "property",
    "test_sensitivity": "end_to_end",
    "test_solves": "end_to_end",
    "test_study": "property",
}


def pytest_configure(config):
    for name, text in KINDS.items():
        config.addinivalue_line("markers", f"{name}: {text}")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if any(item.get_closest_marker(k) for k in KINDS):
            continue
        kind = MODULE_KIND.get(item.module.__name__.rsplit(".", 1)[-1], "property")
        item.add_marker(getattr(pytest.mark, kind))
