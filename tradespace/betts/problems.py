r"""The Betts benchmarks, stated as :class:`~tradespace.ocp.spec.OCPSpec` problems and
flown through *our* dynamics (:func:`tradespace.model.dynamics.eom`) with ω = 0.

Three cases (docs/validation.md §B and §C):

``shuttle_crossrange``
    Space Shuttle maximum crossrange, Betts (2010) Example 6.1: maximise the final
    latitude at the TAEM interface. Published θ_f = 34.1412°, t_f = 2008.59 s.
``shuttle_crossrange_heating``
    The same with the heat-rate limit q = q_a(α) q_r(ρ, v) ≤ 70 BTU/ft²/s.
    Published θ_f = 30.6255°, t_f = 2198.67 s.
``plane_change``
    Betts' optimal aeroassisted plane change (Table 10.3 of the 2nd ed.): one skip
    that turns the orbit plane by 18° and leaves with maximum speed, heat rate
    ≤ 800 BTU/ft²/s. Published v_f = 22043.5079 ft/s, t_f = 1005.8778 s.

Mapping to our conventions
--------------------------
- States (r, θ longitude, φ latitude, V, γ, ψ) in SI. Betts' latitude (his θ) is our
  φ; his longitude (his φ) is our θ.
- Heading: ψ = 90° − ψ_Betts (ours 0 = east, positive toward north).
- Bank: σ = −β_Betts. With our ψ̇ ∝ +L sin σ, positive σ turns toward +ψ (north
  for an east-bound vehicle). Betts' shuttle bank β ∈ [−89°, 1°] becomes
  σ ∈ [−1°, 89°]. The plane-change bank is σ ∈ [0°, 180°] with the turn toward
  +ψ/north (Betts' β ∈ [0°, 180°] in his own sign, which is the same physical turn).
- Shuttle α ∈ [−90°, 90°]; plane-change normalised lift λ ∈ [0, 2].
- The plane-change end condition cos φ_f cos ψ_f = cos 18° is an end constraint
  (``cos_incl_f``): for a non-rotating planet and an equatorial, east-bound start
  it is exactly cos Δi.
- Heat-rate limits are path constraints, written in Betts' ft-slug-s units from our
  SI states. The plane-change limit is imposed at every node (it is not active at
  the optimum: 772 of 800 BTU/ft²/s). The shuttle limit is imposed by default at
  each interval's midpoint (:data:`HEAT_AT`): with piecewise-constant α the heat
  rate drifts within an interval, and a node-only limit makes the optimum converge
  as 1/N instead of 1/N² (−0.029° against −0.009° at N = 100). Between the
  constrained points the re-integrated heat rate can exceed the limit slightly
  (70.9 at N = 100; reported as ``path_max_dense``).

Fixed boundary values are bounds on the first / last node. Objectives are scaled
to O(1): −φ_f / 0.5 rad (shuttle), −V_f / 7 km/s (plane change).

Discretisation and accuracy
---------------------------
The transcription (:class:`~tradespace.ocp.transcription.MultipleShooting`) uses
piecewise-constant controls, whereas Betts' optimum has continuous controls: the
discrete optimum is *below* the published one by an amount that falls as the
number of intervals N grows (roughly as 1/N²). The defaults (:data:`DEFAULTS`)
are the cheapest (N, substeps) measured to meet the issue's targets
(``benchmarks/bench_betts.py`` prints the study).

References
----------
.. [1] Betts, J. T., *Practical Methods for Optimal Control and Estimation Using
   Nonlinear Programming*, 2nd ed., SIAM, 2010, Example 6.1 (pp. 247–256) and the
   aeroassisted plane change example (Table 10.3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..model import backend as B
from ..model.constants import DEG, Planet
from ..model.dynamics import density, eom
from ..model.vehicle import FixedCoefficients
from ..ocp.reintegrate import Reintegration, reintegrate
from ..ocp.spec import Bounds, Constraint, OCPSpec
from ..ocp.transcription import MultipleShooting, RawResult
from .vehicles import (
    BETTS_PLANE_CHANGE_PLANET,
    BETTS_SHUTTLE_PLANET,
    FT_M,
    SLUG_FT3_KG_M3,
    PlaneChangePolar,
    ShuttlePolar,
)

# ------------------------------------------------------------------------------------
# published values and targets


@dataclass(frozen=True)
class BettsCase:
    """One benchmark: what is compared, the published optimum and the target.

    ``tol_kind`` is ``"abs"`` (tolerance in the metric's unit) or ``"rel"``
    (relative).
    """

    name: str
    metric: str
    unit: str
    published: float
    published_tf_s: float
    tolerance: float
    tol_kind: str
    source: str

    def passed(self, ours: float) -> bool:
        if not math.isfinite(ours):
            return False
        err = abs(ours - self.published)
        if self.tol_kind == "rel":
            err /= abs(self.published)
        return err <= self.tolerance


CASES: dict[str, BettsCase] = {
    "shuttle_crossrange": BettsCase(
        "shuttle_crossrange", "theta_f", "deg", 34.1412, 2008.59, 0.02, "abs",
        "Betts 2010, Example 6.1 (unconstrained)"),
    "shuttle_crossrange_heating": BettsCase(
        "shuttle_crossrange_heating", "theta_f", "deg", 30.6255, 2198.67, 0.02, "abs",
        "Betts 2010, Example 6.1 (q <= 70 BTU/ft^2/s)"),
    "plane_change": BettsCase(
        "plane_change", "v_f", "ft/s", 22043.5079, 1005.8778, 5e-4, "rel",
        "Betts 2010, Table 10.3 (aeroassisted plane change, q <= 800 BTU/ft^2/s)"),
}

#: Default discretisation per case (intervals N, RK4 substeps per interval), from the
#: study in benchmarks/bench_betts.py (``--study``). N = 100, one RK4 step per
#: interval is the cheapest setting that meets every target with at least 2x margin
#: and a re-integration defect below 1e-3 (scaled): the errors are −0.0005°,
#: −0.009°, −0.010 %. Doubling the substeps costs more than doubling N and buys less
#: (the control parameterisation, not the integrator, limits the accuracy). The
#: unconstrained shuttle would still pass at N = 50 (−0.002°, ~2.5x faster) but its
#: 40 s RK4 step gives a defect of 1.3e-2.
DEFAULTS: dict[str, dict[str, int]] = {
    "shuttle_crossrange": {"n_intervals": 100, "substeps": 1},
    "shuttle_crossrange_heating": {"n_intervals": 100, "substeps": 1},
    "plane_change": {"n_intervals": 100, "substeps": 1},
}


def _check_case(case: str) -> BettsCase:
    if case not in CASES:
        raise KeyError(f"unknown Betts case {case!r}; valid cases: {', '.join(CASES)}")
    return CASES[case]


# ------------------------------------------------------------------------------------
# shared pieces


def _polar_dynamics(vehicle, planet: Planet):
    """(precompute, dynamics) hooks for a one-control drag polar + bank."""

    def precompute(u, p):
        return tuple(vehicle.coefficients(u[:1]))

    def dynamics(x, u, p, pre):
        return eom(x, None, u[1], FixedCoefficients(pre, vehicle.mass_kg), planet)

    return precompute, dynamics


STATE_NAMES = ("r", "theta", "phi", "v", "gamma", "psi")

# ------------------------------------------------------------------------------------
# B. Space Shuttle maximum crossrange

SHUTTLE_H0_FT = 260000.0
SHUTTLE_V0_FT_S = 25600.0
SHUTTLE_GAMMA0_DEG = -1.0
SHUTTLE_HF_FT = 80000.0
SHUTTLE_VF_FT_S = 2500.0
SHUTTLE_GAMMAF_DEG = -5.0
SHUTTLE_Q_MAX_BTU = 70.0
#: q_a(α̂) = c0 + c1 α̂ + c2 α̂² + c3 α̂³ (α̂ in degrees), Betts Example 6.1.
SHUTTLE_QA = (1.0672181, -0.19213774e-1, 0.21286289e-3, -0.10117249e-5)

#: Scaled state = (x − offset)/scale: altitude/50 km, rad, rad, 7 km/s, 0.1 rad, rad.
SHUTTLE_STATE_SCALE = (5.0e4, 1.0, 0.5, 7.0e3, 0.1, 1.0)


def shuttle_heat_rate(x, u, planet: Planet = BETTS_SHUTTLE_PLANET):
    """Betts' shuttle heat rate q = q_a(α̂) q_r [BTU/ft²/s] at state x (SI), α = u[0] [rad].

    q_r = 17700 √ρ (1e-4 v)^3.07 with ρ [slug/ft³] and v [ft/s].
    """
    rho = density(x[0] - planet.radius, planet) / SLUG_FT3_KG_M3
    v_ft = x[3] / FT_M
    a = u[0] / DEG
    c0, c1, c2, c3 = SHUTTLE_QA
    qa = c0 + (c1 + (c2 + c3 * a) * a) * a
    qr = 17700.0 * B.sqrt(rho) * B.exp(3.07 * B.log(1e-4 * v_ft))
    return qa * qr


#: Where the heat-rate limit is imposed on each interval (Betts enforces it along a
#: continuous control; here the control is piecewise constant):
HEAT_AT = {
    "midpoint": "at the interval midpoint, state x_k + (h/2) f(x_k, u_k) with the "
                "interval's control: the mean of q over the interval is then the limit "
                "to O(h²), and the optimum converges as 1/N² (default)",
    "node": "at the node x_k with the interval's control (the transcription's own "
            "path constraint): q drifts within each interval, and the optimum "
            "converges only as 1/N",
}


def shuttle_spec(heating: bool = False, vehicle: ShuttlePolar | None = None,
                 planet: Planet = BETTS_SHUTTLE_PLANET, n_intervals: int | None = None,
                 heat_at: str = "midpoint") -> OCPSpec:
    """Betts Example 6.1 as an OCPSpec (heat-rate path constraint if ``heating``).

    With ``heating`` and ``heat_at="midpoint"`` (see :data:`HEAT_AT`) the spec carries
    a 7th state T ≡ t_f (Ṫ = 0, end constraint T(t_f) = t_f) so the path constraint
    knows the interval length h = T/N; ``n_intervals`` must then be given.
    """
    vehicle = vehicle or ShuttlePolar()
    precompute, dynamics6 = _polar_dynamics(vehicle, planet)
    if heat_at not in HEAT_AT:
        raise ValueError(f"heat_at = {heat_at!r} is not allowed: use one of {sorted(HEAT_AT)}")
    carry_tf = heating and heat_at == "midpoint"
    if carry_tf and not n_intervals:
        raise ValueError("heat_at = 'midpoint' needs n_intervals")

    def objective(x0, xf, tf, p):
        return -xf[2] / 0.5

    path = ()
    end = ()
    names, scale = STATE_NAMES, SHUTTLE_STATE_SCALE
    dynamics = dynamics6
    if carry_tf:
        names, scale = STATE_NAMES + ("tf",), SHUTTLE_STATE_SCALE + (2000.0,)

        def dynamics(x, u, p, pre):
            return tuple(dynamics6(x[:6], u, p, pre)) + (0.0 * x[6],)

        def heat(x, u, p):
            h2 = x[6] / (2 * n_intervals)
            dx = eom(x[:6], u[:1], u[1], vehicle, planet)
            xm = [x[i] + h2 * dx[i] for i in range(6)]
            return shuttle_heat_rate(xm, u, planet)

        end = (Constraint("tf_state", lambda x0, xf, tf, p: xf[6] - tf, scale=2000.0, unit="s"),)
    else:
        def heat(x, u, p):
            return shuttle_heat_rate(x, u, planet)

    if heating:
        path = (Constraint("heat_rate_btu_ft2_s", heat, scale=SHUTTLE_Q_MAX_BTU,
                           unit="BTU/ft^2/s"),)
    return OCPSpec(
        name="betts/shuttle" + ("-heating" if heating else ""),
        state_names=names,
        control_names=("alpha", "bank"),
        state_scale=scale,
        state_offset=(planet.radius,) + (0.0,) * (len(names) - 1),
        control_scale=(0.3, 1.0),
        dynamics=dynamics,
        precompute=precompute,
        objective=objective,
        end_constraints=end,
        path_constraints=path,
        tf_scale=2000.0,
    )


def shuttle_boundary(planet: Planet = BETTS_SHUTTLE_PLANET):
    """(x0, xf) in SI; the longitude, latitude and heading of xf are free (nan)."""
    R = planet.radius
    x0 = np.array([R + SHUTTLE_H0_FT * FT_M, 0.0, 0.0, SHUTTLE_V0_FT_S * FT_M,
                   SHUTTLE_GAMMA0_DEG * DEG, 0.0])  # ψ_Betts = 90° → ψ = 0
    xf = np.array([R + SHUTTLE_HF_FT * FT_M, np.nan, np.nan, SHUTTLE_VF_FT_S * FT_M,
                   SHUTTLE_GAMMAF_DEG * DEG, np.nan])
    return x0, xf


def shuttle_bounds(n_intervals: int, heating: bool = False,
                   planet: Planet = BETTS_SHUTTLE_PLANET) -> Bounds:
    """Betts' bounds: boundary values fixed, path boxes as in Example 6.1 (h ≥ 0,
    v ≥ 1 ft/s, |γ|, |θ| ≤ 89°, |ψ_B| ≤ 180°), α ∈ [−90°, 90°], σ ∈ [−1°, 89°]."""
    N = n_intervals
    R = planet.radius
    x0, xf = shuttle_boundary(planet)
    lb = np.array([R, -np.inf, -89 * DEG, 1.0 * FT_M, -89 * DEG, -90 * DEG])
    ub = np.array([R + 400000 * FT_M, np.inf, 89 * DEG, 40000 * FT_M, 89 * DEG, 270 * DEG])
    x_lb = np.tile(lb, (N + 1, 1))
    x_ub = np.tile(ub, (N + 1, 1))
    x_lb[0] = x_ub[0] = x0
    for i in (0, 3, 4):
        x_lb[N, i] = x_ub[N, i] = xf[i]
    u_lb = np.tile([-90 * DEG, -1 * DEG], (N, 1))
    u_ub = np.tile([90 * DEG, 89 * DEG], (N, 1))
    path = {"heat_rate_btu_ft2_s": (-np.inf, SHUTTLE_Q_MAX_BTU)} if heating else {}
    return Bounds(x_lb, x_ub, u_lb, u_ub, tf=(500.0, 4000.0), path=path)


def shuttle_guess(n_intervals: int, heating: bool = False,
                  planet: Planet = BETTS_SHUTTLE_PLANET):
    """Linear interpolation between the boundary states (free end values guessed),
    α at maximum L/D (heating: 30°, nearer the heating-limited optimum), σ = 50°.

    Returns (X (N+1, 6), U (N, 2), tf).
    """
    N = n_intervals
    x0, xf = shuttle_boundary(planet)
    xf = xf.copy()
    tf = 2000.0 if not heating else 2200.0
    xf[1] = 1.3  # ~75° downrange
    xf[2] = 0.55  # ~32° crossrange
    xf[5] = 1.2  # heading turned well north
    s = np.linspace(0.0, 1.0, N + 1)[:, None]
    X = x0 + s * (xf - x0)
    alpha = ShuttlePolar().alpha_max_lift_to_drag() if not heating else 30 * DEG
    U = np.tile([alpha, 50 * DEG], (N, 1))
    return X, U, tf


# ------------------------------------------------------------------------------------
# C. Aeroassisted plane change

PLANE_H_FT = 365000.0
PLANE_V0_FT_S = 25745.704
PLANE_GAMMA0_DEG = -0.55
PLANE_DELTA_I_DEG = 18.0
PLANE_Q_MAX_BTU = 800.0

#: altitude/50 km, rad, rad, 7 km/s, 0.02 rad (γ stays within ±2°), 0.3 rad.
PLANE_STATE_SCALE = (5.0e4, 1.0, 0.3, 7.0e3, 0.02, 0.3)


def plane_change_heat_rate(x, planet: Planet = BETTS_PLANE_CHANGE_PLANET):
    """Betts' plane-change heat rate 17600 √(ρ/ρ_s) (v/v_s)^3.15 [BTU/ft²/s].

    ρ_s is the sea-level density of the model and v_s = √(μ/R_e): both ratios are
    unit-free, so they are formed directly from our SI state.
    """
    rho_ratio = density(x[0] - planet.radius, planet) / planet.rho_sl
    v_ratio = x[3] / math.sqrt(planet.mu / planet.radius)
    return 17600.0 * B.sqrt(rho_ratio) * B.exp(3.15 * B.log(v_ratio))


def plane_change_spec(vehicle: PlaneChangePolar | None = None,
                      planet: Planet = BETTS_PLANE_CHANGE_PLANET) -> OCPSpec:
    """Betts' aeroassisted plane change as an OCPSpec."""
    vehicle = vehicle or PlaneChangePolar()
    precompute, dynamics = _polar_dynamics(vehicle, planet)

    def objective(x0, xf, tf, p):
        return -xf[3] / 7.0e3

    def cos_incl(x0, xf, tf, p):
        return B.cos(xf[2]) * B.cos(xf[5])

    return OCPSpec(
        name="betts/plane-change",
        state_names=STATE_NAMES,
        control_names=("lift", "bank"),
        state_scale=PLANE_STATE_SCALE,
        state_offset=(planet.radius, 0.0, 0.0, 0.0, 0.0, 0.0),
        control_scale=(1.0, 1.0),
        dynamics=dynamics,
        precompute=precompute,
        objective=objective,
        end_constraints=(Constraint("cos_incl_f", cos_incl, scale=0.1),),
        path_constraints=(Constraint("heat_rate_btu_ft2_s",
                                     lambda x, u, p: plane_change_heat_rate(x, planet),
                                     scale=PLANE_Q_MAX_BTU, unit="BTU/ft^2/s"),),
        tf_scale=1000.0,
    )


