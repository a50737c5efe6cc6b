"""Solving problem (28): initial guesses, warm starts, multi-start, continuation,
and the solution object every sweep point produces.

Entry point: :func:`solve_skip` (or :class:`SkipEntrySolver` to keep a built NLP).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..constants import DEG, EARTH, K_SUTTON_GRAVES_PAPER, PARKING_ALT_M, Planet
from ..dynamics import aero_forces, density, eom
from ..heating import load_factor, sutton_graves, trajectory_metrics
from ..orbit import interface_dv, mission_dv, plane_change_dv
from ..vehicle import AeroCoefficients, FixedCoefficients
from .reintegrate import Reintegration, reintegrate
from .skip import (
    STATE_SCALE,
    ControlBands,
    Limits,
    SkipBoxes,
    Target,
    make_bounds,
    skip_entry_spec,
    vehicle_params,
)
from .transcription import MultipleShooting, RawResult

_SOLVER_CACHE: dict = {}


def _vehicle_key(vehicle) -> tuple:
    """Everything about a vehicle that is *not* an NLP parameter."""
    params = set(vehicle_params(vehicle))
    if dataclasses.is_dataclass(vehicle):
        items = tuple(
            (f.name, getattr(vehicle, f.name)) for f in dataclasses.fields(vehicle)
            if f.name not in params
        )
    else:  # pragma: no cover - any other Vehicle implementation
        items = (id(vehicle),)
    return (type(vehicle).__name__, items)


def get_transcription(
    vehicle, planet: Planet = EARTH, n_intervals: int = 50, substeps: int = 1,
    limits: tuple[str, ...] = (), smoothing: float = 1e-6, ipopt_options: dict | None = None,
    cache: dict | None = None, objective: str = "interface", parking_alt_m: float = PARKING_ALT_M,
) -> MultipleShooting:
    """A built (and cached) multiple-shooting NLP for this vehicle family."""
    cache = _SOLVER_CACHE if cache is None else cache
    key = (
        _vehicle_key(vehicle), planet, n_intervals, substeps, tuple(sorted(limits)), smoothing,
        tuple(sorted((ipopt_options or {}).items())), objective,
        parking_alt_m if objective == "mission" else None,
    )
    if key not in cache:
        spec = skip_entry_spec(vehicle, planet, tuple(sorted(limits)), objective=objective,
                               parking_alt_m=parking_alt_m)
        cache[key] = MultipleShooting(spec, n_intervals, substeps, smoothing, ipopt_options)
    return cache[key]


# ------------------------------------------------------------------------------------
# initial guesses by forward simulation


@dataclass
class Guess:
    X: np.ndarray
    U: np.ndarray
    tf: float
    delta_i_deg: float
    heading_f_deg: float
    dv_total: float
    label: str


def entry_speed(planet: Planet, alt_m: float) -> float:
    """Earth-relative speed of an east-bound equatorial circular orbit at alt_m."""
    r = planet.radius + alt_m
    return math.sqrt(planet.mu / r) - planet.omega * r


def simulate_guesses(
    vehicle, planet: Planet, bounds, n_intervals: int, *, gammas_deg=None, banks_deg=None,
    shape=None, dt=5.0, t_max=3000.0, alt0_m=None, speed_offsets=(0.0, 250.0, 500.0),
) -> list[Guess]:
    """Fly constant-control skips from the entry interface for a grid of entry
    flight-path angles, bank angles and entry speeds (vectorised RK4), keep those
    that exit the atmosphere, and resample each onto the N-interval grid.

    Entry speeds are the circular speed at the interface plus ``speed_offsets``:
    problem (28) leaves the entry speed free and its optimum is often
    super-circular (the de-orbit burn adds speed that the skip turns into a plane
    change), and with the bank held near 90° only such entries skip out.

    The shape and α are the middle of the control bounds' box (for ``max_ld`` that is
    the max-L/D shape), unless ``shape`` gives the aerodynamic controls.
    """
    u_lo = np.asarray(bounds.u_lb, float)[0]
    u_hi = np.asarray(bounds.u_ub, float)[0]
    if shape is None:
        aero_ctl = tuple(vehicle.default_controls())
        aero_ctl = np.clip(aero_ctl, u_lo[:-1], u_hi[:-1])
    else:
        aero_ctl = np.asarray(shape, float)
    c = vehicle.coefficients(tuple(float(v) for v in aero_ctl))
    if banks_deg is None:
        b_lo, b_hi = u_lo[-1] / DEG, u_hi[-1] / DEG
        banks_deg = np.linspace(max(b_lo, 0.0), b_hi, 10)
    if gammas_deg is None:
        g_lo = max(bounds.x_lb[0][4] / DEG, -6.0)
        g_hi = min(bounds.x_ub[0][4] / DEG, -0.2)
        gammas_deg = np.linspace(g_hi, g_lo, 12)
    G, S, DVo = np.meshgrid(np.asarray(gammas_deg, float), np.asarray(banks_deg, float),
                            np.asarray(speed_offsets, float))
    G, S, DVo = G.ravel() * DEG, S.ravel() * DEG, DVo.ravel()
    n = G.size
    alt0 = bounds.x_lb[0][0] - planet.radius if alt0_m is None else alt0_m
    r_if = bounds.x_lb[-1][0]
    veh = FixedCoefficients(
        AeroCoefficients(np.full(n, float(c.CD)), np.full(n, float(c.CY)), np.full(n, float(c.CL)),
                         np.full(n, float(c.S))),
        float(vehicle.mass_kg),
    )
    x = np.array([np.full(n, planet.radius + alt0), np.zeros(n), np.zeros(n),
                  entry_speed(planet, alt0) + DVo, G, np.zeros(n)])
    hist = [x.copy()]

    def f(x):
        return np.array(eom(tuple(x), None, S, veh, planet))

    exited = np.zeros(n, bool)
    dead = np.zeros(n, bool)
    dipped = np.zeros(n, bool)
    t_exit = np.full(n, np.nan)
    steps = int(t_max / dt)
    for i in range(steps):
        live = ~(exited | dead)
        if not live.any():
            break
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        xn = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x = np.where(live, xn, x)
        hist.append(x.copy())
        dipped |= x[0] < r_if - 5e3
        just_out = live & dipped & (x[0] >= r_if) & (x[4] > 0)
        t_exit[just_out] = (i + 1) * dt
        exited |= just_out
        dead |= live & ((x[0] < planet.radius + 15e3) | (x[3] < 500) | ~np.isfinite(x[0]))
    H = np.array(hist)  # (steps+1, 6, n)
    out = []
    for j in np.flatnonzero(exited):
        tf = t_exit[j]
        tt = np.arange(H.shape[0]) * dt
        tn = np.linspace(0.0, tf, n_intervals + 1)
        Xj = np.stack([np.interp(tn, tt, H[:, s, j]) for s in range(6)], axis=1)
        Xj[-1, 0] = max(Xj[-1, 0], r_if)
        Uj = np.tile(np.concatenate([aero_ctl, [S[j]]]), (n_intervals, 1))
        d = interface_dv(tuple(Xj[0]), 0.0, tuple(Xj[-1]), tf, planet)
        out.append(Guess(Xj, Uj, float(tf), float(d.delta_i) / DEG, float(Xj[-1, 5]) / DEG,
                         float(d.dv_total), f"sim(gamma0={G[j] / DEG:.2f},bank={S[j] / DEG:.0f},dv0={DVo[j]:.0f})"))
    return out


def pick_guesses(guesses: list[Guess], target: Target, k: int = 1) -> list[Guess]:
    """The k guesses closest to the target (ties broken by ΔV), distinct in bank."""
    if not guesses:
        return []

    def miss(g):
        v = g.delta_i_deg if target.kind == "delta_i" else g.heading_f_deg
        return abs(v - target.value_deg)

    ranked = sorted(guesses, key=lambda g: (round(miss(g), 0), g.dv_total))
    picked, banks = [], set()
    for g in ranked:
        b = round(float(g.U[0, -1]) / DEG / 10.0)
        if b in banks and len(ranked) > k:
            continue
        picked.append(g)
        banks.add(b)
        if len(picked) == k:
            break
    return picked


# ------------------------------------------------------------------------------------
# the solution object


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


@dataclass
class SkipSolution:
    """One solved (or failed) skip: trajectory, budgets, metrics and solver record."""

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

    @property
    def control_names(self) -> tuple[str, ...]:
        return tuple(self.vehicle.control_names) + ("bank",)

    def summary(self) -> dict:
        """Flat numbers (no arrays), the runs-table view of this solution."""
        d = {
            "status": "ok" if self.success else "failed",
            "solver_status": self.status,
            "message": self.message,
            "iterations": self.iterations,
            "solve_s": self.solve_s,
            "build_s": self.build_s,
            "delta_i_deg": self.delta_i_deg,
            "heading_f_deg": self.heading_f_deg,
            "dv_deorbit_mps": self.dv_deorbit_mps,
            "dv_recirc_mps": self.dv_recirc_mps,
            "dv_total_mps": self.dv_total_mps,
            "dv_plane_change_mps": self.dv_plane_change_130_mps,
            "plane_change_alt_km": 130.0,
            "dv_plane_change_parking_mps": self.dv_plane_change_parking_mps,
            "parking_alt_km": self.parking_alt_km,
            "savings_pct": self.savings_pct,
            "savings_parking_pct": self.savings_parking_pct,
            "dv_mission_mps": self.dv_mission_mps,
            "savings_mission_pct": self.savings_mission_pct,
            "duration_s": self.tf,
            "min_alt_km": float(np.min(self.X[:, 0]) - self.planet.radius) / 1e3,
            "mid_alt_km": self.mid_alt_km,
            "entry_fpa_deg": float(self.X[0, 4]) / DEG,
            "exit_fpa_deg": float(self.X[-1, 4]) / DEG,
            "entry_alt_km": float(self.X[0, 0] - self.planet.radius) / 1e3,
            "exit_alt_km": float(self.X[-1, 0] - self.planet.radius) / 1e3,
            "reint_max_defect": self.reint.max_defect if self.reint else math.nan,
            "reint_end_alt_err_m": float(self.reint.end_error[0]) if self.reint else math.nan,
            "reint_end_speed_err_mps": float(self.reint.end_error[3]) if self.reint else math.nan,
        }
        d.update(self.metrics)
        return d

    def trajectory(self) -> dict:
        """Node-wise columns of the trajectories table (controls NaN at the last node)."""
        R = self.planet.radius
        X, U = self.X, self.U
        N = U.shape[0]
        pad = np.full((1, U.shape[1]), np.nan)
        Ue = np.vstack([U, pad])
        Uq = np.vstack([U, U[-1:]])  # last interval's control for node-N loads
        rho = density(X[:, 0] - R, self.planet)
        q = 0.5 * rho * X[:, 3] ** 2
        F = [aero_forces(tuple(X[k]), tuple(Uq[k, :-1]), self.vehicle, self.planet)
             for k in range(N + 1)]
        L = np.array([float(f.L) for f in F])
        D = np.array([float(f.D) for f in F])
        Y = np.array([float(f.Y) for f in F])
        cols = {
            "node": np.arange(N + 1),
            "t_s": self.t,
            "alt_m": X[:, 0] - R,
            "lon_deg": X[:, 1] / DEG,
            "lat_deg": X[:, 2] / DEG,
            "speed_mps": X[:, 3],
            "fpa_deg": X[:, 4] / DEG,
            "heading_deg": X[:, 5] / DEG,
        }
        names = self.vehicle.control_names
        for i, n in enumerate(names):
            col = "alpha_deg" if n == "alpha" else (
                f"arm{n[1:]}_deg" if n.startswith("u") and n[1:].isdigit() else f"{n}_ctl")
            cols[col] = Ue[:, i] / DEG if col.endswith("_deg") else Ue[:, i]
        cols["bank_deg"] = Ue[:, -1] / DEG
        cols["q_kpa"] = q / 1e3
        cols["heat_w_cm2"] = sutton_graves(rho, X[:, 3], self.vehicle.nose_radius_m) / 1e4
        cols["g_load"] = load_factor(L, D, Y, self.vehicle.mass_kg, self.planet.g_sl)
        return cols


def _pct(saved_from, cost):
    return 100.0 * (1.0 - cost / saved_from) if saved_from > 0 else math.nan


def _post_process(raw: RawResult, target, mode, vehicle, planet, ms: MultipleShooting,
                  parking_alt_m, attempts, reint=True, k_heating=K_SUTTON_GRAVES_PAPER,
                  message="") -> SkipSolution:
    X, U, tf = raw.X, raw.U, raw.tf
    N = U.shape[0]
    t = np.linspace(0.0, tf, N + 1)
    d = interface_dv(tuple(X[0]), 0.0, tuple(X[-1]), tf, planet)
    di = float(d.delta_i)
    pc130 = float(plane_change_dv(di, 130e3, planet))
    pcp = float(plane_change_dv(di, parking_alt_m, planet))
    mdv = mission_dv(tuple(X[0]), 0.0, tuple(X[-1]), tf, planet, parking_alt_m)
    ri = None
    metrics = {}
    if reint and np.all(np.isfinite(X)) and np.all(np.isfinite(U)):
        try:
            ri = reintegrate(X, U, tf, vehicle, planet, STATE_SCALE)
            rho = density(ri.x[:, 0] - planet.radius, planet)
            # coefficients are constant on an interval: evaluate them once per interval
            C = np.array([[float(c) for c in vehicle.coefficients(tuple(U[k, :-1]))]
                          for k in range(N)])  # (N, 4): CD, CY, CL, S
            Ck = C[ri.u_index]
            qS = 0.5 * rho * ri.x[:, 3] ** 2 * Ck[:, 3]
            forces = (qS * Ck[:, 2], qS * Ck[:, 0], qS * Ck[:, 1])  # L, D, Y
            m = trajectory_metrics(ri.t, rho, ri.x[:, 3], forces, vehicle.mass_kg,
                                   vehicle.nose_radius_m, planet.g_sl, k_heating)
            metrics = m._asdict()
        except Exception as exc:  # re-integration must never sink a sweep point
            message = (message + f"; re-integration failed: {exc}").strip("; ")
    if not metrics:
        metrics = {k: math.nan for k in
                   ("max_q_kpa", "max_g", "peak_heat_w_cm2", "heat_load_kj_cm2", "duration_s")}
    metrics.pop("duration_s", None)
    ok = raw.success
    return SkipSolution(
        target=target, mode=mode, vehicle=vehicle, planet=planet, success=ok,
        status=raw.status, message=message, iterations=raw.iterations, solve_s=raw.solve_s,
        build_s=ms.build_s, t=t, X=X, U=U, tf=tf, objective=raw.objective, max_gap=raw.max_gap,
        delta_i_deg=di / DEG, heading_f_deg=float(X[-1, 5]) / DEG,
        dv_deorbit_mps=float(d.dv_deorbit), dv_recirc_mps=float(d.dv_recirc),
        dv_total_mps=float(d.dv_total), dv_plane_change_130_mps=pc130,
        dv_plane_change_parking_mps=pcp, parking_alt_km=parking_alt_m / 1e3,
        savings_pct=_pct(pc130, float(d.dv_total)), savings_parking_pct=_pct(pcp, float(d.dv_total)),
        dv_mission_mps=float(mdv.dv_total), savings_mission_pct=_pct(pcp, float(mdv.dv_total)),
        metrics=metrics, reint=ri,
        warm=WarmStart(X, U, tf, raw.lam_x, raw.lam_g),
        attempts=attempts, mid_alt_km=float(X[N // 2, 0] - planet.radius) / 1e3,
    )


# ------------------------------------------------------------------------------------


@dataclass
class SolveOptions:
    n_intervals: int = 50
    substeps: int = 1
    multistart: int = 1  # number of simulated guesses to try on a cold solve
    max_iter: int = 400
    max_wall_s: float | None = None
    warm_duals: bool = False
    smoothing: float = 1e-6
    reintegrate: bool = True
    parking_alt_m: float = PARKING_ALT_M
    target_tol_deg: float = 1e-4  # accepted |Δi − target| on a "success"
    seed_free_from_max_ld: bool = True  # free mode: start from the max-L/D-banded optimum
    objective: str = "interface"  # or "mission" (skip.mission_cost_squared)
    #: start cold solves, too, with the warm-start IPOPT set-up (zero multipliers), so a
    #: process builds one IPOPT instance; a failure is retried with the cold set-up
    one_solver: bool = False


class SkipEntrySolver:
    """Problem (28) for one vehicle family, built once and solved many times."""

    def __init__(self, vehicle, planet: Planet = EARTH, options: SolveOptions | None = None,
                 limits: Limits = Limits(), cache: dict | None = None):
        self.vehicle = vehicle
        self.planet = planet
        self.options = options or SolveOptions()
        self.limits = limits
        o = self.options
        ipopt = {"ipopt.max_iter": o.max_iter}
        if o.max_wall_s is not None:
            ipopt["ipopt.max_wall_time"] = float(o.max_wall_s)
        self.ms = get_transcription(vehicle, planet, o.n_intervals, o.substeps, limits.active(),
                                    o.smoothing, ipopt, cache, o.objective, o.parking_alt_m)

    def bounds(self, target, mode, mid_band_km, bands, boxes, vehicle):
        return make_bounds(vehicle, self.options.n_intervals, target, mode, mid_band_km, bands,
                           boxes, self.planet, self.limits)

    def solve(
        self, target: Target, *, vehicle=None, mode: str = "free",
        mid_band_km: tuple[float, float] | None = None, bands: ControlBands = ControlBands(),
        boxes: SkipBoxes = SkipBoxes(), warm: WarmStart | SkipSolution | dict | None = None,
        multistart: int | None = None,
    ) -> SkipSolution:
        """Solve for one target. Never raises for solver trouble: a failed solve returns
        a SkipSolution with ``success=False``, its status and the best iterate kept."""
        vehicle = self.vehicle if vehicle is None else vehicle
        if _vehicle_key(vehicle) != _vehicle_key(self.vehicle):
            raise ValueError("vehicle differs from the built solver in a non-parametric field")
        o = self.options
        params = vehicle_params(vehicle)
        b = self.bounds(target, mode, mid_band_km, bands, boxes, vehicle)
        t_start = time.perf_counter()
        build0 = self.ms.build_s
        attempts = []
        best: RawResult | None = None

        def run(w0, label, lam=None, tgt_bounds=b, use=None):
            nonlocal best
            use = use or ("warm" if o.one_solver else "auto")
            try:
                raw = self.ms.solve(tgt_bounds, w0, params,
                                    *(lam if lam is not None else (None, None)), use=use)
            except Exception as exc:  # CasADi/IPOPT error: record, keep going
                attempts.append((label, f"error: {exc}", math.nan, 0))
                return None
            ok = raw.success and self._on_target(raw, target)
            raw.success = ok
            attempts.append((label, raw.status, raw.objective, raw.iterations))
            if best is None or _better(raw, best):
                best = raw
            return raw

        if isinstance(warm, SkipSolution):
            warm = warm.warm
        elif isinstance(warm, dict):
            warm = WarmStart.from_dict(warm)
        if warm is not None:
            ws = warm.resampled(o.n_intervals)
            lam = None
            if o.warm_duals and ws.lam_x is not None and len(ws.lam_x) == self.ms.nw:
                lam = (ws.lam_x, ws.lam_g)
            raw = run(self.ms.pack(ws.X, ws.U, ws.tf), "warm", lam)
            if raw is None or not raw.success:
                warm = None  # fall through to a cold start
        if warm is None and mode == "free" and hasattr(vehicle, "n_arms") and o.seed_free_from_max_ld:
            # shape-family start: the max-L/D-banded problem converges reliably; its
            # optimum is feasible for the free box and seeds the free solve, so the
            # free optimum found is never worse than the banded one.
            seed = self.solve(target, vehicle=vehicle, mode="max_ld", mid_band_km=mid_band_km,
                              bands=bands, boxes=boxes, multistart=multistart)
            attempts.extend(("max_ld-seed/" + a[0], *a[1:]) for a in seed.attempts)
            if seed.success:
                lam = (seed.warm.lam_x, seed.warm.lam_g) if o.warm_duals else None
                raw = run(self.ms.pack(seed.X, seed.U, seed.tf), "free<-max_ld", lam)
                if raw is not None and raw.success:
                    warm = seed.warm  # done: skip the simulated cold starts
        if warm is None:
            guesses = simulate_guesses(vehicle, self.planet, b, o.n_intervals)
            picked = pick_guesses(guesses, target, multistart or o.multistart)
            if not picked:
                # no constant-control skip exits: fly a generic shallow guess anyway
                picked = [self._fallback_guess(vehicle, b)]
            for g in picked:
                raw = run(self.ms.pack(g.X, g.U, g.tf), g.label)
                if (raw is None or not raw.success) and o.one_solver:
                    raw = run(self.ms.pack(g.X, g.U, g.tf), g.label + "/cold-ipopt", use="cold")
                if (raw is None or not raw.success) and target.kind == "delta_i":
                    # continuation: reach the heading near the guess, then impose Δi
                    hd = Target("heading", float(np.clip(target.value_deg, 0.5, 89.0)))
                    bh = self.bounds(hd, mode, mid_band_km, bands, boxes, vehicle)
                    rh = run(self.ms.pack(g.X, g.U, g.tf), g.label + "+heading", tgt_bounds=bh)
                    if rh is not None and np.all(np.isfinite(rh.w)):
                        run(rh.w, g.label + "+heading->delta_i")
        # wall time of the solve, without IPOPT set-ups built lazily during it
        wall = time.perf_counter() - t_start - (self.ms.build_s - build0)
        if best is None:
            X = np.full((o.n_intervals + 1, 6), np.nan)
            U = np.full((o.n_intervals, self.ms.nu), np.nan)
            best = RawResult(X, U, math.nan, math.nan, False, "no_iterate", 0, wall,
                             np.full(self.ms.nw, np.nan), np.array([]), np.array([]), math.nan)
        total_iter = sum(a[3] for a in attempts)
        sol = _post_process(best, target, mode, vehicle, self.planet, self.ms, o.parking_alt_m,
                            attempts, reint=o.reintegrate and np.all(np.isfinite(best.X)),
                            message="" if best.success else _failure_message(best, target, attempts))
        sol.solve_s = wall
        sol.iterations = total_iter
        return sol

    def _on_target(self, raw: RawResult, target: Target) -> bool:
        if target.kind == "heading":
            return abs(raw.X[-1, 5] / DEG - target.value_deg) < max(self.options.target_tol_deg, 1e-6)
        d = interface_dv(tuple(raw.X[0]), 0.0, tuple(raw.X[-1]), raw.tf, self.planet)
        return abs(float(d.delta_i) / DEG - target.value_deg) < self.options.target_tol_deg * 10

    def _fallback_guess(self, vehicle, b):
        N = self.options.n_intervals
        R = self.planet.radius
        tf = 600.0
        t = np.linspace(0, 1, N + 1)
        alt = 130e3 - 70e3 * np.sin(np.pi * t)
        v0 = entry_speed(self.planet, 130e3)
        X = np.stack([R + alt, v0 * tf * t / R, 0 * t, v0 - 500 * t, -0.02 * np.cos(np.pi * t),
                      0.2 * t], 1)
        u = np.clip(np.concatenate([vehicle.default_controls(), [60 * DEG]]),
                    np.asarray(b.u_lb)[0], np.asarray(b.u_ub)[0])
        return Guess(X, np.tile(u, (N, 1)), tf, math.nan, math.nan, math.nan, "fallback")


def _better(a: RawResult, b: RawResult) -> bool:
    if a.success != b.success:
        return a.success
    if a.success:
        return a.objective < b.objective
    return a.max_gap < b.max_gap if np.isfinite(a.max_gap) else False


def _failure_message(best: RawResult, target: Target, attempts) -> str:
    tried = ", ".join(f"{a[0]}: {a[1]}" for a in attempts) or "no attempt"
    return (f"target {target.kind} = {target.value_deg:g} deg not reached; best iterate kept "
            f"(max shooting gap {best.max_gap:.2e}); attempts: {tried}")


def solve_skip(target_deg: float, kind: str = "delta_i", vehicle=None, planet: Planet = EARTH,
               mode: str = "free", options: SolveOptions | None = None, **kw) -> SkipSolution:
    """One-call convenience: build (cached) and solve problem (28) for one target."""
    from ..aero import MorphingAeroshell

    vehicle = MorphingAeroshell() if vehicle is None else vehicle
    solver = SkipEntrySolver(vehicle, planet, options)
    return solver.solve(Target(kind, target_deg), mode=mode, **kw)
