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

A test marked explicitly keeps its mark; the others get the kind listed for them by
name in ``TEST_KIND``, else the kind of their module in ``MODULE_KIND`` (a module's
tests are mostly of one kind: a rough classification, by where the expected values of
most of its tests come from). ``pytest
--collect-only -q -m KIND`` counts them.
"""

from __future__ import annotations

import os
import tempfile

import pytest

# Compiled NLP derivatives are cached on disk (tradespace.ocp.codegen): the tests use a
# cache of their own, so they never depend on (or fill) the user's, unless
# TRADESPACE_CACHE is set explicitly (e.g. to reuse compiled libraries across runs).
os.environ.setdefault("TRADESPACE_CACHE", tempfile.mkdtemp(prefix="tradespace-test-cache-"))

KINDS = {
    "closed_form": "expected values from an analytic result computed in the test",
    "published": "expected values from a cited publication",
    "property": "an invariant, symmetry, bound, round trip or input check",
    "end_to_end": "a command or pipeline run through its public entry point",
    "fault": "an injected failure (kill, hang, signal, torn file) and the recovery",
}

MODULE_KIND = {
    "test_aero": "closed_form",
    "test_api": "end_to_end",
    "test_api_docs": "end_to_end",
    "test_notebook": "end_to_end",
    "test_betts": "published",
    "test_ci": "end_to_end",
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
    "test_codegen": "property",
    "test_compare": "end_to_end",
    "test_explorer": "end_to_end",
    "test_hardening": "fault",
    "test_report_readability": "property",
    "test_report_study": "end_to_end",
}


#: Tests whose kind differs from their module's (by function name).
TEST_KIND = {
    # fault injection
    "test_kill_and_resume_for_real": "fault",
    "test_sigterm_stops_the_sweep_like_ctrl_c": "fault",
    "test_local_pool_records_failures_and_finishes_the_rest": "fault",
    "test_serial_time_limit": "fault",
    "test_interrupt_then_resume": "fault",
    "test_temp_files_are_invisible_and_removed": "fault",
    "test_crash_during_compaction_is_repaired": "fault",
    "test_orphan_trajectories_are_removed": "fault",
    "test_store_locked_by_another_run": "fault",
    # end to end in property-default modules
    "test_local_cluster_results_equal_the_local_executor": "end_to_end",
    "test_cli_scheduler_option": "end_to_end",
    "test_resume_and_retry_failed_keep_one_row_per_key": "end_to_end",
    "test_warm_starts_and_one_solver_cache_per_worker": "end_to_end",
    # published values in other modules
    "test_comparison_equals_store_and_paper": "published",
    "test_plane_change_paper_case2": "published",
    # invariants in closed-form-default modules
    "test_mirrored_shell_and_bank_mirror_the_turn": "property",
    "test_float_numpy_casadi_agree": "property",
    "test_casadi_jacobian_matches_central_differences": "property",
    # independent computations in property-default modules
    "test_budget_against_an_independent_computation_and_the_plane_change": "closed_form",
    "test_node_loads_are_the_physics_at_every_node": "closed_form",
    "test_mission_cost_is_the_mission_budget": "closed_form",
}


#: Tests that may skip in CI too (by function name), and why a CI runner may lack what
#: they need.
MAY_SKIP_IN_CI = {
    "test_real_mounts": "mounts a tmpfs, which needs root (a CI runner need not be root)",
}


def in_ci() -> bool:
    """Whether the tests run in CI: ``CI`` set, and not empty, 0, false or no."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def _skip_reason(longrepr) -> str:
    """The reason of a skip report (pytest keeps it as (path, line, "Skipped: why"))."""
    reason = longrepr[2] if isinstance(longrepr, tuple) else str(longrepr)
    return reason.removeprefix("Skipped: ")


def _failed_in_ci(report):
    """``report`` (a skip) made a failure that says why."""
    report.outcome = "failed"
    report.longrepr = (f"skipped, and in CI (CI={os.environ.get('CI')}) a skip fails: "
                       f"{_skip_reason(report.longrepr)}")
    return report


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    """In CI, a test that skips (in its set-up or its body) fails instead, unless it
    is one of ``MAY_SKIP_IN_CI``."""
    report = yield
    if (report.skipped and not hasattr(report, "wasxfail") and in_ci()
            and item.originalname not in MAY_SKIP_IN_CI):
        return _failed_in_ci(report)
    return report


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector):
    """In CI, a test module skipped as a whole (``importorskip`` of a missing
    dependency) is a collection error instead."""
    report = yield
    if report.skipped and in_ci():
        return _failed_in_ci(report)
    return report


def pytest_configure(config):
    for name, text in KINDS.items():
        config.addinivalue_line("markers", f"{name}: {text}")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if any(item.get_closest_marker(k) for k in KINDS):
            continue
        kind = TEST_KIND.get(item.originalname) or MODULE_KIND.get(
            item.module.__name__.rsplit(".", 1)[-1], "property")
        item.add_marker(getattr(pytest.mark, kind))
