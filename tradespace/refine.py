"""Where ``tradespace refine`` adds designs.

# interface stub: H12b — the lead keeps H12b's module (the refinement rule); this
# stub only has the same signature: maximin-distance candidates.
"""

from __future__ import annotations

import numpy as np


def propose(X: np.ndarray, Y: np.ndarray, n: int, *, integer_dims=(), seed: int = 0
            ) -> np.ndarray:
    """``n`` new designs in [0, 1]^d (n × d). ``X``: the solved designs' sampled
    parameters scaled to [0, 1] (n_ok × d); ``Y``: their objectives to minimise
    (n_ok × m). Stub: greedy maximin distance among random candidates."""
    X = np.asarray(X, dtype=float)
    d = X.shape[1]
    rng = np.random.default_rng(seed)
    cand = rng.random((max(64 * n, 256), d))
    have = X.copy()
    out = []
    for _ in range(n):
        if len(have):
            dist = np.abs(cand[:, None, :] - have[None, :, :]).sum(axis=2).min(axis=1)
        else:
            dist = np.zeros(len(cand))
        i = int(np.argmax(dist))
        out.append(cand[i])
        have = np.vstack([have, cand[i]])
        cand = np.delete(cand, i, axis=0)
    return np.asarray(out).reshape(n, d)
