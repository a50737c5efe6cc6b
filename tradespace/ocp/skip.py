"""The paper's skip-entry problem (28) and its solve modes (docs/model.md §6).

Problem (28) (Brown & Chou §III.D), stated with :class:`~tradespace.ocp.spec.OCPSpec`:

    min  ΔV_deorbit² + ΔV_recirc²                    (eq. 27 at entry and exit)
    s.t. ẋ = f(x, u)                                 (eqs. 8-16)
         r(t0) ≥ R + 130 km, θ(t0) = φ(t0) = ψ(t0) = 0, −90° ≤ γ(t0) ≤ 0
         r(tf) ≥ R + 130 km, 0 ≤ γ(tf) ≤ 90°, target on ψ(tf) or on Δi
         18° ≤ u_j ≤ 70°, |α| ≤ 10°, |σ| ≤ 90°        (Table 2)

Solve modes (combinable):

- target ``heading``: ψ(tf) fixed (the paper's sequence over ψ_f ∈ [0, 25°]);
- target ``delta_i``: Δi(tf) = target, imposed smoothly as cos i_f = cos Δi
  (exact because i_0 = 0: the entry is on the equator heading east, so r_0, v_0
  and ω lie in the equatorial plane). Solved directly from a dynamically
  feasible guess, and if that fails by continuation from a heading-target solve;
- ``mid_band_km``: altitude at the middle node in a band (case study 2, 50-60 km);
- control ``mode="max_ld"``: arms, α and σ held in bands around the max-L/D shape
  (side arms 70°, others 18°), α ≈ 9°, σ ≈ 90° — the paper's reported runs; band
  half-widths are parameters. ``mode="free"`` uses the whole Table 2 box.
  ``mode="rigid"``: the arms fixed at the max-L/D shape for the whole skip (a rigid
  shell), α and σ free in the Table 2 box;
- rate limits (:class:`Limits` ``arm_rate_deg_s``, ``alpha_rate_deg_s``,
  ``bank_rate_deg_s``): |u_{k+1} − u_k| ≤ rate · t_f/N between consecutive intervals,
  for each arm (or α, σ), as NLP constraints (``OCPSpec.rate_controls``).

Beyond (28), guards that a physical trajectory never touches are added and
reported if active: altitude ≥ 0, |γ| ≤ 80°, |φ| ≤ 80°, 100 ≤ V ≤ 12 km/s,
interface altitude ≤ 300 km, 10 s ≤ tf ≤ 5000 s.

Vehicle mass and geometry (arm length, nose radius) are NLP parameters, so one
built solver serves a sweep over them; the arm count changes the NLP size and so
needs its own solver (cached: :class:`~tradespace.ocp.cache.BuildCache`).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from ..model import backend as B
from ..model import reference as REF
from ..model.constants import (
    DEG,
    EARTH,
    INTERFACE_ALT_M,
    K_SUTTON_GRAVES_PAPER,
    PARKING_ALT_M,
    Planet,
)
from ..model.dynamics import density, eom
from ..model.heating import W_PER_M2_PER_W_PER_CM2, dynamic_pressure, load_factor, sutton_graves
from ..model.orbit import cos_inclination, dv_to_circular_squared, state_to_eci
from ..model.sizing import DEFAULT_COEFFICIENTS, SizingCoefficients, entry_mass_expr, gross_mass_kg
from ..model.vehicle import FixedCoefficients
from .spec import Bounds, Constraint, OCPSpec

#: control modes of :func:`make_bounds`
MODES = REF.MODES

#: vehicle fields that become NLP parameters when the vehicle has them
PARAMETRIC_FIELDS = ("mass_kg", "arm_length_m", "nose_radius_m")

STATE_SCALE = (1.0e5, 0.5, 0.5, 7.0e3, 0.1, 0.5)  # alt/100 km, rad, rad, 7 km/s, 0.1 rad, 0.5 rad

DV_SCALE = 1.0e3  # cost in (km/s)^2
MASS_SCALE = 1.0e3  # gross-mass cost in tonnes

#: scales of the design variables (co-design): scaled value = value / scale, O(1)
DESIGN_SCALE = {"mass_kg": 1000.0, "arm_length_m": 5.0, "nose_radius_m": 0.5}
#: vehicle fields a study may optimise ([optimize]): the continuous geometry
DESIGN_FIELDS = ("arm_length_m", "nose_radius_m")
#: NLP parameters of the gross-mass objective beside the vehicle's, with their defaults
#: (overridden by every solve): specific impulse [s], payload [kg], k / k_paper
GROSS_MASS_PARAMS = {"isp_s": 300.0, "payload_mass_kg": 1000.0, "heat_scale": 1.0}


def symbolic_vehicle(vehicle, values: dict):
    """A shallow copy of ``vehicle`` whose parametric fields hold the given values.

    Used to put CasADi symbols (NLP parameters) in place of mass and geometry; the
    vehicle's ``coefficients`` reads its fields at call time. Validation is
    deliberately bypassed here: numeric values are validated where they are given.
    """
    v = copy.copy(vehicle)
    for k, val in values.items():
        object.__setattr__(v, k, val)
    return v


def vehicle_params(vehicle) -> dict:
    """Numeric values of the vehicle's parametric fields."""
    return {f: float(getattr(vehicle, f)) for f in PARAMETRIC_FIELDS if hasattr(vehicle, f)}


