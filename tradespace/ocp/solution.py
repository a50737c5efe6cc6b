"""The solution of one solve of problem (28): physical arrays, budgets, metrics and
the solver record; the post-processing that makes it from the NLP's best iterate.

A :class:`SkipSolution` holds physical quantities only (SI states, radians, m/s,
the Table 3 metrics); mapping them to storage columns is the pipeline's business.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..model.constants import DEG, INTERFACE_ALT_M, K_SUTTON_GRAVES_PAPER, Planet
from ..model.dynamics import aero_forces, density
from ..model.heating import dynamic_pressure, load_factor, sutton_graves, trajectory_metrics
from ..model.orbit import interface_dv, mission_dv, plane_change_dv
from ..model.sizing import MassBreakdown
from .problem import SkipProblem
from .reintegrate import Reintegration, reintegrate
from .skip import STATE_SCALE, Target
from .transcription import MultipleShooting, RawResult

#: the Table 3 metrics a solution carries (NaN without a re-integration)
METRICS = ("peak_dynamic_pressure_kpa", "peak_load_factor_g", "peak_heat_rate_w_cm2",
           "heat_load_kj_cm2")


@dataclass
class WarmStart:
    """What a neighbour needs to start from a solution: node states, controls, t_f
    and (optionally) IPOPT's multipliers for the same NLP size."""

    X: np.ndarray
    U: np.ndarray
    tf: float
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None

    def resampled(self, n_intervals: int) -> WarmStart:
        N0 = self.U.shape[0]
        if N0 == n_intervals:
            return self
        t0 = np.linspace(0, 1, N0 + 1)
        t1 = np.linspace(0, 1, n_intervals + 1)
        X = np.stack([np.interp(t1, t0, self.X[:, i]) for i in range(self.X.shape[1])], 1)
        c0 = (np.arange(N0) + 0.5) / N0
        c1 = (np.arange(n_intervals) + 0.5) / n_intervals
        U = np.stack([np.interp(c1, c0, self.U[:, i]) for i in range(self.U.shape[1])], 1)
        return WarmStart(X, U, self.tf)

    def to_dict(self) -> dict:
        d = {"X": self.X, "U": self.U, "tf": np.float64(self.tf)}
        if self.lam_x is not None:
            d["lam_x"], d["lam_g"] = self.lam_x, self.lam_g
        return d

    @classmethod
    def from_dict(cls, d: dict) -> WarmStart:
        return cls(np.asarray(d["X"], float), np.asarray(d["U"], float), float(d["tf"]),
                   d.get("lam_x"), d.get("lam_g"))


def as_warm_start(warm) -> WarmStart | None:
    """A warm start from a WarmStart, a SkipSolution, its dict form or None."""
    if isinstance(warm, SkipSolution):
        return warm.warm
    if isinstance(warm, dict):
        return WarmStart.from_dict(warm)
    return warm


