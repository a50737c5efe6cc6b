"""A Gaussian-process surrogate of study results over normalised parameters.

Used by the report's Sobol' indices (:mod:`tradespace.report.indices`) and by the
refinement rule of ``tradespace refine`` (:mod:`tradespace.pipeline.refine`). The kernel's
hyperparameters are fitted with scikit-learn; prediction and posterior sampling are
our own (a Cholesky factor with jitter relative to the prior variance).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import linalg

#: Hyperparameters are fitted on at most this many runs (a seeded subset).
MAX_FIT_ROWS = 256
#: Rows per prediction block (bounds the memory of the cross-covariance).
_BLOCK = 4096


@dataclass
class GaussianProcess:
    """A GP on inputs in [0, 1]^d with fixed (fitted) hyperparameters.

    ``kernel`` is the latent covariance (constant × anisotropic Matérn 5/2) of the
    standardised output, ``noise`` the white-noise variance; ``predict`` and
    ``sample`` are of the latent (noise-free) function in the output's own units.
    """

    kernel: object
    noise: float
    X: np.ndarray
    y: np.ndarray
    y_mean: float
    y_std: float
    L: np.ndarray
    alpha: np.ndarray

    @classmethod
    def fit(cls, X, y, *, seed: int = 0, max_fit_rows: int = MAX_FIT_ROWS,
            restarts: int = 1) -> GaussianProcess:
        """Fit the hyperparameters (on at most ``max_fit_rows`` rows) and condition on
        all rows."""
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

        X = np.asarray(X, dtype=float)
        y = np.asarray(y, dtype=float).ravel()
        d = X.shape[1]
        mean, std = float(y.mean()), float(y.std())
        std = std if std > 0 else 1.0
        z = (y - mean) / std
        rows = np.arange(len(X))
        if len(X) > max_fit_rows:
            rows = np.sort(np.random.default_rng(seed).choice(len(X), max_fit_rows,
                                                              replace=False))
        kernel = (ConstantKernel(1.0, (1e-2, 1e4))
                  * Matern(np.full(d, 0.5), (1e-2, 1e3), nu=2.5)
                  + WhiteKernel(1e-4, (1e-6, 0.5)))
        gpr = GaussianProcessRegressor(kernel, alpha=0.0, normalize_y=False,
                                       n_restarts_optimizer=restarts, random_state=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gpr.fit(X[rows], z[rows])
        latent, white = gpr.kernel_.k1, gpr.kernel_.k2
        return cls._condition(latent, float(white.noise_level), X, y, mean, std)

    @classmethod
    def _condition(cls, kernel, noise, X, y, mean, std) -> GaussianProcess:
        z = (y - mean) / std
        K = kernel(X)
        K[np.diag_indices_from(K)] += noise
        L = _cholesky(K)
        alpha = linalg.cho_solve((L, True), z)
        return cls(kernel, noise, X, y, mean, std, L, alpha)

    def with_points(self, X_new, y_new) -> GaussianProcess:
        """The same hyperparameters conditioned on the runs plus ``(X_new, y_new)``."""
        X = np.vstack([self.X, np.atleast_2d(X_new)])
        y = np.concatenate([self.y, np.atleast_1d(y_new)])
        return self._condition(self.kernel, self.noise, X, y, self.y_mean, self.y_std)

    def predict(self, Xs, return_std: bool = False):
        """Posterior mean (and standard deviation) of the latent function at ``Xs``."""
        Xs = np.atleast_2d(np.asarray(Xs, dtype=float))
        mu = np.empty(len(Xs))
        sd = np.empty(len(Xs)) if return_std else None
        for lo in range(0, len(Xs), _BLOCK):
            blk = Xs[lo:lo + _BLOCK]
            Ks = self.kernel(self.X, blk)
            mu[lo:lo + _BLOCK] = Ks.T @ self.alpha
            if return_std:
                V = linalg.solve_triangular(self.L, Ks, lower=True)
                var = self.kernel.diag(blk) - np.einsum("ij,ij->j", V, V)
                sd[lo:lo + _BLOCK] = np.sqrt(np.maximum(var, 0.0))
        mu = self.y_mean + self.y_std * mu
        return (mu, self.y_std * sd) if return_std else mu

    def sample(self, Xs, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` joint realisations of the latent posterior at ``Xs``: shape (n, len(Xs))."""
        Xs = np.asarray(Xs, dtype=float)
        Ks = self.kernel(self.X, Xs)
        V = linalg.solve_triangular(self.L, Ks, lower=True)
        cov = self.kernel(Xs) - V.T @ V
        mu = Ks.T @ self.alpha
        # round-off in the subtraction is relative to the prior variance, so is the jitter
        C = _cholesky(cov, jitter=1e-12 * float(np.mean(self.kernel.diag(Xs))))
        Z = rng.standard_normal((len(Xs), n))
        return self.y_mean + self.y_std * (mu[:, None] + C @ Z).T


def one_blas_thread():
    """A context limiting BLAS to one thread: the matrices here (≤ a few thousand rows)
    gain little from threads, and on a busy machine oversubscribed BLAS threads made
    the indices of a 1000-run study 6× slower (13 s against 2 s per metric)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _cholesky(K: np.ndarray, jitter: float = 0.0) -> np.ndarray:
    """Lower Cholesky factor, adding diagonal jitter (×10 per failure) when needed."""
    scale = max(float(np.mean(np.diag(K))), 1e-300)
    eps = jitter
    for _ in range(12):
        try:
            A = K if eps == 0 else K + eps * np.eye(len(K))
            return linalg.cholesky(A, lower=True, check_finite=False)
        except linalg.LinAlgError:
            eps = max(10 * eps, 1e-12 * scale)
    # last resort: the PSD part (eigenvalues clipped at 0)
    w, U = linalg.eigh(K)
    return U * np.sqrt(np.clip(w, 0, None))


# ------------------------------------------------------------------ Sobol indices