@dataclass(frozen=True)
class Limits:
    """Optional design limits, imposed as path constraints at every node (None = off)."""

    heat_rate_w_cm2: float | None = None
    dynamic_pressure_kpa: float | None = None
    load_factor_g: float | None = None
    #: total stagnation heat load ∫q̇ dt (trapezoid rule on the nodes) [kJ/cm²]
    heat_load_kj_cm2: float | None = None
    #: actuator rate limits: |Δu| between consecutive intervals ≤ rate · t_f/N [deg/s]
    arm_rate_deg_s: float | None = None
    alpha_rate_deg_s: float | None = None
    bank_rate_deg_s: float | None = None

    PATH = ("heat_rate_w_cm2", "dynamic_pressure_kpa", "load_factor_g")
    INTEGRAL = ("heat_load_kj_cm2",)
    RATE = ("arm_rate_deg_s", "alpha_rate_deg_s", "bank_rate_deg_s")

    def __post_init__(self):
        for k in self.PATH + self.INTEGRAL + self.RATE:
            v = getattr(self, k)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"limit {k} = {v!r} is not allowed: must be a finite number > 0")

    def active(self) -> tuple[str, ...]:
        return tuple(k for k in self.PATH + self.INTEGRAL + self.RATE
                     if getattr(self, k) is not None)


def rate_controls(vehicle, limits: tuple[str, ...]) -> tuple[str, ...]:
    """The control names the rate limits named in ``limits`` apply to (arms of the
    morphing shell for ``arm_rate_deg_s``, ``alpha``, ``bank``)."""
    names = tuple(vehicle.control_names)
    out = []
    if "arm_rate_deg_s" in limits:
        n = getattr(vehicle, "n_arms", 0)
        out += list(names[:n])
    if "alpha_rate_deg_s" in limits and "alpha" in names:
        out.append("alpha")
    if "bank_rate_deg_s" in limits:
        out.append("bank")
    return tuple(out)


def rate_bounds(vehicle, limits: Limits) -> dict[str, tuple[float, float]]:
    """Bounds of the rate constraints [rad/s], keyed ``rate:<control>``."""
    out = {}
    for name in rate_controls(vehicle, limits.active()):
        r = {"bank": limits.bank_rate_deg_s, "alpha": limits.alpha_rate_deg_s}.get(
            name, limits.arm_rate_deg_s)
        out[f"rate:{name}"] = (-r * DEG, r * DEG)
    return out


OBJECTIVES = REF.OBJECTIVES
#: The objective of the reachable-set solve (not a study objective): maximise Δi
#: (:mod:`tradespace.ocp.reach`).
REACH_OBJECTIVE = "max_delta_i"
#: Δi the reach objective is scaled by: −(1 − cos Δi) / (1 − cos 10°) is O(1).
_REACH_SCALE = 1.0 - math.cos(10.0 * DEG)


