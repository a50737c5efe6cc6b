"""Closed-loop flight of one dispersed case: the truth model under guidance
(docs/model.md, "Dispersions and closed-loop guidance").

:func:`fly` flies a :class:`~tradespace.model.dispersions.DispersedCase` from the
nominal plan's entry state (with the case's entry offsets) through the truth model —
the equations of motion of :func:`tradespace.model.dynamics.eom` with the case's
density and aerodynamic coefficients (a CasADi function), integrated by SciPy's
DOP853 — until the exit
interface or a failure event, under guidance:

- ``open_loop``: the nominal plan's controls, piecewise constant in time on its grid
  (the last interval's held after its end);
- ``replan``: at t = 0, ``replan_s``, 2·``replan_s``, … while the remaining horizon is
  longer than :data:`MIN_HORIZON_S`, problem (28) is solved again with the same built NLP
  (:class:`~tradespace.ocp.solve.SkipEntrySolver`) and the nominal, undispersed model,
  node 0 fixed to the current truth state (perfect navigation), the exit and target
  conditions, control box and design limits kept (the heat-load limit as the budget
  left), the mid-altitude band dropped, warm-started from the previous plan resampled
  onto the remaining horizon and rolled out through the NLP's interval map, with the
  previous replan's multipliers; its controls are flown on the truth model until the
  next replan. A replan that cannot reach the target flies the plan nearest it (the
  largest reachable Δi, through :mod:`tradespace.ocp.reach`'s max-Δi NLP); one that
  makes no plan keeps flying the previous plan; after :data:`REPLAN_BACKOFF_AFTER` of those
  in a row the guidance replans less often (every 2, 4, 8, … periods).
  With ``estimate_density`` the replans use a density factor k estimated from the drag
  acceleration sensed so far against the model's (:func:`density_ratio`): as the
  aerodynamic accelerations scale with ρ/m, density × k is flown in the NLP as mass ÷ k,
  with the heat-rate and heat-load limits ÷ √k and the dynamic-pressure limit ÷ k.

What the sample delivers (:class:`FlownSample`): the Δi at the exit interface from the
ECI state, its miss against the target, the propulsive correction of the miss at the
exit, the mission's total ΔV with it, the loads along the truth trajectory, the
guidance effort and the outcome (:data:`OUTCOMES`, rules in :func:`outcome_of`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from ..model import reference as REF
from ..model.atmosphere import exact as exact_atmosphere
from ..model.constants import DEG, EARTH, PARKING_ALT_M, Planet
from ..model.dispersions import DispersedAtmosphere, DispersedCase
from ..model.dynamics import density, eom
from ..model.heating import (
    J_PER_M2_PER_KJ_PER_CM2,
    W_PER_M2_PER_W_PER_CM2,
    heat_load,
    load_factor,
    sutton_graves,
)
from ..model.orbit import (
    circular_speed,
    circular_velocity_direction,
    dv_to_circular,
    inclination,
    mission_dv_eci,
    state_to_eci,
)
from ..model.validation import InputError, check_choice
from ..model.vehicle import FixedCoefficients
from .problem import SkipProblem
from .reach import REACH_MARGIN_DEG, reach_bounds, reach_nlp
from .reintegrate import interval_coefficients
from .skip import STATE_SCALE, Limits, Target, make_bounds, vehicle_params
from .solution import SkipSolution, WarmStart, as_warm_start
from .spec import Bounds

GUIDANCE_KINDS = ("replan", "open_loop")
OUTCOMES = ("ok", "skip_out", "crash", "limit_violated", "guidance_failed")

#: A flight that falls below this altitude has crashed [m].
CRASH_ALT_M = 20e3
#: A flight diving steeper than this has crashed [deg]: the path box of problem (28)
#: (|γ| ≤ 80°); the equations of motion are singular at γ = −90° (the heading rate has
#: 1/cos γ), where a deep dive of a dispersed case otherwise stalls the integration.
CRASH_FPA_DEG = -80.0
#: A climb that tops out (γ = 0) at most this far below the exit interface has reached
#: it: an optimal skip leaves at the top of its climb, on the interface [m].
EXIT_TOL_M = 1000.0
#: No replan is made when less than this remains of the plan's horizon [s].
MIN_HORIZON_S = 30.0
#: The truth flight is stopped as a skip-out at the nominal t_f times this (at least
#: :data:`TIME_LIMIT_MARGIN_S` beyond it).
TIME_LIMIT_FACTOR = 2.0
TIME_LIMIT_MARGIN_S = 300.0
#: A design limit counts as violated when exceeded by more than this fraction.
LIMIT_TOL = 0.01
#: Relative and absolute (in STATE_SCALE units) tolerances of the truth integration.
TRUTH_RTOL = 1e-10
TRUTH_ATOL_SCALED = 1e-10
#: Longest step of the truth integration [s]: an event is found from a sign change
#: between step ends, and a longer step over the top of a climb just above the exit
#: interface crosses it twice and sees neither crossing.
TRUTH_MAX_STEP_S = 5.0
#: Samples of the truth trajectory per flown segment (for peaks and the heat load).
SAMPLES_PER_SEGMENT = 10
#: A replan is on target when its Δi (or final heading) is within this [deg].
REPLAN_TARGET_TOL_DEG = 1e-3
#: Replans warm-start IPOPT's multipliers from the previous replan as well as its primal
#: point (zero multipliers otherwise).
WARM_DUALS = True
#: IPOPT iterations a replan may take. Measured on dispersed case-1 flights (30
#: intervals, max-L/D mode): converged replans took 10 iterations at the median and at
#: most 38, the attempts that failed 35 to 117; beyond 60 a replan is not converging.
#: The target solves of a flight until one converges have the solver's full budget (the
#: capture of the dispersed state: 266 iterations on one max-L/D case, docs/model.md).
REPLAN_MAX_ITER = 60

#: When a replan cannot reach a Δi target, the least-ΔV plan within this of the largest
#: reachable Δi is flown [deg]: the vehicle then leaves through the exit interface with
#: a miss that the exit burn corrects, rather than skipping out.
REACH_SLACK_DEG = 0.01
#: The last resort (and a heading target's): the bands target ± these [deg], in turn.
RELAXED_TARGET_DEG = (0.1, 0.5, 2.0)
#: After this many replans in a row that made no plan, the guidance backs off: the next
#: replan comes 2 periods later, then 4, 8, … while none makes a plan (each failed replan
#: costs up to REPLAN_MAX_ITER iterations per attempt). Stopping the replans instead
#: made 12 of 200 dispersed max-L/D flights guidance_failed, 8 with the back-off.
REPLAN_BACKOFF_AFTER = 3
#: The drag samples that enter the density estimate: model drag acceleration above this.
ESTIMATE_MIN_DRAG_MPS2 = 0.5


@dataclass(frozen=True)
class Guidance:
    """How a dispersed case is flown: ``kind`` (:data:`GUIDANCE_KINDS`), the replan
    period ``replan_s`` [s] and whether replans use an estimated density factor."""

    kind: str = "replan"
    replan_s: float = 20.0
    estimate_density: bool = False

    def __post_init__(self):
        check_choice("guidance.kind", self.kind, GUIDANCE_KINDS)
        if not isinstance(self.replan_s, (int, float)) or isinstance(self.replan_s, bool) \
                or not math.isfinite(self.replan_s) or self.replan_s <= 0:
            raise InputError("guidance.replan_s", self.replan_s, "must be a finite number > 0 s")
        if not isinstance(self.estimate_density, bool):
            raise InputError("guidance.estimate_density", self.estimate_density,
                             "must be true or false")


#: The scalar fields of :class:`FlownSample`, in the order of :meth:`FlownSample.columns`.
SAMPLE_COLUMNS = (
    "index", "outcome", "message", "delta_i_deg", "delta_i_miss_deg", "dv_correction_mps",
    "dv_total_mps", "peak_heat_rate_w_cm2", "peak_load_factor_g", "heat_load_kj_cm2",
    "peak_dynamic_pressure_kpa", "exit_time_s", "density_estimate",
    "replans", "replan_failures", "replan_iterations", "solve_s",
)


@dataclass
class FlownSample:
    """What one dispersed case delivered (NaN where a value does not exist, e.g. the
    exit quantities of a flight that never reached the exit interface).

    delta_i_deg : Δi at the exit interface from the ECI state [deg];
    delta_i_miss_deg : achieved − target [deg];
    dv_correction_mps : the propulsive correction of the miss at the exit [m/s]
        (:func:`plane_fix_dv`);
    dv_total_mps : the mission's total ΔV with the correction, as the solver's objective
        counts it (interface: de-orbit + re-circularisation; mission: the parking-orbit
        budget) [m/s];
    peak_heat_rate_w_cm2, peak_load_factor_g, heat_load_kj_cm2, peak_dynamic_pressure_kpa :
        along the truth trajectory (the problem's Sutton–Graves constant);
    exit_time_s : time of the exit (or of the event that ended the flight) [s];
    density_estimate : the last density factor the replans used (1 without estimation);
    replans, replan_failures, replan_iterations, solve_s : guidance effort (IPOPT
        iterations and wall time summed over the replans);
    trajectory : arrays t, r, theta, phi, v, gamma, psi, the control columns and
        ``replan`` (the index of the plan whose controls were flown, −1 the nominal).
    """

    index: int
    outcome: str
    message: str
    delta_i_deg: float
    delta_i_miss_deg: float
    dv_correction_mps: float
    dv_total_mps: float
    peak_heat_rate_w_cm2: float
    peak_load_factor_g: float
    heat_load_kj_cm2: float
    peak_dynamic_pressure_kpa: float
    exit_time_s: float
    density_estimate: float
    replans: int
    replan_failures: int
    replan_iterations: int
    solve_s: float
    trajectory: dict = field(repr=False, default_factory=dict)

    def columns(self) -> dict:
        """The scalar fields, named as the samples table's columns."""
        return {k: getattr(self, k) for k in SAMPLE_COLUMNS}


# --------------------------------------------------------------------------------------
# the truth model


@dataclass(frozen=True)
class _CasadiDispersed:
    """A :class:`~tradespace.model.dispersions.DispersedAtmosphere` for CasADi symbols:
    the nominal model as the re-integration evaluates it (a tabulated one on its exact
    table's spline), the factor, and δ(h) as CasADi's not-a-knot B-spline interpolant
    (the spline of the numeric evaluation), held at its end values outside its grid."""

    nominal: object
    factor: float
    delta: object
    grid: tuple

    name = "dispersed"

    def density(self, h, exact: bool = True):
        z = ca.fmin(ca.fmax(h / 1e3, self.grid[0]), self.grid[-1])
        return self.nominal.density(h) * self.factor * ca.exp(self.delta(z))

    def params(self) -> dict:
        return {}


def casadi_atmosphere(atm: DispersedAtmosphere) -> _CasadiDispersed:
    """The dispersed atmosphere ``atm`` in CasADi arithmetic (the truth integration's)."""
    delta = ca.interpolant("delta", "bspline", [list(atm.grid_km)], list(atm.perturbation),
                           {"algorithm": "not_a_knot"})
    return _CasadiDispersed(exact_atmosphere(atm.nominal), atm.factor, delta, tuple(atm.grid_km))


@dataclass
class _Plan:
    """Controls U (N, nu) over [t0, t0 + tf], and the plan's node states X (N+1, 6)."""

    t0: float
    tf: float
    X: np.ndarray
    U: np.ndarray
    index: int  # −1: the nominal plan

    def interval(self, t: float) -> int:
        N = self.U.shape[0]
        return int(min(max(math.floor((t - self.t0) / self.tf * N), 0), N - 1))

    def switch_times(self, ta: float, tb: float) -> list[float]:
        """The plan's interval boundaries strictly inside (ta, tb)."""
        N = self.U.shape[0]
        nodes = self.t0 + self.tf * np.arange(1, N) / N
        return [float(t) for t in nodes if ta < t < tb]


@dataclass
class _Truth:
    """The truth model of one case and the flight flown on it so far."""

    planet: Planet  # the dispersed planet
    vehicle: object  # the dispersed vehicle
    model_vehicle: object  # the nominal vehicle (the model's coefficients, for estimation)
    exit_r: float
    crash_r: float
    speed_min: float
    t_limit: float
    ts: list = field(default_factory=list)
    xs: list = field(default_factory=list)
    us: list = field(default_factory=list)
    plan_idx: list = field(default_factory=list)
    coefs: list = field(default_factory=list)
    coefs_model: list = field(default_factory=list)
    x_start: np.ndarray | None = None
    _rhs: object = None
    event: str = ""  # "exit", "crash", "apex" (tops out below the exit), "time" or ""

    def _events(self):
        def exit_(t, y):
            return y[0] - self.exit_r
        exit_.terminal, exit_.direction = True, 1.0

        def crash(t, y):
            return self.crash_margin(y)
        crash.terminal, crash.direction = True, -1.0

        def apex(t, y):
            return y[4]
        apex.terminal, apex.direction = True, -1.0
        return (exit_, crash, apex)

    def fly(self, x, ta: float, tb: float, u, plan_index: int):
        """Fly the controls ``u`` (bank last) from state ``x`` at ``ta`` to ``tb`` or
        the first event; the state reached and whether the flight goes on."""
        c = interval_coefficients(self.vehicle, np.asarray(u, float)[None, :])[0]
        c_model = interval_coefficients(self.model_vehicle, np.asarray(u, float)[None, :])[0]
        q = np.r_[c, float(u[-1]), float(self.vehicle.mass_kg)]
        rhs_fn = self.rhs_function()

        def rhs(_t, y):
            return np.asarray(rhs_fn(y, q)).ravel()

        tb = min(tb, self.t_limit)
        if self.crash_margin(x) <= 0:
            self.event = "crash"  # a segment starting on the guard (an event at its end)
            return x, False
        sol = solve_ivp(rhs, (ta, tb), x, method="DOP853", rtol=TRUTH_RTOL,
                        atol=TRUTH_ATOL_SCALED * np.asarray(STATE_SCALE), dense_output=True,
                        events=self._events(), max_step=TRUTH_MAX_STEP_S)
        if sol.status < 0:
            raise RuntimeError(f"the truth integration failed at t = {sol.t[-1]:.6g} s, "
                               f"state {np.array2string(sol.y[:, -1], precision=6)}: "
                               f"{sol.message}")
        t_end = float(sol.t[-1])
        te = np.linspace(ta, t_end, SAMPLES_PER_SEGMENT + 1)
        keep = slice(0, None) if not self.ts else slice(1, None)
        self.ts.extend(te[keep])
        self.xs.extend(sol.sol(te).T[keep])
        n = len(te[keep])
        self.us.extend([np.asarray(u, float)] * n)
        self.plan_idx.extend([plan_index] * n)
        self.coefs.extend([c] * n)
        self.coefs_model.extend([c_model] * n)
        for name, hit in zip(("exit", "crash", "apex"), sol.t_events, strict=True):
            if hit.size:
                top_on_interface = name == "apex" and sol.y[0, -1] >= self.exit_r - EXIT_TOL_M
                self.event = "exit" if top_on_interface else name
                return sol.y[:, -1], False
        if t_end >= self.t_limit:
            self.event = "time"
            return sol.y[:, -1], False
        return sol.y[:, -1], True

    def crash_margin(self, y) -> float:
        """How far state ``y`` is from a crash, negative past it: the smallest of the
        radius above the crash floor, the speed above the guard and the flight-path angle
        above :data:`CRASH_FPA_DEG`, each in its own unit."""
        return min(y[0] - self.crash_r, y[3] - self.speed_min, y[4] - CRASH_FPA_DEG * DEG)

    def rhs_function(self):
        """The truth model's right-hand side as a CasADi function of (x, q), q = (C_D,
        C_Y, C_L, S, bank, mass): eq. (8)-(13) of :func:`~tradespace.model.dynamics.eom`
        with the dispersed density in CasADi arithmetic (:func:`casadi_atmosphere`)."""
        if self._rhs is None:
            x, q = ca.SX.sym("x", 6), ca.SX.sym("q", 6)
            planet = self.planet.replace(atmosphere=casadi_atmosphere(self.planet.atmosphere))
            dx = eom([x[i] for i in range(6)], None, q[4],
                     FixedCoefficients((q[0], q[1], q[2], q[3]), q[5]), planet)
            self._rhs = ca.Function("truth_rhs", [x, q], [ca.vertcat(*dx)])
        return self._rhs

    def start(self, x0) -> None:
        self.x_start = np.asarray(x0, float)

    @property
    def t(self) -> float:
        """The time flown to [s]."""
        return float(self.ts[-1]) if self.ts else 0.0

    @property
    def x(self) -> np.ndarray:
        """The truth state reached."""
        return np.asarray(self.xs[-1]) if self.xs else self.x_start

    def fly_plan(self, x, plan: _Plan, t_stop: float) -> tuple[np.ndarray, bool]:
        """Fly ``plan``'s controls from ``x`` at the current time to ``t_stop`` (the
        last interval's held beyond the plan's end)."""
        ta = self.t
        going = True
        for tb in plan.switch_times(ta, t_stop) + [t_stop]:
            x, going = self.fly(x, ta, tb, plan.U[plan.interval(0.5 * (ta + tb))], plan.index)
            ta = tb
            if not going:
                break
        return x, going

    def arrays(self) -> dict:
        t = np.asarray(self.ts)
        X = np.asarray(self.xs)
        return {"t": t, "X": X, "U": np.asarray(self.us), "replan": np.asarray(self.plan_idx),
                "C": np.asarray(self.coefs), "C_model": np.asarray(self.coefs_model)}


def truth_loads(arr: dict, planet: Planet, vehicle, k_heating: float) -> dict:
    """Heat rate [W/cm²], dynamic pressure [kPa] and load factor [g] at the samples of
    a truth trajectory, and its heat load [kJ/cm²] (trapezoid rule)."""
    X, C = arr["X"], arr["C"]
    rho = np.asarray(density(X[:, 0] - planet.radius, planet), float)
    q = 0.5 * rho * X[:, 3] ** 2
    qS = q * C[:, 3]
    n = load_factor(qS * C[:, 2], qS * C[:, 0], qS * C[:, 1], vehicle.mass_kg, planet.g_sl)
    qdot = sutton_graves(rho, X[:, 3], vehicle.nose_radius_m, k_heating)
    return {"heat_rate_w_cm2": qdot / W_PER_M2_PER_W_PER_CM2, "q_kpa": q / 1e3,
            "load_factor_g": np.asarray(n, float), "rho": rho,
            "heat_load_kj_cm2": heat_load(arr["t"], qdot) / J_PER_M2_PER_KJ_PER_CM2}


# --------------------------------------------------------------------------------------
# what the sample delivers


def plane_fix_dv(r_exit, v_exit, v_target, cos_i_target: float) -> float:
    """The extra ΔV of doing the exit burn into the target plane [m/s].

    ``v_target`` is the velocity the exit burn aims at in the exit state's own plane
    (the circular velocity, or the apoapsis-raise velocity of the mission budget). The
    same velocity turned about r (Rodrigues) into the plane through r whose inclination
    is the target's (the smaller turn; the nearest plane when none through r has it) is
    the burn with the plane fix; the correction is |that − v| − |v_target − v|."""
    r = np.asarray(r_exit, float)
    v = np.asarray(v_exit, float)
    vt = np.asarray(v_target, float)
    rh = r / np.linalg.norm(r)
    h = np.cross(r, vt)
    h /= np.linalg.norm(h)
    a, b = h[2], np.cross(rh, h)[2]  # h'_z = a cos β + b sin β
    amp = math.hypot(a, b)
    phase = math.atan2(b, a)
    turn = math.acos(max(-1.0, min(1.0, cos_i_target / amp)))
    beta = min((phase + turn, phase - turn), key=lambda x: abs(math.remainder(x, 2 * math.pi)))
    cb, sb = math.cos(beta), math.sin(beta)
    vt_fix = vt * cb + np.cross(rh, vt) * sb + rh * float(rh @ vt) * (1.0 - cb)
    return float(np.linalg.norm(vt_fix - v) - np.linalg.norm(vt - v))


def exit_burn_target(r_exit, v_exit, planet: Planet, objective: str, parking_alt_m: float):
    """The velocity the exit burn aims at in the exit state's own plane: circular
    (interface objectives, eq. 27) or, for the mission budget, the velocity along v
    that raises the apoapsis to the parking radius (none needed: v itself)."""
    r = np.asarray(r_exit, float)
    v = np.asarray(v_exit, float)
    if objective != "mission":
        return float(circular_speed(np.linalg.norm(r), planet)) * np.asarray(
            circular_velocity_direction(tuple(r), tuple(v)), float)
    mu, rp = planet.mu, planet.radius + parking_alt_m
    rn, vn = np.linalg.norm(r), np.linalg.norm(v)
    eps = 0.5 * vn * vn - mu / rn
    hn = np.linalg.norm(np.cross(r, v))
    e = math.sqrt(max(0.0, 1.0 + 2.0 * eps * hn * hn / (mu * mu)))
    if eps >= 0 or -mu / (2 * eps) * (1 + e) >= rp:
        return v
    cos_g = hn / (rn * vn)
    v_new = math.sqrt(2.0 * mu * (1.0 / rn - 1.0 / rp) / (1.0 - (rn * cos_g / rp) ** 2))
    return v * (v_new / vn)


def delivered_dv(x_entry, x_exit, t_exit: float, planet: Planet, cos_i_target: float,
                 objective: str, parking_alt_m: float) -> tuple[float, float]:
    """(correction, total ΔV) [m/s] of a flight from the entry state ``x_entry`` (t = 0;
    its de-orbit burn) to the exit state ``x_exit`` at ``t_exit``, as the objective
    counts the budget (interface: eq. 27 at both ends; mission: the parking-orbit
    burns), the correction (:func:`plane_fix_dv`) included."""
    r0, v0 = state_to_eci(tuple(x_entry), 0.0, planet)
    r1, v1 = state_to_eci(tuple(x_exit), t_exit, planet)
    vt = exit_burn_target(r1, v1, planet, objective, parking_alt_m)
    corr = plane_fix_dv(r1, v1, vt, cos_i_target)
    if objective == "mission":
        base = mission_dv_eci(r0, v0, r1, v1, planet, parking_alt_m).dv_total
    else:
        base = float(dv_to_circular(r0, v0, planet)) + float(dv_to_circular(r1, v1, planet))
    return corr, float(base) + corr


def outcome_of(event: str, loads: dict, problem: SkipProblem, planned: bool) -> tuple[str, str]:
    """(outcome, message) of a flight: ``guidance_failed`` when replanning made no plan;
    ``crash`` when it fell below :data:`CRASH_ALT_M`, dived steeper than
    :data:`CRASH_FPA_DEG` or fell below the speed guard; ``skip_out`` when
    the climb topped out below the exit interface or the time limit came first;
    ``limit_violated`` when a path or heat-load limit of the problem is exceeded by more
    than :data:`LIMIT_TOL` along the truth trajectory; else ``ok``."""
    if not planned:
        return "guidance_failed", "no replan converged: the nominal controls were flown"
    if event == "crash":
        return "crash", (f"fell below {CRASH_ALT_M / 1e3:g} km, dived steeper than "
                         f"{CRASH_FPA_DEG:g}° or fell below the speed guard")
    if event == "apex":
        return "skip_out", "the climb topped out below the exit interface"
    if event == "time":
        return "skip_out", "still in the atmosphere at the time limit"
    lim = problem.limits
    peaks = {"heat_rate_w_cm2": float(np.max(loads["heat_rate_w_cm2"])),
             "dynamic_pressure_kpa": float(np.max(loads["q_kpa"])),
             "load_factor_g": float(np.max(loads["load_factor_g"])),
             "heat_load_kj_cm2": float(loads["heat_load_kj_cm2"])}
    over = [f"{k} {v:.4g} > {getattr(lim, k):g}" for k, v in peaks.items()
            if getattr(lim, k) is not None and v > getattr(lim, k) * (1.0 + LIMIT_TOL)]
    if over:
        return "limit_violated", "; ".join(over)
    return "ok", ""


# --------------------------------------------------------------------------------------
# flying a case


@dataclass
class _Effort:
    replans: int = 0
    failures: int = 0
    iterations: int = 0
    solve_s: float = 0.0
    planned: bool = False
    k: float = 1.0


def target_cos_i(problem: SkipProblem, nominal: WarmStart, planet: Planet) -> float:
    """cos of the Δi the flight must deliver: the target's, or for a heading target the
    nominal plan's own."""
    if problem.target.kind == "delta_i":
        return math.cos(problem.target.value_deg * DEG)
    r, v = state_to_eci(tuple(nominal.X[-1]), nominal.tf, planet)
    return math.cos(float(inclination(r, v)))


def fly(problem: SkipProblem, nominal: SkipSolution | WarmStart, case: DispersedCase,
        guidance: Guidance, *, solver=None, planet: Planet = EARTH) -> FlownSample:
    """Fly ``case`` from ``nominal``'s entry state under ``guidance`` (module docstring).

    ``solver``: the built :class:`~tradespace.ocp.solve.SkipEntrySolver` of the replans
    (built, or fetched from the build cache, for the problem when None; its objective
    is the budget ``dv_total_mps`` counts). ``planet``: the nominal planet the case
    disperses. The vehicle flown is the nominal solution's (its mass, sized or not)."""
    vehicle = nominal.vehicle if isinstance(nominal, SkipSolution) else problem.vehicle
    ws = as_warm_start(nominal)
    if ws is None or not np.all(np.isfinite(ws.X)) or not np.all(np.isfinite(ws.U)):
        raise ValueError("nominal has no finite plan to fly (a failed solve without an iterate?)")
    tf_nom = float(ws.tf)
    truth = _Truth(case.truth_planet(planet), case.truth_vehicle(vehicle), vehicle,
                   planet.radius + problem.boxes.interface_alt_m, planet.radius + CRASH_ALT_M,
                   problem.boxes.speed_mps[0],
                   max(TIME_LIMIT_FACTOR * tf_nom, tf_nom + TIME_LIMIT_MARGIN_S))
    x0 = case.entry_state(ws.X[0])
    plan = _Plan(0.0, tf_nom, np.asarray(ws.X, float), np.asarray(ws.U, float), -1)
    effort = _Effort(planned=guidance.kind == "open_loop")
    truth.start(x0)
    if guidance.kind == "open_loop":
        truth.fly_plan(x0, plan, truth.t_limit)
    else:
        if solver is None:
            solver = _default_solver(problem, vehicle, ws, planet)
        _replan_flight(truth, x0, plan, _Replanner(replan_solver(solver), problem, vehicle,
                                                   guidance, effort, capture=solver))
    objective = REF.OBJECTIVE if solver is None else solver.options.objective
    parking = PARKING_ALT_M if solver is None else solver.options.parking_alt_m
    return _sample(case.index, truth, x0, problem, ws, planet, effort, objective, parking)


def _default_solver(problem: SkipProblem, vehicle, ws: WarmStart, planet: Planet):
    from .solve import SkipEntrySolver, SolveOptions

    return SkipEntrySolver(vehicle, planet, SolveOptions(n_intervals=ws.U.shape[0]),
                           limits=problem.limits)


def replan_solver(solver):
    """``solver`` with IPOPT's iterations capped at :data:`REPLAN_MAX_ITER` (the same
    NLP, from the same build cache): a replan that has not converged by then keeps the
    plan it has (counted as a failed replan) instead of spending a full solve's budget."""
    from .solve import SkipEntrySolver

    opts = dataclasses.replace(solver.options,
                               max_iter=min(solver.options.max_iter, REPLAN_MAX_ITER))
    if opts == solver.options:
        return solver
    return SkipEntrySolver(solver.vehicle, solver.planet, opts, solver.limits, solver.cache)


def _sample(index, truth: _Truth, x0, problem: SkipProblem, ws: WarmStart, planet: Planet,
            effort: _Effort, objective: str, parking_alt_m: float) -> FlownSample:
    arr = truth.arrays()
    loads = truth_loads(arr, truth.planet, truth.vehicle, problem.k_heating)
    outcome, message = outcome_of(truth.event, loads, problem, effort.planned)
    cos_t = target_cos_i(problem, ws, planet)
    di = corr = total = math.nan
    if truth.event in ("exit", "apex"):  # the plane of the orbit at the end exists
        r1, v1 = state_to_eci(tuple(truth.x), truth.t, planet)
        di = float(inclination(r1, v1)) / DEG
    if truth.event == "exit":
        # the de-orbit burn flown is the nominal plan's: the entry offsets are its errors
        corr, total = delivered_dv(ws.X[0], truth.x, truth.t, planet, cos_t, objective,
                                   parking_alt_m)
    traj = {"t": arr["t"], **{n: arr["X"][:, i] for i, n in
                              enumerate(("r", "theta", "phi", "v", "gamma", "psi"))}}
    names = tuple(problem.vehicle.control_names) + ("bank",)
    traj.update({n: arr["U"][:, j] for j, n in enumerate(names)})
    traj["replan"] = arr["replan"]
    return FlownSample(
        index=int(index), outcome=outcome, message=message, delta_i_deg=di,
        delta_i_miss_deg=di - math.acos(cos_t) / DEG, dv_correction_mps=corr,
        dv_total_mps=total, peak_heat_rate_w_cm2=float(np.max(loads["heat_rate_w_cm2"])),
        peak_load_factor_g=float(np.max(loads["load_factor_g"])),
        heat_load_kj_cm2=float(loads["heat_load_kj_cm2"]),
        peak_dynamic_pressure_kpa=float(np.max(loads["q_kpa"])), exit_time_s=truth.t,
        density_estimate=effort.k, replans=effort.replans, replan_failures=effort.failures,
        replan_iterations=effort.iterations, solve_s=effort.solve_s, trajectory=traj)


# --------------------------------------------------------------------------------------
# replanning


def density_ratio(truth: _Truth, planet: Planet) -> float:
    """The density factor k sensed so far: Σ sensed drag acceleration / Σ the model's
    (nominal density and coefficients at the same states and controls) over the truth
    samples where the model's drag acceleration exceeds :data:`ESTIMATE_MIN_DRAG_MPS2`;
    1 before there are any. It sees density and drag-coefficient errors together."""
    if not truth.ts:
        return 1.0
    arr = truth.arrays()
    X = arr["X"]
    q = 0.5 * X[:, 3] ** 2 / float(truth.vehicle.mass_kg)
    rho_true = np.asarray(density(X[:, 0] - planet.radius, truth.planet), float)
    rho_model = np.asarray(density(X[:, 0] - planet.radius, planet), float)
    a_true = q * rho_true * arr["C"][:, 0] * arr["C"][:, 3]
    a_model = q * rho_model * arr["C_model"][:, 0] * arr["C_model"][:, 3]
    m = a_model > ESTIMATE_MIN_DRAG_MPS2
    return float(a_true[m].sum() / a_model[m].sum()) if np.any(m) else 1.0


def replan_limits(problem: SkipProblem, k: float, heat_load_flown_kj_cm2: float) -> Limits:
    """The design limits of a replan, as its NLP sees them: the problem's
    (:meth:`~tradespace.ocp.problem.SkipProblem.nlp_limits`), the heat-load limit the
    budget left after what was flown, and with a density factor ``k`` the heat rate and
    heat load ÷ √k, the dynamic pressure ÷ k (the load factor and rates unchanged)."""
    lim = problem.nlp_limits()
    changes = {}
    if lim.heat_rate_w_cm2 is not None:
        changes["heat_rate_w_cm2"] = lim.heat_rate_w_cm2 / math.sqrt(k)
    if lim.dynamic_pressure_kpa is not None:
        changes["dynamic_pressure_kpa"] = lim.dynamic_pressure_kpa / k
    if lim.heat_load_kj_cm2 is not None:
        left = lim.heat_load_kj_cm2 - heat_load_flown_kj_cm2 / problem.heat_scale
        changes["heat_load_kj_cm2"] = max(left, 1e-3 * lim.heat_load_kj_cm2) / math.sqrt(k)
    return dataclasses.replace(lim, **changes)


def shifted_guess(plan: _Plan, t_now: float, x_now, n_intervals: int):
    """(X, U, t_f) of ``plan``'s remaining horizon [t_now, its end] on ``n_intervals``
    intervals: node states interpolated on the plan's nodes (node 0 the current state),
    each interval's controls those the plan flies at its middle."""
    N0 = plan.U.shape[0]
    tf = plan.t0 + plan.tf - t_now
    t_old = plan.t0 + plan.tf * np.arange(N0 + 1) / N0
    t_new = t_now + tf * np.arange(n_intervals + 1) / n_intervals
    X = np.column_stack([np.interp(t_new, t_old, plan.X[:, i]) for i in range(plan.X.shape[1])])
    X[0] = x_now
    mid = t_now + tf * (np.arange(n_intervals) + 0.5) / n_intervals
    U = plan.U[[plan.interval(t) for t in mid]]
    return X, U, tf


def rolled_out(ms, X, U, tf: float, params: dict) -> np.ndarray:
    """The scaled decision vector of controls ``U`` over ``tf`` flown from ``X[0]``
    through the NLP's own interval map (so the warm start has no shooting gaps)."""
    w = ms.pack(X, U, tf)
    nx, nu, N = ms.nx, ms.nu, ms.N
    Z = w[: nx * (N + 1)].reshape(N + 1, nx)
    V = w[nx * (N + 1): nx * (N + 1) + nu * N].reshape(N, nu)
    p = ms.spec.param_vector(params)
    for k in range(N):
        Z[k + 1] = np.asarray(ms.F(Z[k], V[k], tf / N, p)).ravel()
    w[: nx * (N + 1)] = Z.ravel()
    return w


def relaxed(bounds: Bounds, target: Target, width_deg: float) -> Bounds:
    """``bounds`` with the target widened to the band target ± ``width_deg`` (Δi through
    its cos i_f constraint, a heading through the last node's heading bounds)."""
    if width_deg == 0.0:
        return bounds
    lo, hi = max(target.value_deg - width_deg, 0.0), min(target.value_deg + width_deg, 90.0)
    b = dataclasses.replace(bounds, x_lb=np.array(bounds.x_lb), x_ub=np.array(bounds.x_ub),
                            end=dict(bounds.end))
    if target.kind == "heading":
        b.x_lb[-1, 5], b.x_ub[-1, 5] = lo * DEG, hi * DEG
    else:
        b.end["cos_i_f"] = (math.cos(hi * DEG), math.cos(lo * DEG))
    return b


def on_target(X, tf: float, target: Target, planet: Planet, width_deg: float = 0.0) -> bool:
    """Whether a plan ends on the target (± ``width_deg``): its final heading, or the
    inclination of its exit state (the entry orbit is equatorial, so Δi is i_f), within
    :data:`REPLAN_TARGET_TOL_DEG`."""
    if target.kind == "heading":
        value = X[-1, 5] / DEG
    else:
        r, v = state_to_eci(tuple(X[-1]), tf, planet)
        value = float(inclination(r, v)) / DEG
    return abs(value - target.value_deg) < width_deg + REPLAN_TARGET_TOL_DEG


@dataclass
class _Replanner:
    """The replans of one flight: the built solver, the problem, the flown vehicle."""

    solver: object
    problem: SkipProblem
    vehicle: object
    guidance: Guidance
    effort: _Effort
    #: the solver without the iteration cap (:func:`replan_solver`), for the target solves
    #: of a flight until one has converged
    capture: object = None
    lam: tuple = (None, None)
    #: the multipliers of the last converged max-Δi and band solves (their warm duals)
    lam_reach: tuple = (None, None)
    lam_band: tuple = (None, None)
    #: the last replan found the Δi target out of reach by more than REACH_MARGIN_DEG:
    #: later replans go straight to the nearest plan (the authority left only shrinks)
    out_of_reach: bool = False
    #: replans in a row that made no plan (:data:`REPLAN_BACKOFF_AFTER`)
    idle: int = 0

    def periods_to_next(self) -> int:
        """Replan periods until the next replan: 1, or after :data:`REPLAN_BACKOFF_AFTER`
        replans in a row without a plan 2, 4, 8, …"""
        if self.idle < REPLAN_BACKOFF_AFTER:
            return 1
        return 2 ** (self.idle - REPLAN_BACKOFF_AFTER + 1)

    def plan(self, truth: _Truth, plan: _Plan) -> _Plan | None:
        """A new plan from the current truth state: on target, else (counted as a
        failure) the nearest plan of :meth:`_nearest`; None if no attempt converged (the
        previous plan is kept). The target is tried first unless a max-Δi solve of an
        earlier replan showed it out of reach by more than
        :data:`~tradespace.ocp.reach.REACH_MARGIN_DEG` (0.01°)."""
        ms, planet, p, e = self.solver.ms, self.solver.planet, self.problem, self.effort
        N = self.solver.options.n_intervals
        k = density_ratio(truth, planet) if self.guidance.estimate_density else 1.0
        e.k = k
        # the heat load flown so far matters only to a heat-load limit's budget
        flown = 0.0 if len(truth.ts) < 2 or p.limits.heat_load_kj_cm2 is None else \
            truth_loads(truth.arrays(), truth.planet, truth.vehicle,
                        p.k_heating)["heat_load_kj_cm2"]
        bounds = make_bounds(p.vehicle, N, p.target, p.mode, None, p.bands, p.boxes, planet,
                             replan_limits(p, k, flown), start_state=truth.x)
        X, U, tf = shifted_guess(plan, truth.t, truth.x, N)
        params = vehicle_params(self.vehicle)
        params["mass_kg"] = params["mass_kg"] / k
        w0 = rolled_out(ms, X, U, tf, params)
        e.replans += 1
        # until a replan of this flight has converged on target, its target solve has
        # the full solver's iterations (the capture of the dispersed state), then the cap
        first = self.lam[0] is None and self.capture is not None
        raw = None if self.out_of_reach else self._attempt(
            self.capture.ms if first else ms, bounds, w0, params, self.lam)
        if raw is not None and on_target(raw.X, raw.tf, p.target, planet):
            if WARM_DUALS:
                self.lam = (raw.lam_x, raw.lam_g)
        else:
            e.failures += 1
            raw = self._nearest(bounds, w0, params)
            if raw is None:
                self.idle += 1
                return None
        self.idle = 0
        e.planned = True
        return _Plan(truth.t, float(raw.tf), raw.X, raw.U, e.replans - 1)

    def _nearest(self, bounds: Bounds, w0, params):
        """The plan nearest an unreached target. A Δi target: the largest Δi reachable
        (the max-Δi NLP of :mod:`tradespace.ocp.reach`, from the same start); below the
        target, the least-ΔV plan with Δi in [that − :data:`REACH_SLACK_DEG`, target]
        (or the max-Δi plan itself), else the target again from the max-Δi plan. Then,
        and for a heading target, the bands target ± :data:`RELAXED_TARGET_DEG` in turn.
        The max-Δi and band solves start from the multipliers of their last converged
        solve of this flight."""
        target = self.problem.target
        if target.kind == "delta_i":
            top = self._attempt(reach_nlp(self.solver), reach_bounds(bounds), w0, params,
                                self.lam_reach)
            raw = None if top is None else self._below_reach(bounds, top, params)
            if raw is not None:
                return raw
        for width in RELAXED_TARGET_DEG:
            raw = self._attempt(self.solver.ms, relaxed(bounds, target, width), w0, params,
                                self.lam)
            if raw is not None and on_target(raw.X, raw.tf, target, self.solver.planet, width):
                return raw
        return None

    def _below_reach(self, bounds: Bounds, top, params):
        """From the max-Δi plan ``top``: the least-ΔV plan in the band below it (or
        ``top`` itself when the target is out of reach), the target from ``top`` when
        it is within reach; None if neither converged."""
        target = self.problem.target
        if WARM_DUALS:
            self.lam_reach = (top.lam_x, top.lam_g)
        r, v = state_to_eci(tuple(top.X[-1]), top.tf, self.solver.planet)
        reach = float(inclination(r, v)) / DEG
        self.out_of_reach = reach < target.value_deg - REACH_MARGIN_DEG
        lo = reach - REACH_SLACK_DEG if reach < target.value_deg else target.value_deg
        band = dataclasses.replace(bounds, end=dict(bounds.end, cos_i_f=(
            math.cos(target.value_deg * DEG), math.cos(lo * DEG))))
        raw = self._attempt(self.solver.ms, band, top.w, params, self.lam_band)
        if raw is not None:
            if WARM_DUALS:
                self.lam_band = (raw.lam_x, raw.lam_g)
            return raw
        return top if reach < target.value_deg else None

    def _attempt(self, ms, bounds: Bounds, w0, params, lam):
        """One warm-started solve of ``ms``; its result if IPOPT converged, else None."""
        try:
            raw = ms.solve(bounds, w0, params, *lam, use="warm")
        except Exception:  # CasADi/IPOPT error: counted as not converged
            return None
        self.effort.iterations += int(raw.iterations)
        self.effort.solve_s += float(raw.solve_s)
        return raw if raw.success else None


def _replan_flight(truth: _Truth, x0, plan: _Plan, replanner: _Replanner) -> None:
    """Fly with replans every ``replan_s`` while the plan's horizon left is longer than
    :data:`MIN_HORIZON_S` (less often after replans without a plan,
    :data:`REPLAN_BACKOFF_AFTER`), then the last plan to the end."""
    x, going, wait = x0, True, 0
    while going:
        left = plan.t0 + plan.tf - truth.t
        if left > MIN_HORIZON_S and wait <= 0:
            plan = replanner.plan(truth, plan) or plan
            wait = replanner.periods_to_next()
        wait -= 1
        t_next = truth.t + replanner.guidance.replan_s
        if plan.t0 + plan.tf - t_next <= MIN_HORIZON_S:
            t_next = truth.t_limit
        x, going = truth.fly_plan(x, plan, t_next)


__all__ = ["CRASH_ALT_M", "CRASH_FPA_DEG", "EXIT_TOL_M", "GUIDANCE_KINDS", "LIMIT_TOL",
           "MIN_HORIZON_S", "OUTCOMES", "REPLAN_BACKOFF_AFTER", "SAMPLE_COLUMNS", "FlownSample",
           "Guidance", "delivered_dv", "exit_burn_target", "fly", "outcome_of", "plane_fix_dv",
           "target_cos_i", "truth_loads"]