@dataclass
class SkipSolution:
    """One solved (or failed) skip: trajectory, budgets, metrics and solver record.

    ``metrics`` holds the Table 3 peaks and heat load of :data:`METRICS` along the
    dense re-integration (NaN without one), the heat ones with the Sutton–Graves
    constant ``k_heating``. ``sizing`` is the mass breakdown of a sized vehicle,
    sized for this solution's own heat load (None for a fixed mass)."""

    target: Target
    mode: str
    vehicle: object
    planet: Planet
    success: bool
    status: str
    message: str
    iterations: int
    solve_s: float
    build_s: float
    t: np.ndarray  # node times (N+1,) [s]
    X: np.ndarray  # node states (N+1, 6)
    U: np.ndarray  # interval controls (N, nu), bank last [rad]
    tf: float
    objective: float
    max_gap: float
    delta_i_deg: float
    heading_f_deg: float
    dv_deorbit_mps: float
    dv_recirc_mps: float
    dv_total_mps: float
    dv_plane_change_130_mps: float
    dv_plane_change_parking_mps: float
    parking_alt_km: float
    savings_pct: float  # against the plane change at 130 km
    savings_parking_pct: float  # against the plane change at the parking altitude
    dv_mission_mps: float
    savings_mission_pct: float
    metrics: dict
    reint: Reintegration | None
    warm: WarmStart | None
    attempts: list = field(default_factory=list)  # (label, status, objective, iterations)
    mid_alt_km: float = math.nan
    k_heating: float = K_SUTTON_GRAVES_PAPER  # Sutton–Graves k of the heat metrics [kg^0.5/m]
    sizing: MassBreakdown | None = None
    #: the largest Δi reachable under the limits [deg], when a failed solve looked for
    #: it (:mod:`tradespace.ocp.reach`; NaN otherwise)
    reach_delta_i_deg: float = math.nan
    #: the design variables of a co-design solve by name (:mod:`tradespace.ocp.codesign`;
    #: empty otherwise)
    design: dict = field(default_factory=dict)

    @property
    def control_names(self) -> tuple[str, ...]:
        return tuple(self.vehicle.control_names) + ("bank",)

    def node_loads(self) -> dict[str, np.ndarray]:
        """Loads at the N+1 nodes, physical units: ``q_pa`` dynamic pressure [Pa],
        ``heat_rate_w_m2`` Sutton–Graves stagnation heat flux [W/m²] (with
        ``k_heating``), ``load_factor_g`` |(L, D, Y)|/(m g_SL) [g], ``density_kg_m3``
        the free-stream density [kg/m³]. The last node takes the last interval's
        controls."""
        R = self.planet.radius
        X, U = self.X, self.U
        N = U.shape[0]
        Uq = np.vstack([U, U[-1:]])  # last interval's control for node-N loads
        rho = density(X[:, 0] - R, self.planet)
        F = [aero_forces(tuple(X[k]), tuple(Uq[k, :-1]), self.vehicle, self.planet)
             for k in range(N + 1)]
        L = np.array([float(f.L) for f in F])
        D = np.array([float(f.D) for f in F])
        Y = np.array([float(f.Y) for f in F])
        return {
            "q_pa": dynamic_pressure(rho, X[:, 3]),
            "heat_rate_w_m2": sutton_graves(rho, X[:, 3], self.vehicle.nose_radius_m,
                                            self.k_heating),
            "load_factor_g": load_factor(L, D, Y, self.vehicle.mass_kg, self.planet.g_sl),
            "density_kg_m3": np.asarray(rho, dtype=float),
        }


def _switch_load_factor(ri: Reintegration, rho, vehicle, planet) -> float:
    """Largest load factor where the controls switch: the state at the end of each
    interval with the coefficients of the next one. The dense samples hold each
    interval's own controls up to its end; at a node the load factor jumps with the new
    controls, and that side of the jump is a value the vehicle flies too."""
    k = np.flatnonzero(np.diff(ri.u_index) != 0)   # sample k ends an interval
    if k.size == 0:
        return -math.inf
    C = ri.coefficients[ri.u_index[k + 1]]          # the next interval's CD, CY, CL, S
    qS = 0.5 * rho[k] * ri.x[k, 3] ** 2 * C[:, 3]
    n = load_factor(qS * C[:, 2], qS * C[:, 0], qS * C[:, 1], vehicle.mass_kg, planet.g_sl)
    return float(np.max(n))


def _pct(saved_from, cost):
    return 100.0 * (1.0 - cost / saved_from) if saved_from > 0 else math.nan


def dense_metrics(ri: Reintegration, vehicle, planet: Planet, k_heating: float) -> dict:
    """The :data:`METRICS` along a re-integration: peaks over the dense samples (the
    load factor also on the switching side of each node) and the heat load."""
    rho = density(ri.x[:, 0] - planet.radius, planet)
    # coefficients are constant on an interval: the re-integration evaluated them once
    # per interval, (N, 4): CD, CY, CL, S
    Ck = ri.coefficients[ri.u_index]
    qS = 0.5 * rho * ri.x[:, 3] ** 2 * Ck[:, 3]
    forces = (qS * Ck[:, 2], qS * Ck[:, 0], qS * Ck[:, 1])  # L, D, Y
    m = trajectory_metrics(ri.t, rho, ri.x[:, 3], forces, vehicle.mass_kg,
                           vehicle.nose_radius_m, planet.g_sl, k_heating)._asdict()
    m["peak_load_factor_g"] = max(m["peak_load_factor_g"],
                                  _switch_load_factor(ri, rho, vehicle, planet))
    return {k: m[k] for k in METRICS}


