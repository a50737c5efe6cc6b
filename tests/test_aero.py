"""Tests of tradespace.model.aero against Newtonian closed forms and published values.

Reference values are from docs/validation.md §A (Newtonian closed
forms), §B–C (Betts polars). Every tolerance says where it comes from.
"""

from __future__ import annotations

import itertools
import math

import casadi as ca
import numpy as np
import pytest
from scipy import integrate, optimize

from tradespace.betts.vehicles import (
    BETTS_PLANE_CHANGE_PLANET,
    BETTS_SHUTTLE_PLANET,
    PlaneChangePolar,
    ShuttlePolar,
)
from tradespace.model import aero
from tradespace.model import backend as B
from tradespace.model.aero import (
    PRESSURE_RULES,
    MorphingAeroshell,
    aeroshell_coefficients,
    aeroshell_panels,
    body_to_wind,
    check_deflections,
    freestream_direction,
    max_lift_to_drag_deflections,
    newtonian_panel_force,
)
from tradespace.model.constants import CP_MAX_MODIFIED_GAMMA_1_4
from tradespace.model.validation import InputError
from tradespace.model.vehicle import AeroCoefficients, Vehicle

DEG = math.pi / 180.0
LO, HI = 18.0 * DEG, 70.0 * DEG  # paper problem (28) arm box
AMAX = 10.0 * DEG  # paper problem (28) |alpha| bound

# Round-off tolerance for identities that hold exactly in real arithmetic: a few
# hundred ulps of O(1) quantities summed over up to ~256 panels.
EXACT = 1e-12


def _flat_plate(alpha, rule="newtonian"):
    """A unit-area plate in the body x-y plane (edge-on at α = 0), both faces, through
    newtonian_panel_force; returns body (C_A, C_N) and wind (C_D, C_L) on its area."""
    vhat = freestream_direction(alpha)
    f_lower = newtonian_panel_force(1.0, (0.0, 0.0, -1.0), vhat, 2.0, rule)  # faces -z
    f_upper = newtonian_panel_force(1.0, (0.0, 0.0, 1.0), vhat, 2.0, rule)  # faces +z
    CA, CT, CN = (f_lower[i] + f_upper[i] for i in range(3))
    CD, CY, CL = body_to_wind(CA, CT, CN, alpha)
    return CA, CT, CN, CD, CY, CL


# --------------------------------------------------------------------------------------
# §A closed forms
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("alpha_deg", [1.0, 10.0, 30.0, 54.7356, 80.0, 90.0])
def test_flat_plate_at_incidence(alpha_deg):
    # docs/validation.md §A: C_N = 2 sin²α, C_A = 0, C_L = 2 sin²α cos α, C_D = 2 sin³α,
    # L/D = cot α. These are algebraic identities of the Newtonian law, so round-off.
    a = alpha_deg * DEG
    CA, CT, CN, CD, CY, CL = _flat_plate(a)
    s, c = math.sin(a), math.cos(a)
    assert CA == pytest.approx(0.0, abs=EXACT)
    assert CT == pytest.approx(0.0, abs=EXACT)
    assert CN == pytest.approx(2 * s**2, abs=EXACT)
    assert CL == pytest.approx(2 * s**2 * c, abs=EXACT)
    assert CD == pytest.approx(2 * s**3, abs=EXACT)
    if alpha_deg < 90.0:
        assert CL / CD == pytest.approx(1.0 / math.tan(a), rel=EXACT)


def test_flat_plate_negative_incidence_shadows_the_other_face():
    # At α < 0 the +z face is windward and the -z face is shadowed: C_N = -2 sin²|α|.
    a = -25.0 * DEG
    _, _, CN, CD, _, CL = _flat_plate(a)
    assert CN == pytest.approx(-2 * math.sin(a) ** 2, abs=EXACT)
    assert CD == pytest.approx(2 * abs(math.sin(a)) ** 3, abs=EXACT)


def test_flat_plate_max_lift():
    # docs/validation.md §A: C_L,max = 0.769800 at α = 54.7356°, where C_D = 1.08866
    # (analytically tan²α = 2, C_L = 4/(3√3), C_D = 2 (2/3)^1.5). Tolerances are half
    # a unit in the last published digit; xatol=1e-12 rad puts the optimizer's own
    # error far below that (C_L is flat at the max, α is found to ~1e-8 rad).
    res = optimize.minimize_scalar(
        lambda a: -_flat_plate(a)[5], bounds=(1e-3, 0.5 * math.pi), method="bounded",
        options={"xatol": 1e-12},
    )
    a_star = res.x
    CL = -res.fun
    CD = _flat_plate(a_star)[3]
    assert a_star / DEG == pytest.approx(54.7356, abs=5e-5)
    assert CL == pytest.approx(0.769800, abs=5e-7)
    assert CD == pytest.approx(1.08866, abs=5e-6)
    assert a_star == pytest.approx(math.atan(math.sqrt(2.0)), abs=1e-7)