def plane_change_boundary(planet: Planet = BETTS_PLANE_CHANGE_PLANET):
    R = planet.radius
    x0 = np.array([R + PLANE_H_FT * FT_M, 0.0, 0.0, PLANE_V0_FT_S * FT_M,
                   PLANE_GAMMA0_DEG * DEG, 0.0])
    xf = np.array([R + PLANE_H_FT * FT_M, np.nan, np.nan, np.nan, np.nan, np.nan])
    return x0, xf


def plane_change_bounds(n_intervals: int, planet: Planet = BETTS_PLANE_CHANGE_PLANET) -> Bounds:
    """Start fixed, final altitude fixed, cos φ_f cos ψ_f = cos 18°, q ≤ 800,
    λ ∈ [0, 2], σ ∈ [0°, 180°]; loose guards on the path (never active)."""
    N = n_intervals
    R = planet.radius
    x0, xf = plane_change_boundary(planet)
    lb = np.array([R, -np.inf, -89 * DEG, 100.0, -30 * DEG, -180 * DEG])
    ub = np.array([R + 1.0e6 * FT_M, np.inf, 89 * DEG, 40000 * FT_M, 30 * DEG, 180 * DEG])
    x_lb = np.tile(lb, (N + 1, 1))
    x_ub = np.tile(ub, (N + 1, 1))
    x_lb[0] = x_ub[0] = x0
    x_lb[N, 0] = x_ub[N, 0] = xf[0]
    c = math.cos(PLANE_DELTA_I_DEG * DEG)
    return Bounds(x_lb, x_ub, np.tile([0.0, 0.0], (N, 1)), np.tile([2.0, math.pi], (N, 1)),
                  tf=(200.0, 3000.0), end={"cos_incl_f": (c, c)},
                  path={"heat_rate_btu_ft2_s": (-np.inf, PLANE_Q_MAX_BTU)})


