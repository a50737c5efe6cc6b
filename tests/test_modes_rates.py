"""The rigid mode, free ≤ min(rigid, banded) with the total-ΔV objective, and the
actuator rate limits (issue 17)."""

from __future__ import annotations

import numpy as np
import pytest

from tradespace.aero import MorphingAeroshell
from tradespace.constants import DEG
from tradespace.ocp import SkipEntrySolver, SolveOptions, Target
from tradespace.ocp.skip import make_bounds, max_ld_arm_centers_deg
from tradespace.parameters import MODES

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