def mission_cost_squared(x0, xf, tf, planet: Planet, parking_alt_m: float):
    """Sum of squares of the three mission-budget burns, smooth, for the NLP [m²/s²].

    The burns of :func:`tradespace.model.orbit.mission_dv_eci` in the branch that a skip
    from a lower parking orbit takes: de-orbit where the entry conic crosses r_p;
    at the exit interface a burn (keeping the flight-path angle) that puts the
    apoapsis at r_p; circularisation there. Closed forms (Vallado §6.3):
        ΔV_d² = (h₀/r_p − √(μ/r_p))² + v_r²,  v_r² = 2(ε₀ + μ/r_p) − (h₀/r_p)²
        v'² = 2μ(1/r₁ − 1/r_p) / (1 − (h₁/(v₁ r_p))²),  ΔV_raise = v' − v₁
        ΔV_c = √(μ/r_p) − h₁ v'/(v₁ r_p)
    v_r² is passed through a smooth max(·, 0) (width 1 m²/s²) so the cost stays
    defined when the entry conic does not reach r_p; the stored budget is always
    recomputed exactly after the solve.
    """
    dvd2, dvr, dvc = mission_burns(x0, xf, tf, planet, parking_alt_m)
    return dvd2 + dvr * dvr + dvc * dvc


def mission_burns(x0, xf, tf, planet: Planet, parking_alt_m: float):
    """(ΔV_d², ΔV_raise, ΔV_c) of :func:`mission_cost_squared`, smooth [m²/s², m/s, m/s]:
    the de-orbit burn squared (v_r² smoothed) and the two burns at and after the exit
    (signed: a negative one brakes)."""
    mu = planet.mu
    rp = planet.radius + parking_alt_m
    r0, v0 = state_to_eci(x0, 0.0, planet)
    r1, v1 = state_to_eci(xf, tf, planet)
    vc = B.sqrt(mu / rp)
    h0 = B.norm(B.cross(r0, v0))
    eps0 = 0.5 * B.dot(v0, v0) - mu / B.norm(r0)
    vr2 = 2.0 * (eps0 + mu / rp) - (h0 / rp) ** 2
    vr2 = 0.5 * (vr2 + B.sqrt(vr2 * vr2 + 1.0))
    dvd2 = (h0 / rp - vc) ** 2 + vr2
    h1 = B.norm(B.cross(r1, v1))
    v1n = B.norm(v1)
    rn1 = B.norm(r1)
    vnew = B.sqrt(2.0 * mu * (1.0 / rn1 - 1.0 / rp) / (1.0 - (h1 / (v1n * rp)) ** 2))
    dvr = vnew - v1n
    dvc = vc - h1 * vnew / (v1n * rp)
    return dvd2, dvr, dvc


def mission_dv_smooth(x0, xf, tf, planet: Planet, parking_alt_m: float):
    """The mission budget's total ΔV = |ΔV_d| + |ΔV_raise| + |ΔV_c| [m/s], each burn's
    magnitude smoothed as √(ΔV² + 1 m²/s²) (it exceeds |ΔV| by at most 1 m/s, by
    1/(2|ΔV|) m/s for a burn of |ΔV| m/s: 0.005 m/s for a 100 m/s burn), so the sum is
    differentiable where a burn vanishes. The ΔV the propellant of the gross mass is
    burned for (the sum, not the sum of squares :func:`mission_cost_squared`)."""
    dvd2, dvr, dvc = mission_burns(x0, xf, tf, planet, parking_alt_m)
    return B.sqrt(dvd2 + 1.0) + B.sqrt(dvr * dvr + 1.0) + B.sqrt(dvc * dvc + 1.0)


def limit_constraints(
    vehicle, planet: Planet, limits: tuple[str, ...], k_heating: float = K_SUTTON_GRAVES_PAPER,
) -> tuple[tuple[Constraint, ...], tuple[Constraint, ...]]:
    """(path, integral) constraints of the named :class:`Limits`, written with the
    functions of :mod:`tradespace.model.heating` (docs/model.md §7): Sutton–Graves heat rate
    [W/cm²] and its integral [kJ/cm²], dynamic pressure [kPa], load factor [g]."""
    pnames = vehicle_params(vehicle)
    nctl = len(vehicle.control_names)

    def veh(p):
        return symbolic_vehicle(vehicle, {k: p[k] for k in pnames})

    def rho_at(x):
        return density(x[0] - planet.radius, planet)

    def heat(x, u, p):
        rn = p["nose_radius_m"] if "nose_radius_m" in p else vehicle.nose_radius_m
        return sutton_graves(rho_at(x), x[3], rn, k_heating) / W_PER_M2_PER_W_PER_CM2

    def heat_kj(x, u, p):
        # integrand of the heat load: W/cm² → kJ/cm² per second
        return heat(x, u, p) / 1e3

    def qdyn(x, u, p):
        return dynamic_pressure(rho_at(x), x[3]) / 1e3  # kPa

    def gload(x, u, p):
        v = veh(p)
        c = v.coefficients(u[:nctl])
        qS = dynamic_pressure(rho_at(x), x[3]) * c.S
        return load_factor(qS * c.CL, qS * c.CD, qS * c.CY, v.mass_kg, planet.g_sl)

    path, integral = [], []
    if "heat_rate_w_cm2" in limits:
        path.append(Constraint("heat_rate_w_cm2", heat, scale=100.0, unit="W/cm^2"))
    if "heat_load_kj_cm2" in limits:
        integral.append(Constraint("heat_load_kj_cm2", heat_kj, scale=10.0, unit="kJ/cm^2"))
    if "dynamic_pressure_kpa" in limits:
        path.append(Constraint("dynamic_pressure_kpa", qdyn, scale=10.0, unit="kPa"))
    if "load_factor_g" in limits:
        # depends on the controls (the force coefficients): held at both interval ends
        path.append(Constraint("load_factor_g", gload, scale=1.0, unit="g", both_ends=True))
    return tuple(path), tuple(integral)


