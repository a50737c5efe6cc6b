"""The multiple-shooting NLP in stage-wise form, solved by FATROP.

FATROP (a structure-exploiting interior-point solver, through CasADi's ``fatrop``
plugin with ``structure_detection="auto"``) needs the NLP ordered stage by stage,
(y_0, u_0, y_1, u_1, …, y_N), each stage's constraints after its variables, the
stages coupled only by gaps y_{k+1} = Φ(y_k, u_k), and no variable shared by all
stages. :class:`StagewiseShooting` builds that form of exactly the NLP of
:class:`~tradespace.ocp.transcription.MultipleShooting` (same interval map, path,
integral, rate and closure functions) by augmenting the node state x_k:

- ``c_k = (t_f / tf_scale, d)``: t_f and the design variables, one copy per stage
  (c_{k+1} = c_k), bounded at stage 0 only;
- ``a_k``: the entry-state components the objective or the end constraints depend
  on (a_1 = x_0[sel], a_{k+1} = a_k), so those terms are stage-N terms;
- ``I_k``: the trapezoid integrals as accumulated states (I_1 = ½ dt f(x_0, u_0),
  I_{k+1} = I_k + dt f(x_k, u_k)); the value at the end is I_N + ½ dt f(x_N, u_{N−1});
- ``up_k = u_{k−1}``: the previous control, for the rate limits, the smoothing term,
  the interval-end path constraints and the last node's path constraints.

Stage 0 carries (x_0, c_0) only. Every constraint of the public NLP is one row of the
stage-wise NLP with the same value at a feasible point, so the two NLPs have the same
solutions; :meth:`StagewiseShooting.solve` maps the public decision vector and
multipliers (the layout of ``MultipleShooting``, so callers and warm starts are
unchanged) to the stage-wise ones and back. The multipliers of the augmented gaps are
not part of the public layout: they are recovered from the stationarity conditions
of the augmented states (a square, block-triangular linear system).

A FATROP solve that fails (or raises) is repeated by IPOPT on the public NLP from the
same start; the result says so (``RawResult.note``).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import casadi as ca
import numpy as np
from scipy.sparse.linalg import spsolve

from ..model import reference as REF
from .spec import Bounds
from .transcription import MultipleShooting, RawResult

#: the NLP solvers a built NLP can be solved by (``SolveOptions.nlp_solver``)
NLP_SOLVERS = ("ipopt", "fatrop")

FATROP_DEFAULTS = {
    "fatrop.tol": 1e-8,
    "fatrop.max_iter": REF.MAX_ITER,
    "fatrop.print_level": 0,
    "print_time": False,
    "structure_detection": "auto",
    "show_eval_warnings": False,
}

#: FATROP's options of a primal-dual warm start (as IPOPT's: a small barrier, the
#: start pushed little into the interior)
FATROP_WARM = {"fatrop.mu_init": 1e-5, "fatrop.bound_push": 1e-6, "fatrop.bound_frac": 1e-6}

#: IPOPT options with a FATROP counterpart (FATROP has no wall-time limit)
_IPOPT_TO_FATROP = {"ipopt.max_iter": "fatrop.max_iter", "ipopt.tol": "fatrop.tol",
                    "ipopt.mu_init": "fatrop.mu_init"}


class _Layout(NamedTuple):
    """Sizes and slices of the augmented stage state y = (x, a, c, I, up)."""

    nx: int
    na: int
    nc: int
    ni: int
    nu: int

    @property
    def ny(self) -> int:
        return self.nx + self.na + self.nc + self.ni + self.nu

    def part(self, y, name: str):
        """The ``name`` part ("x", "a", "c", "i" or "up") of a stage-k ≥ 1 state y."""
        sizes = {"x": self.nx, "a": self.na, "c": self.nc, "i": self.ni, "up": self.nu}
        off = 0
        for n, s in sizes.items():
            if n == name:
                return y[off : off + s]
            off += s
        raise KeyError(name)


def fatrop_solver_options(ipopt_options: dict | None = None,
                          fatrop_options: dict | None = None) -> dict:
    """FATROP's options: the defaults, the IPOPT limits that have a FATROP
    counterpart, then ``fatrop_options``."""
    opts = dict(FATROP_DEFAULTS)
    for k, v in (ipopt_options or {}).items():
        if k in _IPOPT_TO_FATROP:
            opts[_IPOPT_TO_FATROP[k]] = v
    opts.update(fatrop_options or {})
    return opts


class StagewiseShooting(MultipleShooting):
    """A :class:`MultipleShooting` NLP that is solved by FATROP in stage-wise form,
    IPOPT (the public NLP) being the fallback. ``fatrop_error`` (public) is the reason
    the stage-wise NLP could not be built (None when it was): every solve is then
    IPOPT's. ``last_fatrop`` (public) is the stage-wise solution of the last FATROP
    solve (``x``, ``lam_x``, ``lam_g`` as FATROP returned them, and FATROP's ``stats``)."""

    def __init__(self, spec, n_intervals: int = 50, substeps: int = 1,
                 smoothing: float = 1e-6, ipopt_options: dict | None = None,
                 warm_ipopt_options: dict | None = None, symbolic: str = "sx",
                 compiled: bool | None = None, fatrop_options: dict | None = None):
        super().__init__(spec, n_intervals, substeps, smoothing, ipopt_options,
                         warm_ipopt_options, symbolic, compiled)
        t0 = time.perf_counter()
        self._fatrop_opts = fatrop_solver_options(ipopt_options, fatrop_options)
        self._fatrop = {}  # FATROP instances: see _fatrop_solver
        self.last_fatrop = None
        self.fatrop_error = None
        try:
            self._build_stagewise()
        except Exception as exc:  # a spec whose stage-wise form cannot be built
            self.fatrop_error = f"stage-wise NLP not built: {exc}"
        self.build_s += time.perf_counter() - t0

    # --- the stage functions -------------------------------------------------------
    def _entry_dependence(self) -> list:
        """Indices of the entry-state components the objective or the end constraints
        depend on (carried to stage N as the states a_k)."""
        x0 = ca.SX.sym("x0", self.nx)
        xf = ca.SX.sym("xf", self.nx)
        tf = ca.SX.sym("tf")
        P = ca.SX.sym("p", len(self._pnames))
        pd = {n: P[i] for i, n in enumerate(self._pnames)}
        phys0 = [x0[i] for i in range(self.nx)]
        physf = [xf[i] for i in range(self.nx)]
        e = [self.spec.objective(phys0, physf, tf, pd)]
        e += [c.fun(phys0, physf, tf, pd) for c in self.spec.end_constraints]
        jac = ca.jacobian(ca.vertcat(*e), x0)
        return sorted({int(c) for c in jac.sparsity().get_triplet()[1]})

    def _phys(self, xs, sel=None):
        """Physical state components of scaled ones (all, or the ``sel`` components;
        the others 0, which the expressions using them do not depend on)."""
        sel = range(self.nx) if sel is None else sel
        out = [0.0] * self.nx
        for j, i in enumerate(sel):
            out[i] = xs[j] * self._xs[i] + self._xo[i]
        return out

    def _step_functions(self, L: _Layout):
        """(Φ_0, Φ): the next augmented state from stage 0's (x_0, c_0) and u_0, and
        from a stage k ≥ 1 state y_k and u_k."""
        N = self.N
        P = ca.SX.sym("p", len(self._pnames))
        u = ca.SX.sym("u", L.nu)

        def nxt(x, c, a_next, i_prev, w):
            dt = c[0] * self.spec.tf_scale / N
            peff = self._with_design(P, c[1:])
            parts = [self.F(x, u, dt, peff), a_next, c]
            if L.ni:
                parts.append(i_prev + w * dt * self.Fint(x, u, peff))
            return ca.vertcat(*parts, u)

        y0 = ca.SX.sym("y0", L.nx + L.nc)
        x0, c0 = y0[: L.nx], y0[L.nx :]
        step0 = ca.Function("step0", [y0, u, P],
                            [nxt(x0, c0, x0[self._sel], ca.SX.zeros(L.ni), 0.5)])
        y = ca.SX.sym("y", L.ny)
        step = ca.Function("step", [y, u, P], [nxt(L.part(y, "x"), L.part(y, "c"),
                                                   L.part(y, "a"), L.part(y, "i"), 1.0)])
        return step0, step

    def _stage_rows(self, L: _Layout, y, u, P, k: int):
        """The constraints of stage k as (block name, rows) pairs, in row order: path
        constraints at node k, their interval-end values, the rates (k ≥ 1), and at
        stage N the end constraints, integrals and closures."""
        N = self.N
        x = y[: L.nx]
        c = y[L.nx : L.nx + L.nc] if k == 0 else L.part(y, "c")
        peff = self._with_design(P, c[1:])
        ucur = L.part(y, "up") if k == N else u
        rows = []
        if self.Fpath is not None:
            rows.append(("path", self.Fpath(x, ucur, peff)))
        if k == 0:
            return rows
        up = L.part(y, "up")
        if self._path_ends:
            rows.append(("path_end", self.Fpath_end(x, up, peff)))
        if k < N and self._rate_idx:
            rows.append(("rate", ca.vertcat(*[(u[j] - up[j]) * (N / c[0])
                                              for j in self._rate_idx])))
        if k == N:
            rows += self._final_rows(L, y, c, peff)
        return rows

    def _final_rows(self, L: _Layout, y, c, peff):
        """Stage N's end constraints, integrals and closure equalities."""
        x0 = self._phys(L.part(y, "a"), self._sel)
        xf = self._phys(L.part(y, "x"))
        tf = c[0] * self.spec.tf_scale
        pd = {n: peff[i] for i, n in enumerate(self._pnames)}
        rows = []
        if self.spec.end_constraints:
            rows.append(("end", ca.vertcat(*[e.fun(x0, xf, tf, pd) / e.scale
                                             for e in self.spec.end_constraints])))
        if L.ni:
            ints = L.part(y, "i") + 0.5 * tf / self.N * self.Fint(
                L.part(y, "x"), L.part(y, "up"), peff)
            rows.append(("int", ints))
            if self.spec.closure_constraints:
                named = {e.name: ints[i] * e.scale
                         for i, e in enumerate(self.spec.integral_constraints)}
                rows.append(("closure", ca.vertcat(*[e.fun(named, pd) / e.scale for e in
                                                     self.spec.closure_constraints])))
        return rows

    def _stage_cost(self, L: _Layout, y, u, P, k: int):
        """Stage k's cost: the smoothing of u_k − u_{k−1} (1 ≤ k < N), and at stage N
        the spec's objective."""
        N = self.N
        if k == N:
            c = L.part(y, "c")
            peff = self._with_design(P, c[1:])
            pd = {n: peff[i] for i, n in enumerate(self._pnames)}
            return self.spec.objective(self._phys(L.part(y, "a"), self._sel),
                                       self._phys(L.part(y, "x")), c[0] * self.spec.tf_scale,
                                       pd)
        if k == 0 or not (self.smoothing > 0 and N > 1):
            return 0
        return self.smoothing * ca.sumsqr(u - L.part(y, "up"))

    # --- the stage-wise NLP ----------------------------------------------------------
    def _build_stagewise(self) -> None:
        """The stage-wise NLP, its row and column maps to the public NLP and the
        functions of the dual recovery."""
        N, nx, nu = self.N, self.nx, self.nu
        self._sel = self._entry_dependence()
        L = self._layout = _Layout(nx, len(self._sel), 1 + len(self.design), self._n_int, nu)
        step0, step = self._step_functions(L)
        P = ca.SX.sym("p", len(self._pnames))
        Y = [ca.SX.sym("y0", L.nx + L.nc)] + [ca.SX.sym(f"y{k}", L.ny) for k in range(1, N + 1)]
        U = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
        w, g, J, rows = [], [], 0, _RowMap(self)
        for k in range(N + 1):
            w += [Y[k]] + ([U[k]] if k < N else [])
            if k < N:  # the gap first (as FATROP takes it: y_{k+1} − Φ), then the rest
                nxt = Y[k + 1] - (step0 if k == 0 else step)(Y[k], U[k], P)
                g.append(nxt)
                rows.add_gap(k, nxt.numel())
            for name, r in self._stage_rows(L, Y[k], U[k] if k < N else None, P, k):
                g.append(r)
                rows.add(name, k, r.numel())
            J = J + self._stage_cost(L, Y[k], U[k] if k < N else None, P, k)
        W, G = ca.vertcat(*w), ca.vertcat(*g)
        self._stage_nlp = {"x": W, "p": P, "f": J, "g": G}
        self._g_pub, self._g_aug = rows.public(), rows.augmented()
        #: sign of each public row in the stage-wise NLP (the gaps are negated)
        self._g_sign = np.ones(len(self._g_pub))
        self._g_sign[: self._n_gap] = -1.0
        self._w_pub, self._w_aug = self._column_maps(L)
        self._steps = (step0, step)
        lam = ca.SX.sym("lam", G.numel())
        self._dual_fn = ca.Function("duals", [W, P, lam], [
            ca.gradient(J + ca.dot(lam, G), W),
            ca.jacobian(G[self._g_aug.tolist()], W)[:, self._w_aug.tolist()]])

    def _column_maps(self, L: _Layout):
        """(positions of the public w's entries in the stage-wise w, positions of the
        augmented states of stages 1..N)."""
        N, nx, nu = self.N, self.nx, self.nu
        start = [0, L.nx + L.nc + nu]  # offset of stage k's y
        for _ in range(2, N + 1):
            start.append(start[-1] + L.ny + nu)
        xs = [np.arange(start[k], start[k] + nx) for k in range(N + 1)]
        ys = [start[k] + (L.nx + L.nc if k == 0 else L.ny) for k in range(N)]
        us = [np.arange(ys[k], ys[k] + nu) for k in range(N)]
        c0 = np.arange(nx, nx + L.nc)
        pub = np.concatenate(xs + us + [c0])
        aug = np.concatenate([np.arange(start[k] + nx, start[k] + L.ny) for k in range(1, N + 1)])
        self._nw_stage = start[N] + L.ny
        return pub, aug

    # --- public ↔ stage-wise ---------------------------------------------------------
    def to_stagewise(self, w, p) -> np.ndarray:
        """The stage-wise decision vector of the public (scaled) w: nodes, controls and
        c_0 copied, the augmented states propagated by the stage maps."""
        w = np.asarray(w, float).ravel()
        nx, N, L = self.nx, self.N, self._layout
        out = np.zeros(self._nw_stage)
        out[self._w_pub] = w
        X = w[: nx * (N + 1)].reshape(N + 1, nx)
        U = w[nx * (N + 1) : self.itf].reshape(N, self.nu)
        y = np.concatenate([X[0], w[self.itf :]])
        step0, step = self._steps
        for k in range(N):
            y = np.asarray((step0 if k == 0 else step)(y, U[k], p)).ravel()
            y[:nx] = X[k + 1]
            i = self._w_pub[nx * (k + 1)]  # stage k+1's first entry
            out[i : i + L.ny] = y
        return out

    def stage_duals(self, w_stage, p, lam_x, lam_g) -> tuple[np.ndarray, np.ndarray]:
        """(lam_x, lam_g) of the stage-wise NLP from the public multipliers at the
        stage-wise point ``w_stage``: the public rows and columns copied, the
        multipliers of the augmented gaps from the stationarity of the augmented
        states (which carry no bounds): A^T μ = −∇_y (f + λ·g) with μ = 0."""
        lx = np.zeros(self._nw_stage)
        lx[self._w_pub] = np.asarray(lam_x, float).ravel()
        lg = np.zeros(self._stage_nlp["g"].numel())
        lg[self._g_pub] = np.asarray(lam_g, float).ravel() * self._g_sign
        grad, A = self._dual_fn(w_stage, p, lg)
        rhs = -np.asarray(grad).ravel()[self._w_aug]
        lg[self._g_aug] = spsolve(A.sparse().T.tocsc(), rhs)
        return lx, lg

    def _fatrop_solver(self, equality: np.ndarray, fixed: np.ndarray, warm: bool):
        """The FATROP instance for this equality pattern of the stage-wise rows (FATROP
        takes it at set-up), this pattern of fixed variables (lbx = ubx) and this start
        (cold or warm), built on first use. An instance that once solved with other
        variables fixed answers worse from then on (measured: the max-L/D point after a
        rigid solve stopped at a cost 7e-7 above the optimum, whatever ``fatrop.tol``),
        so each pattern has its own."""
        key = (np.packbits(equality).tobytes(), np.packbits(fixed).tobytes(), warm)
        if key not in self._fatrop:
            t0 = time.perf_counter()
            opts = dict(self._fatrop_opts, equality=[bool(e) for e in equality])
            if warm:
                opts.update(FATROP_WARM)
            self._fatrop[key] = ca.nlpsol("fatrop", "fatrop", self._stage_nlp, opts)
            self.build_s += time.perf_counter() - t0
        return self._fatrop[key]

    # --- solving ---------------------------------------------------------------------
    def solve(self, bounds: Bounds, guess_w: np.ndarray, params: dict | None = None,
              lam_x: np.ndarray | None = None, lam_g: np.ndarray | None = None,
              use: str = "auto") -> RawResult:
        """As :meth:`MultipleShooting.solve` (same arguments, same public layout of the
        result), solved by FATROP; a FATROP failure is solved again by IPOPT from the
        same start, its time and iterations added, ``note`` saying so."""
        if use not in ("auto", "warm", "cold"):
            raise ValueError(f"use = {use!r} is not allowed: 'auto', 'warm' or 'cold'")
        reason, spent, its = self.fatrop_error, 0.0, 0
        if reason is None:
            t0 = time.perf_counter()
            try:
                raw = self._solve_fatrop(bounds, guess_w, params, lam_x, lam_g, use)
                if raw.success:
                    return raw
                reason, its = f"ended with {raw.status} after {raw.iterations} iterations", \
                    raw.iterations
            except Exception as exc:  # CasADi/FATROP error: IPOPT takes over
                reason = f"raised: {exc}"
            spent = time.perf_counter() - t0
        raw = super().solve(bounds, guess_w, params, lam_x, lam_g, use)
        raw.solve_s += spent
        raw.iterations += its
        raw.note = f"FATROP {reason}; IPOPT's answer"
        return raw

    def _solve_fatrop(self, bounds, guess_w, params, lam_x, lam_g, use) -> RawResult:
        """One FATROP solve of the stage-wise NLP, mapped to the public layout."""
        lbw, ubw, lbg, ubg = self._bounds(bounds)
        p = self.spec.param_vector(params)
        w0 = np.array(guess_w, float)
        self._design_box(bounds, p, lbw, ubw, w0)
        w0 = np.clip(w0, lbw, ubw)
        ws = self.to_stagewise(w0, p)
        nws, ngs = self._nw_stage, self._stage_nlp["g"].numel()
        lbx, ubx = np.full(nws, -np.inf), np.full(nws, np.inf)
        lbx[self._w_pub], ubx[self._w_pub] = lbw, ubw
        lbgs, ubgs = np.zeros(ngs), np.zeros(ngs)
        lbgs[self._g_pub], ubgs[self._g_pub] = lbg, ubg
        args = {"x0": ws, "lbx": lbx, "ubx": ubx, "lbg": lbgs, "ubg": ubgs, "p": p}
        if use == "warm" and (lam_x is None or lam_g is None):
            lam_x, lam_g = np.zeros(self.nw), np.zeros(len(lbg))
        warm = use != "cold" and lam_x is not None and lam_g is not None
        if warm:
            args["lam_x0"], args["lam_g0"] = self.stage_duals(ws, p, lam_x, lam_g)
        solver = self._fatrop_solver(lbgs == ubgs, lbx == ubx, warm)
        t0 = time.perf_counter()
        sol = solver(**args)
        solve_s = time.perf_counter() - t0
        st = solver.stats()
        out = {k: np.asarray(sol[k]).ravel() for k in ("x", "g", "lam_x", "lam_g")}
        out["stats"] = dict(st.get("fatrop", {}))  # FATROP's own timings and counts
        self.last_fatrop = out
        sign = self._g_sign
        public = {"x": out["x"][self._w_pub], "g": out["g"][self._g_pub] * sign,
                  "f": sol["f"], "lam_x": out["lam_x"][self._w_pub],
                  "lam_g": out["lam_g"][self._g_pub] * sign}
        status = f"fatrop: {st.get('unified_return_status', st.get('return_status'))}"
        return self._raw_result(public, {"success": st.get("success", False),
                                         "return_status": status,
                                         "iter_count": st.get("iter_count", -1)}, solve_s)


class _RowMap:
    """The stage-wise rows of the public constraint blocks, filled stage by stage."""

    def __init__(self, ms: MultipleShooting):
        N, n_p, n_pe = ms.N, len(ms.spec.path_constraints), len(ms._path_ends)
        self.nx, self.row = ms.nx, 0
        self.blocks = {"gap": np.zeros((N, ms.nx), int), "end": np.zeros((ms._n_end, 1), int),
                       "path": np.zeros((n_p, N + 1), int),
                       "path_end": np.zeros((n_pe, N), int),
                       "int": np.zeros((ms._n_int, 1), int),
                       "rate": np.zeros((len(ms._rate_idx), max(N - 1, 0)), int),
                       "closure": np.zeros((len(ms.spec.closure_constraints), 1), int)}
        self.aug = []
        #: the column of stage k's rows in each block (path_end and rate: node k - 1)
        self.col = {"gap": 0, "end": 0, "path": 0, "path_end": -1, "int": 0, "rate": -1,
                    "closure": 0}

    def add_gap(self, k: int, n: int) -> None:
        """Stage k's gap rows: the node state's first (public), then the augmented."""
        self.blocks["gap"][k] = np.arange(self.row, self.row + self.nx)
        self.aug.append(np.arange(self.row + self.nx, self.row + n))
        self.row += n

    def add(self, name: str, k: int, n: int) -> None:
        """Stage k's ``n`` rows of the public block ``name``."""
        rows = np.arange(self.row, self.row + n)
        block = self.blocks[name]
        if name in ("end", "int", "closure"):
            block[:, 0] = rows
        else:
            block[:, k + self.col[name]] = rows
        self.row += n

    def public(self) -> np.ndarray:
        """The stage-wise row of every public row, in the public order."""
        return np.concatenate([b.ravel() for b in self.blocks.values()])

    def augmented(self) -> np.ndarray:
        """The stage-wise rows of the augmented gaps."""
        return np.concatenate(self.aug) if self.aug else np.zeros(0, int)
