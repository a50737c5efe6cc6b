"""Direct multiple shooting of an :class:`~tradespace.ocp.spec.OCPSpec` for IPOPT.

Transcription
-------------
- Time is normalised, t = τ t_f with τ ∈ [0, 1] and N equal intervals; t_f is a
  decision variable (scaled by ``spec.tf_scale``).
- Controls are piecewise constant, one vector per interval.
- Each interval is integrated by ``substeps`` classical RK4 steps of the *scaled*
  dynamics; the shooting gaps x_{k+1} − F(x_k, u_k) are equality constraints.
- States and controls are scaled by the spec's nominal values, the cost is O(1),
  and IPOPT's own gradient-based scaling is switched off (``nlp_scaling_method
  none``), as recommended once a problem is scaled by hand.
- The interval map is one SX function (aerodynamic coefficients evaluated once per
  interval through the spec's ``precompute`` hook) applied over all intervals with
  ``Function.map``; by default (``symbolic="sx"``) the decision vector is SX, so the
  whole NLP is one SX graph and IPOPT gets exact sparse Hessians cheaply
  (12 ms per Hessian on a case-1 NLP, vs 25 ms for an MX graph over the mapped SX
  function, whose build is faster: 0.3 s vs 2.2 s; ``symbolic="mx"``).
- Everything numeric that varies between solves of a sweep (boundary values,
  targets, bands, control boxes, final-time window) is a bound, and quantities
  entering the dynamics (mass, geometry) are NLP parameters: one built solver
  serves the whole sweep (see :func:`build`, which caches).

Compiled derivatives
--------------------
By default (``compiled=None``: unless ``TRADESPACE_CODEGEN=0`` or no C compiler is
found) IPOPT's constraint Jacobian and Lagrangian Hessian are not the SX graph's
but assembled from two per-interval functions compiled to C
(:mod:`tradespace.ocp.codegen`, cached on disk): ``ivj`` (the interval map and its
Jacobian in z_k = (x_k, u_k, t_f)) and ``ivh`` (the upper triangle of the Hessian
of λ_k·F(z_k) in z_k), mapped over the intervals. Their nonzeros are placed into the
NLP's sparsity (the t_f entries summed) by one constant sparse matrix product; the
derivatives of the small remaining terms (objective, smoothing, end, path and
integral constraints) stay interpreted SX. Objective and constraint values are the
SX graph's either way, so both paths converge to the same point (same iterates to
rounding). ``compiled=False`` is the interpreted SX of every derivative.

Optionally a small control-smoothing term ε Σ_k |Δu_k / u_scale|² is added to the
cost. Controls on intervals flown in near-vacuum have almost no effect on the
trajectory; without the term the reduced Hessian is singular along them and IPOPT
wanders. The default ε is chosen so that its contribution to the cost is below the
solver tolerance on a converged point (measured in the benchmarks).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..model import reference as REF
from . import codegen
from .spec import Bounds, OCPSpec

IPOPT_DEFAULTS = {
    "ipopt.tol": 1e-8,
    "ipopt.acceptable_tol": 1e-5,
    "ipopt.acceptable_iter": 10,
    "ipopt.max_iter": REF.MAX_ITER,
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.nlp_scaling_method": "none",
    "ipopt.mu_strategy": "adaptive",
    "ipopt.linear_solver": "mumps",
    "print_time": False,
    # trial points of the line search may leave the domain (e.g. V -> 0); IPOPT
    # backtracks from them, so CasADi's evaluation warnings are noise here
    "show_eval_warnings": False,
}

WARM_OPTIONS = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_bound_frac": 1e-6,
    "ipopt.warm_start_slack_bound_push": 1e-6,
    "ipopt.warm_start_slack_bound_frac": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.mu_init": 1e-5,
}


@dataclass
class RawResult:
    """What one NLP solve returned, unscaled, plus the solver record."""

    X: np.ndarray  # (N+1, nx) node states, physical units
    U: np.ndarray  # (N, nu) interval controls
    tf: float
    objective: float
    success: bool
    status: str
    iterations: int
    solve_s: float
    w: np.ndarray  # raw decision vector (scaled), for warm starts
    lam_x: np.ndarray
    lam_g: np.ndarray
    max_gap: float  # largest scaled shooting gap at the returned point
    end_values: dict = field(default_factory=dict)  # end-constraint values
    path_values: dict = field(default_factory=dict)  # path-constraint values (N+1,)


class MultipleShooting:
    """A built NLP for one spec and one discretisation; solve it many times.

    ``build_s`` (public) is the time spent building it [s]: the NLP graph (and the
    compiled interval functions, from the disk cache or compiled now), plus each
    IPOPT set-up when it is built on first use. ``compiled`` (public, after
    construction) says whether the compiled derivatives are in use.
    """

    def __init__(
        self,
        spec: OCPSpec,
        n_intervals: int = 50,
        substeps: int = 1,
        smoothing: float = 1e-6,
        ipopt_options: dict | None = None,
        warm_ipopt_options: dict | None = None,
        symbolic: str = "sx",
        compiled: bool | None = None,
    ):
        t0 = time.perf_counter()
        self.spec = spec
        self.N = int(n_intervals)
        self.M = int(substeps)
        self.smoothing = float(smoothing)
        nx, nu, N = spec.nx, spec.nu, self.N
        self.nx, self.nu = nx, nu
        xs = np.asarray(spec.state_scale, float)
        xo = np.asarray(spec.state_offset, float)
        us = np.asarray(spec.control_scale, float)
        self._xs, self._xo, self._us = xs, xo, us
        names = list(spec.params)
        self._pnames = names

        # --- one interval, scaled: F(xs, us, dtau*tf, p) -> xs_next ------------------
        Xs = ca.SX.sym("x", nx)
        Us = ca.SX.sym("u", nu)
        DT = ca.SX.sym("dt")  # physical interval duration [s]
        P = ca.SX.sym("p", len(names))
        pdict = {n: P[i] for i, n in enumerate(names)}

        u_phys = [Us[i] * us[i] for i in range(nu)]
        pre = spec.precompute(u_phys, pdict) if spec.precompute is not None else None

        def f_scaled(z):
            x = [z[i] * xs[i] + xo[i] for i in range(nx)]
            dx = spec.dynamics(x, u_phys, pdict, pre)
            return ca.vertcat(*[dx[i] / xs[i] for i in range(nx)])

        h = DT / self.M
        z = Xs
        for _ in range(self.M):
            k1 = f_scaled(z)
            k2 = f_scaled(z + h / 2 * k1)
            k3 = f_scaled(z + h / 2 * k2)
            k4 = f_scaled(z + h * k3)
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.F = ca.Function("F", [Xs, Us, DT, P], [z], ["x", "u", "dt", "p"], ["xf"])

        # path constraints at a node, physical units in, scaled out
        if spec.path_constraints:
            x = [Xs[i] * xs[i] + xo[i] for i in range(nx)]
            u = [Us[i] * us[i] for i in range(nu)]
            pc = ca.vertcat(*[c.fun(x, u, pdict) / c.scale for c in spec.path_constraints])
            self.Fpath = ca.Function("path", [Xs, Us, P], [pc])
        else:
            self.Fpath = None
        # control-dependent path constraints also at each interval's end node
        self._path_ends = tuple(c for c in spec.path_constraints if c.both_ends)
        if self._path_ends:
            x = [Xs[i] * xs[i] + xo[i] for i in range(nx)]
            u = [Us[i] * us[i] for i in range(nu)]
            pe = ca.vertcat(*[c.fun(x, u, pdict) / c.scale for c in self._path_ends])
            self.Fpath_end = ca.Function("path_end", [Xs, Us, P], [pe])
        if spec.integral_constraints:
            x = [Xs[i] * xs[i] + xo[i] for i in range(nx)]
            u = [Us[i] * us[i] for i in range(nu)]
            ic = ca.vertcat(*[c.fun(x, u, pdict) / c.scale for c in spec.integral_constraints])
            self.Fint = ca.Function("integrand", [Xs, Us, P], [ic])
        else:
            self.Fint = None

        # --- decision vector ----------------------------------------------------------
        if symbolic not in ("sx", "mx", "mx-expand"):
            raise ValueError(f"symbolic = {symbolic!r} is not allowed: use 'sx', 'mx' or 'mx-expand'")
        self.symbolic = symbolic
        Sym = ca.SX if symbolic == "sx" else ca.MX
        W = Sym.sym("w", nx * (N + 1) + nu * N + 1)
        if symbolic != "sx":
            P = ca.MX.sym("p", len(names))
            pdict = {n: P[i] for i, n in enumerate(names)}
        self.nw = W.numel()
        Xk = ca.reshape(W[: nx * (N + 1)], nx, N + 1)
        Uk = ca.reshape(W[nx * (N + 1) : nx * (N + 1) + nu * N], nu, N)
        tf_s = W[-1]
        tf = tf_s * spec.tf_scale
        dt = tf / N

        Fmap = self.F.map(N)
        xnext = Fmap(Xk[:, :N], Uk, ca.repmat(dt, 1, N), ca.repmat(P, 1, N))
        g = [ca.vec(xnext - Xk[:, 1:])]
        self._n_gap = nx * N

        def unscale(col):
            return [col[i] * xs[i] + xo[i] for i in range(nx)]

        x0 = unscale(Xk[:, 0])
        xf = unscale(Xk[:, N])
        end = [c.fun(x0, xf, tf, pdict) / c.scale for c in spec.end_constraints]
        if end:
            g.append(ca.vertcat(*end))
        self._n_end = len(end)
        if self.Fpath is not None:
            Uext = ca.horzcat(Uk, Uk[:, N - 1])
            pv = self.Fpath.map(N + 1)(Xk, Uext, ca.repmat(P, 1, N + 1))
            g.append(ca.vec(pv.T))  # grouped by constraint, node-major inside
        self._n_path = len(spec.path_constraints) * (N + 1)
        if self._path_ends:
            pe = self.Fpath_end.map(N)(Xk[:, 1:], Uk, ca.repmat(P, 1, N))
            g.append(ca.vec(pe.T))  # node k+1 with interval k's control, k = 0..N-1
        self._n_path_end = len(self._path_ends) * N
        if self.Fint is not None:
            Uext = ca.horzcat(Uk, Uk[:, N - 1])
            iv = self.Fint.map(N + 1)(Xk, Uext, ca.repmat(P, 1, N + 1))
            wts = np.ones(N + 1)
            wts[0] = wts[-1] = 0.5
            g.append(ca.mtimes(iv, ca.DM(wts)) * dt)  # trapezoid rule over the nodes
        self._n_int = len(spec.integral_constraints)
        # rate limits of named controls (spec.rate_controls): the change
        # between consecutive intervals per interval duration, in scaled control units
        # per tf_scale seconds: (u_{k+1} − u_k) N / tf_s, bounded by ±rate·tf_scale/u_scale
        self._rate_idx = tuple(spec.control_names.index(c)
                               for c in spec.rate_controls)
        if self._rate_idx and N > 1:
            rows = [(Uk[j, 1:] - Uk[j, :-1]).T * (N / tf_s) for j in self._rate_idx]
            g.append(ca.vertcat(*rows))  # grouped by control, interval-major inside
        else:
            self._rate_idx = ()
        G = ca.vertcat(*g)

        J = spec.objective(x0, xf, tf, pdict)
        if self.smoothing > 0 and N > 1:
            dU = Uk[:, 1:] - Uk[:, :-1]
            J = J + self.smoothing * ca.sumsqr(dU)

        nlp = {"x": W, "p": P, "f": J, "g": G}
        opts = dict(IPOPT_DEFAULTS)
        if symbolic == "mx-expand":
            opts["expand"] = True
        opts.update(ipopt_options or {})
        # compiled interval derivatives: IPOPT's constraint Jacobian and Lagrangian
        # Hessian assembled from per-interval C functions (see _compiled_derivatives)
        if compiled is None:
            compiled = codegen.enabled()
        self.compiled = False
        if compiled and symbolic == "sx":
            fns = self._compiled_derivatives(W, P, J, g[1:])
            if fns is not None:
                nlp, opts["jac_g"], opts["hess_lag"] = fns
                self.compiled = True
        self._opts = opts
        self._nlp = nlp
        self._warm_opts = dict(opts)
        self._warm_opts.update(WARM_OPTIONS)
        self._warm_opts.update(warm_ipopt_options or {})
        # IPOPT instances are built on first use: one set up for a cold start, one for
        # a primal-dual warm start. A sweep that warm-starts everything (including cold
        # starts with zero multipliers, see solve(use=...)) builds only the second.
        self._solver = None
        self._warm_solver = None
        self.build_s = time.perf_counter() - t0

    def interval_functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        """The per-interval pieces, in z = (x_k, u_k, t_f) scaled and p:
        ``ivj(z, p) -> (x_{k+1} of the interval map, its Jacobian in z)``,
        ``ivh(z, p, λ) -> upper triangle of the Hessian of λ·x_{k+1} in z`` and
        ``ivf(z, p) -> x_{k+1}``."""
        nx, nu, N = self.nx, self.nu, self.N
        z = ca.SX.sym("z", nx + nu + 1)
        p = ca.SX.sym("p", len(self._pnames))
        lam = ca.SX.sym("lam", nx)
        xf = self.F(z[:nx], z[nx : nx + nu], z[-1] * self.spec.tf_scale / N, p)
        ivj = ca.Function("ivj", [z, p], [xf, ca.jacobian(xf, z)], ["z", "p"], ["xf", "jac"])
        H = ca.triu(ca.hessian(ca.dot(lam, xf), z)[0])
        ivh = ca.Function("ivh", [z, p, lam], [H], ["z", "p", "lam"], ["hess"])
        ivf = ca.Function("ivf", [z, p], [xf], ["z", "p"], ["xf"])
        return ivj, ivh, ivf

    def _compiled_derivatives(self, W, P, J, g_rest):
        """IPOPT's ``jac_g`` and ``hess_lag`` from the compiled interval functions,
        mapped over the intervals; their nonzeros are placed (and the t_f entries
        summed) by one sparse matrix product each, and the derivatives of the other,
        small terms (objective, smoothing, end/path/integral constraints) come from
        interpreted SX. None if the pieces could not be compiled."""
        nx, nu, N, nw = self.nx, self.nu, self.N, self.nw
        ivj, ivh, ivf = self.interval_functions()
        # ivf with its Jacobian (jac_ivf, found by the external): first-order reverse
        # mode through the mapped interval function, for CasADi's multiplier function
        comp = codegen.compile_functions(f"ms{nx}x{nu}n{N}m{self.M}",
                                         [ivj, ivh, ivf, ivf.jacobian()])
        if comp is None:
            return None
        ivj, ivh, ivf, _ = comp
        n_gap = self._n_gap
        Gr = ca.vertcat(*g_rest) if g_rest else ca.SX(0, 1)
        ng = n_gap + Gr.numel()
        zidx = np.array([[k * nx + i for i in range(nx)]
                         + [nx * (N + 1) + k * nu + j for j in range(nu)] + [nw - 1]
                         for k in range(N)])  # (N, nz) positions of z_k in w

        def placement(sp_block, rows_of, sp_rest, nrow):
            """The union sparsity and the 0/1 matrix taking the N blocks' nonzeros
            (block after block) to its nonzeros."""
            br, bc = sp_block.get_triplet()
            br, bc = np.array(br, int), np.array(bc, int)
            R = np.concatenate([rows_of(k, br) for k in range(N)])
            C = np.concatenate([zidx[k, bc] for k in range(N)])
            rr, rc = sp_rest.get_triplet()
            sp = ca.Sparsity.triplet(nrow, nw, np.concatenate([R, rr]).tolist(),
                                     np.concatenate([C, rc]).tolist())
            sr, sc = sp.get_triplet()  # column-major: keys c * nrow + r ascend
            keys = np.array(sc, int) * nrow + np.array(sr, int)
            nzi = np.searchsorted(keys, C * nrow + R)
            A = ca.DM(ca.Sparsity.triplet(sp.nnz(), len(R), nzi.tolist(),
                                          list(range(len(R)))), 1.0)
            return sp, A

        # Jacobian: gap rows F(z_k) - x_{k+1}, then the other constraints
        eye_r = np.arange(n_gap)
        eye_c = nx + eye_r  # x_{k+1} of gap row k*nx + i
        Jr = ca.vertcat(ca.SX(n_gap, nw), ca.jacobian(Gr, W))
        Jr = Jr + ca.SX(ca.Sparsity.triplet(ng, nw, eye_r.tolist(), eye_c.tolist()), -1.0)
        spJ, AJ = placement(ivj.sparsity_out(1), lambda k, r: k * nx + r, Jr.sparsity(), ng)
        jrest = ca.Function("jac_rest", [W, P], [Gr, ca.project(Jr, spJ)])
        # Hessian (upper triangle): the interval blocks, then the rest
        lam_f = ca.SX.sym("lam_f")
        lam_r = ca.SX.sym("lam_r", Gr.numel())
        Hr = ca.triu(ca.hessian(lam_f * J + ca.dot(lam_r, Gr), W)[0])
        spH, AH = placement(ivh.sparsity_out(0), lambda k, r: zidx[k, r], Hr.sparsity(), nw)
        hrest = ca.Function("hess_rest", [W, P, lam_f, lam_r], [ca.project(Hr, spH)])
        # the MX functions IPOPT calls
        Wm, Pm = ca.MX.sym("x", nw), ca.MX.sym("p", P.numel())
        Xm = ca.reshape(Wm[: nx * (N + 1)], nx, N + 1)
        Um = ca.reshape(Wm[nx * (N + 1) : nx * (N + 1) + nu * N], nu, N)
        Zm = ca.vertcat(Xm[:, :N], Um, ca.repmat(Wm[-1], 1, N))
        Prep = ca.repmat(Pm, 1, N)

        def nonzeros(M):
            return ca.sparsity_cast(M, ca.Sparsity.dense(M.nnz(), 1))

        xf_m, jb_m = ivj.map(N)(Zm, Prep)
        g_r, j_r = jrest(Wm, Pm)
        gm = ca.vertcat(ca.vec(xf_m - Xm[:, 1:]), g_r)
        jm = ca.sparsity_cast(ca.densify(ca.mtimes(AJ, nonzeros(jb_m))), spJ) + j_r
        jac_g = ca.Function("nlp_jac_g", [Wm, Pm], [gm, jm], ["x", "p"], ["g", "jac_g_x"])
        lf_m, lg_m = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ng)
        hb_m = ivh.map(N)(Zm, Prep, ca.reshape(lg_m[:n_gap], nx, N))
        hm = ca.sparsity_cast(ca.densify(ca.mtimes(AH, nonzeros(hb_m))), spH) + hrest(Wm, Pm, lf_m,
                                                                           lg_m[n_gap:])
        hess = ca.Function("nlp_hess_l", [Wm, Pm, lf_m, lg_m], [hm],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        # the NLP itself over the compiled interval map (its set-up is cheaper than
        # the SX graph's: no SX functions over all intervals to initialise)
        frest = ca.Function("rest", [W, P], [J, Gr])
        J_m, gr_m = frest(Wm, Pm)
        g_m = ca.vertcat(ca.vec(ivf.map(N)(Zm, Prep) - Xm[:, 1:]), gr_m)
        return {"x": Wm, "p": Pm, "f": J_m, "g": g_m}, jac_g, hess

    @property
    def solver(self):
        """IPOPT set up for a cold start (built on first use)."""
        if self._solver is None:
            t0 = time.perf_counter()
            self._solver = ca.nlpsol("solver", "ipopt", self._nlp, self._opts)
            self.build_s += time.perf_counter() - t0
        return self._solver

    @property
    def warm_solver(self):
        """IPOPT set up for a primal-dual warm start (built on first use)."""
        if self._warm_solver is None:
            t0 = time.perf_counter()
            self._warm_solver = ca.nlpsol("solver_warm", "ipopt", self._nlp, self._warm_opts)
            self.build_s += time.perf_counter() - t0
        return self._warm_solver

    # --- packing ---------------------------------------------------------------------
    def pack(self, X, U, tf) -> np.ndarray:
        """Physical node states (N+1, nx), controls (N, nu) and t_f → scaled w."""
        X = np.asarray(X, float)
        U = np.asarray(U, float)
        Xs = (X - self._xo) / self._xs
        Us = U / self._us
        return np.concatenate([Xs.ravel(), Us.ravel(), [tf / self.spec.tf_scale]])

    def unpack(self, w):
        w = np.asarray(w, float).ravel()
        nx, nu, N = self.nx, self.nu, self.N
        X = w[: nx * (N + 1)].reshape(N + 1, nx) * self._xs + self._xo
        U = w[nx * (N + 1) : nx * (N + 1) + nu * N].reshape(N, nu) * self._us
        return X, U, float(w[-1] * self.spec.tf_scale)

    def _rate_name(self, j: int) -> str:
        """Name of control ``j``'s rate constraint in ``Bounds.path``."""
        return f"rate:{self.spec.control_names[j]}"

    def _bounds(self, b: Bounds):
        N = self.N
        x_lb = np.broadcast_to(np.asarray(b.x_lb, float), (N + 1, self.nx))
        x_ub = np.broadcast_to(np.asarray(b.x_ub, float), (N + 1, self.nx))
        u_lb = np.broadcast_to(np.asarray(b.u_lb, float), (N, self.nu))
        u_ub = np.broadcast_to(np.asarray(b.u_ub, float), (N, self.nu))
        lbw = self.pack(x_lb, u_lb, b.tf[0])
        ubw = self.pack(x_ub, u_ub, b.tf[1])
        # infinite offsets stay infinite after scaling
        lbg = [np.zeros(self._n_gap)]
        ubg = [np.zeros(self._n_gap)]
        unknown = set(b.end) - {c.name for c in self.spec.end_constraints}
        unknown |= set(b.path) - {c.name for c in self.spec.path_constraints} - {
            self._rate_name(j) for j in self._rate_idx}
        unknown |= set(b.integral) - {c.name for c in self.spec.integral_constraints}
        if unknown:
            raise KeyError(f"bounds given for unknown constraints {sorted(unknown)}")
        for c in self.spec.end_constraints:
            lo, hi = b.end.get(c.name, (-np.inf, np.inf))
            lbg.append([lo / c.scale])
            ubg.append([hi / c.scale])
        for c in self.spec.path_constraints:
            lo, hi = b.path.get(c.name, (-np.inf, np.inf))
            lbg.append(np.full(N + 1, lo / c.scale))
            ubg.append(np.full(N + 1, hi / c.scale))
        for c in self._path_ends:
            lo, hi = b.path.get(c.name, (-np.inf, np.inf))
            lbg.append(np.full(N, lo / c.scale))
            ubg.append(np.full(N, hi / c.scale))
        for c in self.spec.integral_constraints:
            lo, hi = b.integral.get(c.name, (-np.inf, np.inf))
            lbg.append([lo / c.scale])
            ubg.append([hi / c.scale])
        rate_scale = self.spec.tf_scale / self._us
        for j in self._rate_idx:  # physical rate bounds → scaled (see __init__)
            lo, hi = b.path.get(self._rate_name(j), (-np.inf, np.inf))
            lbg.append(np.full(N - 1, lo * rate_scale[j]))
            ubg.append(np.full(N - 1, hi * rate_scale[j]))
        return lbw, ubw, np.concatenate(lbg), np.concatenate(ubg)

    def solve(
        self,
        bounds: Bounds,
        guess_w: np.ndarray,
        params: dict | None = None,
        lam_x: np.ndarray | None = None,
        lam_g: np.ndarray | None = None,
        use: str = "auto",
    ) -> RawResult:
        """Solve from a scaled initial point.

        ``use``: "auto" takes the warm-start IPOPT set-up when multipliers are given and
        the cold one otherwise; "warm" always takes the warm set-up (zero multipliers if
        none are given: measured 19-22 vs 14-23 iterations from a simulated guess on
        case-1 points, and it saves building the second IPOPT instance); "cold" the cold.
        """
        if use not in ("auto", "warm", "cold"):
            raise ValueError(f"use = {use!r} is not allowed: 'auto', 'warm' or 'cold'")
        lbw, ubw, lbg, ubg = self._bounds(bounds)
        p = self.spec.param_vector(params)
        w0 = np.clip(np.asarray(guess_w, float), lbw, ubw)
        args = {"x0": w0, "lbx": lbw, "ubx": ubw, "lbg": lbg, "ubg": ubg, "p": p}
        if use == "warm" and (lam_x is None or lam_g is None):
            lam_x, lam_g = np.zeros(self.nw), np.zeros(len(lbg))
        if use == "cold":
            lam_x = lam_g = None
        warm = lam_x is not None and lam_g is not None
        solver = self.warm_solver if warm else self.solver
        if warm:
            args["lam_x0"] = lam_x
            args["lam_g0"] = lam_g
        t0 = time.perf_counter()
        sol = solver(**args)
        solve_s = time.perf_counter() - t0
        st = solver.stats()
        w = np.asarray(sol["x"]).ravel()
        gv = np.asarray(sol["g"]).ravel()
        X, U, tf = self.unpack(w)
        end_values = {}
        off = self._n_gap
        for c in self.spec.end_constraints:
            end_values[c.name] = float(gv[off]) * c.scale
            off += 1
        path_values = {}
        for c in self.spec.path_constraints:
            path_values[c.name] = gv[off : off + self.N + 1] * c.scale
            off += self.N + 1
        for c in self._path_ends:   # the interval-end values, nodes 1..N
            path_values[c.name + "@end"] = gv[off : off + self.N] * c.scale
            off += self.N
        for c in self.spec.integral_constraints:
            end_values[c.name] = float(gv[off]) * c.scale
            off += 1
        for j in self._rate_idx:  # rates between consecutive intervals [unit/s], N−1
            path_values[self._rate_name(j)] = (gv[off : off + self.N - 1] * self._us[j]
                                               / self.spec.tf_scale)
            off += self.N - 1
        return RawResult(
            X=X,
            U=U,
            tf=tf,
            objective=float(sol["f"]),
            success=bool(st.get("success", False)),
            status=str(st.get("return_status", "unknown")),
            iterations=int(st.get("iter_count", -1)),
            solve_s=solve_s,
            w=w,
            lam_x=np.asarray(sol["lam_x"]).ravel(),
            lam_g=np.asarray(sol["lam_g"]).ravel(),
            max_gap=float(np.max(np.abs(gv[: self._n_gap]))) if self._n_gap else 0.0,
            end_values=end_values,
            path_values=path_values,
        )
