"""The FATROP solver option: the stage-wise form of problem (28)'s NLP is the same NLP.

Small real solves (16 intervals, the paper's vehicle, Δi = 10°). IPOPT on the public
NLP and FATROP on the stage-wise one start from the same simulated guess; both are
run to a tight tolerance (1e-12), so their answers agree far below what the reports
show, and the comparison bounds below are the solvers' tolerances, not the physics:
- ΔV and Δi to 1e-6 relative (the KKT points agree to ~1e-8 in the cost);
- node states to 1e-6 in the scaled units of the NLP (100 km, 7 km/s, 0.1 rad).
"""

import dataclasses

import numpy as np
import pytest

from tradespace.model.aero import MorphingAeroshell
from tradespace.model.constants import DEG, EARTH
from tradespace.model.orbit import interface_dv
from tradespace.ocp import (
    BuildCache,
    ControlBands,
    SkipEntrySolver,
    SkipProblem,
    SolveOptions,
    Target,
)
from tradespace.ocp.codesign import nlp_params
from tradespace.ocp.skip import Limits
from tradespace.ocp.stagewise import StagewiseShooting
from tradespace.ocp.strategy import SolveJob, picked_guesses
from tradespace.ocp.transcription import MultipleShooting

N = 16
BANDS = ControlBands(arm_deg=2.0, alpha_deg=1.0)
TIGHT = {"ipopt.tol": 1e-12}  # FATROP takes it as fatrop.tol