def plane_change_guess(n_intervals: int, planet: Planet = BETTS_PLANE_CHANGE_PLANET):
    """Piecewise-linear "glide, dip, climb" guess, t_f = 1000 s.

    A skip that must turn the plane by 18° at the least speed loss glides shallowly
    to the dense layer, makes the turn in a short, deep dip there (where lift per
    unit drag loss is cheapest in time) and climbs out. So: altitude falls linearly
    to 50 km at 70 % of the time and climbs back; speed is held, then drops by
    ~1.1 km/s across the dip; γ dips to −1.5° and turns to +3°; the heading and most
    of the latitude are gained across the dip; λ = 1 (max L/D), σ = 120°.
    (Shape set from the physics above; the dip time and depth were tuned once on
    the N = 100 solve: 29 IPOPT iterations against 68 from a half-sine dip.)
    Returns (X (N+1, 6), U (N, 2), tf).
    """
    N = n_intervals
    x0, _ = plane_change_boundary(planet)
    tf, sd = 1000.0, 0.7
    s = np.linspace(0.0, 1.0, N + 1)
    h0 = x0[0] - planet.radius
    X = np.tile(x0, (N + 1, 1))
    X[:, 0] = planet.radius + np.interp(s, [0, sd, 1], [h0, 50e3, h0])
    X[:, 1] = s * tf * x0[3] / planet.radius
    X[:, 2] = np.interp(s, [0, sd, 1], [0.0, 1.5 * DEG, 5.0 * DEG])
    X[:, 3] = np.interp(s, [0, sd - 0.1, sd + 0.1, 1], [x0[3], x0[3], 6820.0, 6720.0])
    X[:, 4] = np.interp(s, [0, sd - 0.1, sd, sd + 0.1, 1],
                        [x0[4], x0[4], -1.5 * DEG, 3.0 * DEG, 0.0])
    X[:, 5] = np.interp(s, [0, sd - 0.1, sd + 0.1, 1], [0.0, 0.0, 17.5 * DEG, 17.5 * DEG])
    U = np.tile([1.0, 120 * DEG], (N, 1))
    return X, U, tf