def objective_functions(planet: Planet, parking_alt_m: float = PARKING_ALT_M) -> dict:
    """The costs of :data:`OBJECTIVES` as ``objective(x0, xf, tf, p)``, O(1):
    "interface" (28)'s (ΔV_deorbit² + ΔV_recirc²) / (1 km/s)², "interface_sum"
    (ΔV_deorbit + ΔV_recirc) / (1 km/s), each burn smoothed by (1 m/s)² so the cost stays
    differentiable when it vanishes, "mission" :func:`mission_cost_squared` / (1 km/s)²,
    "gross_mass" m_entry · exp(ΔV_mission / (g₀ I_sp)) / 1000 kg with ΔV_mission
    :func:`mission_dv_smooth` (needs the parameters ``mass_kg`` and ``isp_s``)."""

    def interface(x0, xf, tf, p):
        r0, v0 = state_to_eci(x0, 0.0, planet)
        rf, vf = state_to_eci(xf, tf, planet)
        return (dv_to_circular_squared(r0, v0, planet)
                + dv_to_circular_squared(rf, vf, planet)) / DV_SCALE**2

    def interface_sum(x0, xf, tf, p):
        r0, v0 = state_to_eci(x0, 0.0, planet)
        rf, vf = state_to_eci(xf, tf, planet)
        d0 = B.sqrt(dv_to_circular_squared(r0, v0, planet) + 1.0)
        df = B.sqrt(dv_to_circular_squared(rf, vf, planet) + 1.0)
        return (d0 + df) / DV_SCALE

    def mission(x0, xf, tf, p):
        return mission_cost_squared(x0, xf, tf, planet, parking_alt_m) / DV_SCALE**2

    def max_delta_i(x0, xf, tf, p):
        rf, vf = state_to_eci(xf, tf, planet)
        return -(1.0 - cos_inclination(rf, vf)) / _REACH_SCALE

    def gross_mass(x0, xf, tf, p):
        dv = mission_dv_smooth(x0, xf, tf, planet, parking_alt_m)
        return gross_mass_kg(p["mass_kg"], dv, p["isp_s"]) / MASS_SCALE

    return {"interface": interface, "interface_sum": interface_sum, "mission": mission,
            "gross_mass": gross_mass, REACH_OBJECTIVE: max_delta_i}


def aero_dynamics(vehicle, planet: Planet):
    """(precompute, dynamics) of the skip for an OCPSpec: the vehicle's aerodynamic
    coefficients once per interval from the controls and NLP parameters, and eqs.
    (8)-(16) with them and the bank angle (the last control)."""
    pnames = vehicle_params(vehicle)
    nctl = len(vehicle.control_names)

    def veh(p):
        return symbolic_vehicle(vehicle, {k: p[k] for k in pnames})

    def precompute(u, p):
        return tuple(veh(p).coefficients(u[:nctl]))

    def dynamics(x, u, p, pre):
        return eom(x, None, u[nctl], FixedCoefficients(pre, veh(p).mass_kg), planet)

    return precompute, dynamics


