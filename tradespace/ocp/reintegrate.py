"""Independent re-integration of a transcribed solution with an adaptive integrator.

The NLP integrates each interval with fixed-step RK4 inside CasADi; here the same
piecewise-constant controls are flown through the equations of motion written once
more from :func:`tradespace.model.dynamics.eom` (coefficients evaluated once per interval
and frozen, :class:`~tradespace.model.vehicle.FixedCoefficients`) by an adaptive
integrator at tight tolerances. Two numbers prove the solution obeys the dynamics:

- ``max_defect``: the worst per-interval defect |x_{k+1} − Φ(x_k, u_k)| in scaled
  state units (the NLP's own scaling), each interval started from the NLP node;
- ``end_error``: the end-state error of one continuous integration from x_0 through
  all intervals, against the NLP's final node (per state, physical units).

Integrators (``method``):

- ``"cvodes"`` (default): SUNDIALS CVODES (variable-order Adams, functional
  iteration) through CasADi on the scaled states, all intervals' defects in one
  mapped call and the continuous integration with its dense samples in one
  ``mapaccum`` call; relative tolerance ``rtol``, absolute ``atol_scaled`` in scaled
  units, as for DOP853. About 5–10 ms for 50 intervals.
- ``"dop853"``: SciPy's DOP853 on the plain-Python right-hand side (floats), the
  reference implementation (about 80 ms).

Both integrate the same frozen-coefficient right-hand side; neither shares code with
the transcription's RK4. A tabulated atmosphere (US76, NRLMSIS) is evaluated on its exact
table (:func:`tradespace.model.atmosphere.exact`), not the NLP's fit of it.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from ..model.atmosphere import exact as exact_atmosphere
from ..model.dynamics import eom
from ..model.vehicle import FixedCoefficients

METHODS = ("cvodes", "dop853")


def interval_coefficients(vehicle, U) -> np.ndarray:
    """(N, 4) coefficients (C_D, C_Y, C_L, S) of each interval's controls (U's last
    column, the bank angle, is not an aerodynamic control)."""
    U = np.asarray(U, float)
    return np.array([[float(c) for c in vehicle.coefficients(tuple(float(v) for v in U[k, :-1]))]
                     for k in range(U.shape[0])])


@dataclass
class Reintegration:
    max_defect: float  # scaled units
    interval_defects: np.ndarray  # (N,) scaled, max over states
    end_error: np.ndarray  # (nx,) physical units, continuous integration minus NLP node
    t: np.ndarray  # dense sample times of the continuous integration [s]
    x: np.ndarray  # (len(t), nx) dense states
    u_index: np.ndarray  # interval index of each dense sample
    coefficients: np.ndarray | None = None  # (N, 4) C_D, C_Y, C_L, S per interval


_CVODES: dict = {}


def _cvodes_functions(planet, scale: tuple, rtol: float, atol: float, samples: int, N: int):
    """(defects, continuous) CasADi functions for one planet, scaling, tolerances,
    sampling and interval count (built once per thread: CasADi objects are not shared
    across threads here, as for the built NLPs)."""
    key = (threading.get_ident(), planet, scale, rtol, atol, samples, N)
    if key in _CVODES:
        return _CVODES[key]
    z = ca.SX.sym("z", 6)
    q = ca.SX.sym("q", 7)  # C_D, C_Y, C_L, S, bank, mass, interval duration
    x = [z[i] * scale[i] for i in range(6)]
    dx = eom(x, None, q[4], FixedCoefficients((q[0], q[1], q[2], q[3]), q[5]), planet)
    ode = ca.vertcat(*[q[6] * dx[i] / scale[i] for i in range(6)])  # d/dτ, τ ∈ [0, 1]
    dae = {"x": z, "p": q, "ode": ode}
    opts = {"abstol": atol, "reltol": rtol, "linear_multistep_method": "adams",
            "nonlinear_solver_iteration": "functional", "max_num_steps": 100000,
            "show_eval_warnings": False}
    one = ca.integrator("reint_interval", "cvodes", dae, 0.0, 1.0, opts)
    dense = ca.integrator("reint_dense", "cvodes", dae, 0.0,
                          list(np.linspace(0.0, 1.0, samples + 1)[1:]), opts)
    x0, qk = ca.MX.sym("x0", 6), ca.MX.sym("q", 7)
    xs = dense(x0=x0, p=qk)["xf"]
    step = ca.Function("reint_step", [x0, qk], [xs[:, -1], xs])
    fns = (one.map(N), step.mapaccum(N))
    _CVODES[key] = fns
    return fns


def reintegrate(
    X, U, tf, vehicle, planet, state_scale, rtol=1e-10, atol_scaled=1e-10, samples_per_interval=20,
    method: str = "cvodes", coefficients: np.ndarray | None = None,
) -> Reintegration:
    """Re-integrate node states X (N+1, nx) with controls U (N, nu) (last column bank).

    ``coefficients`` (N, 4) may be given when the caller has them already."""
    if method not in METHODS:
        raise ValueError(f"method = {method!r} is not allowed: use one of {METHODS}")
    X = np.asarray(X, float)
    U = np.asarray(U, float)
    N = U.shape[0]
    dt = tf / N
    scale = np.asarray(state_scale, float)
    C = interval_coefficients(vehicle, U) if coefficients is None else np.asarray(coefficients)
    S = samples_per_interval
    if planet.atmosphere is not None:
        planet = planet.replace(atmosphere=exact_atmosphere(planet.atmosphere))
    if method == "dop853":
        return _dop853(X, U, tf, vehicle, planet, scale, rtol, atol_scaled, S, C)
    defect_fn, dense_fn = _cvodes_functions(planet, tuple(float(s) for s in scale), float(rtol),
                                            float(atol_scaled), int(S), N)
    Q = np.column_stack([C, U[:, -1], np.full(N, float(vehicle.mass_kg)), np.full(N, dt)]).T
    Z = (X / scale).T  # (6, N+1) scaled
    try:
        Zf = np.asarray(defect_fn(x0=Z[:, :N], p=Q)["xf"])
        _, Zd = dense_fn(Z[:, 0], Q)
    except RuntimeError:
        # CVODES gave up (e.g. CV_TOO_MUCH_WORK on a far-from-converged iterate that
        # dives into the atmosphere): the SciPy integrator still gives the answer
        return _dop853(X, U, tf, vehicle, planet, scale, rtol, atol_scaled, S, C)
    defects = np.max(np.abs(Zf - Z[:, 1:]), axis=0)
    Zd = np.asarray(Zd)  # (6, N*S): samples 1..S of each interval
    xd = np.vstack([X[0], Zd.T * scale])
    t = np.concatenate([[0.0], ((np.arange(N)[:, None] + np.arange(1, S + 1)[None, :] / S)
                                * dt).ravel()])
    ks = np.concatenate([[0], np.repeat(np.arange(N), S)])
    return Reintegration(
        max_defect=float(defects.max()), interval_defects=defects, end_error=xd[-1] - X[-1],
        t=t, x=xd, u_index=ks, coefficients=C,
    )


def _dop853(X, U, tf, vehicle, planet, scale, rtol, atol_scaled, S, C) -> Reintegration:
    """The SciPy DOP853 reference (plain-Python right-hand side on floats)."""
    N = U.shape[0]
    dt = tf / N
    atol = atol_scaled * scale
    defects = np.zeros(N)
    xc = X[0].copy()
    ts, xs, ks = [], [], []
    mass = float(vehicle.mass_kg)
    for k in range(N):
        veh = FixedCoefficients(tuple(float(c) for c in C[k]), mass)
        bank = float(U[k, -1])

        def rhs(_t, y, veh=veh, bank=bank):
            return eom(y, None, bank, veh, planet)

        t0, t1 = k * dt, (k + 1) * dt
        s1 = solve_ivp(rhs, (t0, t1), X[k], method="DOP853", rtol=rtol, atol=atol)
        defects[k] = np.max(np.abs(s1.y[:, -1] - X[k + 1]) / scale)
        te = np.linspace(t0, t1, S + 1)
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
        coefficients=C,
    )
