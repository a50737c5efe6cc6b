"""The side force of the morphing aeroshell against plain vector geometry.

Every expected value here is built in the test with numpy from the shell's definition
(docs/model.md §3), not from :mod:`tradespace.model.aero`: the arm tips, each panel's
normal as the unit cross product of its two arms oriented to face upstream (n_x < 0),
the Newtonian pressure C_p,max cos²η on the windward panels, the summed force over the
frontal area, and the wind axes as an orthonormal triad (drag along the freestream, lift
perpendicular to it in the body x-z plane, side force completing the triad). Shapes are
random and asymmetric, so the tangential force C_T is far from zero: a sign error in the
y component of a panel normal mirrors the shell about the x-z plane, which a symmetric
shape (or a test of the mirror symmetry itself) cannot see.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tradespace.model import dynamics
from tradespace.model.aero import MorphingAeroshell, aeroshell_coefficients
from tradespace.model.constants import DEG, EARTH

pytestmark = pytest.mark.closed_form

LO, HI = 18.0 * DEG, 70.0 * DEG
L_ARM, R_NOSE, CP_MAX = 4.52, 0.5, 2.0


def _shell_by_geometry(u, alpha, beta=0.0, L=L_ARM, rn=R_NOSE, cp_max=CP_MAX) -> dict:
    """Body (C_A, C_T, C_N) and orthonormal wind (C_D, C_Y, C_L) coefficients, with the
    Newtonian hemisphere's drag (C_p,max/2) π r_n² / S along the freestream."""
    u = np.asarray(u, dtype=float)
    n = len(u)
    phi = 2.0 * np.pi * np.arange(n) / n          # arm j at azimuth φ_j, +y toward +z
    tips = L * np.column_stack([np.cos(u), np.sin(u) * np.cos(phi), np.sin(u) * np.sin(phi)])
    force = np.zeros(3)
    frontal = 0.0
    v = np.array([math.cos(alpha) * math.cos(beta), math.sin(beta),
                  math.sin(alpha) * math.cos(beta)])
    for j in range(n):
        c = np.cross(tips[j], tips[(j + 1) % n])
        area = 0.5 * np.linalg.norm(c)
        normal = c / np.linalg.norm(c)
        if normal[0] > 0:                          # the face that meets the flow
            normal = -normal
        frontal += area * abs(normal[0])
        cos_eta = float(v @ normal)
        if cos_eta < 0:                            # windward
            force += -cp_max * cos_eta**2 * area * normal
    body = force / frontal + 0.5 * cp_max * math.pi * rn**2 / frontal * v
    e_drag = v
    e_lift = np.array([-math.sin(alpha), 0.0, math.cos(alpha)])
    e_side = np.cross(e_lift, e_drag)
    assert abs(e_lift @ e_drag) < 1e-15 and abs(np.linalg.norm(e_side) - 1) < 1e-15
    return {"CA": body[0], "CT": body[1], "CN": body[2], "CD": body @ e_drag,
            "CY": body @ e_side, "CL": body @ e_lift, "S": frontal}


def _random_shells(seed: int, n_arms: int, count: int = 6):
    """Random deflections in the control box and α with |α| ≥ 2°."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        u = rng.uniform(LO, HI, n_arms)
        alpha = rng.choice([-1.0, 1.0]) * rng.uniform(2.0, 10.0) * DEG
        yield u, alpha


@pytest.mark.parametrize("n_arms", [3, 5, 8, 12])
def test_asymmetric_shells_against_vector_geometry(n_arms):
    """All six coefficients and S, at β = 0 (where eq. (7) is the rotation above)."""
    side = []
    for u, alpha in _random_shells(10 + n_arms, n_arms):
        ref = _shell_by_geometry(u, alpha)
        got = aeroshell_coefficients(list(u), alpha)
        side.append(abs(ref["CT"]))
        for name in ("CA", "CT", "CN", "CD", "CY", "CL", "S"):
            assert float(getattr(got, name)) == pytest.approx(ref[name], rel=1e-12,
                                                              abs=1e-14), name
    assert min(side) > 1e-4 and max(side) > 1e-2   # asymmetric: a real side force


@pytest.mark.parametrize("n_arms", [4, 8])
def test_sideslip_against_vector_geometry(n_arms):
    """With sideslip the panel normals' y components also decide which panels are
    windward and how hard the flow hits them (cos η = V̂·n̂ has a sin β n_y term);
    the orthonormal wind axes are the triad above for any β."""
    rng = np.random.default_rng(50 + n_arms)
    for u, alpha in _random_shells(60 + n_arms, n_arms):
        beta = rng.uniform(-8.0, 8.0) * DEG
        ref = _shell_by_geometry(u, alpha, beta)
        got = aeroshell_coefficients(list(u), alpha, beta, wind_axes="orthonormal")
        for name in ("CA", "CT", "CN", "CD", "CY", "CL"):
            assert float(getattr(got, name)) == pytest.approx(ref[name], rel=1e-12,
                                                              abs=1e-14), name


def test_one_open_arm_unbalances_the_opposite_side():
    """Arm 1 (on +y) opened to 70°, the others at 18°, α = 0. In the closed pyramid the
    panel beside arm 1 has the normal (−0.288, 0.885, 0.367), balanced by its mirror
    image on the −y side; opening arm 1 stretches its two neighbouring panels toward
    ±z (normals (−0.242, 0.088, ±0.966)), so the −y panels, still facing −y, are no
    longer balanced and push the shell toward +y: C_T = C_Y > 0."""
    u = [HI] + [LO] * 7
    ref = _shell_by_geometry(u, 0.0)
    got = aeroshell_coefficients(u, 0.0)
    assert ref["CT"] > 0.05
    assert float(got.CT) == pytest.approx(ref["CT"], rel=1e-12)
    assert float(got.CY) == pytest.approx(ref["CT"], rel=1e-12)


def test_side_force_turns_the_heading_as_the_geometry_says():
    """Level flight (γ = 0) east (ψ = 0) over the equator of a non-rotating Earth, no
    bank: the body y axis points to the right of the flight path (south), so a side
    force C_Y turns the heading by V ψ̇ = −q S C_Y / m, with C_Y from the geometry."""
    planet = EARTH.replace(omega=0.0)
    veh = MorphingAeroshell()
    r, v = EARTH.radius + 70e3, 7000.0
    rho = planet.rho_sl * math.exp(-70e3 / planet.scale_height)
    for u, alpha in _random_shells(7, 8, count=4):
        ref = _shell_by_geometry(u, alpha)
        d = dynamics.eom((r, 0.0, 0.0, v, 0.0, 0.0), (*u, alpha), 0.0, veh, planet)
        q_s = 0.5 * rho * v * v * ref["S"]
        assert v * float(d[5]) == pytest.approx(-q_s * ref["CY"] / veh.mass_kg, rel=1e-10)
