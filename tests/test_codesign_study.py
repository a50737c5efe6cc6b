"""The [optimize] study section and isp_s (tradespace.study.studyfile, the registry):
bad input is refused naming the field and the allowed range, the design bounds become
job parameters, and a study without [optimize] keeps its keys."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tradespace.model import sizing as Z
from tradespace.ocp.codesign import design_starts
from tradespace.study import StudyError, job_key, load_study, loads_study
from tradespace.study.parameters import KEY_PARAMS, PARAMS, job_params

ROOT = Path(__file__).resolve().parents[1]

SIZED = """name = "cd"
[vehicle]
mass_model = "sized"
payload_mass_kg = 1000.0
[mission]
objective = "gross_mass"
isp_s = 320.0
delta_i_target_deg = 10.0
[grid]
n_arms = [6, 8]
"""

OPT = """[optimize]
variables = ["arm_length_m", "nose_radius_m"]
multistart = 2
[optimize.bounds]
arm_length_m = [3.0, 7.0]
nose_radius_m = [0.2, 1.0]
"""


def _refused(text: str) -> str:
    with pytest.raises(StudyError) as e:
        loads_study(text)
    return str(e.value)


def test_optimize_bounds_become_job_parameters_in_the_key():
    s = loads_study(SIZED + OPT)
    p = s.jobs[0].params
    assert (p["optimize_arm_length_min_m"], p["optimize_arm_length_max_m"]) == (3.0, 7.0)
    assert (p["optimize_nose_radius_min_m"], p["optimize_nose_radius_max_m"]) == (0.2, 1.0)
    assert p["optimize_multistart"] == 2 and p["isp_s"] == 320.0
    plain = loads_study(SIZED)
    assert s.jobs[0].key != plain.jobs[0].key  # the co-design job is another job
    narrower = loads_study(SIZED + OPT.replace("[3.0, 7.0]", "[3.0, 6.0]"))
    assert narrower.jobs[0].key != s.jobs[0].key


def test_unset_new_parameters_change_no_key():
    """isp_s and the [optimize] parameters are out of the key while unset: every job of
    the committed studies keeps the key it had (the golden key of test_study holds)."""
    new = ("isp_s", "optimize_arm_length_min_m", "optimize_arm_length_max_m",
           "optimize_nose_radius_min_m", "optimize_nose_radius_max_m", "optimize_multistart")
    assert set(new) <= set(KEY_PARAMS)
    for path in sorted((ROOT / "studies").glob("*.toml")):
        if path.stem == "codesign":
            continue
        for job in load_study(path).jobs[:5]:
            assert all(job.params[n] is None for n in new), path
            old = {k: v for k, v in job.params.items() if k not in new}
            assert job.key == job_key(old), path
    base = job_params({"delta_i_target_deg": 5.0})
    assert job_key(dict(base, isp_s=300.0)) != job_key(base)


@pytest.mark.parametrize("change, field, allowed", [
    ('variables = ["n_arms"]\n[optimize.bounds]\nn_arms = [6, 8]', "optimize.variables",
     "stays a [grid] axis"),
    ('variables = ["arm_length_m"]\n[optimize.bounds]\narm_length_m = [3.0, 70.0]',
     "optimize.bounds.arm_length_m", "(0.5 m, 20 m]"),
    ('variables = ["nose_radius_m"]\n[optimize.bounds]\nnose_radius_m = [0.01, 1.0]',
     "optimize.bounds.nose_radius_m", "[0.05 m, 3 m]"),
    ('variables = ["arm_length_m"]\n[optimize.bounds]\narm_length_m = [6.0, 3.0]',
     "optimize.bounds.arm_length_m", "lo <= hi"),
    ('variables = ["arm_length_m"]\n[optimize.bounds]\narm_length_m = 4.0',
     "optimize.bounds.arm_length_m", "[lo, hi]"),
    ('variables = ["arm_length_m"]\n[optimize.bounds]\nnose_radius_m = [0.2, 1.0]',
     "optimize.bounds.nose_radius_m", "not in optimize.variables"),
    ('variables = ["arm_length_m"]\nmultistart = 0\n[optimize.bounds]\n'
     'arm_length_m = [3.0, 7.0]', "optimize.multistart", "[1, 16]"),
    ('variables = ["arm_length_m"]\nstarts = 2\n[optimize.bounds]\narm_length_m = [3.0, 7.0]',
     "optimize.starts", "variables"),
])
def test_bad_optimize_input_names_the_field(change, field, allowed):
    msg = _refused(SIZED + "[optimize]\n" + change + "\n")
    assert f"{field} = " in msg and allowed in msg


def test_an_optimised_parameter_given_elsewhere_is_refused():
    on_axis = SIZED.replace("n_arms = [6, 8]", "arm_length_m = [3.5, 5.5]")
    msg = _refused(on_axis + OPT)
    assert "optimize.bounds.arm_length_m" in msg and "[grid] axis" in msg
    assert "(0.5 m, 20 m]" in msg  # the allowed range of the bounds
    fixed = SIZED.replace("payload_mass_kg = 1000.0", "payload_mass_kg = 1000.0\n"
                          "nose_radius_m = 0.4")
    assert "optimize.bounds.nose_radius_m" in _refused(fixed + OPT)
    assert "grid.optimize_multistart" in _refused(SIZED + "optimize_multistart = [1, 2]\n")


def test_gross_mass_needs_a_sized_mass_and_isp():
    assert "mission.isp_s" in _refused(SIZED.replace("isp_s = 320.0\n", ""))
    fixed = SIZED.replace('mass_model = "sized"\npayload_mass_kg = 1000.0\n', "")
    assert "mission.objective" in _refused(fixed)
    assert "isp_s" in _refused(SIZED.replace("320.0", "-1.0"))
    sized_sum = SIZED.replace('"gross_mass"', '"interface_sum"')
    loads_study(sized_sum)  # isp_s alone: the gross mass is a stored result
    assert "mission.objective" in _refused(sized_sum + OPT)


@pytest.mark.closed_form
def test_rocket_equation_and_sizing_closure_by_hand():
    # 1500 m/s at 320 s: m_p / m_e = exp(1500 / (9.80665 · 320)) − 1 = 0.612 …
    ratio = math.exp(1500.0 / (9.80665 * 320.0)) - 1.0
    assert Z.propellant_mass_kg(1100.0, 1500.0, 320.0) == pytest.approx(1100.0 * ratio,
                                                                         rel=1e-14)
    assert float(Z.gross_mass_kg(1100.0, 1500.0, 320.0)) == pytest.approx(
        1100.0 * (1.0 + ratio), rel=1e-14)
    # the arithmetic closure equals the float model for Q >= 0, at several designs
    for n, L, rn, q in ((8, 4.52, 0.5, 20.0), (6, 3.1, 0.2, 41.5), (12, 7.0, 1.0, 0.0)):
        m = Z.size_vehicle(1000.0, n, L, rn, q).entry_mass_kg
        assert Z.entry_mass_expr(1000.0, n, L, rn, q) == pytest.approx(m, rel=1e-14)


def test_design_starts_spread_over_the_box():
    box = (("arm_length_m", 3.0, 7.0), ("nose_radius_m", 0.2, 1.0))
    s = design_starts(box, 4)
    assert s[0] == pytest.approx({"arm_length_m": 5.0, "nose_radius_m": 0.6})  # the centre
    # Halton points k = 1, 2, 3 in bases 2 and 3: (1/2, 1/3), (1/4, 2/3), (3/4, 1/9)
    assert s[1] == pytest.approx({"arm_length_m": 5.0, "nose_radius_m": 0.2 + 0.8 / 3})
    assert s[2] == pytest.approx({"arm_length_m": 4.0, "nose_radius_m": 0.2 + 1.6 / 3})
    assert s[3] == pytest.approx({"arm_length_m": 6.0, "nose_radius_m": 0.2 + 0.8 / 9})
    assert design_starts((), 3) == [{}]
    assert PARAMS["optimize_multistart"].check("m", 16) == 16


def test_report_states_where_the_optimum_lies_and_the_baseline_gross_mass():
    import pandas as pd

    from tradespace.report.codesign import _match, gross_mass_of, where_in_box

    assert where_in_box(3.0, 3.0, 7.0) == "at lower bound"
    assert where_in_box(7.0 - 1e-5, 3.0, 7.0) == "at upper bound"  # within 1e-4 of the box
    assert where_in_box(5.0, 3.0, 7.0) == "inside"
    assert where_in_box(4.0, 4.0, 4.0) == "fixed"
    base = pd.DataFrame({"n_arms": [8, 8, 6], "delta_i_target_deg": [10.0, 10.0, 10.0],
                         "entry_mass_kg": [1100.0, 1200.0, 1000.0],
                         "dv_mission_mps": [1500.0, 1400.0, 1500.0]})
    g = gross_mass_of(base, 320.0)
    assert g[0] == pytest.approx(1100.0 * math.exp(1500.0 / (9.80665 * 320.0)), rel=1e-14)
    # a row without a limit matches the baseline's rows (which have no limit column)
    row = pd.Series({"n_arms": 8, "delta_i_target_deg": 10.0,
                     "max_heat_rate_w_cm2": float("nan")})
    axes = ["n_arms", "delta_i_target_deg", "max_heat_rate_w_cm2"]
    assert list(_match(row, base, axes).index) == [0, 1]
    limited = row.copy()
    limited["max_heat_rate_w_cm2"] = 80.0
    assert _match(limited, base, axes).empty
