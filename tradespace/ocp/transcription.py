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
- Design variables (``spec.design``, control co-design): named parameters that are
  decision variables instead, static over the trajectory, appended to w after t_f
  (scaled by ``spec.design_scale``) with bounds given at solve time
  (``Bounds.design``; unbounded names are held at their parameter value). They enter
  every interval like t_f does: z_k = (x_k, u_k, t_f, d).
- Closure constraints (``spec.closure_constraints``): equalities c(∫…, p) = 0 of the
  integrals and the parameters (the sized-mass closure m = sizing(design, ∫q̇ dt)).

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
from typing import NamedTuple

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
    design: dict = field(default_factory=dict)  # design variables (spec.design), physical
    note: str = ""  # what the solver did besides the plain solve (e.g. a fallback)


class _Decision(NamedTuple):
    """The NLP's decision vector with its views, and its parameters."""

    W: object  # the decision vector w
    P: object  # the parameter vector
    pdict: dict  # parameters by name, the design variables in place of theirs
    Peff: object  # the parameter vector with the design variables in place
    Xk: object  # (nx, N+1) scaled node states
    Uk: object  # (nu, N) scaled interval controls
    tf_s: object  # t_f / tf_scale
    tf: object  # t_f [s]
    dt: object  # t_f / N [s]
    x0: list  # physical entry state
    xf: list  # physical final state


class _MXIntervals(NamedTuple):
    """MX arguments of IPOPT's functions and the interval views of them."""

    W: object  # decision vector
    P: object  # parameters
    X: object  # (nx, N+1) scaled node states
    Z: object  # (nz, N) interval arguments z_k
    Prep: object  # parameters repeated over the N intervals