def sizing_closure(vehicle, planet: Planet, integral: tuple[Constraint, ...],
                   coefficients: SizingCoefficients = DEFAULT_COEFFICIENTS):
    """(integral constraints, closure) of the sized mass inside the NLP: the heat-load
    integral ∫q̇ dt (added, unbounded, when no heat-load limit made it) and the equality
    m − sizing(payload, N, L, r_n, k/k_paper · ∫q̇ dt) = 0 (:func:`entry_mass_expr`;
    the NLP's q̇ uses the paper's k), scaled by 100 kg."""
    if not any(c.name == "heat_load_kj_cm2" for c in integral):
        _, extra = limit_constraints(vehicle, planet, ("heat_load_kj_cm2",))
        integral = tuple(integral) + extra
    n_arms = vehicle.n_arms

    def closure(ints, p):
        q = p["heat_scale"] * ints["heat_load_kj_cm2"]
        return p["mass_kg"] - entry_mass_expr(p["payload_mass_kg"], n_arms, p["arm_length_m"],
                                              p["nose_radius_m"], q, coefficients)

    return integral, (Constraint("sizing_closure_kg", closure, scale=100.0, unit="kg"),)


def skip_entry_spec(
    vehicle, planet: Planet = EARTH, limits: tuple[str, ...] = (),
    k_heating: float = K_SUTTON_GRAVES_PAPER, objective: str = "interface",
    parking_alt_m: float = PARKING_ALT_M, design: tuple[str, ...] = (),
    coefficients: SizingCoefficients = DEFAULT_COEFFICIENTS,
) -> OCPSpec:
    """Problem (28) for ``vehicle`` (any :class:`~tradespace.model.vehicle.Vehicle`).

    ``limits`` names which optional limit constraints exist in the NLP (their values
    are bounds given at solve time): any of ``Limits`` field names.
    ``objective``: "interface" is (28)'s ΔV_deorbit² + ΔV_recirc² at the 130 km
    interface (the paper's; it is not the total ΔV: unbalancing the two burns can
    lower their sum while raising the sum of squares); "interface_sum" is
    ΔV_deorbit + ΔV_recirc itself; "mission" the squares of the mission budget's burns from and back to
    the circular parking orbit at ``parking_alt_m`` (:func:`mission_cost_squared`);
    "gross_mass" the gross mass in the parking orbit (a sized morphing shell: the entry
    mass is a design variable tied to the design and the heat load by
    :func:`sizing_closure` with ``coefficients``).
    ``design``: vehicle fields (:data:`DESIGN_FIELDS`) that are decision variables.
    """
    if objective not in OBJECTIVES and objective != REACH_OBJECTIVE:
        raise ValueError(f"objective = {objective!r} is not allowed: use one of {OBJECTIVES}")
    bad = [d for d in design if d not in DESIGN_FIELDS]
    if bad:
        raise ValueError(f"design = {bad} is not allowed: the design variables are "
                         f"{list(DESIGN_FIELDS)}")
    precompute, dynamics = aero_dynamics(vehicle, planet)

    def cos_i_f(x0, xf, tf, p):
        rf, vf = state_to_eci(xf, tf, planet)
        return cos_inclination(rf, vf)

    path, integral = limit_constraints(vehicle, planet, limits, k_heating)
    params, closure = vehicle_params(vehicle), ()
    if objective == "gross_mass":
        if not hasattr(vehicle, "n_arms"):
            raise ValueError("objective = 'gross_mass' needs the sized morphing aeroshell")
        integral, closure = sizing_closure(vehicle, planet, integral, coefficients)
        params.update(GROSS_MASS_PARAMS)
        design = ("mass_kg", *design)
    return OCPSpec(
        name=f"skip-entry/{type(vehicle).__name__}/{len(vehicle.control_names)}",
        state_names=("r", "theta", "phi", "v", "gamma", "psi"),
        control_names=tuple(vehicle.control_names) + ("bank",),
        state_scale=STATE_SCALE,
        state_offset=(planet.radius, 0.0, 0.0, 0.0, 0.0, 0.0),
        control_scale=tuple(vehicle.control_scale) + (1.0,),
        dynamics=dynamics,
        precompute=precompute,
        objective=objective_functions(planet, parking_alt_m)[objective],
        params=params,
        end_constraints=(Constraint("cos_i_f", cos_i_f),),
        path_constraints=path,
        integral_constraints=integral,
        tf_scale=500.0,
        rate_controls=rate_controls(vehicle, limits),
        design=tuple(design),
        design_scale=tuple(DESIGN_SCALE[d] for d in design),
        closure_constraints=closure,
    )