# ------------------------------------------------------------------------------------
# building and solving


@dataclass
class BettsProblem:
    """A built NLP for one case and discretisation, with its bounds and guess."""

    case: BettsCase
    ms: MultipleShooting
    bounds: Bounds
    guess_w: np.ndarray
    vehicle: object
    planet: Planet

    @property
    def build_s(self) -> float:
        return self.ms.build_s


_CACHE: dict = {}


def _append_tf_state(bounds: Bounds, X: np.ndarray, tf: float):
    """Bounds and guess for a spec that carries T ≡ t_f as a 7th state."""
    n = X.shape[0]
    lo, hi = bounds.tf
    x_lb = np.column_stack([np.asarray(bounds.x_lb, float), np.full(n, lo)])
    x_ub = np.column_stack([np.asarray(bounds.x_ub, float), np.full(n, hi)])
    end = dict(bounds.end, tf_state=(0.0, 0.0))
    b = Bounds(x_lb, x_ub, bounds.u_lb, bounds.u_ub, bounds.tf, end=end, path=dict(bounds.path))
    return b, np.column_stack([X, np.full(n, tf)])


def build_betts(case: str, n_intervals: int | None = None, substeps: int | None = None,
                smoothing: float = 1e-6, ipopt_options: dict | None = None,
                heat_at: str = "midpoint", cache: bool = True,
                compiled: bool | None = None) -> BettsProblem:
    """Build (or fetch from the cache) the NLP of a Betts case.

    ``n_intervals`` / ``substeps`` default to :data:`DEFAULTS`; ``heat_at`` (shuttle
    heating case only) is a key of :data:`HEAT_AT`; ``compiled`` as for
    :class:`~tradespace.ocp.transcription.MultipleShooting` (None: compiled
    derivatives unless ``TRADESPACE_CODEGEN=0`` or no C compiler).
    """
    c = _check_case(case)
    d = DEFAULTS[case]
    N = int(n_intervals or d["n_intervals"])
    M = int(substeps or d["substeps"])
    key = (case, N, M, smoothing, heat_at, tuple(sorted((ipopt_options or {}).items())),
           compiled)
    if cache and key in _CACHE:
        return _CACHE[key]
    if case.startswith("shuttle"):
        heating = case.endswith("heating")
        vehicle, planet = ShuttlePolar(), BETTS_SHUTTLE_PLANET
        spec = shuttle_spec(heating, vehicle, planet, n_intervals=N, heat_at=heat_at)
        bounds = shuttle_bounds(N, heating, planet)
        X, U, tf = shuttle_guess(N, heating, planet)
    else:
        vehicle, planet = PlaneChangePolar(), BETTS_PLANE_CHANGE_PLANET
        spec = plane_change_spec(vehicle, planet)
        bounds = plane_change_bounds(N, planet)
        X, U, tf = plane_change_guess(N, planet)
    if spec.nx == 7:
        bounds, X = _append_tf_state(bounds, X, tf)
    ms = MultipleShooting(spec, N, M, smoothing=smoothing, ipopt_options=ipopt_options,
                          compiled=compiled)
    prob = BettsProblem(c, ms, bounds, ms.pack(X, U, tf), vehicle, planet)
    if cache:
        _CACHE[key] = prob
    return prob


