"""The refinement rule (tradespace.pipeline.refine): exact hypervolume, closed-form EHVI, and
``propose``: n distinct in-bounds points, deterministic, better than random on ZDT1."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import qmc

from tradespace.pipeline import refine as R


def test_hypervolume_2d_hand_computed():
    # staircase (1,3), (2,2), (3,1) under ref (4,4): 1·1 + 1·2 + 1·3 = 6; a dominated
    # point (3,3) and one outside the reference box (5, 0.5) add nothing
    Y = np.array([[2, 2], [1, 3], [3, 3], [3, 1], [5, 0.5]], dtype=float)
    assert R.hypervolume_2d(Y, (4, 4)) == pytest.approx(6.0, abs=1e-12)
    assert R.hypervolume_2d(Y[:1], (4, 4)) == pytest.approx(4.0)
    assert R.hypervolume_2d(np.empty((0, 2)), (4, 4)) == 0.0
    assert R.hypervolume(Y, np.array([4.0, 4.0])) == pytest.approx(6.0)


def test_hypervolume_3d_hand_computed():
    # under ref (3,3,3) the boxes [1,3]×[2,3]×[0,3] and [2,3]×[1,3]×[0,3]:
    # (1,2,0): 2·1·3 = 6; (2,1,0): 1·2·3 = 6; overlap [2,3]×[2,3]×[0,3] = 3 → 9
    Y = np.array([[1, 2, 0], [2, 1, 0]], dtype=float)
    assert R.hypervolume(Y, np.array([3.0, 3.0, 3.0])) == pytest.approx(9.0)


def test_ehvi_closed_form_matches_monte_carlo():
    rng = np.random.default_rng(0)
    front = np.array([[0.1, 0.8], [0.3, 0.5], [0.6, 0.2], [0.9, 0.1]])
    ref = np.array([1.1, 1.1])
    mu, sd = rng.uniform(0, 1, (4, 2)), rng.uniform(0.02, 0.3, (4, 2))
    exact = R.ehvi_2d(mu, sd, front, ref)
    base = R.hypervolume_2d(front, ref)
    for i in range(4):
        draws = mu[i] + sd[i] * rng.standard_normal((3000, 2))
        hvi = np.array([R.hypervolume_2d(np.vstack([front, y]), ref) - base for y in draws])
        # 4 standard errors of the Monte-Carlo mean
        assert abs(exact[i] - hvi.mean()) <= 4 * hvi.std() / np.sqrt(len(hvi)) + 1e-12
    # zero spread: the improvement itself
    y = np.array([[0.2, 0.3]])
    hvi = R.hypervolume_2d(np.vstack([front, y]), ref) - base
    assert R.ehvi_2d(y, np.full((1, 2), 1e-12), front, ref)[0] == pytest.approx(hvi)


def zdt1(X):
    f1, g = X[:, 0], 1 + 9 * X[:, 1]
    return np.column_stack([f1, g * (1 - np.sqrt(f1 / g))])


def test_propose_distinct_in_bounds_and_deterministic():
    X = qmc.Sobol(3, scramble=True, seed=5).random(16)
    X[:, 2] = np.round(X[:, 2] * 4) / 4  # an integer parameter with 5 levels
    Y = np.column_stack([zdt1(X[:, :2])[:, 0] + X[:, 2], zdt1(X[:, :2])[:, 1]])
    P = R.propose(X, Y, 6, integer_dims={2: 5}, seed=3)
    assert P.shape == (6, 3)
    assert np.all((P >= 0) & (P <= 1))
    assert set(np.round(P[:, 2] * 4, 12)) <= {0.0, 1.0, 2.0, 3.0, 4.0}
    assert len(np.unique(P, axis=0)) == 6
    assert np.abs(P[:, None] - X[None]).max(axis=2).min() > 1e-9  # none already solved
    np.testing.assert_array_equal(P, R.propose(X, Y, 6, integer_dims={2: 5}, seed=3))


def test_propose_from_caller_candidates_and_too_few():
    X = np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.2]])
    Y = zdt1(X)
    C = np.array([[0.0, 0.0], [0.25, 0.0], [0.75, 0.0], [0.25, 0.0]])
    P = R.propose(X, Y, 2, candidates=C)
    assert {tuple(p) for p in P} == {(0.25, 0.0), (0.75, 0.0)}
    with pytest.raises(ValueError, match="distinct new candidate"):
        R.propose(X, Y, 3, candidates=C)


def test_propose_beats_random_points_on_zdt1():
    """16 initial Sobol designs, 8 more by the rule or uniformly at random: the median
    hypervolume gain over 5 seeds is larger by the rule, and by a clear margin (it was
    1.36 vs 0.11 with the reference point (1.1, 11))."""
    ref = (1.1, 11.0)
    gain_rule, gain_random = [], []
    for seed in range(5):
        X0 = qmc.Sobol(2, scramble=True, seed=100 + seed).random(16)
        Y0 = zdt1(X0)
        hv0 = R.hypervolume_2d(Y0, ref)
        P = R.propose(X0, Y0, 8, seed=seed)
        Xr = np.random.default_rng(seed).random((8, 2))
        gain_rule.append(R.hypervolume_2d(np.vstack([Y0, zdt1(P)]), ref) - hv0)
        gain_random.append(R.hypervolume_2d(np.vstack([Y0, zdt1(Xr)]), ref) - hv0)
    assert np.median(gain_rule) > 2 * np.median(gain_random)
    assert sum(a > b for a, b in zip(gain_rule, gain_random, strict=True)) >= 4


def test_default_objectives_are_runs_columns():
    from tradespace.pipeline.refine import DEFAULT_OBJECTIVES
    from tradespace.store.schema import runs_schema

    assert set(DEFAULT_OBJECTIVES) <= set(runs_schema().names)
