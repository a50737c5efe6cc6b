"""Equations of motion (tradespace.model.dynamics; paper eqs. (8)-(16)).

Physics checks that do not reuse the equations under test:
- circular-orbit equilibrium of eqs. (11)-(12) with g(r) of eq. (14);
- conservation of specific energy V²/2 − μ_g/r on a non-rotating planet and of the
  Jacobi integral V²/2 − μ_g/r − ω² r² cos²φ / 2 in the rotating frame, for a
  vehicle whose aerodynamic force does no work (D = 0; lift and side force are
  perpendicular to the Earth-relative velocity);
- a drag-free trajectory in the rotating variables, mapped to ECI with
  tradespace.model.orbit.state_to_eci, against an independent Cartesian two-body
  propagation (validates eqs. (8)-(13) and (17)-(22) together).
Here μ_g = g_SL R² is the gravitational parameter the dynamics use (eq. (14));
it differs from planet.mu by 2e-6 relative (see tradespace.model.constants).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tradespace.model import dynamics, orbit
from tradespace.model.constants import DEG, EARTH
from tradespace.model.vehicle import AeroCoefficients, Vehicle

R = EARTH.radius
MU_G = EARTH.g_sl * R**2
NONROT = EARTH.replace(omega=0.0)


class PolarVehicle:
    """A tiny test vehicle: C_L = a α, C_D = C_D0 + k α², C_Y = c α, constant S.

    Its single control α [rad] makes the control Jacobian non-trivial; with all
    coefficients zero it is a point mass.
    """

    name = "test polar"
    control_names = ("alpha",)
    control_bounds = ((-0.5, 0.5),)
    control_scale = (0.1,)

    def __init__(self, a=1.2, cd0=0.05, k=1.1, c=0.3, S=3.0, mass_kg=1250.0):
        self.a, self.cd0, self.k, self.c, self.S = a, cd0, k, c, S
        self.mass_kg = mass_kg
        self.nose_radius_m = 0.5

    def coefficients(self, controls):
        (alpha,) = controls
        return AeroCoefficients(
            CD=self.cd0 + self.k * alpha * alpha,
            CY=self.c * alpha,
            CL=self.a * alpha,
            S=self.S + 0.0 * alpha,
        )

    def default_controls(self):
        return (0.15,)


BALLISTIC = PolarVehicle(a=0.0, cd0=0.0, k=0.0, c=0.0)  # no aerodynamic force at all
LIFT_NO_DRAG = PolarVehicle(a=1.2, cd0=0.0, k=0.0, c=0.3)  # L, Y ≠ 0, D = 0
FULL = PolarVehicle()

X_TEST = [
    (R + 70e3, 0.3, 0.2, 7300.0, -0.03, 0.4),
    (R + 45e3, -1.0, -0.5, 6500.0, 0.08, 2.0),
    (R + 110e3, 2.0, 1.0, 7800.0, -0.01, -1.0),
]
U_TEST = [((0.15,), 1.2), ((-0.1,), -0.4), ((0.3,), 0.0)]


def test_test_vehicle_satisfies_protocol():
    assert isinstance(FULL, Vehicle)


def _rhs(vehicle, planet, controls=(0.0,), bank=0.0):
    def f(t, y):
        return dynamics.eom(tuple(y), controls, bank, vehicle, planet)
    return f


# --- backends and derivatives ----------------------------------------------------------


def test_float_numpy_casadi_agree():
    ref = np.array([[float(c) for c in dynamics.eom(x, u, b, FULL, EARTH)]
                    for x, (u, b) in zip(X_TEST, U_TEST, strict=True)])
    xa = tuple(np.array([x[k] for x in X_TEST]) for k in range(6))
    ua = (np.array([u[0][0] for u in U_TEST]),)
    ba = np.array([u[1] for u in U_TEST])
    vec = np.array(dynamics.eom(xa, ua, ba, FULL, EARTH)).T
    np.testing.assert_allclose(vec, ref, rtol=1e-14, atol=1e-18)  # same ops, same order
    xs, us, bs = ca.SX.sym("x", 6), ca.SX.sym("u"), ca.SX.sym("b")
    f = ca.Function("f", [xs, us, bs],
                    [ca.vertcat(*dynamics.eom([xs[k] for k in range(6)], (us,), bs, FULL, EARTH))])
    cas = np.array([np.array(f(x, u[0][0], u[1])).ravel() for x, u in zip(X_TEST, U_TEST,
                                                                          strict=True)])
    np.testing.assert_allclose(cas, ref, rtol=1e-13, atol=1e-18)  # CasADi may reorder ops


def test_casadi_jacobian_matches_central_differences():
    xs, us, bs = ca.SX.sym("x", 6), ca.SX.sym("u"), ca.SX.sym("b")
    z = ca.vertcat(xs, us, bs)
    rhs = ca.vertcat(*dynamics.eom([xs[k] for k in range(6)], (us,), bs, FULL, EARTH))
    jac = ca.Function("J", [z], [ca.jacobian(rhs, z)])
    f = ca.Function("f", [z], [rhs])
    # Each input gets a nominal scale (r: 10 km, angles: 0.01 rad, V: 100 m/s) and a
    # central-difference step of 1e-4 of it. Truncation O(h²) and round-off ε|f|/h
    # together stay ~1e-9 of each row's largest sensitivity (measured 2e-9; 2e-7 with
    # 10x larger steps, confirming the h² truncation regime): tolerance 1e-6.
    x_scale = np.array([1e4, 1e-2, 1e-2, 1e2, 1e-2, 1e-2, 1e-2, 1e-2])
    h = 1e-4 * x_scale
    for x, (u, b) in zip(X_TEST, U_TEST, strict=True):
        z0 = np.array([*x, u[0], b])
        J = np.array(jac(z0))
        fd = np.column_stack([
            (np.array(f(z0 + h[k] * np.eye(8)[k])) - np.array(f(z0 - h[k] * np.eye(8)[k]))).ravel()
            / (2 * h[k]) for k in range(8)
        ])
        Js, fds = J * x_scale, fd * x_scale  # sensitivity to a nominal change of each input
        row_scale = np.max(np.abs(Js), axis=1, keepdims=True)
        np.testing.assert_allclose(Js / row_scale, fds / row_scale, rtol=0, atol=1e-6)


# --- equilibria and turning ------------------------------------------------------------


@pytest.mark.parametrize("h,phi,psi", [(130e3, 0.0, 0.0), (400e3, 0.5, 1.0), (80e3, -1.2, -2.5)])
def test_circular_orbit_is_an_equilibrium_of_v_and_gamma(h, phi, psi):
    # ω = 0, no force, γ = 0 and V² / r = g(r) = g_SL (R/r)²: eq. (11) gives
    # V̇ = −g sin γ = 0 and eq. (12) V γ̇ = (V²/r − g) cos γ = 0 at any φ, ψ.
    r = R + h
    v = math.sqrt(EARTH.g_sl * R**2 / r)
    d = dynamics.eom((r, 0.3, phi, v, 0.0, psi), (0.0,), 0.7, BALLISTIC, NONROT)
    assert d[0] == 0.0
    assert d[3] == pytest.approx(0.0, abs=1e-15)
    assert d[4] == pytest.approx(0.0, abs=1e-18)  # rad/s; V²/r − g ≈ 1e-15 m/s² round-off
    # the ground track is a great circle: θ̇, φ̇ have the orbital rate v/r
    assert math.hypot(d[1] * math.cos(phi), d[2]) == pytest.approx(v / r, rel=1e-14)


@pytest.mark.parametrize("planet", [EARTH, NONROT], ids=["rotating", "nonrotating"])
def test_positive_bank_turns_north(planet):
    # At the equator heading east, eq. (13) reduces to ψ̇ = (L sin σ)/(m V cos γ) −
    # (Y cos σ)/(m V cos γ): every ω term carries sin φ or sin ψ, or tan φ.
    # With C_Y = 0, positive σ turns the heading north (ψ̇ > 0), negative σ south.
    veh = PolarVehicle(a=1.2, cd0=0.05, k=1.1, c=0.0)
    x = (R + 60e3, 0.0, 0.0, 7400.0, -0.01, 0.0)
    sig = 60.0 * DEG
    F = dynamics.aero_forces(x, (0.15,), veh, planet)
    expected = F.L * math.sin(sig) / (veh.mass_kg * x[3] * math.cos(x[4]))
    up = dynamics.eom(x, (0.15,), sig, veh, planet)[5]
    down = dynamics.eom(x, (0.15,), -sig, veh, planet)[5]
    assert up > 0.0 > down
    assert up == pytest.approx(expected, rel=1e-13)
    assert down == pytest.approx(-expected, rel=1e-13)


def test_aero_forces_follow_eq16():
    x = X_TEST[0]
    F = dynamics.aero_forces(x, (0.15,), FULL, EARTH)
    rho = EARTH.rho_sl * math.exp(-(x[0] - R) / EARTH.scale_height)
    q = 0.5 * rho * x[3] ** 2
    assert F.q == pytest.approx(q, rel=1e-14)
    assert F.L == pytest.approx(q * 3.0 * 1.2 * 0.15, rel=1e-14)
    assert F.D == pytest.approx(q * 3.0 * (0.05 + 1.1 * 0.15**2), rel=1e-14)
    assert F.Y == pytest.approx(q * 3.0 * 0.3 * 0.15, rel=1e-14)


# --- integrals of motion ---------------------------------------------------------------

# DOP853 at rtol 1e-12 keeps the integration error well below the 1e-9 relative
# conservation tolerance asked for (measured drift ~1e-15). Both arcs start at 130 km
# descending, dip to 70-90 km (the lifting one skips back out) and stay away from
# cos γ = 0 and the poles. The rotating-planet start has a lower Earth-relative speed
# because ω × r adds ~460 m/s of inertial speed.
X0_NONROT = (R + 130e3, 0.0, 0.1, 7900.0, -1.2 * DEG, 20.0 * DEG)
X0_ROT = (R + 130e3, 0.0, 0.1, 7450.0, -1.2 * DEG, 20.0 * DEG)
ATOL = np.array([1e-6, 1e-12, 1e-12, 1e-9, 1e-12, 1e-12])


def _integrate(vehicle, planet, x0, t_end, controls=(0.2,), bank=0.8, **kw):
    return solve_ivp(_rhs(vehicle, planet, controls, bank), (0.0, t_end), x0, method="DOP853",
                     rtol=1e-12, atol=ATOL, **kw)


def _energy(y, omega):
    r, phi, v = y[0], y[2], y[3]
    return 0.5 * v**2 - MU_G / r - 0.5 * (omega * r * np.cos(phi)) ** 2


@pytest.mark.parametrize("vehicle", [BALLISTIC, LIFT_NO_DRAG], ids=["ballistic", "lift_no_drag"])
def test_energy_conserved_without_drag_nonrotating(vehicle):
    sol = _integrate(vehicle, NONROT, X0_NONROT, 1500.0)
    assert sol.success
    e = _energy(sol.y, 0.0)
    drift = np.max(np.abs(e - e[0])) / abs(e[0])
    assert drift < 1e-9
    if vehicle is LIFT_NO_DRAG:  # the force is real: it turned and lifted the vehicle
        ballistic = _integrate(BALLISTIC, NONROT, X0_NONROT, 1500.0)
        assert abs(sol.y[5, -1] - ballistic.y[5, -1]) > 1e-2
        assert np.max(sol.y[0]) - np.max(ballistic.y[0]) > 50e3


@pytest.mark.parametrize("vehicle", [BALLISTIC, LIFT_NO_DRAG], ids=["ballistic", "lift_no_drag"])
def test_jacobi_integral_conserved_in_rotating_frame(vehicle):
    # In the rotating frame the Coriolis force does no work and the centrifugal force
    # derives from −ω² ρ_axis²/2 with ρ_axis = r cos φ: V²/2 − μ_g/r − ω² r² cos² φ/2 is
    # constant. Checks the ω² terms of eq. (11) against eqs. (8) and (10).
    sol = _integrate(vehicle, EARTH, X0_ROT, 1500.0)
    assert sol.success
    e = _energy(sol.y, EARTH.omega)
    assert np.max(np.abs(e - e[0])) / abs(e[0]) < 1e-9
    # and the plain energy is *not* conserved (the check can fail): the centrifugal
    # term changes by ~ω² r² Δ(cos² φ)/2 over the arc
    e_plain = _energy(sol.y, 0.0)
    assert np.max(np.abs(e_plain - e_plain[0])) / abs(e_plain[0]) > 1e-6


def _two_body(t, y):
    r = y[:3]
    return np.concatenate([y[3:], -MU_G * r / np.linalg.norm(r) ** 3])


def test_rotating_frame_trajectory_matches_inertial_two_body():
    # A drag-free arc flown in the rotating variables (eqs. (8)-(13), ω ≠ 0), mapped to
    # ECI by eqs. (17)-(22), must coincide with a Cartesian two-body propagation in ECI
    # started from the same inertial state. Both integrations at rtol 1e-12 over
    # 3000 s (more than half an orbit, up to φ ≈ 33°) agree to ~3e-5 m (measured); the
    # assertion allows 1e-3 m (1.5e-10 relative). A sign error in any Coriolis or
    # centrifugal term would give kilometres.
    x0 = (R + 130e3, 0.0, 0.0, 7500.0, 1.0 * DEG, 35.0 * DEG)
    t_eval = np.linspace(0.0, 3000.0, 31)
    rot = _integrate(BALLISTIC, EARTH, x0, 3000.0, controls=(0.0,), bank=0.0, t_eval=t_eval)
    r0, v0 = orbit.state_to_eci(x0, 0.0, EARTH)
    ine = solve_ivp(_two_body, (0.0, 3000.0), np.r_[r0, v0], method="DOP853", rtol=1e-12,
                    atol=np.r_[[1e-6] * 3, [1e-9] * 3], t_eval=t_eval)
    assert rot.success and ine.success
    assert np.max(np.abs(rot.y[2])) > 30.0 * DEG  # the arc really leaves the equator
    pos_err = vel_err = 0.0
    for k, t in enumerate(t_eval):
        r, v = orbit.state_to_eci(tuple(rot.y[:, k]), t, EARTH)
        pos_err = max(pos_err, float(np.linalg.norm(np.array(r) - ine.y[:3, k])))
        vel_err = max(vel_err, float(np.linalg.norm(np.array(v) - ine.y[3:, k])))
    assert pos_err < 1e-3  # m
    assert vel_err < 1e-6  # m/s (measured ~2e-8)


def test_morphing_aeroshell_eom_derivatives():
    # The paper's vehicle (tradespace.model.aero) through the same checks: float vs CasADi SX
    # values, and the AD Jacobian w.r.t. state, the 8 arms, α and σ vs central
    # differences (same scaling argument and tolerance as above). Asymmetric arms so
    # that the side force and its derivatives are non-zero.
    from tradespace.model.aero import MorphingAeroshell

    veh = MorphingAeroshell()
    n_u = len(veh.control_names)
    u0 = np.array([70, 18, 30, 18, 60, 25, 18, 40, 0.0], dtype=float) * DEG
    u0[-1] = 8.0 * DEG
    assert n_u == len(u0)
    x0 = np.array([R + 65e3, 0.2, 0.1, 7400.0, -0.02, 0.3])
    z0 = np.r_[x0, u0, 80.0 * DEG]
    n = len(z0)
    zs = ca.SX.sym("z", n)

    def rhs(z):
        return dynamics.eom([z[k] for k in range(6)], [z[6 + k] for k in range(n_u)], z[n - 1],
                            veh, EARTH)

    f = ca.Function("f", [zs], [ca.vertcat(*rhs(zs))])
    jac = ca.Function("J", [zs], [ca.jacobian(ca.vertcat(*rhs(zs)), zs)])
    ref = np.array([float(c) for c in rhs(z0)])
    np.testing.assert_allclose(np.array(f(z0)).ravel(), ref, rtol=1e-12, atol=1e-18)
    assert abs(float(dynamics.aero_forces(x0, u0[:n_u], veh, EARTH).Y)) > 0.0
    z_scale = np.r_[1e4, 1e-2, 1e-2, 1e2, 1e-2, 1e-2, np.full(n_u, 1e-2), 1e-2]
    h = 1e-4 * z_scale
    J = np.array(jac(z0))
    eye = np.eye(n)
    fd = np.column_stack([(np.array(f(z0 + h[k] * eye[k])) - np.array(f(z0 - h[k] * eye[k]))).ravel()
                          / (2 * h[k]) for k in range(n)])
    Js, fds = J * z_scale, fd * z_scale
    row_scale = np.max(np.abs(Js), axis=1, keepdims=True)
    np.testing.assert_allclose(Js / row_scale, fds / row_scale, rtol=0, atol=1e-6)


# ---------------------------------------------------------------- the side force


def _aero_acceleration_by_geometry(x, controls, sigma, veh, planet):
    """The aerodynamic acceleration in local (east, north, up) axes, built from the
    body-axis coefficients (C_A, C_T, C_N) by plain vector geometry.

    Body axes: the freestream (air relative to the vehicle, the direction of drag) is
    V̂_b = (cos α, 0, sin α) (paper eq. (1)); x, y, z right-handed. In local axes the
    vehicle moves along v̂ = (cos γ cos ψ, cos γ sin ψ, sin γ), so the freestream is −v̂.
    At σ = 0 the body z axis leans into the vertical plane (lift up, n̂ ⊥ v̂); a positive
    bank σ rotates it about v̂ toward ĥ = (−sin ψ, cos ψ, 0), the direction of
    increasing ψ. Then e_D = −v̂, e_L = cos σ n̂ + sin σ ĥ, e_Y = e_L × e_D completes a
    right-handed wind triad (e_D, e_Y, e_L) and the body axes are x = cos α e_D − sin α
    e_L, y = e_Y, z = sin α e_D + cos α e_L.
    """
    r, _, _, v, gam, psi = x
    alpha = controls[-1]
    c = veh.shell_coefficients(controls)
    rho = planet.rho_sl * math.exp(-(r - planet.radius) / planet.scale_height)
    qS = 0.5 * rho * v * v * float(c.S)
    vhat = np.array([math.cos(gam) * math.cos(psi), math.cos(gam) * math.sin(psi),
                     math.sin(gam)])
    n_up = np.array([-math.sin(gam) * math.cos(psi), -math.sin(gam) * math.sin(psi),
                     math.cos(gam)])
    h_left = np.array([-math.sin(psi), math.cos(psi), 0.0])
    e_d = -vhat
    e_l = math.cos(sigma) * n_up + math.sin(sigma) * h_left
    e_y = np.cross(e_l, e_d)
    bx = math.cos(alpha) * e_d - math.sin(alpha) * e_l
    by = e_y
    bz = math.sin(alpha) * e_d + math.cos(alpha) * e_l
    assert np.dot(np.cross(bx, by), bz) == pytest.approx(1.0, abs=1e-12)  # right-handed
    force = qS * (float(c.CA) * bx + float(c.CT) * by + float(c.CN) * bz)
    return force / veh.mass_kg, vhat, n_up, h_left


ASYMMETRIC_ARMS = np.array([70, 18, 30, 18, 60, 25, 18, 40], float) * DEG


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_side_force_against_vector_geometry(seed):
    """V γ̇, V cos γ ψ̇ and V̇ of eqs. (11)-(13) (non-rotating planet) equal the
    components of the aerodynamic force built above, plus the point-mass terms over a
    sphere written here: V γ̇ = a·n̂ + (V²/r − g) cos γ,
    V cos γ ψ̇ = a·ĥ − (V²/r) cos²γ cos ψ tan φ, V̇ = a·v̂ − g sin γ. Asymmetric arms:
    C_T ≠ 0, so the side force is tested, not only lift and drag."""
    from tradespace.model.aero import MorphingAeroshell

    veh = MorphingAeroshell()
    rng = np.random.default_rng(seed)
    for _ in range(10):
        u = rng.permutation(ASYMMETRIC_ARMS)
        alpha = rng.uniform(-10, 10) * DEG
        sigma = rng.uniform(-180, 180) * DEG
        x = (R + rng.uniform(40e3, 120e3), rng.uniform(-3, 3), rng.uniform(-1, 1),
             rng.uniform(5000, 8000), rng.uniform(-0.2, 0.2), rng.uniform(-3, 3))
        controls = (*u, alpha)
        assert abs(float(veh.shell_coefficients(controls).CT)) > 1e-3
        a, vhat, n_up, h_left = _aero_acceleration_by_geometry(x, controls, sigma, veh,
                                                               NONROT)
        r, _, phi, v, gam, psi = x
        g = MU_G / r**2
        d = dynamics.eom(x, controls, sigma, veh, NONROT)
        scale = np.linalg.norm(a) + g
        assert v * float(d[4]) == pytest.approx(
            a @ n_up + (v * v / r - g) * math.cos(gam), abs=1e-12 * scale)
        assert v * math.cos(gam) * float(d[5]) == pytest.approx(
            a @ h_left - v * v / r * math.cos(gam) ** 2 * math.cos(psi) * math.tan(phi),
            abs=1e-12 * scale)
        assert float(d[3]) == pytest.approx(a @ vhat - g * math.sin(gam), abs=1e-12 * scale)


def _mirror_arms(u):
    """Arm j at azimuth 2πj/N from +y toward +z; the mirror y → −y sends azimuth φ to
    π − φ, i.e. arm j to arm (N/2 − j) mod N."""
    n = len(u)
    return np.array([u[(n // 2 - j) % n] for j in range(n)])


@pytest.mark.parametrize("seed", [0, 1])
def test_mirrored_shell_and_bank_mirror_the_turn(seed):
    """Mirror the shell through its x-z plane and the bank (σ → −σ) and the state
    through the equator (φ, ψ → −φ, −ψ), non-rotating planet: the side force changes
    sign, the turn rates ψ̇ and φ̇ change sign, V̇, γ̇, ṙ and θ̇ are unchanged."""
    from tradespace.model.aero import MorphingAeroshell

    veh = MorphingAeroshell()
    rng = np.random.default_rng(10 + seed)
    for _ in range(6):
        u = rng.permutation(ASYMMETRIC_ARMS)
        alpha = rng.uniform(-10, 10) * DEG
        sigma = rng.uniform(-180, 180) * DEG
        x = (R + rng.uniform(40e3, 120e3), rng.uniform(-3, 3), rng.uniform(-1, 1),
             rng.uniform(5000, 8000), rng.uniform(-0.2, 0.2), rng.uniform(-3, 3))
        xm = (x[0], x[1], -x[2], x[3], x[4], -x[5])
        um = _mirror_arms(u)
        c, cm = veh.shell_coefficients((*u, alpha)), veh.shell_coefficients((*um, alpha))
        assert float(cm.CT) == pytest.approx(-float(c.CT), rel=1e-12, abs=1e-15)
        assert abs(float(c.CT)) > 1e-3
        for k in ("CA", "CN", "S"):
            assert float(getattr(cm, k)) == pytest.approx(float(getattr(c, k)), rel=1e-12)
        d = np.array(dynamics.eom(x, (*u, alpha), sigma, veh, NONROT), float)
        dm = np.array(dynamics.eom(xm, (*um, alpha), -sigma, veh, NONROT), float)
        np.testing.assert_allclose(dm, d * np.array([1, 1, -1, 1, 1, -1]), rtol=1e-11,
                                   atol=1e-14 * np.abs(d).max())
        # the turn is the side force's too: with the arms not mirrored the rates differ
        d_unmirrored = np.array(dynamics.eom(xm, (*u, alpha), -sigma, veh, NONROT), float)
        assert abs(d_unmirrored[5] + d[5]) > 1e-9