def _reintegrated(X, U, tf, problem: SkipProblem, planet: Planet, message: str):
    """(re-integration, metrics, message): the re-integration of the controls and its
    metrics, or (None, NaN metrics, the message with the reason) if it fails."""
    try:
        ri = reintegrate(X, U, tf, problem.vehicle, planet, STATE_SCALE)
        return ri, dense_metrics(ri, problem.vehicle, planet, problem.k_heating), message
    except Exception as exc:  # re-integration must never sink a sweep point
        message = (message + f"; re-integration failed: {exc}").strip("; ")
        return None, dict.fromkeys(METRICS, math.nan), message


def post_process(raw: RawResult, problem: SkipProblem, planet: Planet, ms: MultipleShooting,
                 parking_alt_m: float, attempts, reint=True, message="") -> SkipSolution:
    """The SkipSolution of the best iterate: interface and mission ΔV budgets, the
    plane-change comparisons, and (``reint``) the adaptive re-integration with the
    Table 3 metrics along it (NaN metrics if it is off or fails)."""
    X, U, tf = raw.X, raw.U, raw.tf
    N = U.shape[0]
    d = interface_dv(tuple(X[0]), 0.0, tuple(X[-1]), tf, planet)
    di = float(d.delta_i)
    pc130 = float(plane_change_dv(di, INTERFACE_ALT_M, planet))
    pcp = float(plane_change_dv(di, parking_alt_m, planet))
    mdv = mission_dv(tuple(X[0]), 0.0, tuple(X[-1]), tf, planet, parking_alt_m)
    ri, metrics = None, dict.fromkeys(METRICS, math.nan)
    if reint and np.all(np.isfinite(X)) and np.all(np.isfinite(U)):
        ri, metrics, message = _reintegrated(X, U, tf, problem, planet, message)
    return SkipSolution(
        target=problem.target, mode=problem.mode, vehicle=problem.vehicle, planet=planet,
        success=raw.success, status=raw.status, message=message, iterations=raw.iterations,
        solve_s=raw.solve_s, build_s=ms.build_s, t=np.linspace(0.0, tf, N + 1), X=X, U=U,
        tf=tf, objective=raw.objective, max_gap=raw.max_gap,
        delta_i_deg=di / DEG, heading_f_deg=float(X[-1, 5]) / DEG,
        dv_deorbit_mps=float(d.dv_deorbit), dv_recirc_mps=float(d.dv_recirc),
        dv_total_mps=float(d.dv_total), dv_plane_change_130_mps=pc130,
        dv_plane_change_parking_mps=pcp, parking_alt_km=parking_alt_m / 1e3,
        savings_pct=_pct(pc130, float(d.dv_total)), savings_parking_pct=_pct(pcp, float(d.dv_total)),
        dv_mission_mps=float(mdv.dv_total), savings_mission_pct=_pct(pcp, float(mdv.dv_total)),
        metrics=metrics, reint=ri,
        warm=WarmStart(X, U, tf, raw.lam_x, raw.lam_g),
        attempts=attempts, mid_alt_km=float(X[N // 2, 0] - planet.radius) / 1e3,
        k_heating=problem.k_heating, design=dict(raw.design),
    )


def better(a: RawResult, b: RawResult) -> bool:
    """Whether attempt ``a`` beats ``b``: success first, then the lower objective, and
    among failures the smaller shooting gap."""
    if a.success != b.success:
        return a.success
    if a.success:
        return a.objective < b.objective
    return a.max_gap < b.max_gap if np.isfinite(a.max_gap) else False


def failure_message(best: RawResult, target: Target, attempts) -> str:
    tried = ", ".join(f"{a[0]}: {a[1]}" for a in attempts) or "no attempt"
    return (f"target {target.kind} = {target.value_deg:g} deg not reached; best iterate kept "
            f"(max shooting gap {best.max_gap:.2e}); attempts: {tried}")


def no_iterate(n_intervals: int, nu: int, nw: int, wall_s: float) -> RawResult:
    """The stand-in result when no attempt returned an iterate (all NaN, unsuccessful)."""
    X = np.full((n_intervals + 1, 6), np.nan)
    U = np.full((n_intervals, nu), np.nan)
    return RawResult(X, U, math.nan, math.nan, False, "no_iterate", 0, wall_s,
                     np.full(nw, np.nan), np.array([]), np.array([]), math.nan)


__all__ = ["METRICS", "SkipSolution", "WarmStart", "as_warm_start", "better", "dense_metrics",
           "failure_message", "no_iterate", "post_process"]