@pytest.mark.parametrize("alpha_deg", [5.0, 30.0, 60.0])
def test_paper_literal_rule_flat_plate(alpha_deg):
    # Paper eqs. (3)-(5) as printed multiply C_p by (V̂·n̂)² = sin²α on a plate at
    # incidence α, so C_N = 2 sin⁴α (C_A = 0): an algebraic identity, round-off.
    a = alpha_deg * DEG
    CA, _, CN, CD, _, CL = _flat_plate(a, rule="paper_literal")
    assert CA == pytest.approx(0.0, abs=EXACT)
    assert CN == pytest.approx(2 * math.sin(a) ** 4, abs=EXACT)
    assert CD == pytest.approx(2 * math.sin(a) ** 5, abs=EXACT)
    assert CL == pytest.approx(2 * math.sin(a) ** 4 * math.cos(a), abs=EXACT)


def test_pressure_rules_each_cite_a_source():
    assert set(PRESSURE_RULES) == {"newtonian", "paper_literal"}
    with pytest.raises(InputError, match="pressure_rule.*newtonian"):
        aeroshell_coefficients([0.5] * 8, 0.0, pressure_rule="modified")
    assert "Anderson" in PRESSURE_RULES["newtonian"].source
    assert "eqs. (3)-(5)" in PRESSURE_RULES["paper_literal"].source


@pytest.mark.parametrize("n", [3, 4, 8, 12, 64])
def test_disc_facing_the_flow(n):
    # docs/validation.md §A: disc facing the flow, C_D = C_p,max = 2 on its frontal area,
    # which for N arms at 90° is the regular N-gon of circumradius L:
    # S = (N/2) L² sin(2π/N). Exact in real arithmetic, so round-off tolerance.
    L = 4.52
    c = aeroshell_coefficients([0.5 * math.pi] * n, 0.0, arm_length=L, nose=False)
    assert c.CD == pytest.approx(2.0, abs=EXACT)
    assert c.CL == pytest.approx(0.0, abs=EXACT)
    assert c.CY == pytest.approx(0.0, abs=EXACT)
    assert c.S == pytest.approx(0.5 * n * L**2 * math.sin(2 * math.pi / n), rel=EXACT)


def test_hemisphere_nose():
    # docs/validation.md §A: Newtonian hemisphere C_D = 1.000 on π r_n² (0.91969 with the
    # modified-Newtonian C_p,max = 1.839 = tradespace.model.constants.CP_MAX_MODIFIED_GAMMA_1_4).
    # The increment is (C_p,max/2) π r_n²/S by construction, so round-off tolerance;
    # 0.91969 is published to 5 decimals (half-unit 5e-6).
    u = [30 * DEG] * 8
    rn = 0.5
    on = aeroshell_coefficients(u, 0.0, nose_radius=rn)
    off = aeroshell_coefficients(u, 0.0, nose_radius=rn, nose=False)
    cd_nose = (on.CD - off.CD) * on.S / (math.pi * rn**2)
    assert cd_nose == pytest.approx(1.0, abs=EXACT)
    assert on.CD_nose * on.S / (math.pi * rn**2) == pytest.approx(1.0, abs=EXACT)
    assert off.CD_nose == 0.0
    assert on.S == off.S  # S is the faceted shell's frontal area, without the nose
    mod = aeroshell_coefficients(u, 0.0, nose_radius=rn, cp_max=CP_MAX_MODIFIED_GAMMA_1_4)
    assert mod.CD_nose * mod.S / (math.pi * rn**2) == pytest.approx(0.91969, abs=5e-6)

    # Independent check of C_D = C_p,max/2: integrate C_p,max cos²θ · cos θ over the
    # hemisphere (θ from the stagnation point, dA = 2π r² sin θ dθ) and divide by π r².
    # quad's own error is ~1e-14 on this smooth integrand.
    val, _ = integrate.quad(
        lambda t: 2.0 * math.cos(t) ** 3 * 2 * math.pi * math.sin(t), 0, 0.5 * math.pi
    )
    assert val / math.pi == pytest.approx(1.0, abs=1e-12)
    assert aero.hemisphere_drag_area(rn, 2.0) == pytest.approx(val * rn**2, rel=1e-12)


def test_nose_adds_drag_only():
    # docs/model.md §3: the nose adds drag along V̂ only, so C_L and C_Y are unchanged and
    # the body coefficients change by ΔC_D·V̂ (and eq. (7) at β = 0 then maps them to
    # the wind coefficients). Round-off tolerance.
    rng = np.random.default_rng(7)
    u = list(rng.uniform(LO, HI, 8))
    a = 7.0 * DEG
    on = aeroshell_coefficients(u, a)
    off = aeroshell_coefficients(u, a, nose=False)
    assert on.CL == pytest.approx(off.CL, abs=EXACT)
    assert on.CY == pytest.approx(off.CY, abs=EXACT)
    vhat = freestream_direction(a)
    for body_on, body_off, vk in zip(on[:3], off[:3], vhat, strict=True):
        assert body_on - body_off == pytest.approx(on.CD_nose * vk, abs=EXACT)
    CD, CY, CL = body_to_wind(on.CA, on.CT, on.CN, a)
    assert (CD, CY, CL) == pytest.approx((on.CD, on.CY, on.CL), abs=EXACT)


