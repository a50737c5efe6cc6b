"""The rigid mode, free ≤ min(rigid, banded) with the total-ΔV objective, and the
actuator rate limits."""

from __future__ import annotations

import numpy as np
import pytest

from tradespace.model.aero import MorphingAeroshell
from tradespace.model.constants import DEG
from tradespace.ocp import Limits, SkipEntrySolver, SolveOptions, Target
from tradespace.ocp.skip import make_bounds, max_ld_arm_centers_deg
from tradespace.study.parameters import MODES

N = 30
TARGET = Target("delta_i", 10.0)


@pytest.fixture(scope="module")
def solver():
    return SkipEntrySolver(MorphingAeroshell(),
                           options=SolveOptions(n_intervals=N, objective="interface_sum"))


@pytest.fixture(scope="module")
def solutions(solver):
    return {m: solver.solve(TARGET, mode=m) for m in ("max_ld", "rigid", "free")}


def test_rigid_is_a_registry_mode_after_the_existing_ones():
    assert MODES[:2] == ("max_ld", "free") and "rigid" in MODES


def test_rigid_bounds_fix_the_arms_and_free_alpha_and_bank():
    v = MorphingAeroshell()
    b = make_bounds(v, N, TARGET, mode="rigid")
    shape = max_ld_arm_centers_deg(v.n_arms) * DEG
    lb, ub = np.asarray(b.u_lb), np.asarray(b.u_ub)
    assert np.array_equal(lb[:, :8], ub[:, :8]) and np.allclose(lb[:, :8], shape)
    free = make_bounds(v, N, TARGET, mode="free")
    assert np.array_equal(lb[:, 8:], np.asarray(free.u_lb)[:, 8:])
    assert np.array_equal(ub[:, 8:], np.asarray(free.u_ub)[:, 8:])


def test_rigid_shape_is_constant_over_the_skip(solutions):
    s = solutions["rigid"]
    assert s.success, s.message
    shape = max_ld_arm_centers_deg(8) * DEG
    assert np.all(np.abs(s.U[:, :8] - shape) < 1e-12)
    assert s.U.shape == (N, 10)


def test_free_not_worse_than_rigid_or_banded(solutions):
    dv = {m: s.dv_total_mps for m, s in solutions.items()}
    assert all(s.success for s in solutions.values()), dv
    best = min(dv["rigid"], dv["max_ld"])
    assert dv["free"] <= best * (1 + 1e-6), dv
    labels = [a[0] for a in solutions["free"].attempts]
    assert "free<-max_ld" in labels and "free<-rigid" in labels


# --- rate limits ----------------------------------------------------------------------

def _rates_deg_s(sol, cols):
    """|u_{k+1} − u_k| / (t_f/N) of the stored controls, per column [deg/s]."""
    return np.abs(np.diff(sol.U[:, cols], axis=0)) / DEG / (sol.tf / sol.U.shape[0])


def test_arm_rate_limit_holds_and_is_the_same_compiled_or_interpreted(monkeypatch):
    from tradespace.ocp import BuildCache

    lim = Limits(arm_rate_deg_s=0.05)
    o = SolveOptions(n_intervals=N)
    s = SkipEntrySolver(MorphingAeroshell(), options=o, limits=lim, cache=BuildCache()).solve(
        TARGET, mode="free")
    assert s.success, s.message
    r = _rates_deg_s(s, slice(0, 8))
    assert r.max() <= 0.05 * (1 + 1e-6) and r.max() > 0.04  # held, and binding
    monkeypatch.setenv("TRADESPACE_CODEGEN", "0")
    solver = SkipEntrySolver(MorphingAeroshell(), options=o, limits=lim, cache=BuildCache())
    assert not solver.ms.compiled
    c = solver.solve(TARGET, mode="free")
    assert c.success, c.message
    assert np.max(np.abs(c.U - s.U)) < 1e-8 and abs(c.tf - s.tf) < 1e-6


def test_a_tight_rate_limit_costs_delta_v(solutions):
    o = SolveOptions(n_intervals=N, objective="interface_sum")
    # the arms: free morphing under an arm-rate limit is no better than unlimited
    arm = SkipEntrySolver(MorphingAeroshell(), options=o, limits=Limits(arm_rate_deg_s=0.05))
    a = arm.solve(TARGET, mode="free")
    assert a.success, a.message
    assert _rates_deg_s(a, slice(0, 8)).max() <= 0.05 * (1 + 1e-6)
    assert a.dv_total_mps >= solutions["free"].dv_total_mps * (1 - 1e-6)
    # the bank (a Python option): binding on the rigid shell, and it costs ΔV
    bank = SkipEntrySolver(MorphingAeroshell(), options=o, limits=Limits(bank_rate_deg_s=0.05))
    b = bank.solve(TARGET, mode="rigid")
    assert b.success, b.message
    rb = _rates_deg_s(b, slice(9, 10))
    assert rb.max() <= 0.05 * (1 + 1e-6)
    assert _rates_deg_s(solutions["rigid"], slice(9, 10)).max() > 0.05  # it binds
    assert b.dv_total_mps > solutions["rigid"].dv_total_mps


def test_rate_limit_maps_from_the_registry():
    from tradespace.pipeline.config import JobConfig
    from tradespace.study import job_key

    cfg = JobConfig.from_params({"delta_i_target_deg": 5.0, "max_arm_rate_deg_s": 2.0})
    lim = cfg.problem.limits
    assert lim.arm_rate_deg_s == 2.0 and "arm_rate_deg_s" in lim.active()
    assert JobConfig.from_params({"delta_i_target_deg": 5.0}).problem.limits.active() == ()
    base = {"delta_i_target_deg": 5.0}
    assert job_key({**base, "max_arm_rate_deg_s": None}) == job_key(base)  # unset: no key change
    assert job_key({**base, "max_arm_rate_deg_s": 2.0}) != job_key(base)