@dataclass
class BettsResult:
    """Ours against Betts for one case. Errors are ours − published."""

    case: str
    metric: str
    unit: str
    ours: float
    published: float
    abs_error: float  # in ``unit``
    rel_error: float  # |ours − published| / |published|
    tf: float
    tf_published: float
    solve_s: float  # one IPOPT call, build excluded
    build_s: float
    iterations: int
    status: str
    success: bool
    max_defect: float  # adaptive re-integration, worst interval, scaled state units
    end_error: list  # continuous re-integration minus final node, physical units
    n_intervals: int
    substeps: int
    tolerance: float
    tol_kind: str
    passed: bool
    path_max: float | None = None  # largest constrained heat rate in the NLP [BTU/ft²/s]
    path_max_dense: float | None = None  # largest heat rate along the re-integration
    path_limit: float | None = None
    raw: RawResult | None = field(default=None, repr=False)
    reint: Reintegration | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__
                if k not in ("raw", "reint")}


def _heat_rate(case: str, x, u, planet: Planet):
    """Betts' heat rate of ``case`` [BTU/ft²/s] (x, u may be arrays over samples)."""
    if case.startswith("shuttle"):
        return shuttle_heat_rate(x, u, planet)
    return plane_change_heat_rate(x, planet)


def _metric(case: BettsCase, X: np.ndarray) -> float:
    if case.metric == "theta_f":
        return float(X[-1, 2]) / DEG
    return float(X[-1, 3]) / FT_M


