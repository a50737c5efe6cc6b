r"""Newtonian aerodynamics of the N-arm morphing aeroshell.

The aeroshell (paper §III.A, docs/model.md §3) is N flat triangular panels spanned
by N arms of length L hinged at the apex; arm j sits at azimuth
φ_j = 2π(j−1)/N (from +y toward +z) and is deflected u_j from the +x axis, which
points downstream. Each windward panel carries the Newtonian pressure
C_p = C_p,max cos²η, cos η = V̂·n̂ (eq. (2)); the panel forces are summed, divided
by the frontal area S = Σ A_j^ref (eq. (6)) and rotated to wind axes by eq. (7).
A hemispherical nose of radius r_n adds drag along V̂.

Pressure rule
-------------
The paper's eqs. (3)–(5) print the integrand as C_p (V̂·n̂)² n̂ — an extra factor
(V̂·n̂)² = cos²η on top of the C_p = C_p,max cos²η of eq. (2). Standard Newtonian
theory (Anderson, ch. 3), and every closed form it is checked against (flat plate,
cone, sphere, disc), has C_p alone, so C_p alone is what we implement by default
(``pressure_rule="newtonian"``). The literal reading, C_p,max cos⁴η, is available
as ``pressure_rule="paper_literal"`` for comparison with the paper's numbers.

Sign conventions
----------------
n̂_j = −(p_j × p_{j+1})/|p_j × p_{j+1}| is the outward (upstream-facing) normal;
pressure pushes the surface inward, so the force over the dynamic pressure is
F/q = −Σ_j C_p,j A_j n̂_j [m²]. (C_A, C_T, C_N) = (F_x, F_y, F_z)/S: C_A > 0 is a
force downstream (drag-like), C_N > 0 is toward +z, which is where positive α
puts the lift (the flow then moves toward +z and hits the −z side of the shell).

Everything here is written in component arithmetic through
:mod:`tradespace.model.backend`, so the same function accepts floats, numpy arrays
(vectorised over samples) and CasADi SX/MX scalars.

References
----------
.. [1] Brown, A. and Chou, G., "Design and Trajectory Optimization of a
   Shape-Morphing Aeroshell for Skip-Entry Orbital Inclination Change",
   §III.A, eqs. (1)–(7).
.. [2] Anderson, J. D., *Hypersonic and High-Temperature Gas Dynamics*, 2nd ed.,
   AIAA, 2006, ch. 3 (Newtonian and modified Newtonian theory; the Newtonian
   sphere/hemisphere).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import backend as B
from . import reference as REF
from .constants import CP_MAX_NEWTONIAN, DEG
from .validation import InputError, check_choice, check_finite, check_int, check_range
from .vehicle import AeroCoefficients

__all__ = [
    "PRESSURE_RULES",
    "WIND_AXES",
    "Panel",
    "PressureRule",
    "ShellCoefficients",
    "MorphingAeroshell",
    "arm_azimuths",
    "arm_tips",
    "panel_geometry",
    "aeroshell_panels",
    "freestream_direction",
    "pressure_coefficient",
    "newtonian_panel_force",
    "body_to_wind",
    "hemisphere_drag_area",
    "shell_force_area",
    "aeroshell_coefficients",
    "side_arm_indices",
    "max_lift_to_drag_deflections",
    "check_deflections",
]

#: Limits on arm deflections accepted by the model (not the OCP box): (0°, 90°].
#: At 0 an arm lies on the axis and its panels have no frontal area; beyond 90° the
#: shell folds forward and the "upstream-facing" normal and |n_x| = −n_x no longer hold.
DEFLECTION_MIN_RAD = 0.0
DEFLECTION_MAX_RAD = 0.5 * math.pi
#: Default OCP control box (paper problem (28)) [rad].
ARM_BOUNDS_RAD = (18.0 * DEG, 70.0 * DEG)
ALPHA_BOUNDS_RAD = (-10.0 * DEG, 10.0 * DEG)
#: Largest arm count a MorphingAeroshell accepts (tests use 256 for the cone limit).
MAX_ARMS = 512


# --------------------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------------------


def arm_azimuths(n_arms: int) -> tuple[float, ...]:
    """Arm azimuths φ_j = 2π(j−1)/N [rad], j = 1..N, measured from +y toward +z."""
    return tuple(2.0 * math.pi * j / n_arms for j in range(n_arms))


def arm_tips(u, arm_length=REF.ARM_LENGTH_M):
    r"""Arm tip positions p_j = L (cos u_j, sin u_j cos φ_j, sin u_j sin φ_j) [m].

    Parameters
    ----------
    u : sequence of N scalars
        Arm deflections from the +x axis [rad] (floats, numpy arrays or CasADi).
    arm_length : scalar
        Arm length L [m].

    Returns
    -------
    tuple of N 3-tuples
        Tip of arm j = 1..N, body axes [m] (docs/model.md §3).
    """
    phis = arm_azimuths(len(u))
    tips = []
    for uj, phi in zip(u, phis, strict=True):
        s = arm_length * B.sin(uj)
        tips.append((arm_length * B.cos(uj), s * math.cos(phi), s * math.sin(phi)))
    return tuple(tips)


class Panel(NamedTuple):
    """One flat triangular panel (0, p_j, p_{j+1}).

    area : wetted area A_j [m²]; normal : outward unit normal n̂_j (3-tuple) [-];
    ref_area : frontal area A_j^ref = A_j |n̂_j,x| [m²] (paper eq. (6)).
    """

    area: object
    normal: tuple
    ref_area: object


def panel_geometry(p, q) -> Panel:
    r"""Area, outward normal and frontal area of the triangle (0, p, q).

    A = |p × q|/2 [m²], n̂ = −(p × q)/|p × q| [-], A^ref = A |n̂_x| [m²] (paper §III.A:
    "wetted surface area ... from the cross product of its defining arm vectors,
    projected reference area ... via the dot product with the x unit vector").

    |n̂_x| is written as −n̂_x, which is smooth and exact in the model's domain: for
    arms p_j, p_{j+1} of an N-arm shell (N ≥ 3) with deflections in (0°, 180°),
    (p × q)_x = L² sin u_j sin u_{j+1} sin(2π/N) > 0, so n̂_x < 0 (the panel faces
    upstream) and A^ref = (p × q)_x / 2.
    """
    c = B.cross(p, q)
    two_a = B.norm(c)
    normal = (-c[0] / two_a, -c[1] / two_a, -c[2] / two_a)
    area = 0.5 * two_a
    return Panel(area, normal, -area * normal[0])


def aeroshell_panels(u, arm_length=REF.ARM_LENGTH_M) -> tuple[Panel, ...]:
    """The N panels j = (0, p_j, p_{j+1 mod N}) of the shell with deflections u [rad]."""
    tips = arm_tips(u, arm_length)
    n = len(tips)
    return tuple(panel_geometry(tips[j], tips[(j + 1) % n]) for j in range(n))


def freestream_direction(alpha, beta=0.0):
    """Unit freestream vector V̂ = (cos α cos β, sin β, sin α cos β) (paper eq. (1)).

    alpha, beta : angle of attack and sideslip [rad].
    """
    cb = B.cos(beta)
    return (B.cos(alpha) * cb, B.sin(beta) + 0.0 * alpha, B.sin(alpha) * cb)


# --------------------------------------------------------------------------------------
# Pressure and forces
# --------------------------------------------------------------------------------------


class PressureRule(NamedTuple):
    """A windward-panel pressure law C_p(cos η, C_p,max) and where it comes from."""

    cp: Callable
    source: str


def _cp_newtonian(cos_eta, cp_max):
    return cp_max * cos_eta * cos_eta


def _cp_paper_literal(cos_eta, cp_max):
    c2 = cos_eta * cos_eta
    return cp_max * c2 * c2


#: Pressure laws selectable by ``pressure_rule``; each value cites its source.
PRESSURE_RULES: dict[str, PressureRule] = {
    "newtonian": PressureRule(
        _cp_newtonian,
        "C_p = C_p,max cos²η: Newtonian (sine-squared) law, Anderson, Hypersonic and "
        "High-Temperature Gas Dynamics, ch. 3; Brown & Chou eq. (2). Default.",
    ),
    "paper_literal": PressureRule(
        _cp_paper_literal,
        "C_p (V̂·n̂)² = C_p,max cos⁴η: Brown & Chou eqs. (3)-(5) as printed (extra "
        "(V̂·n̂)² factor in the integrand). For comparison only.",
    ),
}


def pressure_coefficient(cos_eta, cp_max=CP_MAX_NEWTONIAN, rule="newtonian"):
    r"""Panel pressure coefficient, zero on shadowed panels (paper eq. (2)).

    Parameters
    ----------
    cos_eta : scalar
        cos η = V̂·n̂ with n̂ the outward normal [-]; the panel is windward when
        cos η < 0.
    cp_max : scalar
        Stagnation pressure coefficient C_p,max [-] (2 Newtonian, 1.839 modified).
    rule : str
        Key of :data:`PRESSURE_RULES`.

    Notes
    -----
    The shadow switch is ``B.where(cos η < 0, C_p, 0)``: exact, and smooth (hence
    fine for IPOPT) wherever no panel crosses grazing incidence, which holds inside
    the paper's control box (docs/model.md §3; checked in tests).
    """
    law = PRESSURE_RULES[check_choice("pressure_rule", rule, PRESSURE_RULES)].cp
    return B.where(cos_eta < 0.0, law(cos_eta, cp_max), 0.0 * cos_eta)


def newtonian_panel_force(area, normal, vhat, cp_max=CP_MAX_NEWTONIAN, rule="newtonian"):
    r"""Force of the Newtonian pressure on one flat panel, over the dynamic pressure.

    F/q = −C_p A n̂ [m²] with C_p from :func:`pressure_coefficient` (paper eqs. (2)–(5)
    for a flat panel, where the surface integral is C_p A).

    Parameters
    ----------
    area : scalar
        Wetted area A [m²].
    normal : 3-tuple
        Outward unit normal n̂ [-] (pointing into the flow on a windward panel).
    vhat : 3-tuple
        Unit freestream direction V̂ [-] (eq. (1)).
    cp_max : scalar
        C_p,max [-].
    rule : str
        ``"newtonian"`` (default, C_p,max cos²η) or ``"paper_literal"``
        (C_p,max cos⁴η); see :data:`PRESSURE_RULES`.

    Returns
    -------
    3-tuple
        (F_x, F_y, F_z)/q in body axes [m²].
    """
    cp = pressure_coefficient(B.dot(vhat, normal), cp_max, rule)
    k = -cp * area
    return (k * normal[0], k * normal[1], k * normal[2])


def _wind_rows_paper(alpha, beta):
    ca, sa, cb, sb = B.cos(alpha), B.sin(alpha), B.cos(beta), B.sin(beta)
    return (
        (ca * cb, sb, sa * cb),
        (ca * sb, cb, -sa * sb),
        (-sa, 0.0, ca),
    )


def _wind_rows_orthonormal(alpha, beta):
    ca, sa, cb, sb = B.cos(alpha), B.sin(alpha), B.cos(beta), B.sin(beta)
    return (
        (ca * cb, sb, sa * cb),
        (-ca * sb, cb, -sa * sb),
        (-sa, 0.0, ca),
    )


#: Body-to-wind rotations selectable by ``wind_axes`` in :func:`body_to_wind`.
WIND_AXES: dict[str, tuple[Callable, str]] = {
    "paper_eq7": (
        _wind_rows_paper,
        "Brown & Chou eq. (7) exactly as printed. Default. At β = 0 it is a rotation; "
        "for β ≠ 0 its second row (cos α sin β, cos β, −sin α sin β) is not orthogonal "
        "to the first.",
    ),
    "orthonormal": (
        _wind_rows_orthonormal,
        "Standard body-to-wind rotation R_y/R_z (e.g. Etkin, Dynamics of Atmospheric "
        "Flight, §4.3): as eq. (7) but with −cos α sin β in the side-force row. "
        "Identical to eq. (7) at β = 0.",
    ),
}


def body_to_wind(CA, CT, CN, alpha, beta=0.0, wind_axes="paper_eq7"):
    r"""Wind-axis (C_D, C_Y, C_L) from body-axis (C_A, C_T, C_N) (paper eq. (7)).

    [C_D, C_Y, C_L]ᵀ = [[cα cβ, sβ, sα cβ], [cα sβ, cβ, −sα sβ], [−sα, 0, cα]]
    [C_A, C_T, C_N]ᵀ, α and β in [rad]. ``wind_axes="orthonormal"`` selects the
    standard rotation instead (differs only for β ≠ 0; see :data:`WIND_AXES`).
    """
    rows = WIND_AXES[check_choice("wind_axes", wind_axes, WIND_AXES)][0](alpha, beta)
    return tuple(r[0] * CA + r[1] * CT + r[2] * CN for r in rows)


def hemisphere_drag_area(nose_radius, cp_max=CP_MAX_NEWTONIAN):
    r"""Newtonian drag area of a hemisphere facing the flow, C_D·A = (C_p,max/2) π r_n² [m²].

    Integrating C_p,max cos²θ over the hemisphere and projecting on the flow gives
    C_D = C_p,max/2 on the frontal area π r_n² (C_D = 1 at C_p,max = 2; 0.9197 with the
    modified-Newtonian 1.839); Anderson, ch. 3 (Newtonian sphere). docs/model.md §3.

    nose_radius : r_n [m]; cp_max : C_p,max [-].
    """
    return 0.5 * cp_max * math.pi * nose_radius * nose_radius


class ShellCoefficients(NamedTuple):
    """All aerodynamic coefficients of the aeroshell, on the reference area S.

    CA, CT, CN : body-axis axial (+x), tangential (+y), normal (+z) force
        coefficients [-], shell plus the nose force projected along V̂.
    CD, CY, CL : wind-axis drag, side force and lift [-] (paper eq. (7)), shell plus
        nose drag.
    S : reference (frontal) area of the faceted shell [m²] (eq. (6)); excludes the nose.
    CD_nose : nose drag increment ΔC_D = (C_p,max/2) π r_n² / S [-] (0 without nose).
    """

    CA: object
    CT: object
    CN: object
    CD: object
    CY: object
    CL: object
    S: object
    CD_nose: object


def shell_force_area(u, vhat, arm_length=REF.ARM_LENGTH_M, cp_max=CP_MAX_NEWTONIAN,
                     pressure_rule="newtonian"):
    """The shell's Newtonian force over the dynamic pressure, F/q = −Σ_j C_p,j A_j n̂_j
    in body axes [m²] (eqs. (2)–(5)), and its frontal area S = Σ_j A_j^ref [m²]
    (eq. (6)), for deflections u [rad] and the unit freestream vector V̂."""
    fx = fy = fz = 0.0
    s_ref = 0.0
    for p in aeroshell_panels(u, arm_length):
        f = newtonian_panel_force(p.area, p.normal, vhat, cp_max, pressure_rule)
        fx, fy, fz = fx + f[0], fy + f[1], fz + f[2]
        s_ref = s_ref + p.ref_area
    return (fx, fy, fz), s_ref


def _with_nose_drag(CA, CT, CN, CD, CY, CL, s_ref, vhat, dcd) -> ShellCoefficients:
    """The shell's coefficients with the nose drag increment ΔC_D added: to C_D, and
    along V̂ to the body coefficients (C_L and C_Y unchanged)."""
    return ShellCoefficients(CA + dcd * vhat[0], CT + dcd * vhat[1], CN + dcd * vhat[2],
                             CD + dcd, CY, CL, s_ref, dcd)


def aeroshell_coefficients(
    u, alpha, beta=0.0, *, arm_length=REF.ARM_LENGTH_M, nose_radius=REF.NOSE_RADIUS_M,
    cp_max=CP_MAX_NEWTONIAN, pressure_rule="newtonian", nose=True, wind_axes="paper_eq7",
) -> ShellCoefficients:
    r"""Newtonian coefficients of the N-arm morphing aeroshell (paper eqs. (1)–(7)).

    Parameters
    ----------
    u : sequence of N scalars
        Arm deflections u_1..u_N from +x [rad], each in (0, π/2].
    alpha, beta : scalar
        Angle of attack and sideslip [rad].
    arm_length : scalar
        Arm length L [m].
    nose_radius : scalar
        Hemispherical nose radius r_n [m].
    cp_max : scalar
        C_p,max [-].
    pressure_rule : str
        Key of :data:`PRESSURE_RULES` (default the standard Newtonian C_p alone).
    nose : bool
        Include the nose drag increment.
    wind_axes : str
        Key of :data:`WIND_AXES` (default eq. (7) as printed).

    Returns
    -------
    ShellCoefficients
        Body and wind coefficients on S, S [m²] and ΔC_D of the nose.

    Notes
    -----
    Shell: F/q = −Σ_j C_p,j A_j n̂_j (eqs. (2)–(5)), (C_A, C_T, C_N) = F/(q S)
    (eq. (6): the area-weighted sum of per-panel coefficients is exactly this).

    Nose: a hemisphere of radius r_n at the apex adds drag only, along V̂:
    ΔC_D = (C_p,max/2) π r_n²/S. It is added to C_D directly (so C_L and C_Y never
    see it, even under eq. (7) with β ≠ 0), and to the body coefficients as
    ΔC_D·V̂, so (C_A, C_T, C_N) is the total body force for loads. With β = 0 (the
    default) or ``wind_axes="orthonormal"`` the two are related exactly by eq. (7).
    """
    vhat = freestream_direction(alpha, beta)
    (fx, fy, fz), s_ref = shell_force_area(u, vhat, arm_length, cp_max, pressure_rule)
    CA, CT, CN = fx / s_ref, fy / s_ref, fz / s_ref
    CD, CY, CL = body_to_wind(CA, CT, CN, alpha, beta, wind_axes)
    dcd = hemisphere_drag_area(nose_radius, cp_max) / s_ref if nose else 0.0 * s_ref
    return _with_nose_drag(CA, CT, CN, CD, CY, CL, s_ref, vhat, dcd)


# --------------------------------------------------------------------------------------
# Shapes and input checks
# --------------------------------------------------------------------------------------


def side_arm_indices(n_arms: int) -> tuple[int, ...]:
    """0-based indices of the arms nearest ±y (azimuth 0 and π), the "side arms".

    Even N: arms 0 and N/2 (exactly on ±y). Odd N: arm 0 on +y and the two arms
    tied nearest −y, (N−1)/2 and (N+1)/2.
    """
    n = check_int("n_arms", n_arms, 3, MAX_ARMS)
    if n % 2 == 0:
        return (0, n // 2)
    return (0, (n - 1) // 2, (n + 1) // 2)


def max_lift_to_drag_deflections(n_arms: int, bounds=ARM_BOUNDS_RAD) -> tuple[float, ...]:
    """The max-L/D arm set: side arms (:func:`side_arm_indices`) at the upper bound,
    all others at the lower bound [rad].

    For N = 8 and the paper's box this is the optimum of L/D over the box (paper
    §IV: "side arms at 70° and top/bottom arms at 18°", checked in tests). Opening
    the ±y arms flattens the shell into a wing-like plate spread along y, and closing
    the others makes that plate thin in z; the paper's "approaching the flat-plate
    limit". For other N it is the natural analogue, not a proven optimum.
    """
    lo, hi = bounds
    side = set(side_arm_indices(n_arms))
    return tuple(hi if j in side else lo for j in range(n_arms))


def check_deflections(u, n_arms: int | None = None) -> tuple:
    """Validate numeric arm deflections [rad]: the right count, finite, each in (0°, 90°].

    90° itself is allowed (to 1e-12 rad, for degree-to-radian round-off). Returns the
    deflections as a tuple. Raises InputError naming the offending
    element (``u[i]``, 0-based, with its arm number) and the allowed range.
    """
    try:
        vals = tuple(u)
    except TypeError:
        raise InputError("u", u, "must be a sequence of arm deflections [rad]") from None
    if n_arms is not None and len(vals) != n_arms:
        raise InputError(
            "u", vals, f"must have exactly n_arms = {n_arms} deflections, got {len(vals)}"
        )
    if n_arms is None and len(vals) < 3:
        raise InputError("u", vals, f"must have at least 3 deflections, got {len(vals)}")
    allowed = "must be finite and in (0°, 90°], i.e. (0, π/2] rad"
    for i, v in enumerate(vals):
        field = f"u[{i}] (arm {i + 1})"
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise InputError(field, v, allowed) from None
        if not np.all(np.isfinite(a)) or np.any(a <= DEFLECTION_MIN_RAD) or np.any(
            a > DEFLECTION_MAX_RAD + 1e-12
        ):
            raise InputError(field, v, allowed)
    return vals


# --------------------------------------------------------------------------------------
# Vehicles
# --------------------------------------------------------------------------------------


def _at_least(field: str, value, unit: str, *, strict: bool) -> float:
    """check_positive / non-negative with the whole allowed range (and unit) in every
    message: finite and > 0 (``strict``) or >= 0."""
    allowed = f"must be finite and {'>' if strict else '>='} 0 [{unit}]"
    try:
        v = check_finite(field, value)
    except InputError:
        raise InputError(field, value, allowed) from None
    if v < 0.0 or (strict and v == 0.0):
        raise InputError(field, value, allowed)
    return v


def _positive(field: str, value, unit: str) -> float:
    return _at_least(field, value, unit, strict=True)


def _nonnegative(field: str, value, unit: str) -> float:
    return _at_least(field, value, unit, strict=False)


def _bounds(field: str, value, lo: float, hi: float, unit: str, *, lo_open=False):
    """A (low, high) pair with lo (<) <= low < high <= hi."""
    try:
        low, high = value
    except (TypeError, ValueError):
        raise InputError(field, value, "must be a (low, high) pair") from None
    low = check_range(f"{field}[0]", low, lo, hi, lo_open=lo_open, unit=unit)
    high = check_range(f"{field}[1]", high, lo, hi, lo_open=lo_open, unit=unit)
    if not low < high:
        raise InputError(field, value, "must have low < high")
    return (low, high)


def _components(controls, n: int, who: str):
    """Controls as a tuple of n scalars (accepts tuples, lists, numpy and CasADi vectors)."""
    if B.is_casadi(controls):
        count = controls.numel()
        comps = tuple(controls[i] for i in range(count))
    else:
        comps = tuple(controls)
        count = len(comps)
    if count != n:
        raise InputError(f"{who} controls", f"<{count} values>", f"must have {n} values")
    return comps


@dataclass(frozen=True)
class MorphingAeroshell:
    r"""The paper's N-arm shape-morphing aeroshell as a :class:`~tradespace.model.vehicle.Vehicle`.

    Controls are (u_1, ..., u_N, α) [rad]; :meth:`coefficients` evaluates
    :func:`aeroshell_coefficients`. Defaults are the paper's Table 2.

    Parameters
    ----------
    n_arms : int
        Number of arms N, 3 ≤ N ≤ 512.
    arm_length_m : float
        Arm length L [m], > 0.
    nose_radius_m : float
        Hemispherical nose radius r_n [m], ≥ 0 (also the heating radius).
    mass_kg : float
        Vehicle mass [kg], > 0.
    cp_max : float
        C_p,max [-], > 0.
    pressure_rule : str
        Key of :data:`PRESSURE_RULES`.
    nose : bool
        Include the nose drag.
    beta_rad : float
        Fixed sideslip β [rad], |β| ≤ π/2 (paper: 0).
    arm_bounds_rad, alpha_bounds_rad : (float, float)
        The OCP control box (paper problem (28)): 18°–70° and ±10° by default. These
        are optimizer bounds, not limits of the aerodynamic model (which accepts
        deflections in (0°, 90°], see :func:`check_deflections`).
    """

    n_arms: int = REF.N_ARMS
    arm_length_m: float = REF.ARM_LENGTH_M
    nose_radius_m: float = REF.NOSE_RADIUS_M
    mass_kg: float = REF.MASS_KG
    cp_max: float = CP_MAX_NEWTONIAN
    pressure_rule: str = "newtonian"
    nose: bool = True
    beta_rad: float = 0.0
    arm_bounds_rad: tuple[float, float] = ARM_BOUNDS_RAD
    alpha_bounds_rad: tuple[float, float] = ALPHA_BOUNDS_RAD

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "n_arms", check_int("n_arms", self.n_arms, 3, MAX_ARMS))
        set_(self, "arm_length_m", _positive("arm_length_m", self.arm_length_m, "m"))
        set_(self, "nose_radius_m", _nonnegative("nose_radius_m", self.nose_radius_m, "m"))
        set_(self, "mass_kg", _positive("mass_kg", self.mass_kg, "kg"))
        set_(self, "cp_max", _positive("cp_max", self.cp_max, "-"))
        check_choice("pressure_rule", self.pressure_rule, PRESSURE_RULES)
        if not isinstance(self.nose, bool | np.bool_):
            raise InputError("nose", self.nose, "must be True or False")
        set_(self, "nose", bool(self.nose))
        set_(
            self,
            "beta_rad",
            check_range("beta_rad", self.beta_rad, -0.5 * math.pi, 0.5 * math.pi, unit="rad"),
        )
        set_(
            self,
            "arm_bounds_rad",
            _bounds(
                "arm_bounds_rad", self.arm_bounds_rad, DEFLECTION_MIN_RAD,
                DEFLECTION_MAX_RAD, "rad", lo_open=True,
            ),
        )
        set_(
            self,
            "alpha_bounds_rad",
            _bounds("alpha_bounds_rad", self.alpha_bounds_rad, -0.5 * math.pi, 0.5 * math.pi, "rad"),
        )

    # --- Vehicle protocol ------------------------------------------------------------
    @property
    def name(self) -> str:
        return f"{self.n_arms}-arm morphing aeroshell (L = {self.arm_length_m:g} m)"

    @property
    def control_names(self) -> tuple[str, ...]:
        return tuple(f"u{j + 1}" for j in range(self.n_arms)) + ("alpha",)

    @property
    def control_bounds(self) -> tuple[tuple[float, float], ...]:
        return (self.arm_bounds_rad,) * self.n_arms + (self.alpha_bounds_rad,)

    @property
    def control_scale(self) -> tuple[float, ...]:
        arm = max(abs(b) for b in self.arm_bounds_rad)
        alpha = max(abs(b) for b in self.alpha_bounds_rad)
        return (arm,) * self.n_arms + (alpha,)

    def shell_coefficients(self, controls) -> ShellCoefficients:
        """All coefficients (body, wind, S, nose ΔC_D) for controls (u_1..u_N, α) [rad]."""
        c = _components(controls, self.n_arms + 1, "MorphingAeroshell")
        return aeroshell_coefficients(
            c[:-1],
            c[-1],
            self.beta_rad,
            arm_length=self.arm_length_m,
            nose_radius=self.nose_radius_m,
            cp_max=self.cp_max,
            pressure_rule=self.pressure_rule,
            nose=self.nose,
        )

    def coefficients(self, controls) -> AeroCoefficients:
        """(C_D, C_Y, C_L, S [m²]) for controls (u_1..u_N, α) [rad] (paper eq. (7))."""
        c = self.shell_coefficients(controls)
        return AeroCoefficients(c.CD, c.CY, c.CL, c.S)

    def default_controls(self) -> tuple[float, ...]:
        """The max-L/D shape: side arms at the upper arm bound, the others at the lower
        bound, α at its upper bound (:func:`max_lift_to_drag_deflections`).

        With the default box (18°–70°, ±10°) and N = 8 this is the L/D optimum over the
        box, L/D ≈ 1.62 at α = +10° with the nose (tests/test_aero.py); the paper's
        constrained runs hold α near 9°, where L/D is within 3% of it.
        """
        return max_lift_to_drag_deflections(self.n_arms, self.arm_bounds_rad) + (
            self.alpha_bounds_rad[1],
        )

    def check_deflections(self, u) -> tuple:
        """:func:`check_deflections` with this shell's arm count."""
        return check_deflections(u, self.n_arms)