CONE_CASES = [
    # (δ [deg], α [deg], C_A, C_N) from docs/validation.md §A
    (10.0, 0.0, 0.060307, 0.0),
    (20.0, 10.0, 0.253527, 0.302011),
    (30.0, 0.0, 0.5, 0.0),
    (45.0, 0.0, 1.0, 0.0),
]


def _cone(delta, alpha):
    """Newtonian sharp cone (docs/validation.md §A), base-area reference, α ≤ δ."""
    ca_ = 2 * math.sin(delta) ** 2 * math.cos(alpha) ** 2 + math.cos(delta) ** 2 * math.sin(alpha) ** 2
    cn_ = math.cos(delta) ** 2 * math.sin(2 * alpha)
    return ca_, cn_


@pytest.mark.parametrize("delta_deg, alpha_deg, ca_pub, cn_pub", CONE_CASES)
def test_pyramid_converges_to_cone(delta_deg, alpha_deg, ca_pub, cn_pub):
    # Sign mapping: the cone formula's C_N is positive for positive α and normalised
    # by the base area; ours (F_z/S) is positive toward +z, where positive α puts the
    # lift (the flow moves toward +z and loads the -z side), and S -> π L² sin²δ, the
    # cone base. So C_A and C_N map one to one, with no sign change.
    d, a = delta_deg * DEG, alpha_deg * DEG
    ca_cone, cn_cone = _cone(d, a)
    # The published values are rounded to 6 decimals: half a unit.
    assert (ca_cone, cn_cone) == pytest.approx((ca_pub, cn_pub), abs=5e-7)
    errs = {}
    for n in (8, 16, 64, 256):
        c = aeroshell_coefficients([d] * n, a, nose=False)
        errs[n] = math.hypot(c.CA - ca_cone, c.CN - cn_cone)
        assert c.CT == pytest.approx(0.0, abs=EXACT)  # symmetric about x-z plane
        if a == 0.0:
            # Faceting error, leading order: every face is inclined δ' with
            # tan δ' = tan δ cos(π/N), so C_A = 2 sin²δ' = cone − 2 sin²δ cos²δ (π/N)²
            # + O(N⁻⁴). 10% covers the O(N⁻⁴) rest at N ≥ 16 (it is 5% at N = 8).
            pred = 2 * math.sin(d) ** 2 * math.cos(d) ** 2 * (math.pi / n) ** 2
            assert c.CA - ca_cone == pytest.approx(-pred, rel=0.1)
            assert c.CN == pytest.approx(0.0, abs=EXACT)
    print(f"pyramid->cone δ={delta_deg} α={alpha_deg}: errors", errs)
    # Monotone convergence, at the second-order rate of a faceted surface:
    # going 64 -> 256 arms divides the error by ~16 (14-18 allows the O(N⁻⁴) term).
    assert errs[8] > errs[16] > errs[64] > errs[256]
    assert 14.0 < errs[64] / errs[256] < 18.0
    # Small at 256: (π/256)² ≈ 1.5e-4 times an O(1) coefficient (≤ 2 sin²δ cos²δ ≤ 0.5).
    assert errs[256] < 1e-4


# --------------------------------------------------------------------------------------
# Symmetries
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [3, 5, 8, 12])
def test_axisymmetric_at_zero_alpha_has_no_lift_or_side_force(n):
    # All arms equal and α = 0: the shell has N-fold symmetry about the flow axis, so
    # the transverse force cancels; round-off at 1e-14 (O(1) terms, N ≤ 12 panels).
    for d in (18.0, 40.0, 70.0):
        c = aeroshell_coefficients([d * DEG] * n, 0.0)
        assert abs(c.CL) < 1e-14 and abs(c.CY) < 1e-14


