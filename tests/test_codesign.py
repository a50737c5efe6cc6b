"""Control co-design (tradespace.ocp.codesign, docs/model.md §11): the design variables of
the NLP against a scan of ordinary fixed-design jobs, the stored optimum re-solved as a
fixed design, the gross mass by the rocket equation, and the sizing closure inside the
NLP against the float sizing model at the solution. Small real solves (20 intervals)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tradespace.model import sizing as Z
from tradespace.ocp import BuildCache, SkipEntrySolver, SkipProblem, SolveOptions, Target
from tradespace.ocp.cache import transcription_key
from tradespace.pipeline.jobsolve import solve_job
from tradespace.study.parameters import job_params

pytestmark = pytest.mark.end_to_end

#: a sized 8-arm shell at Δi = 10°, gross mass in the 500 km parking orbit at I_sp 320 s
BASE = {"delta_i_target_deg": 10.0, "n_intervals": 20, "mass_model": "sized",
        "payload_mass_kg": 1000.0, "objective": "gross_mass", "isp_s": 320.0,
        "nose_radius_m": 0.5}
#: the arm-length box of the co-design job and the scan of fixed designs over it
BOX = (4.75, 5.75)
SCAN = np.round(np.arange(4.75, 5.7501, 0.125), 10)


@pytest.fixture(scope="module")
def scratch():
    return {}  # the runner's per-process scratch: one BuildCache for the module


def _job(scratch, warm=None, **over):
    out = solve_job(job_params({**BASE, **over}), warm, cache=scratch)
    assert out.run["status"] == "ok", out.run["message"]
    return out


@pytest.fixture(scope="module")
def scan(scratch):
    """Ordinary jobs with the arm length fixed, warm-started along the scan."""
    runs, warm = [], None
    for L in SCAN:
        out = _job(scratch, warm, arm_length_m=float(L))
        runs.append(out.run)
        warm = out.warm
    return runs


@pytest.fixture(scope="module")
def codesign(scratch):
    out = _job(scratch, optimize_arm_length_min_m=BOX[0], optimize_arm_length_max_m=BOX[1],
               optimize_multistart=1)
    return out


def test_codesign_optimum_matches_a_fine_scan_of_fixed_designs(scan, codesign):
    J = np.array([r["gross_mass_kg"] for r in scan])  # the figure of merit minimised
    best = int(np.argmin(J))
    assert 0 < best < len(SCAN) - 1  # the scan's minimum is interior
    run = codesign.run
    # never worse than the best scanned design, and equal to it within 0.1 %
    assert run["gross_mass_kg"] <= J[best] * (1 + 1e-3)
    assert run["gross_mass_kg"] == pytest.approx(J[best], rel=1e-3)
    # the optimal arm length lies within one scan step of the scan's best
    assert abs(run["optimal_arm_length_m"] - SCAN[best]) <= 0.125 + 1e-9
    assert math.isnan(run["optimal_nose_radius_m"])  # not a design variable here


def test_stored_optimum_resolved_as_a_fixed_design_reproduces_it(scratch, codesign):
    run = codesign.run
    fixed = _job(scratch, codesign.warm, arm_length_m=run["optimal_arm_length_m"]).run
    assert fixed["gross_mass_kg"] == pytest.approx(run["gross_mass_kg"], rel=1e-6)
    assert fixed["dv_mission_mps"] == pytest.approx(run["dv_mission_mps"], rel=1e-5)
    assert fixed["entry_mass_kg"] == pytest.approx(run["entry_mass_kg"], rel=1e-6)


def test_gross_mass_is_the_rocket_equation_on_the_entry_mass(codesign):
    run = codesign.run
    by_hand = run["entry_mass_kg"] * math.exp(run["dv_mission_mps"] / (9.80665 * 320.0))
    assert run["gross_mass_kg"] == pytest.approx(by_hand, rel=1e-12)
    assert run["gross_mass_kg"] == run["entry_mass_kg"] + run["propellant_mass_kg"]


def test_sizing_closure_in_the_nlp_is_the_sizing_fixed_point(codesign):
    """The entry mass the trajectory was flown with (the NLP's mass variable) equals the
    float sizing model of the optimal design at the heat load of that trajectory,
    recomputed here from the stored node heat rates (trapezoid rule)."""
    run, traj = codesign.run, codesign.trajectory
    q = np.trapezoid(np.asarray(traj["heat_rate_w_cm2"]) / 1e3, np.asarray(traj["t_s"]))
    sized = Z.size_vehicle(1000.0, 8, run["optimal_arm_length_m"], 0.5, q)
    assert run["entry_mass_kg"] == pytest.approx(sized.entry_mass_kg, abs=1e-4)
    assert run["mass_nose_tps_kg"] == pytest.approx(sized.nose_tps, abs=1e-4)
    # the dense re-integration's heat load agrees with the nodes' trapezoid to ~1 %
    assert run["heat_load_kj_cm2"] == pytest.approx(q, rel=0.03)


def test_equal_bounds_reproduce_the_ordinary_solve_and_build_is_keyed_apart():
    cache = BuildCache()
    opts = SolveOptions(n_intervals=20, objective="interface_sum")
    from tradespace.model.aero import MorphingAeroshell

    v = MorphingAeroshell(n_arms=8, arm_length_m=4.52)
    plain = SkipEntrySolver(v, options=opts, cache=cache)
    held = SkipEntrySolver(v, options=opts, cache=cache, design=("arm_length_m",))
    assert len(cache) == 2 and held.ms is not plain.ms and held.ms.nw == plain.ms.nw + 1
    key = transcription_key(v, n_intervals=20, objective="interface_sum",
                            ipopt_options=plain.ipopt_options)
    assert key in cache  # the ordinary build keeps the key it always had
    target = Target("delta_i", 10.0)
    a = plain.solve_problem(SkipProblem(target, v))
    b = held.solve_problem(SkipProblem(target, v, design_bounds=(("arm_length_m", 4.52, 4.52),)))
    assert a.success and b.success
    assert b.objective == pytest.approx(a.objective, rel=1e-9)
    assert b.dv_total_mps == pytest.approx(a.dv_total_mps, rel=1e-7)
    assert b.design == {"arm_length_m": pytest.approx(4.52, rel=1e-12)}
    with pytest.raises(ValueError, match="sized mass with design variables"):
        from tradespace.ocp import SizedMass

        held.solve_problem(SkipProblem(target, v, sized_mass=SizedMass(1000.0),
                                       design_bounds=(("arm_length_m", 3.0, 5.0),)))
