"""Independent re-integration of a transcribed solution with an adaptive integrator.

The NLP integrates each interval with fixed-step RK4 inside CasADi; here the same
piecewise-constant controls are flown through the plain-Python equations of motion
(:func:`tradespace.dynamics.eom` on floats, coefficients evaluated once per
interval) by SciPy's DOP853 at tight tolerances. Two numbers prove the solution
obeys the dynamics:

- ``max_defect``: the worst per-interval defect |x_{k+1} − Φ(x_k, u_k)| in scaled
  state units (the NLP's own scaling), each interval started from the NLP node;
- ``end_error``: the end-state error of one continuous integration from x_0 through
  all intervals, against the NLP's final node (per state, physical units).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ..dynamics import eom
from ..vehicle import FixedCoefficients


def _frozen(vehicle, controls) -> FixedCoefficients:
    """The vehicle with its coefficients evaluated once for an interval's controls."""
    c = vehicle.coefficients(tuple(float(v) for v in controls))
    return FixedCoefficients(tuple(float(x) for x in c), float(vehicle.mass_kg))


@dataclass
class Reintegration:
    max_defect: float  # scaled units
    interval_defects: np.ndarray  # (N,) scaled, max over states
    end_error: np.ndarray  # (nx,) physical units, continuous integration minus NLP node
    t: np.ndarray  # dense sample times of the continuous integration [s]
    x: np.ndarray  # (len(t), nx) dense states
    u_index: np.ndarray  # interval index of each dense sample


def reintegrate(
    X, U, tf, vehicle, planet, state_scale, rtol=1e-10, atol_scaled=1e-10, samples_per_interval=20,
) -> Reintegration:
    """Re-integrate node states X (N+1, nx) with controls U (N, nu) (last column bank)."""
    X = np.asarray(X, float)
    U = np.asarray(U, float)
    N = U.shape[0]
    dt = tf / N
    scale = np.asarray(state_scale, float)
    atol = atol_scaled * scale
    defects = np.zeros(N)
    xc = X[0].copy()
    ts, xs, ks = [], [], []
    for k in range(N):
        veh = _frozen(vehicle, U[k, :-1])
        bank = float(U[k, -1])

        def rhs(_t, y, veh=veh, bank=bank):
            return eom(y, None, bank, veh, planet)

        t0, t1 = k * dt, (k + 1) * dt
        s1 = solve_ivp(rhs, (t0, t1), X[k], method="DOP853", rtol=rtol, atol=atol)
        defects[k] = np.max(np.abs(s1.y[:, -1] - X[k + 1]) / scale)
        te = np.linspace(t0, t1, samples_per_interval + 1)
        s2 = solve_ivp(rhs, (t0, t1), xc, method="DOP853", rtol=rtol, atol=atol, t_eval=te)
        keep = slice(0, None) if k == 0 else slice(1, None)
        ts.append(s2.t[keep])
        xs.append(s2.y.T[keep])
        ks.append(np.full(len(s2.t[keep]), k))
        xc = s2.y[:, -1]
    return Reintegration(
        max_defect=float(defects.max()),
        interval_defects=defects,
        end_error=xc - X[-1],
        t=np.concatenate(ts),
        x=np.vstack(xs),
        u_index=np.concatenate(ks),
    )