def _mirror_y(u):
    """Mirror about the x-z plane (y -> -y): azimuth φ -> π − φ, index k -> N/2 − k.
    Only a map of the arm lattice when N is even (for odd N there is no arm at π − φ_k)."""
    n = len(u)
    assert n % 2 == 0
    return [u[(n // 2 - k) % n] for k in range(n)]


def _mirror_z(u):
    """Mirror about the x-y plane (z -> -z): azimuth φ -> −φ, index k -> −k (any N)."""
    n = len(u)
    return [u[(-k) % n] for k in range(n)]


@pytest.mark.parametrize("n", [4, 6, 8, 12])
def test_mirror_about_xz_plane_flips_side_force(n):
    # y -> -y reverses F_y and leaves F_x, F_z (and V̂ at β = 0) alone: C_Y flips,
    # C_L, C_D are kept. Exact symmetry, round-off tolerance.
    rng = np.random.default_rng(100 + n)
    u = list(rng.uniform(LO, HI, n))
    a = 6.0 * DEG
    c = aeroshell_coefficients(u, a)
    m = aeroshell_coefficients(_mirror_y(u), a)
    assert abs(c.CY) > 1e-3  # the random set really is asymmetric
    assert m.CY == pytest.approx(-c.CY, abs=EXACT)
    assert m.CL == pytest.approx(c.CL, abs=EXACT)
    assert m.CD == pytest.approx(c.CD, abs=EXACT)


@pytest.mark.parametrize("n", [3, 5, 8, 12])
def test_mirror_about_xy_plane_with_negative_alpha_flips_lift(n):
    # z -> -z maps V̂(α) to V̂(−α) and reverses F_z: C_L flips, C_D and C_Y are kept.
    rng = np.random.default_rng(200 + n)
    u = list(rng.uniform(LO, HI, n))
    a = 8.0 * DEG
    c = aeroshell_coefficients(u, a)
    m = aeroshell_coefficients(_mirror_z(u), -a)
    assert abs(c.CL) > 1e-3
    assert m.CL == pytest.approx(-c.CL, abs=EXACT)
    assert m.CD == pytest.approx(c.CD, abs=EXACT)
    assert m.CY == pytest.approx(c.CY, abs=EXACT)


def test_wind_axes_eq7_is_a_rotation_only_at_zero_sideslip():
    # Eq. (7) at β = 0 is the rotation R_y(α); the orthonormal variant equals it there.
    # For β ≠ 0 the printed second row is not orthogonal to the first (row1·row2 =
    # 2 sinβ cosβ cos²α), which is why the nose drag is added to C_D directly.
    a, b = 7.0 * DEG, 3.0 * DEG
    for fn in (aero._wind_rows_paper, aero._wind_rows_orthonormal):
        M = np.array(fn(a, 0.0), dtype=float)
        assert M @ M.T == pytest.approx(np.eye(3), abs=EXACT)
    M = np.array(aero._wind_rows_orthonormal(a, b), dtype=float)
    assert M @ M.T == pytest.approx(np.eye(3), abs=EXACT)
    P = np.array(aero._wind_rows_paper(a, b), dtype=float)
    expected = 2 * math.sin(b) * math.cos(b) * math.cos(a) ** 2
    assert P[0] @ P[1] == pytest.approx(expected, abs=EXACT)
    # Row 1 is V̂ in both: C_D is the force along the freestream.
    assert P[0] == pytest.approx(np.array(freestream_direction(a, b), dtype=float), abs=EXACT)


# --------------------------------------------------------------------------------------
# Maximum L/D over the paper's box
# --------------------------------------------------------------------------------------

# Computed once by the multi-start search below (N = 8, Table 2 vehicle, nose on).
LD_MAX_N8 = 1.6195565451


def _reference_coefficients(u, alpha, L=4.52, rn=0.5, cp_max=2.0):
    """Independent numpy re-implementation of eqs. (1)-(7) (np.cross, matrices)."""
    n = len(u)
    phi = 2 * np.pi * np.arange(n) / n
    u = np.asarray(u)
    tips = L * np.stack([np.cos(u), np.sin(u) * np.cos(phi), np.sin(u) * np.sin(phi)], axis=1)
    c = np.cross(tips, np.roll(tips, -1, axis=0))
    area = 0.5 * np.linalg.norm(c, axis=1)
    nhat = -c / np.linalg.norm(c, axis=1)[:, None]
    S = np.sum(area * np.abs(nhat[:, 0]))
    v = np.array([np.cos(alpha), 0.0, np.sin(alpha)])
    cos_eta = nhat @ v
    cp = np.where(cos_eta < 0, cp_max * cos_eta**2, 0.0)
    F = -(cp * area) @ nhat
    M = np.array([[np.cos(alpha), 0, np.sin(alpha)], [0, 1, 0], [-np.sin(alpha), 0, np.cos(alpha)]])
    CD, CY, CL = M @ (F / S)
    return CD + 0.5 * cp_max * np.pi * rn**2 / S, CY, CL, S, area, nhat, cos_eta, cp


def test_max_lift_to_drag_over_the_control_box():
    v = MorphingAeroshell()  # N = 8, nose on, Table 2
    bounds = v.control_bounds

    def neg_ld(x):
        c = v.coefficients(x)
        return -c.CL / c.CD

    rng = np.random.default_rng(2024)
    starts = [
        np.full(9, 0.5 * (LO + HI)) * np.r_[np.ones(8), 0.0],  # all arms 44°, α = 0
        np.r_[np.full(8, 40 * DEG), 5 * DEG],
        np.r_[[60, 25, 25, 25, 60, 25, 25, 25], 0.0] * DEG,  # near the paper's shape
        np.r_[[HI if k % 2 else LO for k in range(8)], 0.0],  # alternating
    ] + [np.array([rng.uniform(lo, hi) for lo, hi in bounds]) for _ in range(6)]
    results = [optimize.minimize(neg_ld, s, method="L-BFGS-B", bounds=bounds) for s in starts]
    best = min(results, key=lambda r: r.fun)
    # The landscape has local optima (e.g. arms 2 and 5 open, L/D ≈ 1.39; the
    # alternating shape, ≈ 1.20): several starts are needed, and the best must be:
    expected = np.r_[[HI, LO, LO, LO, HI, LO, LO, LO], AMAX]
    # L-BFGS-B lands exactly on the active bounds; 1e-6 rad allows its projection slack.
    assert best.x == pytest.approx(expected, abs=1e-6)
    assert -best.fun == pytest.approx(LD_MAX_N8, rel=1e-7)
    assert all(-r.fun <= LD_MAX_N8 * (1 + 1e-9) for r in results)
    assert v.default_controls() == pytest.approx(tuple(expected), abs=0.0)

    # Why this configuration: KKT for a box. At the optimum every control sits on a
    # bound and the gradient points out of the box: d(L/D)/du > 0 for the side arms
    # (+-y, at 70°), < 0 for the others (at 18°), d(L/D)/dα > 0 (at +10°). CasADi's
    # exact gradient, so the signs are not finite-difference noise.
    x = ca.SX.sym("x", 9)
    c = v.coefficients(x)
    grad = ca.Function("g", [x], [ca.gradient(c.CL / c.CD, x)])(expected).full().ravel()
    assert grad[0] > 0 and grad[4] > 0 and grad[8] > 0
    assert all(grad[k] < 0 for k in (1, 2, 3, 5, 6, 7))

    # Independent evaluation of the same configuration (a separate numpy
    # implementation of eqs. (1)-(7)): agreement to round-off.
    CD, CY, CL, S, area, nhat, cos_eta, cp = _reference_coefficients(expected[:8], AMAX)
    assert CL / CD == pytest.approx(LD_MAX_N8, rel=1e-7)
    assert CY == pytest.approx(0.0, abs=EXACT)

    # Why the value is what it is (physics): opening the ±y arms and closing the others
    # spreads the shell into a wing-like, flattened pyramid; its lift comes from the
    # lower (-z facing) panels, which meet the flow at ~24°-26° incidence, while the
    # upper panels (at ~4°-7°) push down. Each panel's own L/D is at most the flat
    # plate's cot(incidence) (Newtonian force is normal to the panel), so the shell's
    # L/D is bounded by the best lifting panel's cot(θ) = cot 24.0° = 2.249. The shell
    # alone reaches 2.023; the nose adds ΔC_D = 0.0704 (25% more drag), giving 1.620.
    theta = np.arcsin(-cos_eta)  # incidence of each panel's surface to the flow
    force = -(cp * area)[:, None] * nhat
    lift_dir = np.array([-math.sin(AMAX), 0.0, math.cos(AMAX)])
    lifting = force @ lift_dir > 0
    bound = np.max(1.0 / np.tan(theta[lifting]))
    shell = aeroshell_coefficients(list(expected[:8]), AMAX, nose=False)
    ld_shell = shell.CL / shell.CD
    # the shell alone through the independent implementation (r_n = 0: no nose term)
    cd0, cy0, cl0, s0 = _reference_coefficients(expected[:8], AMAX, rn=0.0)[:4]
    assert ld_shell == pytest.approx(cl0 / cd0, rel=1e-12)
    # the nose's drag: the Newtonian hemisphere, (C_p,max / 2) π r_n² on S
    nose_cd = v.shell_coefficients(expected).CD_nose
    assert nose_cd == pytest.approx(math.pi * 0.5**2 / s0, rel=1e-12)
    assert LD_MAX_N8 < ld_shell < bound < 1.0 / math.tan(AMAX)  # flat plate at 10°: 5.67
    nose = v.shell_coefficients(expected)
    assert LD_MAX_N8 == pytest.approx(ld_shell * shell.CD / (shell.CD + nose.CD_nose), rel=1e-7)


@pytest.mark.parametrize("n", [3, 4, 5, 8, 12])
def test_max_lift_to_drag_shape_helper(n):
    u = max_lift_to_drag_deflections(n)
    side = aero.side_arm_indices(n)
    for k in range(n):
        assert u[k] == (HI if k in side else LO)
    # The shape is its own x-y mirror for any N; for even N it is also its own x-z
    # mirror, so by the y -> -y symmetry above its side force vanishes at any α.
    assert _mirror_z(list(u)) == list(u)
    if n % 2 == 0:
        assert _mirror_y(list(u)) == list(u)
        assert aeroshell_coefficients(list(u), AMAX).CY == pytest.approx(0.0, abs=EXACT)


# --------------------------------------------------------------------------------------
# Backends and derivatives
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [3, 8, 12])
def test_float_numpy_casadi_agree(n):
    # The same component arithmetic on three backends: equal to round-off.
    rng = np.random.default_rng(300 + n)
    k = 5
    U = rng.uniform(LO, HI, (n, k))
    A = rng.uniform(-AMAX, AMAX, k)
    vec = aeroshell_coefficients(list(U), A)  # numpy, vectorised over k samples
    xs = ca.SX.sym("u", n)
    a_s = ca.SX.sym("a")
    cs = aeroshell_coefficients([xs[i] for i in range(n)], a_s)
    f_sx = ca.Function("f", [xs, a_s], [ca.vertcat(*cs)])
    xm = ca.MX.sym("u", n)
    a_m = ca.MX.sym("a")
    cm = aeroshell_coefficients([xm[i] for i in range(n)], a_m)
    f_mx = ca.Function("f", [xm, a_m], [ca.vertcat(*cm)])
    for i in range(k):
        flt = aeroshell_coefficients([float(x) for x in U[:, i]], float(A[i]))
        sx = f_sx(U[:, i], A[i]).full().ravel()
        mx = f_mx(U[:, i], A[i]).full().ravel()
        for j, name in enumerate(aero.ShellCoefficients._fields):
            assert float(flt[j]) == pytest.approx(float(vec[j][i]), rel=EXACT, abs=EXACT), name
            assert sx[j] == pytest.approx(float(flt[j]), rel=EXACT, abs=EXACT), name
            assert mx[j] == pytest.approx(float(flt[j]), rel=EXACT, abs=EXACT), name


@pytest.mark.parametrize("n", [3, 8, 12])
def test_casadi_jacobian_matches_finite_differences(n):
    # Central differences with h = 1e-5 rad: truncation error ~ h² f''' ~ 1e-10 and
    # round-off ~ ε f / h ~ 1e-11, so agreement to rel 1e-6 (abs 1e-8 for entries
    # near zero) tests the AD derivative, not the FD noise. Inside the box no panel
    # is shadowed, so the functions are smooth there (test below).
    rng = np.random.default_rng(400 + n)
    v = MorphingAeroshell(n_arms=n)
    x = ca.SX.sym("x", n + 1)
    c = v.coefficients(x)
    out = ca.vertcat(c.CL, c.CD, c.CY)
    jac = ca.Function("J", [x], [ca.jacobian(out, x)])
    val = ca.Function("F", [x], [out])
    h = 1e-5
    for _ in range(3):
        x0 = np.r_[rng.uniform(LO, HI, n), rng.uniform(-AMAX, AMAX)]
        J = jac(x0).full()
        Jfd = np.zeros_like(J)
        for i in range(n + 1):
            e = np.zeros(n + 1)
            e[i] = h
            Jfd[:, i] = (val(x0 + e).full() - val(x0 - e).full()).ravel() / (2 * h)
        assert J == pytest.approx(Jfd, rel=1e-6, abs=1e-8)


def test_vehicle_accepts_casadi_vectors_and_numpy():
    v = MorphingAeroshell()
    x0 = np.array(v.default_controls())
    x = ca.MX.sym("x", 9)
    f = ca.Function("f", [x], [ca.vertcat(*v.coefficients(x))])
    ref = v.coefficients(tuple(x0))
    assert f(x0).full().ravel() == pytest.approx([float(r) for r in ref], rel=EXACT)
    assert isinstance(ref, AeroCoefficients)


# --------------------------------------------------------------------------------------
# docs/model.md §3 claim: no shadowed panel inside the control box, N = 3..12
# --------------------------------------------------------------------------------------


def _panel_margin_grid(n):
    """min over the box of −cos η for every panel of an N-arm shell.

    Panel j depends only on (u_j, u_{j+1}, α) (and its azimuth), so a dense grid over
    that 3-D box, for each j, covers the whole (N+1)-D control box. The minimum is then
    polished by bounded L-BFGS-B from the best grid point.
    """
    g = np.linspace(LO, HI, 27)
    ga = np.linspace(-AMAX, AMAX, 21)
    U1, U2, A = np.meshgrid(g, g, ga, indexing="ij")
    worst = (np.inf, None)
    for j in range(n):

        def margin(u1, u2, a, j=j):
            u = [45 * DEG + 0.0 * u1] * n
            u[j], u[(j + 1) % n] = u1, u2
            p = aeroshell_panels(u)[j]
            return -B.dot(freestream_direction(a), p.normal)

        m = margin(U1, U2, A)
        i = np.unravel_index(np.argmin(m), m.shape)
        res = optimize.minimize(
            lambda z, margin=margin: float(margin(*z)),
            [U1[i], U2[i], A[i]], method="L-BFGS-B",
            bounds=[(LO, HI), (LO, HI), (-AMAX, AMAX)],
        )
        if res.fun < worst[0]:
            worst = (res.fun, (j, *np.degrees(res.x)))
    return worst


def test_no_shadowed_panel_inside_the_control_box():
    margins = {}
    for n in range(3, 13):
        m, where = _panel_margin_grid(n)
        # Cross-check with whole-vehicle samples: all 2^(N+1) corners for N <= 8,
        # the alternating 18°/70° shapes, and random interior points.
        rng = np.random.default_rng(n)
        samples = []
        if n <= 8:
            samples += [list(c) for c in itertools.product((LO, HI), repeat=n)]
        alt = [HI if k % 2 else LO for k in range(n)]
        samples += [alt, alt[1:] + alt[:1]]
        samples += [list(rng.uniform(LO, HI, n)) for _ in range(200)]
        U = np.array(samples).T
        for a in (-AMAX, 0.0, AMAX):
            panels = aeroshell_panels(list(U), 4.52)
            vhat = freestream_direction(a)
            sample_min = min(float(np.min(-B.dot(vhat, p.normal))) for p in panels)
            # the per-panel search covers the box, so no sample may beat it
            assert sample_min >= m - 1e-9
        margins[n] = (m, math.degrees(math.asin(m)), where)
    print("min |cos η| per N (margin, grazing angle [deg], (panel, u_j, u_j+1, α)):")
    for n, (m, deg, where) in margins.items():
        print(f"  N={n:2d}: {m:.6f}  {deg:.3f}°  {where}")
    assert all(m > 0 for m, _, _ in margins.values())
    # docs/model.md §3: "with 12 arms alternating 18°/70° a panel comes within 0.3° of
    # grazing": the worst N = 12 panel has one arm at 18°, the next at 70°, |α| = 10°.
    m12, deg12, where12 = margins[12]
    assert 0.0 < deg12 < 0.3
    assert {round(where12[1]), round(where12[2])} == {18, 70} and abs(where12[3]) == pytest.approx(10)
    assert min(m for m, _, _ in margins.values()) == m12


# --------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, field, allowed",
    [
        ({"n_arms": 2}, "n_arms", "[3, 512]"),
        ({"n_arms": 8.5}, "n_arms", "integer"),
        ({"n_arms": 1000}, "n_arms", "[3, 512]"),
        ({"arm_length_m": 0.0}, "arm_length_m", "> 0"),
        ({"arm_length_m": -1.0}, "arm_length_m", "> 0"),
        ({"arm_length_m": float("nan")}, "arm_length_m", "> 0"),
        ({"arm_length_m": float("inf")}, "arm_length_m", "> 0"),
        ({"mass_kg": 0.0}, "mass_kg", "> 0"),
        ({"mass_kg": -5.0}, "mass_kg", "> 0"),
        ({"nose_radius_m": -0.1}, "nose_radius_m", ">= 0"),
        ({"nose_radius_m": float("nan")}, "nose_radius_m", ">= 0"),
        ({"cp_max": 0.0}, "cp_max", "> 0"),
        ({"pressure_rule": "modified"}, "pressure_rule", "newtonian"),
        ({"arm_bounds_rad": (0.0, 1.0)}, "arm_bounds_rad[0]", "(0 rad"),
        ({"arm_bounds_rad": (1.0, 0.5)}, "arm_bounds_rad", "low < high"),
    ],
)
def test_morphing_aeroshell_validation(kwargs, field, allowed):
    with pytest.raises(InputError) as e:
        MorphingAeroshell(**kwargs)
    msg = str(e.value)
    assert e.value.field == field
    assert field in msg and allowed in msg


def test_morphing_aeroshell_accepts_large_arm_counts_and_zero_nose():
    v = MorphingAeroshell(n_arms=256, nose_radius_m=0.0)
    assert len(v.control_names) == 257 and v.control_names[-1] == "alpha"
    assert isinstance(v, Vehicle)


@pytest.mark.parametrize(
    "u, field",
    [
        ([0.0] + [0.5] * 7, "u[0]"),
        ([0.5] * 3 + [91 * DEG] + [0.5] * 4, "u[3]"),
        ([0.5] * 5 + [float("nan")] + [0.5] * 2, "u[5]"),
    ],
)
def test_check_deflections_rejects_out_of_range(u, field):
    with pytest.raises(InputError) as e:
        check_deflections(u, 8)
    msg = str(e.value)
    assert field in msg and "(0°, 90°]" in msg


def test_check_deflections_count_and_limits():
    with pytest.raises(InputError, match=r"u = .*exactly n_arms = 8"):
        check_deflections([0.5] * 7, 8)
    with pytest.raises(InputError, match=r"u\[2\].*\(0°, 90°\]"):
        MorphingAeroshell(n_arms=3).check_deflections([0.5, 0.5, -0.1])
    # 90° is allowed (the disc), as are tiny positive deflections.
    assert check_deflections([0.5 * math.pi] * 8, 8)
    assert check_deflections([1e-6, 0.5, 0.5], 3)


def test_vehicle_protocol_for_every_model():
    for v in (MorphingAeroshell(), MorphingAeroshell(n_arms=5), ShuttlePolar(), PlaneChangePolar()):
        assert isinstance(v, Vehicle)
        n = len(v.control_names)
        assert len(v.control_bounds) == n == len(v.control_scale) == len(v.default_controls())
        for x, (lo, hi) in zip(v.default_controls(), v.control_bounds, strict=True):
            assert lo <= x <= hi
        c = v.coefficients(v.default_controls())
        assert isinstance(c, AeroCoefficients) and float(c.CD) > 0 and float(c.S) > 0
    with pytest.raises(InputError, match="must have 9 values"):
        MorphingAeroshell().coefficients([0.5] * 8)


# --------------------------------------------------------------------------------------
# Betts polars and planets (docs/validation.md §B, §C)
# --------------------------------------------------------------------------------------


def test_shuttle_polar():
    p = ShuttlePolar()
    c = p.coefficients((0.0,))
    # α̂ = 0 gives the constant terms exactly.
    assert (c.CL, c.CD, c.CY) == (pytest.approx(-0.20704), pytest.approx(0.07854), 0.0)
    # α̂ = 10°: a0 + 10 a1, b0 + 10 b1 + 100 b2 (polynomial in degrees, round-off).
    c10 = p.coefficients((10 * DEG,))
    assert c10.CL == pytest.approx(-0.20704 + 0.29244, abs=EXACT)
    assert c10.CD == pytest.approx(0.07854 - 0.061592 + 0.0621408, abs=EXACT)
    # SI conversions (exact unit definitions): 2690 ft², 203000 lb / 32.174 ft/s².
    assert c.S == pytest.approx(2690 * 0.3048**2, rel=1e-15)
    assert p.mass_kg == pytest.approx(203000 / 32.174 * 14.593902937, rel=1e-15)
    # Independent route: 203000 lbf in N over standard g0 = 9.80665 m/s². Betts' g0 of
    # 32.174 ft/s² is the standard 32.17405 rounded, hence the 2e-6 relative tolerance.
    assert p.mass_kg == pytest.approx(203000 * 4.4482216152605 / 9.80665, rel=2e-6)
    # Max L/D of the polar: the closed-form root agrees with a numerical search
    # (xatol 1e-10 rad), and the value, 1.892 at 17.4°, is the Shuttle's hypersonic
    # L/D of about 1.9 the paper quotes (§I, ref. [3]).
    res = optimize.minimize_scalar(
        lambda a: -p.lift_to_drag(a), bounds=(0, 45 * DEG), method="bounded",
        options={"xatol": 1e-10},
    )
    assert p.alpha_max_lift_to_drag() == pytest.approx(res.x, abs=1e-7)
    assert p.default_controls()[0] / DEG == pytest.approx(17.39, abs=0.01)
    assert -res.fun == pytest.approx(1.892, abs=1e-3)


def test_plane_change_polar():
    p = PlaneChangePolar()
    # docs/validation.md §C: (L/D)max = 2.362 at λ = 1; closed form 1/(2√(k C_D0)) = 2.3623.
    res = optimize.minimize_scalar(
        lambda x: -p.lift_to_drag(x), bounds=(1e-6, 2.0), method="bounded",
        options={"xatol": 1e-10},
    )
    assert res.x == pytest.approx(1.0, abs=1e-6)
    assert -res.fun == pytest.approx(0.5 / math.sqrt(1.4 * 0.032), rel=1e-12)
    assert p.max_lift_to_drag() == pytest.approx(2.362, abs=5e-4)  # published to 3 dp
    c = p.coefficients((1.0,))
    assert c.CD == pytest.approx(0.064) and c.CY == 0.0
    assert c.S == pytest.approx(125.84 * 0.3048**2, rel=1e-15)
    assert p.mass_kg == pytest.approx(331.5 * 14.593902937, rel=1e-15)
    assert p.control_bounds == ((0.0, 2.0),)


@pytest.mark.parametrize(
    "kwargs, field", [({"mass_kg": 0.0}, "mass_kg"), ({"cd0": -1.0}, "cd0"), ({"k": float("nan")}, "k")]
)
def test_polar_validation(kwargs, field):
    with pytest.raises(InputError) as e:
        PlaneChangePolar(**kwargs)
    assert field in str(e.value) and "> 0" in str(e.value)


def test_betts_planets():
    ft, slug_ft3 = 0.3048, 14.593902937 / 0.3048**3
    for planet, mu_ft, re_ft in (
        (BETTS_SHUTTLE_PLANET, 0.14076539e17, 20902900.0),
        (BETTS_PLANE_CHANGE_PLANET, 1.40895e16, 2.092643e7),
    ):
        assert planet.omega == 0.0
        assert planet.mu == pytest.approx(mu_ft * ft**3, rel=1e-15)
        assert planet.radius == pytest.approx(re_ft * ft, rel=1e-15)
        # g_sl (R/r)² must be Betts' μ/r² at any radius (round-off).
        r = planet.radius + 50e3
        assert planet.g_sl * (planet.radius / r) ** 2 == pytest.approx(planet.mu / r**2, rel=1e-14)
    # Shuttle: ρ0 = 0.002378 slug/ft³, hr = 23800 ft.
    assert BETTS_SHUTTLE_PLANET.rho_sl == pytest.approx(0.002378 * slug_ft3, rel=1e-15)
    assert BETTS_SHUTTLE_PLANET.scale_height == pytest.approx(23800 * ft, rel=1e-15)
    # Plane change: ρ(1e5 ft) = 3.3195e-5 slug/ft³ with H = 24138.8 ft (round-off).
    p = BETTS_PLANE_CHANGE_PLANET
    rho_100k = p.rho_sl * math.exp(-1e5 * ft / p.scale_height)
    assert rho_100k == pytest.approx(3.3195e-5 * slug_ft3, rel=1e-13)
    assert p.scale_height == pytest.approx(24138.8 * ft, rel=1e-15)