def _nonzeros(M):
    """The nonzeros of M as a dense column (no copy)."""
    return ca.sparsity_cast(M, ca.Sparsity.dense(M.nnz(), 1))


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
        if symbolic not in ("sx", "mx", "mx-expand"):
            raise ValueError(f"symbolic = {symbolic!r} is not allowed: use 'sx', 'mx' or 'mx-expand'")
        self.spec = spec
        self.N = int(n_intervals)
        self.M = int(substeps)
        self.smoothing = float(smoothing)
        self.symbolic = symbolic
        self.nx, self.nu = spec.nx, spec.nu
        self._xs = np.asarray(spec.state_scale, float)
        self._xo = np.asarray(spec.state_offset, float)
        self._us = np.asarray(spec.control_scale, float)
        self._pnames = list(spec.params)
        unknown = set(spec.design) - set(self._pnames)
        if unknown:
            raise ValueError(f"design variables {sorted(unknown)} are not NLP parameters "
                             f"of the spec (known: {self._pnames})")
        self.design = tuple(spec.design)
        self._ds = np.asarray(spec.design_scale, float).reshape(-1)
        if len(self._ds) != len(self.design):
            raise ValueError("spec.design_scale needs one scale per design variable")
        #: index of t_f / tf_scale in w; the design variables follow it
        self.itf = self.nx * (self.N + 1) + self.nu * self.N
        P, pdict = self._add_interval_functions()
        d = self._add_variables(P, pdict)
        g = self._add_constraints(d)
        J = self._add_objective(d)
        self._set_up_nlp(d, J, g, ipopt_options, warm_ipopt_options, compiled)
        self.build_s = time.perf_counter() - t0

    # --- construction phases ---------------------------------------------------------
    def _add_interval_functions(self):
        """The SX functions of one interval and one node, scaled states and controls in:
        ``F`` (``substeps`` RK4 steps of the scaled dynamics over a duration dt),
        ``Fpath`` and ``Fpath_end`` (path constraints, scaled), ``Fint`` (integrands).
        Returns the SX parameter vector and its dict by name (an SX NLP shares them)."""
        spec, nx, nu = self.spec, self.nx, self.nu
        Xs = ca.SX.sym("x", nx)
        Us = ca.SX.sym("u", nu)
        DT = ca.SX.sym("dt")  # physical interval duration [s]
        P = ca.SX.sym("p", len(self._pnames))
        pdict = {n: P[i] for i, n in enumerate(self._pnames)}
        self.F = ca.Function("F", [Xs, Us, DT, P], [self._rk4(Xs, Us, DT, pdict)],
                             ["x", "u", "dt", "p"], ["xf"])
        self.Fpath = self._node_function("path", spec.path_constraints, Xs, Us, P, pdict)
        # control-dependent path constraints also at each interval's end node
        self._path_ends = tuple(c for c in spec.path_constraints if c.both_ends)
        self.Fpath_end = self._node_function("path_end", self._path_ends, Xs, Us, P, pdict)
        self.Fint = self._node_function("integrand", spec.integral_constraints, Xs, Us, P,
                                        pdict)
        return P, pdict

    def _rk4(self, Xs, Us, DT, pdict):
        """The scaled state after ``substeps`` classical RK4 steps over DT, the
        aerodynamic precompute evaluated once for the interval's controls."""
        spec, nx, xs, xo, us = self.spec, self.nx, self._xs, self._xo, self._us
        u_phys = [Us[i] * us[i] for i in range(self.nu)]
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
        return z

    def _node_function(self, name, constraints, Xs, Us, P, pdict) -> ca.Function | None:
        """The constraints at a node, physical units in, divided by their scales out
        (None without constraints)."""
        if not constraints:
            return None
        x = [Xs[i] * self._xs[i] + self._xo[i] for i in range(self.nx)]
        u = [Us[i] * self._us[i] for i in range(self.nu)]
        return ca.Function(name, [Xs, Us, P],
                           [ca.vertcat(*[c.fun(x, u, pdict) / c.scale for c in constraints])])

    def _add_variables(self, P, pdict) -> _Decision:
        """The decision vector w = (scaled node states, scaled controls, t_f / tf_scale)
        and its views; the parameters are the SX ones for an SX NLP, new MX otherwise."""
        nx, nu, N = self.nx, self.nu, self.N
        Sym = ca.SX if self.symbolic == "sx" else ca.MX
        W = Sym.sym("w", self.itf + 1 + len(self.design))
        if self.symbolic != "sx":
            P = ca.MX.sym("p", len(self._pnames))
        self.nw = W.numel()
        Xk = ca.reshape(W[: nx * (N + 1)], nx, N + 1)
        Uk = ca.reshape(W[nx * (N + 1) : self.itf], nu, N)
        tf_s = W[self.itf]
        tf = tf_s * self.spec.tf_scale
        Peff = self._with_design(P, W[self.itf + 1 :])
        pdict = {n: Peff[i] for i, n in enumerate(self._pnames)}

        def unscale(col):
            return [col[i] * self._xs[i] + self._xo[i] for i in range(nx)]

        return _Decision(W, P, pdict, Peff, Xk, Uk, tf_s, tf, tf / N, unscale(Xk[:, 0]),
                         unscale(Xk[:, N]))

    def _with_design(self, P, D_s):
        """The parameter vector P with the design variables (scaled ``D_s``, physical
        ``D_s · design_scale``) in place of their parameters (P itself without any)."""
        if not self.design:
            return P
        entries = [P[i] for i in range(P.numel())]
        for j, name in enumerate(self.design):
            entries[self._pnames.index(name)] = D_s[j] * self._ds[j]
        return ca.vertcat(*entries)

    def _add_constraints(self, d: _Decision) -> list:
        """The constraint blocks, in the order of g: shooting gaps, end constraints,
        path constraints (grouped by constraint, node-major inside), their interval-end
        values, integrals (trapezoid rule over the nodes), rates between intervals."""
        N, nx = self.N, self.nx
        xnext = self.F.map(N)(d.Xk[:, :N], d.Uk, ca.repmat(d.dt, 1, N), ca.repmat(d.Peff, 1, N))
        g = [ca.vec(xnext - d.Xk[:, 1:])]
        self._n_gap = nx * N
        end = [c.fun(d.x0, d.xf, d.tf, d.pdict) / c.scale for c in self.spec.end_constraints]
        if end:
            g.append(ca.vertcat(*end))
        self._n_end = len(end)
        g += self._path_blocks(d)
        ints = None
        if self.Fint is not None:
            Uext = ca.horzcat(d.Uk, d.Uk[:, N - 1])
            iv = self.Fint.map(N + 1)(d.Xk, Uext, ca.repmat(d.Peff, 1, N + 1))
            wts = np.ones(N + 1)
            wts[0] = wts[-1] = 0.5
            ints = ca.mtimes(iv, ca.DM(wts)) * d.dt  # trapezoid rule over the nodes
            g.append(ints)
        self._n_int = len(self.spec.integral_constraints)
        g += self._rate_blocks(d)
        g += self._closure_blocks(d, ints)
        return g

    def _closure_blocks(self, d: _Decision, ints) -> list:
        """The closure equalities c(integrals, p) / scale = 0, the integrals by name in
        physical units (after every other block, so their offsets are today's)."""
        cons = self.spec.closure_constraints
        if not cons:
            return []
        named = {c.name: ints[i] * c.scale
                 for i, c in enumerate(self.spec.integral_constraints)}
        return [ca.vertcat(*[c.fun(named, d.pdict) / c.scale for c in cons])]

    def _path_blocks(self, d: _Decision) -> list:
        """Path constraints at the N+1 nodes (node N with the last interval's control),
        and the control-dependent ones at nodes k+1 with interval k's control."""
        N, out = self.N, []
        if self.Fpath is not None:
            Uext = ca.horzcat(d.Uk, d.Uk[:, N - 1])
            pv = self.Fpath.map(N + 1)(d.Xk, Uext, ca.repmat(d.Peff, 1, N + 1))
            out.append(ca.vec(pv.T))  # grouped by constraint, node-major inside
        self._n_path = len(self.spec.path_constraints) * (N + 1)
        if self._path_ends:
            pe = self.Fpath_end.map(N)(d.Xk[:, 1:], d.Uk, ca.repmat(d.Peff, 1, N))
            out.append(ca.vec(pe.T))  # node k+1 with interval k's control, k = 0..N-1
        self._n_path_end = len(self._path_ends) * N
        return out

    def _rate_blocks(self, d: _Decision) -> list:
        """Rate limits of named controls (spec.rate_controls): the change between
        consecutive intervals per interval duration, in scaled control units per
        tf_scale seconds, (u_{k+1} − u_k) N / tf_s, bounded by ±rate·tf_scale/u_scale;
        grouped by control, interval-major inside."""
        N = self.N
        self._rate_idx = tuple(self.spec.control_names.index(c)
                               for c in self.spec.rate_controls)
        if not (self._rate_idx and N > 1):
            self._rate_idx = ()
            return []
        rows = [(d.Uk[j, 1:] - d.Uk[j, :-1]).T * (N / d.tf_s) for j in self._rate_idx]
        return [ca.vertcat(*rows)]

    def _add_objective(self, d: _Decision):
        """The spec's objective plus the control smoothing ε Σ_k |Δu_k / u_scale|²."""
        J = self.spec.objective(d.x0, d.xf, d.tf, d.pdict)
        if self.smoothing > 0 and self.N > 1:
            dU = d.Uk[:, 1:] - d.Uk[:, :-1]
            J = J + self.smoothing * ca.sumsqr(dU)
        return J

    def _set_up_nlp(self, d: _Decision, J, g: list, ipopt_options, warm_ipopt_options,
                    compiled) -> None:
        """The NLP and the options of its two IPOPT set-ups (cold and primal-dual warm),
        with the compiled interval derivatives when they are on and can be compiled."""
        nlp = {"x": d.W, "p": d.P, "f": J, "g": ca.vertcat(*g)}
        #: number of NLP constraints (the length of IPOPT's ``lam_g``)
        self.ng = nlp["g"].numel()
        opts = dict(IPOPT_DEFAULTS)
        if self.symbolic == "mx-expand":
            opts["expand"] = True
        opts.update(ipopt_options or {})
        # compiled interval derivatives: IPOPT's constraint Jacobian and Lagrangian
        # Hessian assembled from per-interval C functions (see _compiled_derivatives)
        if compiled is None:
            compiled = codegen.enabled()
        self.compiled = False
        if compiled and self.symbolic == "sx":
            fns = self._compiled_derivatives(d.W, d.P, J, g[1:])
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

    def interval_functions(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        """The per-interval pieces, in z = (x_k, u_k, t_f, d) scaled and p (whose design
        entries z's d replaces):
        ``ivj(z, p) -> (x_{k+1} of the interval map, its Jacobian in z)``,
        ``ivh(z, p, λ) -> upper triangle of the Hessian of λ·x_{k+1} in z`` and
        ``ivf(z, p) -> x_{k+1}``."""
        nx, nu, N = self.nx, self.nu, self.N
        z = ca.SX.sym("z", nx + nu + 1 + len(self.design))
        p = ca.SX.sym("p", len(self._pnames))
        lam = ca.SX.sym("lam", nx)
        xf = self.F(z[:nx], z[nx : nx + nu], z[nx + nu] * self.spec.tf_scale / N,
                    self._with_design(p, z[nx + nu + 1 :]))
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
        nx, nu, N = self.nx, self.nu, self.N
        ivj, ivh, ivf = self.interval_functions()
        # ivf with its Jacobian (jac_ivf, found by the external): first-order reverse
        # mode through the mapped interval function, for CasADi's multiplier function
        tag = f"d{len(self.design)}" if self.design else ""
        comp = codegen.compile_functions(f"ms{nx}x{nu}n{N}m{self.M}{tag}",
                                         [ivj, ivh, ivf, ivf.jacobian()])
        if comp is None:
            return None
        ivj, ivh, ivf, _ = comp
        Gr = ca.vertcat(*g_rest) if g_rest else ca.SX(0, 1)
        zidx = np.array([[k * nx + i for i in range(nx)]
                         + [nx * (N + 1) + k * nu + j for j in range(nu)]
                         + list(range(self.itf, self.nw))
                         for k in range(N)])  # (N, nz) positions of z_k in w
        jac_rest = self._jacobian_rest(W, P, Gr, ivj, zidx)
        hess_rest = self._hessian_rest(W, P, J, Gr, ivh, zidx)
        m = self._mx_intervals(P.numel())
        jac_g = self._mx_jac_g(m, ivj, *jac_rest)
        hess = self._mx_hess_lag(m, ivh, *hess_rest, Gr.numel())
        # the NLP itself over the compiled interval map (its set-up is cheaper than
        # the SX graph's: no SX functions over all intervals to initialise)
        frest = ca.Function("rest", [W, P], [J, Gr])
        J_m, gr_m = frest(m.W, m.P)
        g_m = ca.vertcat(ca.vec(ivf.map(N)(m.Z, m.Prep) - m.X[:, 1:]), gr_m)
        return {"x": m.W, "p": m.P, "f": J_m, "g": g_m}, jac_g, hess

    def _placement(self, sp_block, rows_of, sp_rest, nrow: int, zidx):
        """The union sparsity of the N interval blocks (block k's nonzero (r, c) at row
        ``rows_of(k, r)``, column ``zidx[k, c]``) and ``sp_rest``, and the 0/1 matrix
        taking the blocks' nonzeros (block after block) to the union's nonzeros."""
        N, nw = self.N, self.nw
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

    def _jacobian_rest(self, W, P, Gr, ivj, zidx):
        """(SX function of the other constraints and their Jacobian, the Jacobian's
        sparsity, the placement of the interval blocks): the gap rows are
        F(z_k) − x_{k+1}, their −x_{k+1} part is here, F's part comes from ``ivj``."""
        nx, n_gap, nw = self.nx, self._n_gap, self.nw
        ng = n_gap + Gr.numel()
        eye_r = np.arange(n_gap)
        eye_c = nx + eye_r  # x_{k+1} of gap row k*nx + i
        Jr = ca.vertcat(ca.SX(n_gap, nw), ca.jacobian(Gr, W))
        Jr = Jr + ca.SX(ca.Sparsity.triplet(ng, nw, eye_r.tolist(), eye_c.tolist()), -1.0)
        spJ, AJ = self._placement(ivj.sparsity_out(1), lambda k, r: k * nx + r,
                                  Jr.sparsity(), ng, zidx)
        return ca.Function("jac_rest", [W, P], [Gr, ca.project(Jr, spJ)]), spJ, AJ

    def _hessian_rest(self, W, P, J, Gr, ivh, zidx):
        """(SX function of the upper triangle of the Lagrangian Hessian of the objective
        and the other constraints, the Hessian's sparsity, the placement of the
        interval blocks of ``ivh``)."""
        lam_f = ca.SX.sym("lam_f")
        lam_r = ca.SX.sym("lam_r", Gr.numel())
        Hr = ca.triu(ca.hessian(lam_f * J + ca.dot(lam_r, Gr), W)[0])
        spH, AH = self._placement(ivh.sparsity_out(0), lambda k, r: zidx[k, r],
                                  Hr.sparsity(), self.nw, zidx)
        return ca.Function("hess_rest", [W, P, lam_f, lam_r], [ca.project(Hr, spH)]), spH, AH

    def _mx_intervals(self, n_params: int) -> _MXIntervals:
        """The MX decision vector and parameters IPOPT's functions take, with the node
        states and the N interval arguments z_k = (x_k, u_k, t_f / tf_scale, d)."""
        nx, nu, N = self.nx, self.nu, self.N
        Wm, Pm = ca.MX.sym("x", self.nw), ca.MX.sym("p", n_params)
        Xm = ca.reshape(Wm[: nx * (N + 1)], nx, N + 1)
        Um = ca.reshape(Wm[nx * (N + 1) : self.itf], nu, N)
        Zm = ca.vertcat(Xm[:, :N], Um, ca.repmat(Wm[self.itf :], 1, N))
        return _MXIntervals(Wm, Pm, Xm, Zm, ca.repmat(Pm, 1, N))

    def _mx_jac_g(self, m: _MXIntervals, ivj, jrest, spJ, AJ) -> ca.Function:
        """IPOPT's constraints and their Jacobian: the mapped compiled ``ivj`` blocks
        placed by ``AJ``, plus the rest."""
        xf_m, jb_m = ivj.map(self.N)(m.Z, m.Prep)
        g_r, j_r = jrest(m.W, m.P)
        gm = ca.vertcat(ca.vec(xf_m - m.X[:, 1:]), g_r)
        jm = ca.sparsity_cast(ca.densify(ca.mtimes(AJ, _nonzeros(jb_m))), spJ) + j_r
        return ca.Function("nlp_jac_g", [m.W, m.P], [gm, jm], ["x", "p"], ["g", "jac_g_x"])

    def _mx_hess_lag(self, m: _MXIntervals, ivh, hrest, spH, AH, n_rest: int) -> ca.Function:
        """IPOPT's Lagrangian Hessian (upper triangle): the mapped compiled ``ivh``
        blocks with the gap multipliers, placed by ``AH``, plus the rest."""
        n_gap = self._n_gap
        lf_m, lg_m = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_gap + n_rest)
        hb_m = ivh.map(self.N)(m.Z, m.Prep, ca.reshape(lg_m[:n_gap], self.nx, self.N))
        hm = (ca.sparsity_cast(ca.densify(ca.mtimes(AH, _nonzeros(hb_m))), spH)
              + hrest(m.W, m.P, lf_m, lg_m[n_gap:]))
        return ca.Function("nlp_hess_l", [m.W, m.P, lf_m, lg_m], [hm],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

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
    def pack(self, X, U, tf, design: dict | None = None) -> np.ndarray:
        """Physical node states (N+1, nx), controls (N, nu), t_f and the design variables
        (by name; a missing one NaN, which :meth:`solve` fills with its parameter
        value) → scaled w."""
        X = np.asarray(X, float)
        U = np.asarray(U, float)
        Xs = (X - self._xo) / self._xs
        Us = U / self._us
        d = [float((design or {}).get(n, np.nan)) / s for n, s in zip(self.design, self._ds, strict=True)]
        return np.concatenate([Xs.ravel(), Us.ravel(), [tf / self.spec.tf_scale], d])

    def unpack(self, w):
        """Scaled w → (node states, controls, t_f) in physical units."""
        w = np.asarray(w, float).ravel()
        nx, nu, N = self.nx, self.nu, self.N
        X = w[: nx * (N + 1)].reshape(N + 1, nx) * self._xs + self._xo
        U = w[nx * (N + 1) : self.itf].reshape(N, nu) * self._us
        return X, U, float(w[self.itf] * self.spec.tf_scale)

    def unpack_design(self, w) -> dict:
        """The design variables of scaled w by name, physical units."""
        w = np.asarray(w, float).ravel()
        return {n: float(w[self.itf + 1 + j] * s) for j, (n, s) in
                enumerate(zip(self.design, self._ds, strict=True))}

    def _design_box(self, b: Bounds, p: list, lbw, ubw, w0) -> None:
        """The design entries of lbw, ubw and w0 (in place): bounds from ``b.design``
        (a name not bounded there is held at its parameter value), a NaN start at the
        parameter value."""
        unknown = set(b.design) - set(self.design)
        if unknown:
            raise KeyError(f"design bounds given for {sorted(unknown)}, which are not design "
                           f"variables of this NLP ({list(self.design)})")
        for j, (name, s) in enumerate(zip(self.design, self._ds, strict=True)):
            i, v = self.itf + 1 + j, p[self._pnames.index(name)]
            lo, hi = b.design.get(name, (v, v))
            lbw[i], ubw[i] = lo / s, hi / s
            if not np.isfinite(w0[i]):
                w0[i] = v / s

    def _rate_name(self, j: int) -> str:
        """Name of control ``j``'s rate constraint in ``Bounds.path``."""
        return f"rate:{self.spec.control_names[j]}"

    def _bounds(self, b: Bounds):
        N = self.N
        x_lb = np.broadcast_to(np.asarray(b.x_lb, float), (N + 1, self.nx))
        x_ub = np.broadcast_to(np.asarray(b.x_ub, float), (N + 1, self.nx))
        u_lb = np.broadcast_to(np.asarray(b.u_lb, float), (N, self.nu))
        u_ub = np.broadcast_to(np.asarray(b.u_ub, float), (N, self.nu))
        lbw = self.pack(x_lb, u_lb, b.tf[0])  # design entries: _design_box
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
        n_closure = len(self.spec.closure_constraints)  # equalities
        lbg.append(np.zeros(n_closure))
        ubg.append(np.zeros(n_closure))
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
        w0 = np.array(guess_w, float)
        self._design_box(bounds, p, lbw, ubw, w0)
        w0 = np.clip(w0, lbw, ubw)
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
        return self._raw_result(sol, solver.stats(), solve_s)

    def _raw_result(self, sol: dict, st: dict, solve_s: float) -> RawResult:
        """The RawResult of IPOPT's answer ``sol`` with its stats ``st``."""
        w = np.asarray(sol["x"]).ravel()
        gv = np.asarray(sol["g"]).ravel()
        X, U, tf = self.unpack(w)
        end_values, path_values = self._constraint_values(gv)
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
            design=self.unpack_design(w),
        )

    def _constraint_values(self, gv: np.ndarray) -> tuple[dict, dict]:
        """(end values, path values) in physical units from the constraint vector g:
        end constraints and integrals by name; path constraints at the N+1 nodes, their
        interval-end values (nodes 1..N) as ``name@end``, rates between consecutive
        intervals [unit/s] (N−1)."""
        N, off = self.N, self._n_gap
        end_values, path_values = {}, {}
        for c in self.spec.end_constraints:
            end_values[c.name] = float(gv[off]) * c.scale
            off += 1
        for c in self.spec.path_constraints:
            path_values[c.name] = gv[off : off + N + 1] * c.scale
            off += N + 1
        for c in self._path_ends:
            path_values[c.name + "@end"] = gv[off : off + N] * c.scale
            off += N
        for c in self.spec.integral_constraints:
            end_values[c.name] = float(gv[off]) * c.scale
            off += 1
        for j in self._rate_idx:
            path_values[self._rate_name(j)] = (gv[off : off + N - 1] * self._us[j]
                                               / self.spec.tf_scale)
            off += N - 1
        for c in self.spec.closure_constraints:
            end_values[c.name] = float(gv[off]) * c.scale
            off += 1
        return end_values, path_values
