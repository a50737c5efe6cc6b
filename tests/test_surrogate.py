"""The Gaussian-process surrogate (tradespace.study.surrogate) against scikit-learn's own
posterior, and the Kriging-believer batches of the refinement rule built on it.

scikit-learn's ``GaussianProcessRegressor`` with the same kernel and noise, its
hyperparameter optimiser off (``optimizer=None``) and its own output standardisation
(``normalize_y=True``), is an independent implementation of the same posterior: mean
and standard deviation must agree to round-off. The data sit far from unit scale
(values ~1e5, spread ~3e4), so a prediction left in standardised units, or without the
mean added back, is off by orders of magnitude.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import qmc
from sklearn.gaussian_process import GaussianProcessRegressor

from tradespace.pipeline import refine as R
from tradespace.study.surrogate import GaussianProcess

pytestmark = pytest.mark.property


def _data(n: int = 40, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = rng.random((n, 2))
    y = 1e5 + 3e4 * np.sin(3.0 * X[:, 0]) * np.cos(2.0 * X[:, 1]) + 50.0 * rng.standard_normal(n)
    return X, y, rng.random((60, 2))


@pytest.fixture(scope="module")
def fitted():
    """The data and the surrogate fitted on them (hyperparameters by scikit-learn)."""
    X, y, Xs = _data()
    return X, y, Xs, GaussianProcess.fit(X, y, seed=0)


def _sklearn(gp: GaussianProcess, X, y, *, normalize=True) -> GaussianProcessRegressor:
    """scikit-learn's regressor with ``gp``'s fitted latent kernel and noise, fixed."""
    return GaussianProcessRegressor(gp.kernel, alpha=gp.noise, normalize_y=normalize,
                                    optimizer=None).fit(X, y)


def test_mean_and_sigma_equal_scikit_learn_s(fitted):
    X, y, Xs, gp = fitted
    assert gp.y_std > 1e4 and abs(gp.y_mean - 1e5) < 2e4
    mu, sd = gp.predict(Xs, return_std=True)
    mu_sk, sd_sk = _sklearn(gp, X, y).predict(Xs, return_std=True)
    np.testing.assert_allclose(mu, mu_sk, rtol=1e-10)
    np.testing.assert_allclose(sd, sd_sk, rtol=1e-6, atol=1e-9 * gp.y_std)
    assert sd.max() > 100.0     # σ in the output's units (m/s-like), not standardised
    np.testing.assert_allclose(gp.predict(Xs), mu_sk, rtol=1e-10)


def test_conditioning_on_believed_points_equals_scikit_learn_s(fitted):
    """with_points keeps the hyperparameters and the standardisation of the first fit
    and conditions on the extra points: scikit-learn fitted on all points, on the
    output standardised with the first fit's mean and spread."""
    X, y, Xs, gp = fitted
    X_new = np.array([[0.5, 0.5], [0.9, 0.1]])
    y_new = gp.predict(X_new) + np.array([3e3, -2e3])
    both = gp.with_points(X_new, y_new)
    Xa, ya = np.vstack([X, X_new]), np.concatenate([y, y_new])
    sk = _sklearn(gp, Xa, (ya - gp.y_mean) / gp.y_std, normalize=False)
    m, s = sk.predict(Xs, return_std=True)
    mu, sd = both.predict(Xs, return_std=True)
    np.testing.assert_allclose(mu, gp.y_mean + gp.y_std * m, rtol=1e-10)
    np.testing.assert_allclose(sd, gp.y_std * s, rtol=1e-6, atol=1e-9 * gp.y_std)


def test_posterior_samples_have_scikit_learn_s_mean_and_spread(fitted):
    """4000 joint draws at 5 points: their mean within 4 standard errors of
    scikit-learn's posterior mean, their spread within 5 % of its σ."""
    X, y, Xs, gp = fitted
    pts = Xs[:5]
    mu_sk, sd_sk = _sklearn(gp, X, y).predict(pts, return_std=True)
    draws = gp.sample(pts, 4000, np.random.default_rng(1))
    assert draws.shape == (4000, 5)
    assert np.all(np.abs(draws.mean(axis=0) - mu_sk) <= 4 * sd_sk / np.sqrt(4000))
    np.testing.assert_allclose(draws.std(axis=0), sd_sk, rtol=0.05)


# ---------------------------------------------------------------- Kriging believer

def test_a_batch_puts_each_pick_in_its_own_gap():
    """One design variable x ∈ [0, 1], objectives (x, (1 − x)²): every x is on the
    Pareto front, solved at x = 0, 0.2, …, 1. A correct Kriging believer believes each
    pick's predicted value, which puts the pick on the front: a second point in the
    same gap could only add the sliver beside it, while other gaps (twice as wide) are
    still open. So the 4 picks fall in 4 different gaps, none closer to another than
    half a gap (0.1); the picks are the candidates' (steps of 0.005)."""
    X = np.linspace(0.0, 1.0, 6)[:, None]
    Y = np.column_stack([X[:, 0], (1.0 - X[:, 0]) ** 2])
    C = np.linspace(0.0, 1.0, 201)[:, None]
    P = R.propose(X, Y, 4, candidates=C, seed=0)[:, 0]
    gaps = np.floor(P / 0.2).astype(int)
    assert len(set(gaps.tolist())) == 4, P
    assert np.min(np.abs(P[:, None] - P[None, :]) + np.eye(4)) >= 0.1 - 1e-12, P
    assert np.all(np.isin(np.round(P / 0.005), np.arange(201)))


def test_a_batch_on_zdt1_spreads_out():
    """ZDT1 (2 variables, the front at x₂ = 0) from 16 scrambled-Sobol' designs, a batch
    of 6: each believed pick lowers the expected improvement around it, so no two picks
    of the batch are closer than 0.05 (a twentieth of the box)."""
    X = qmc.Sobol(2, scramble=True, seed=1).random(16)
    f1, g = X[:, 0], 1 + 9 * X[:, 1]
    Y = np.column_stack([f1, g * (1 - np.sqrt(f1 / g))])
    P = R.propose(X, Y, 6, seed=0)
    d = np.linalg.norm(P[:, None] - P[None, :], axis=2) + 9.0 * np.eye(6)
    assert d.min() > 0.05, P


def test_a_batch_leaves_an_uncertain_pick_s_neighbourhood():
    """Solved at x = 0, 0.1, …, 0.5 on the front (x, 1 − x), and at x = 1 with the
    dominated value (1, 1): the unexplored (0.5, 1) is where the surrogate is unsure.
    A pick made there for its spread (its believed mean is dominated, so the front
    does not move) must take that spread with it: conditioned on the believed pick,
    the second objective's σ 0.05 away falls fourfold (0.076 → 0.018, Matérn length
    scale 0.6). So the next picks go elsewhere: none within 0.05 of another."""
    x = np.array([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 1.0])
    Y = np.column_stack([x, np.where(x <= 0.5, 1.0 - x, 1.0)])
    C = np.linspace(0.0, 1.0, 201)[:, None]
    P = R.propose(x[:, None], Y, 3, candidates=C, seed=0)[:, 0]
    assert 0.5 < P[0] < 1.0, P                 # the first pick explores
    assert np.min(np.abs(P[:, None] - P[None, :]) + np.eye(3)) >= 0.05, P