@pytest.fixture(scope="module", autouse=True)
def _interpreted():
    """The NLPs here interpreted (no C compilation of the interval derivatives: the
    comparison does not depend on it, and a first compilation costs seconds)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TRADESPACE_CODEGEN", "0")
        yield


LOOSE = Limits(heat_rate_w_cm2=1e4)  # the heat-rate constraint, far from binding


def _job(mode: str, limits: Limits = LOOSE):
    veh = MorphingAeroshell()
    solver = SkipEntrySolver(veh, options=SolveOptions(n_intervals=N), limits=LOOSE,
                             cache=BuildCache())
    problem = SkipProblem(Target("delta_i", 10.0), veh, mode, bands=BANDS, limits=limits)
    return solver, SolveJob(problem, solver.bounds(problem),
                            nlp_params(problem, solver.ms.spec.params))


def _budget(raw):
    d = interface_dv(tuple(raw.X[0]), 0.0, tuple(raw.X[-1]), raw.tf, EARTH)
    return float(d.dv_deorbit + d.dv_recirc), float(d.delta_i) / DEG


def _scaled(ms, raw):
    return (raw.X - ms._xo) / ms._xs


def _same(ms, a, b):
    """IPOPT's answer ``a`` and FATROP's ``b`` are the same solution."""
    assert a.success and b.success, (a.status, b.status)
    assert b.status.startswith("fatrop:") and not b.note
    (dva, dia), (dvb, dib) = _budget(a), _budget(b)
    assert dib == pytest.approx(10.0, abs=1e-6)
    assert dvb == pytest.approx(dva, rel=1e-6)
    assert dib == pytest.approx(dia, rel=1e-6)
    assert np.max(np.abs(_scaled(ms, a) - _scaled(ms, b))) < 1e-6
    assert b.tf == pytest.approx(a.tf, rel=1e-6)


@pytest.fixture(scope="module")
def pair():
    """(IPOPT's NLP, the stage-wise one) of problem (28) with the heat-rate constraint
    (every mode is a set of bounds of the same NLP)."""
    solver, _ = _job("rigid")
    spec = solver.ms.spec
    return (MultipleShooting(spec, N, ipopt_options=TIGHT, compiled=False),
            StagewiseShooting(spec, N, ipopt_options=TIGHT, compiled=False))


def _solve_both(pair, job, w0):
    """IPOPT from ``w0``, then FATROP (cold) from IPOPT's optimum: the stage-wise NLP
    has the same KKT point, and FATROP, which moves away from a cold start (its
    barrier starts at 0.1), converges back to it."""
    ip, fa = pair
    a = ip.solve(job.bounds, w0, job.params)
    return a, fa.solve(job.bounds, a.w, job.params, use="cold")


def _from_guess(pair, mode):
    solver, job = _job(mode)
    g = picked_guesses(solver, job, 1)[0]
    return (job, *_solve_both(pair, job, pair[0].pack(g.X, g.U, g.tf)))


@pytest.fixture(scope="module")
def rigid(pair):
    return _from_guess(pair, "rigid")


@pytest.fixture(scope="module")
def max_ld(pair):
    return _from_guess(pair, "max_ld")


def test_same_solution_rigid(pair, rigid):
    ip, _ = pair
    _, a, b = rigid
    _same(ip, a, b)
    # the public layout: the multipliers are IPOPT's (same KKT point, same signs)
    scale = max(1.0, np.max(np.abs(a.lam_g)))
    assert np.max(np.abs(a.lam_g - b.lam_g)) < 1e-4 * scale
    assert len(b.w) == ip.nw and len(b.lam_x) == ip.nw and len(b.lam_g) == ip.ng


def test_same_solution_max_ld(pair, max_ld):
    _same(pair[0], *max_ld[1:])


def test_same_solution_free(pair, max_ld):
    """Free mode from the max-L/D optimum, as the strategy seeds it."""
    _, job = _job("free")
    _same(pair[0], *_solve_both(pair, job, max_ld[1].w))


def test_same_solution_under_heat_rate_limit(pair, rigid):
    """A binding heat-rate limit, 0.95 of the unlimited optimum's peak at the nodes."""
    a0 = rigid[1]
    limit = 0.95 * float(np.max(a0.path_values["heat_rate_w_cm2"]))
    _, job = _job("rigid", Limits(heat_rate_w_cm2=limit))
    a, b = _solve_both(pair, job, a0.w)
    _same(pair[0], a, b)
    assert np.max(b.path_values["heat_rate_w_cm2"]) <= limit * (1 + 1e-6)
    assert a.objective > a0.objective  # the limit binds


def test_stagewise_duals_are_fatrop_own(pair, rigid):
    """The multipliers of the augmented gaps recovered from the public ones (the
    stationarity of the augmented states) are those FATROP returned."""
    fa = pair[1]
    job, a, _ = rigid
    b = fa.solve(job.bounds, a.w, job.params, use="cold")
    p = fa.spec.param_vector(job.params)
    ws = fa.to_stagewise(b.w, p)
    assert np.max(np.abs(ws - fa.last_fatrop["x"])) < 1e-6
    _, lg = fa.stage_duals(ws, p, b.lam_x, b.lam_g)
    own = fa.last_fatrop["lam_g"]
    assert np.max(np.abs(lg - own)) < 1e-5 * max(1.0, np.max(np.abs(own)))


def test_warm_start_converges_in_few_iterations(pair, rigid):
    """From a converged point with its multipliers: at most half the iterations of a
    cold start from the same point."""
    ip, fa = pair
    job, _, b = rigid
    cold = fa.solve(job.bounds, b.w, job.params, use="cold")
    warm = fa.solve(job.bounds, b.w, job.params, b.lam_x, b.lam_g)
    assert warm.success and warm.status.startswith("fatrop:")
    assert warm.iterations <= cold.iterations // 2
    assert np.max(np.abs(_scaled(ip, warm) - _scaled(ip, b))) < 1e-6


def test_fallback_to_ipopt_is_recorded(pair, rigid):
    """FATROP limited to one iteration fails; IPOPT's answer is returned and says so."""
    ip = pair[0]
    job, a, _ = rigid
    fa = StagewiseShooting(ip.spec, N, ipopt_options=TIGHT, compiled=False,
                           fatrop_options={"fatrop.max_iter": 1})
    g = picked_guesses(_job("rigid")[0], job, 1)[0]
    r = fa.solve(job.bounds, ip.pack(g.X, g.U, g.tf), job.params)
    assert r.success and not r.status.startswith("fatrop:")
    assert r.note.startswith("FATROP ended with fatrop:") and "IPOPT's answer" in r.note
    assert r.objective == pytest.approx(a.objective, rel=1e-8)


def test_unbuilt_stagewise_form_falls_back(pair, rigid, monkeypatch):
    """A spec whose stage-wise form cannot be built: every solve is IPOPT's, and says
    why."""
    def fail(self):
        raise RuntimeError("no stage structure")

    monkeypatch.setattr(StagewiseShooting, "_build_stagewise", fail)
    fa = StagewiseShooting(pair[0].spec, N, ipopt_options=TIGHT, compiled=False)
    job, a, _ = rigid
    r = fa.solve(job.bounds, a.w, job.params)
    assert fa.fatrop_error == "stage-wise NLP not built: no stage structure"
    assert r.note == "FATROP stage-wise NLP not built: no stage structure; IPOPT's answer"
    same = pair[0].solve(job.bounds, a.w, job.params)  # IPOPT's from the same start
    assert r.success and r.objective == pytest.approx(same.objective, rel=1e-12)
    # the row's message (a successful solve's message is otherwise empty)
    s = SkipEntrySolver(MorphingAeroshell(), cache=BuildCache(),
                        options=SolveOptions(n_intervals=N, nlp_solver="fatrop"))
    sol = s.solve(Target("delta_i", 10.0), mode="rigid")
    assert sol.success and sol.status == "Solve_Succeeded"
    assert sol.message == "FATROP stage-wise NLP not built: no stage structure; IPOPT's answer"


def test_option_threads_to_solver_and_record():
    veh = MorphingAeroshell()
    cache = BuildCache()
    s = SkipEntrySolver(veh, options=SolveOptions(n_intervals=N, nlp_solver="fatrop"),
                        cache=cache)
    assert isinstance(s.ms, StagewiseShooting)
    base = SkipEntrySolver(veh, options=SolveOptions(n_intervals=N), cache=cache)
    assert type(base.ms) is MultipleShooting and len(cache) == 2
    sol = s.solve(Target("delta_i", 10.0), mode="rigid")
    assert sol.success and sol.status.startswith("fatrop:"), sol.message


def test_bad_nlp_solver_names_the_field():
    with pytest.raises(ValueError, match=r"nlp_solver = 'snopt'.*\['ipopt', 'fatrop'\]"):
        SolveOptions(nlp_solver="snopt")
    with pytest.raises(ValueError, match="nlp_solver"):
        dataclasses.replace(SolveOptions(), nlp_solver="")


def test_study_option_keeps_keys_and_reaches_the_solver():
    """``nlp_solver`` in [solver]: the same job keys as without it, the solver options
    carry it, an axis of it and an unknown value are refused naming the field."""
    from tradespace.pipeline.config import JobConfig
    from tradespace.study import StudyError, loads_study

    text = 'name = "t"\n[mission]\ndelta_i_target_deg = 10\n[grid]\nmode = ["rigid", "max_ld"]\n'
    plain = loads_study(text, "t.toml")
    fat = loads_study(text + '[solver]\nnlp_solver = "fatrop"\n', "t.toml")
    assert [j.key for j in fat.jobs] == [j.key for j in plain.jobs]
    cfg = JobConfig.from_params(fat.jobs[0].params)
    assert cfg.options.nlp_solver == "fatrop"
    assert cfg.solver_options()["nlp_solver"] == "fatrop"
    base = JobConfig.from_params(plain.jobs[0].params)
    assert base.options.nlp_solver == "ipopt" and "nlp_solver" not in base.solver_options()
    with pytest.raises(StudyError, match="nlp_solver"):
        loads_study(text.replace('mode = ["rigid", "max_ld"]',
                                 'nlp_solver = ["ipopt", "fatrop"]'), "t.toml")
    with pytest.raises(StudyError, match=r"nlp_solver = 'snopt' is not allowed.*'fatrop', 'ipopt'"):
        loads_study(text + '[solver]\nnlp_solver = "snopt"\n', "t.toml")


def test_codesign_design_variable_as_replicated_state():
    """Co-design (the arm length a decision variable, a copy per stage in the stage-wise
    form): FATROP's optimum is IPOPT's, the design at its bound of the box."""
    v = MorphingAeroshell(n_arms=8, arm_length_m=4.52)
    problem = SkipProblem(Target("delta_i", 10.0), v,
                          design_bounds=(("arm_length_m", 3.0, 5.0),))
    out = {}
    for name in ("ipopt", "fatrop"):
        s = SkipEntrySolver(v, options=SolveOptions(n_intervals=N, objective="interface_sum",
                                                    nlp_solver=name),
                            cache=BuildCache(), design=("arm_length_m",))
        out[name] = s.solve_problem(problem)
    a, b = out["ipopt"], out["fatrop"]
    assert a.success and b.success and b.status.startswith("fatrop:"), b.message
    assert b.dv_total_mps == pytest.approx(a.dv_total_mps, rel=1e-6)
    assert b.design["arm_length_m"] == pytest.approx(a.design["arm_length_m"], rel=1e-6)


def test_betts_shuttle_heating_limit():
    """The Betts shuttle with its heating limit (same transcription, 100 intervals, from
    the case's guess): FATROP's θ_f is IPOPT's, both within the acceptance target of
    Betts' published 30.6255° (0.02°)."""
    from tradespace.betts import problems as P

    prob = P.build_betts("shuttle_crossrange_heating", compiled=False, cache=False)
    a = prob.ms.solve(prob.bounds, prob.guess_w)
    fa = StagewiseShooting(prob.ms.spec, prob.ms.N, prob.ms.M, compiled=False)
    b = fa.solve(prob.bounds, prob.guess_w)
    assert a.success and b.success and b.status.startswith("fatrop:"), (a.status, b.note)
    assert b.X[-1, 2] == pytest.approx(a.X[-1, 2], rel=1e-6)
    assert abs(b.X[-1, 2] / DEG - 30.6255) < 0.02