# ------------------------------------------------------------------------------------
# bounds of one solve


@dataclass(frozen=True)
class ControlBands:
    """Half-widths of the max-L/D bands (paper §III.F.3: arms near the max-L/D
    shape, α close to 9°, bank near 90°). Each band is intersected with the box."""

    arm_deg: float = REF.ARM_BAND_DEG
    alpha_center_deg: float = REF.ALPHA_CENTER_DEG
    alpha_deg: float = REF.ALPHA_BAND_DEG
    bank_center_deg: float = REF.BANK_CENTER_DEG
    bank_deg: float = REF.BANK_BAND_DEG


@dataclass(frozen=True)
class SkipBoxes:
    """Problem (28) bounds (Table 2) and the guards, in physical units."""

    interface_alt_m: float = INTERFACE_ALT_M
    interface_alt_max_m: float = 300e3
    gamma0_deg: tuple[float, float] = (-90.0, 0.0)
    gammaf_deg: tuple[float, float] = (0.0, 90.0)
    heading_f_deg: tuple[float, float] = (0.0, 25.0)  # (28); Δi-target mode widens to 90°
    bank_deg: tuple[float, float] = (-90.0, 90.0)
    tf_s: tuple[float, float] = (10.0, 5000.0)
    min_alt_m: float = 0.0
    speed_mps: tuple[float, float] = (100.0, 12000.0)


@dataclass(frozen=True)
class Target:
    """What the skip must achieve: ``kind`` is "delta_i" or "heading", value in degrees."""

    kind: str
    value_deg: float

    def __post_init__(self):
        if self.kind not in ("delta_i", "heading"):
            raise ValueError(f"target kind = {self.kind!r} is not allowed: use 'delta_i' or 'heading'")
        if not (math.isfinite(self.value_deg) and 0.0 < self.value_deg <= 90.0):
            raise ValueError(
                f"target {self.kind} = {self.value_deg!r} deg is not allowed: must be in (0, 90] deg")


def max_ld_arm_centers_deg(n_arms: int, lo=18.0, hi=70.0) -> np.ndarray:
    """Arm deflections of the max-L/D shape: arms nearest ±y (azimuth 0 or π) at the
    upper bound, all others at the lower bound (paper §IV)."""
    phi = 2 * np.pi * np.arange(n_arms) / n_arms
    side = np.abs(np.sin(phi)) < np.sin(np.pi / n_arms) - 1e-12
    return np.where(side, hi, lo)


def make_bounds(
    vehicle, n_intervals: int, target: Target, mode: str = REF.MODE,
    mid_band_km: tuple[float, float] | None = None, bands: ControlBands = ControlBands(),
    boxes: SkipBoxes = SkipBoxes(), planet: Planet = EARTH, limits: Limits = Limits(),
    start_state=None,
) -> Bounds:
    """Numeric bounds for one solve of problem (28) with the given mode.

    ``start_state`` (r, θ, φ, V, γ, ψ): node 0 fixed to it instead of the entry
    interface's bounds (a replan from a state in flight, :mod:`tradespace.ocp.guidance`)."""
    N = n_intervals
    x_lb, x_ub, end = state_bounds(N, target, mid_band_km, boxes, planet)
    if start_state is not None:
        x_lb[0] = x_ub[0] = np.asarray(start_state, dtype=float)
    lo, hi = control_box(vehicle, mode, bands, boxes)
    path = {k: (-np.inf, getattr(limits, k)) for k in limits.active() if k in Limits.PATH}
    integral = {k: (-np.inf, getattr(limits, k)) for k in limits.active() if k in Limits.INTEGRAL}
    path.update(rate_bounds(vehicle, limits))
    return Bounds(x_lb=x_lb, x_ub=x_ub, u_lb=np.tile(lo, (N, 1)), u_ub=np.tile(hi, (N, 1)),
                  tf=boxes.tf_s, end=end, path=path, integral=integral)