def solve_betts(case: str, n_intervals: int | None = None, substeps: int | None = None,
                reint: bool = True, problem: BettsProblem | None = None, **build_kw) -> BettsResult:
    """Solve one Betts case (cold, from the case's guess) and compare with the optimum.

    ``solve_s`` is the wall time of the IPOPT call only; ``build_s`` is the NLP
    construction (cached per case and discretisation, so repeated calls are cheap).
    """
    c = _check_case(case)
    prob = problem or build_betts(case, n_intervals, substeps, **build_kw)
    raw = prob.ms.solve(prob.bounds, prob.guess_w)
    ours = _metric(c, raw.X)
    err = ours - c.published
    ri = None
    max_defect, end_error = math.nan, [math.nan] * 6
    X6 = raw.X[:, :6]
    if reint and np.all(np.isfinite(raw.X)):
        ri = reintegrate(X6, raw.U, raw.tf, prob.vehicle, prob.planet,
                         prob.ms.spec.state_scale[:6])
        max_defect, end_error = ri.max_defect, ri.end_error.tolist()
    path_max = path_dense = path_limit = None
    if prob.ms.spec.path_constraints:
        name = prob.ms.spec.path_constraints[0].name
        path_max = float(np.max(raw.path_values[name]))
        path_limit = float(prob.bounds.path[name][1])
        if ri is not None:
            path_dense = float(np.max(_heat_rate(case, ri.x.T, raw.U[ri.u_index].T, prob.planet)))
    return BettsResult(
        case=case, metric=c.metric, unit=c.unit, ours=ours, published=c.published,
        abs_error=err, rel_error=abs(err) / abs(c.published), tf=raw.tf,
        tf_published=c.published_tf_s, solve_s=raw.solve_s, build_s=prob.build_s,
        iterations=raw.iterations, status=raw.status, success=raw.success,
        max_defect=max_defect, end_error=end_error, n_intervals=prob.ms.N,
        substeps=prob.ms.M, tolerance=c.tolerance, tol_kind=c.tol_kind,
        passed=bool(raw.success and c.passed(ours)), path_max=path_max,
        path_max_dense=path_dense, path_limit=path_limit,
        raw=raw, reint=ri,
    )


__all__ = [
    "CASES", "DEFAULTS", "BettsCase", "BettsProblem", "BettsResult", "build_betts",
    "plane_change_bounds", "plane_change_guess", "plane_change_heat_rate",
    "plane_change_spec", "shuttle_bounds", "shuttle_guess", "shuttle_heat_rate",
    "shuttle_spec", "solve_betts",
]