def state_bounds(N: int, target: Target, mid_band_km: tuple[float, float] | None,
                 boxes: SkipBoxes, planet: Planet):
    """(x_lb, x_ub, end): node state bounds (N+1, 6) — the guards on every node, the
    entry and exit interfaces, the target heading or the Δi end constraint's bounds
    (``end``), the middle node's altitude band."""
    R = planet.radius
    inf = np.inf
    path_lb = np.array([R + boxes.min_alt_m, -inf, -80 * DEG, boxes.speed_mps[0], -80 * DEG, -np.pi])
    path_ub = np.array([R + 2e6, inf, 80 * DEG, boxes.speed_mps[1], 80 * DEG, np.pi])
    x_lb = np.tile(path_lb, (N + 1, 1))
    x_ub = np.tile(path_ub, (N + 1, 1))
    # entry
    x_lb[0] = [R + boxes.interface_alt_m, 0, 0, boxes.speed_mps[0], boxes.gamma0_deg[0] * DEG, 0]
    x_ub[0] = [R + boxes.interface_alt_max_m, 0, 0, boxes.speed_mps[1], boxes.gamma0_deg[1] * DEG, 0]
    # exit
    x_lb[N, 0] = R + boxes.interface_alt_m
    x_ub[N, 0] = R + boxes.interface_alt_max_m
    x_lb[N, 4], x_ub[N, 4] = boxes.gammaf_deg[0] * DEG, boxes.gammaf_deg[1] * DEG
    end = {}
    if target.kind == "heading":
        x_lb[N, 5] = x_ub[N, 5] = target.value_deg * DEG
    else:
        x_lb[N, 5], x_ub[N, 5] = boxes.heading_f_deg[0] * DEG, 90 * DEG
        c = math.cos(target.value_deg * DEG)
        end["cos_i_f"] = (c, c)
    if mid_band_km is not None:
        lo, hi = mid_band_km
        x_lb[N // 2, 0] = R + lo * 1e3
        x_ub[N // 2, 0] = R + hi * 1e3
    return x_lb, x_ub, end


def control_box(vehicle, mode: str, bands: ControlBands, boxes: SkipBoxes):
    """(lo, hi) of the controls (the vehicle's, then bank) [rad] in ``mode``: the Table 2
    box ("free"), the arms fixed at the max-L/D shape ("rigid") or every control in its
    max-L/D band intersected with the box ("max_ld")."""
    lo = np.array([b[0] for b in vehicle.control_bounds] + [boxes.bank_deg[0] * DEG])
    hi = np.array([b[1] for b in vehicle.control_bounds] + [boxes.bank_deg[1] * DEG])
    if mode in ("max_ld", "rigid") and not hasattr(vehicle, "n_arms"):
        raise ValueError(f"mode = {mode!r} is only defined for the morphing aeroshell")
    if mode == "rigid":
        n = vehicle.n_arms
        c = max_ld_arm_centers_deg(n, lo[0] / DEG, hi[0] / DEG) * DEG
        lo[:n] = hi[:n] = c  # the max-L/D shape, held; α and σ keep the Table 2 box
    elif mode == "max_ld":
        n = vehicle.n_arms
        lo_a, hi_a = lo[0] / DEG, hi[0] / DEG
        c = max_ld_arm_centers_deg(n, lo_a, hi_a)
        lo[:n] = np.maximum(lo[:n], (c - bands.arm_deg) * DEG)
        hi[:n] = np.minimum(hi[:n], (c + bands.arm_deg) * DEG)
        ia = n  # alpha
        lo[ia] = max(lo[ia], (bands.alpha_center_deg - bands.alpha_deg) * DEG)
        hi[ia] = min(hi[ia], (bands.alpha_center_deg + bands.alpha_deg) * DEG)
        lo[-1] = max(lo[-1], (bands.bank_center_deg - bands.bank_deg) * DEG)
        hi[-1] = min(hi[-1], (bands.bank_center_deg + bands.bank_deg) * DEG)
    elif mode != "free":
        raise ValueError(f"mode = {mode!r} is not allowed: use one of {list(MODES)}")
    if np.any(lo > hi):
        raise ValueError("control bands are empty after intersecting with the box")
    return lo, hi


__all__ = [
    "DESIGN_FIELDS", "DESIGN_SCALE", "GROSS_MASS_PARAMS", "MODES", "REACH_OBJECTIVE",
    "STATE_SCALE", "ControlBands", "Limits", "SkipBoxes", "Target", "mission_burns",
    "mission_dv_smooth", "sizing_closure",
    "aero_dynamics", "control_box", "limit_constraints", "make_bounds",
    "max_ld_arm_centers_deg", "objective_functions", "rate_bounds", "rate_controls",
    "skip_entry_spec", "state_bounds", "symbolic_vehicle", "vehicle_params",
]
