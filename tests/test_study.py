"""Study files: validation errors, grid expansion, stable keys, neighbour graph."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tradespace import study as S
from tradespace.study import (
    KEY_PARAMS,
    WARM_INCOMPATIBLE_AXES,
    GridNeighbours,
    StudyError,
    StudySyntaxError,
    job_key,
    load_study,
    loads_study,
)

STUDIES = Path(__file__).resolve().parents[1] / "studies"

BASE = 'name = "t"\n'


def _study(text: str, source: str = "t.toml"):
    return loads_study(text, source)


# ---------------------------------------------------------------- shipped studies

def test_paper_case1():
    s = load_study(STUDIES / "paper_case1.toml")
    assert s.name == "paper_case1" and s.n_jobs == 25
    assert [j.params["delta_i_target_deg"] for j in s.jobs] == [float(i) for i in range(1, 26)]
    p = s.jobs[0].params
    assert (p["n_arms"], p["arm_length_m"], p["nose_radius_m"], p["mass_kg"]) == (
        8, 4.52, 0.5, 1250.0)
    assert p["mode"] == "max_ld" and p["heading_target_deg"] is None
    assert p["mid_alt_min_km"] is None and p["mid_alt_max_km"] is None


def test_paper_case2():
    s = load_study(STUDIES / "paper_case2.toml")
    assert s.name == "paper_case2" and s.n_jobs == 2
    assert [j.params["delta_i_target_deg"] for j in s.jobs] == [28.5, 47.1]
    p = s.jobs[0].params
    assert (p["mid_alt_min_km"], p["mid_alt_max_km"]) == (50.0, 60.0)
    assert p["mode"] == "free"


def test_geometry_trade():
    s = load_study(STUDIES / "geometry_trade.toml")
    assert s.name == "geometry_trade" and s.n_jobs == 288 == len(s.jobs)
    assert s.max_n_arms == 12
    assert set(s.axes) == {"n_arms", "arm_length_m", "nose_radius_m", "mass_kg",
                           "delta_i_target_deg"}
    assert len({j.key for j in s.jobs}) == 288


# ---------------------------------------------------------------- validation errors

ERRORS = [
    # (what, file text, field named in the error, a phrase of what is allowed)
    ("unknown key", BASE + "[vehicle]\nn_arm = 8\n[mission]\ndelta_i_target_deg = 5",
     "vehicle.n_arm", "did you mean 'n_arms'"),
    ("unknown section", BASE + "[vehicel]\nn_arms = 8", "vehicel", "unknown key"),
    ("key in the wrong section", BASE + "[mission]\nn_arms = 8\ndelta_i_target_deg = 5",
     "mission.n_arms", "belongs in [vehicle]"),
    ("unknown axis", BASE + "[grid]\ndelta_i = [1, 2]", "grid.delta_i", "unknown key"),
    ("wrong type", BASE + '[vehicle]\nn_arms = "eight"\n[mission]\ndelta_i_target_deg = 5',
     "vehicle.n_arms", "must be an integer"),
    ("wrong type (float)", BASE + "[vehicle]\nn_arms = 8.5\n[mission]\ndelta_i_target_deg = 5",
     "vehicle.n_arms", "must be an integer"),
    ("wrong type (bool)", BASE + '[solver]\nmultistart = "yes"\n[mission]\n'
     'delta_i_target_deg = 5', "solver.multistart", "true or false"),
    ("out of range", BASE + "[mission]\ndelta_i_target_deg = 75", "mission.delta_i_target_deg",
     "(0 deg, 60 deg]"),
    ("out of range in an axis", BASE + "[grid]\ndelta_i_target_deg = [5, 10]\n"
     "n_arms = [8, 30]", "grid.n_arms[1]", "[3, 24]"),
    ("out of range arm length", BASE + "[vehicle]\narm_length_m = 0.5\n[mission]\n"
     "delta_i_target_deg = 5", "vehicle.arm_length_m", "(0.5 m, 20 m]"),
    ("out of range nose", BASE + "[vehicle]\nnose_radius_m = 4\n[mission]\n"
     "delta_i_target_deg = 5", "vehicle.nose_radius_m", "[0.05 m, 3 m]"),
    ("out of range mass", BASE + "[vehicle]\nmass_kg = 10\n[mission]\ndelta_i_target_deg = 5",
     "vehicle.mass_kg", "(10 kg, 100000 kg]"),
    ("out of range intervals", BASE + "[solver]\nn_intervals = 5\n[mission]\n"
     "delta_i_target_deg = 5", "solver.n_intervals", "[10, 200]"),
    ("bad mode", BASE + '[mission]\nmode = "fast"\ndelta_i_target_deg = 5', "mission.mode",
     "one of ['free', 'max_ld', 'rigid']"),
    ("band order", BASE + "[mission]\nmid_alt_band_km = [60, 50]\ndelta_i_target_deg = 5",
     "mission.mid_alt_band_km", "min < max"),
    ("band range", BASE + "[mission]\nmid_alt_band_km = [10, 50]\ndelta_i_target_deg = 5",
     "mission.mid_alt_band_km[0]", "[20 km, 130 km]"),
    ("band axis of numbers", BASE + "[mission]\ndelta_i_target_deg = 5\n[grid]\n"
     "mid_alt_band_km = [50, 60]", "grid.mid_alt_band_km", "list of bands"),
    ("empty grid axis", BASE + "[grid]\ndelta_i_target_deg = []", "grid.delta_i_target_deg",
     "empty grid"),
    ("empty range", BASE + "[grid]\ndelta_i_target_deg = {start = 10, stop = 5, step = 1}",
     "grid.delta_i_target_deg.stop", "empty grid"),
    ("bad step", BASE + "[grid]\ndelta_i_target_deg = {start = 1, stop = 5, step = 0}",
     "grid.delta_i_target_deg.step", "> 0"),
    ("range without step", BASE + "[grid]\ndelta_i_target_deg = {start = 1, stop = 5}",
     "grid.delta_i_target_deg", "exactly one of step or num"),
    ("range of a choice", BASE + '[mission]\ndelta_i_target_deg = 5\n[grid]\n'
     'mode = {start = 1, stop = 2, step = 1}', "grid.mode", "numeric parameter"),
    ("scalar axis", BASE + "[grid]\ndelta_i_target_deg = 5", "grid.delta_i_target_deg",
     "list of values"),
    ("duplicate axis", BASE + "[vehicle]\nn_arms = 8\n[mission]\ndelta_i_target_deg = 5\n"
     "[grid]\nn_arms = [6, 8]", "grid.n_arms", "duplicate axis"),
    ("duplicate value", BASE + "[grid]\ndelta_i_target_deg = [5, 10, 5.0]",
     "grid.delta_i_target_deg", "duplicate value 5"),
    ("two targets", BASE + "[mission]\nheading_target_deg = 10\n[grid]\n"
     "delta_i_target_deg = [5]", "mission.delta_i_target_deg", "exactly one of"),
    ("no target", BASE + "[vehicle]\nn_arms = 8", "mission.delta_i_target_deg",
     "exactly one of"),
    ("no name", "[mission]\ndelta_i_target_deg = 5", "name", "required"),
    ("bad name", 'name = "../x"\n[mission]\ndelta_i_target_deg = 5', "name", "letters"),
    ("name ending in dots", 'name = "a.."\n[mission]\ndelta_i_target_deg = 5', "name",
     "must not end in '.'"),
    ("name ending in a dot", 'name = "case1."\n[mission]\ndelta_i_target_deg = 5', "name",
     "must not end in '.'"),
    ("too many designs", BASE + '[mission]\ndelta_i_target_deg = 5\n[design]\nkind = "sobol"\n'
     "n = 1000000\n[design.bounds]\nmass_kg = [900, 1300]", "design.n", "[1, 10000]"),
    # a sized vehicle is its payload plus sized components: the payload is required and
    # mass_kg, which it ignores, cannot vary
    ("sized without a payload", BASE + '[vehicle]\nmass_model = "sized"\n[mission]\n'
     "delta_i_target_deg = 5", "vehicle.payload_mass_kg", "required"),
    ("sized axis without a payload", BASE + '[mission]\ndelta_i_target_deg = 5\n[grid]\n'
     'mass_model = ["fixed", "sized"]', "vehicle.payload_mass_kg", "required"),
    ("sized with an unset payload on the axis", BASE + '[vehicle]\nmass_model = "sized"\n'
     '[mission]\ndelta_i_target_deg = 5\n[grid]\npayload_mass_kg = [800, "none"]',
     "grid.payload_mass_kg", "must not contain"),
    ("sized with a mass axis", BASE + '[vehicle]\nmass_model = "sized"\n'
     "payload_mass_kg = 1000\n[mission]\ndelta_i_target_deg = 5\n[grid]\n"
     "mass_kg = [900, 1250]", "grid.mass_kg", "ignores mass_kg"),
    ("sized with a sampled mass", BASE + '[vehicle]\nmass_model = "sized"\n'
     'payload_mass_kg = 1000\n[mission]\ndelta_i_target_deg = 5\n[design]\nkind = "sobol"\n'
     "n = 4\n[design.bounds]\nmass_kg = [900, 1300]", "design.bounds.mass_kg",
     "ignores mass_kg"),
]


@pytest.mark.parametrize("what, text, field, allowed", ERRORS, ids=[e[0] for e in ERRORS])
def test_invalid_study_errors(what, text, field, allowed):
    with pytest.raises(StudyError) as info:
        _study(text, "studies/bad.toml")
    err = info.value
    msg = str(err)
    assert msg.startswith("studies/bad.toml: "), msg       # the file
    assert err.field == field, msg                         # the key
    assert f"{field} = " in msg and repr(err.value) in msg  # the value
    assert allowed in err.allowed, msg                     # what is allowed


def test_sized_studies_that_are_accepted():
    """A payload given on an axis or sampled satisfies the sized model, and a fixed-mass
    study may still vary mass_kg (every one of its jobs uses it)."""
    sized = BASE + '[vehicle]\nmass_model = "sized"\n[mission]\ndelta_i_target_deg = 5\n'
    assert _study(sized + "[grid]\npayload_mass_kg = [800, 1000]").n_jobs == 2
    assert _study(sized + '[design]\nkind = "sobol"\nn = 4\n[design.bounds]\n'
                  "payload_mass_kg = [800, 1000]").n_jobs == 4
    assert _study(BASE + "[mission]\ndelta_i_target_deg = 5\n[grid]\n"
                  "mass_kg = [900, 1250]").n_jobs == 2


def test_invalid_toml_names_file_and_position(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text('name = "x"\n[grid\ndelta_i_target_deg = [1]\n')
    with pytest.raises(StudySyntaxError) as info:
        load_study(f)
    assert str(f) in str(info.value) and "line 2" in str(info.value)


def test_duplicate_toml_key_is_an_error(tmp_path):
    with pytest.raises(StudySyntaxError, match="t.toml: not valid TOML"):
        _study(BASE + "[grid]\nn_arms = [6]\nn_arms = [8]\n")


def test_missing_file():
    with pytest.raises(StudyError, match="cannot be read"):
        load_study("/nonexistent/study.toml")


# ---------------------------------------------------------------- grid and keys

def test_range_equals_list_and_keys_are_stable():
    a = _study(BASE + "[grid]\ndelta_i_target_deg = {start = 1, stop = 3, step = 1}")
    b = _study(BASE + "[grid]\ndelta_i_target_deg = [3.0, 1, 2]")
    c = _study(BASE + "[grid]\ndelta_i_target_deg = {start = 1, stop = 3, num = 3}")
    assert [j.key for j in a.jobs] == [j.key for j in b.jobs] == [j.key for j in c.jobs]


def test_float_steps_are_canonical():
    s = _study(BASE + "[grid]\ndelta_i_target_deg = {start = 0.1, stop = 0.7, step = 0.1}")
    vals = [j.params["delta_i_target_deg"] for j in s.jobs]
    assert vals == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    t = _study(BASE + "[grid]\ndelta_i_target_deg = [0.3]")
    assert t.jobs[0].key == s.jobs[2].key  # 0.1 + 2*0.1 is 0.30000000000000004


def test_key_ignores_file_layout_name_and_effort_limits():
    a = _study(BASE + "[vehicle]\nmass_kg = 900\nn_arms = 8\n[mission]\ndelta_i_target_deg = 5")
    b = _study('name = "other"\n[solver]\nmax_iter = 50\nmax_wall_s = 3\n'
               '[mission]\ndelta_i_target_deg = 5.0\n[vehicle]\nn_arms = 8\nmass_kg = 900.0\n')
    assert a.jobs[0].key == b.jobs[0].key
    assert b.jobs[0].params["max_iter"] == 50  # but the solver gets them
    c = _study(BASE + "[vehicle]\nmass_kg = 901\n[mission]\ndelta_i_target_deg = 5")
    assert c.jobs[0].key != a.jobs[0].key


def test_key_golden_value():
    """The key of a fixed parameter set must never change silently: stores depend on it."""
    params = {"mode": "max_ld", "delta_i_target_deg": 5.0, "heading_target_deg": None,
              "n_arms": 8, "arm_length_m": 4.52, "nose_radius_m": 0.5, "mass_kg": 1250.0,
              "mid_alt_min_km": None, "mid_alt_max_km": None, "parking_alt_km": 500.0,
              "objective": "interface", "n_intervals": 50, "multistart": False,
              "arm_band_deg": 2.0, "alpha_band_deg": 1.0, "bank_band_deg": 30.0,
              "max_iter": 1000, "max_wall_s": 120.0}
    assert job_key(params, "1") == "29139cfe54896623"
    assert len(job_key(params)) == S.KEY_LENGTH == 16
    assert job_key(params, "2") != job_key(params, "1")          # model version is in
    assert job_key(dict(params, max_iter=5, max_wall_s=1.0), "1") == "29139cfe54896623"
    limits = {"interface_alt_max_km", "max_heat_rate_w_cm2", "max_dynamic_pressure_kpa",
              "max_load_factor_g", "max_heat_load_kj_cm2",
              "max_arm_rate_deg_s", "mass_model",
              "payload_mass_kg", "nose_drag", "cp_max", "pressure_rule",
              "heating_constant", "atmosphere", "f107", "f107a", "ap", "epoch",
              "entry_lat_deg", "entry_lon_deg", "warm_start", "isp_s",
              "optimize_arm_length_min_m", "optimize_arm_length_max_m",
              "optimize_nose_radius_min_m", "optimize_nose_radius_max_m",
              "optimize_multistart"}  # added later: out of the key unset
    assert set(KEY_PARAMS) == (set(params) | limits) - {"max_iter", "max_wall_s"}
    assert job_key(dict(params, max_heat_rate_w_cm2=None), "1") == "29139cfe54896623"
    assert job_key(dict(params, max_heat_rate_w_cm2=80.0), "1") != "29139cfe54896623"


def test_defaults_and_band_axis():
    s = _study(BASE + '[mission]\ndelta_i_target_deg = 10\n[grid]\n'
               'mid_alt_band_km = [[60, 70], "none", [50, 60]]')
    assert s.n_jobs == 3
    bands = [(j.params["mid_alt_min_km"], j.params["mid_alt_max_km"]) for j in s.jobs]
    assert bands == [(None, None), (50.0, 60.0), (60.0, 70.0)]   # sorted, none first
    p = s.jobs[0].params
    for name, param in S.PARAMS.items():
        if name not in ("mid_alt_band_km", "delta_i_target_deg"):
            assert p[name] == param.default
    assert list(p) == list(S.JOB_PARAMS)


def test_heading_target_range_is_the_solvers():
    """The entry heads east on the equator: a heading target is a turn north in (0, 90]°
    (the solver's Target accepts exactly that), refused in the study file otherwise."""
    for bad in ("-5", "0", "95"):
        with pytest.raises(StudyError, match=r"heading_target_deg.*\(0 deg, 90 deg\]"):
            _study(BASE + f"[mission]\nheading_target_deg = {bad}\n")
    assert _study(BASE + "[mission]\nheading_target_deg = 90\n").jobs[0].params[
        "heading_target_deg"] == 90.0


def test_heading_target_and_categorical_axis_order():
    s = _study(BASE + '[grid]\nheading_target_deg = [10, 5]\nmode = ["free", "max_ld"]')
    # axes in canonical parameter order (mode first), whatever the file's order
    assert list(s.axes) == ["mode", "heading_target_deg"]
    assert [j.params["mode"] for j in s.jobs] == ["free", "free", "max_ld", "max_ld"]
    assert [j.params["heading_target_deg"] for j in s.jobs] == [5.0, 10.0, 5.0, 10.0]
    assert all(j.params["delta_i_target_deg"] is None for j in s.jobs)


# ---------------------------------------------------------------- neighbour graph

def test_neighbours_chain():
    s = _study(BASE + "[grid]\ndelta_i_target_deg = [10, 1, 5]")
    k = [j.key for j in s.jobs]   # sorted: 1, 5, 10
    g = GridNeighbours(s)
    assert g == {k[0]: (k[1],), k[1]: (k[0], k[2]), k[2]: (k[1],)}


def test_neighbours_grid_and_warm_exclusion():
    s = _study(BASE + "[grid]\nn_arms = [6, 8, 10]\ndelta_i_target_deg = [1, 2, 3, 4]")
    by = {(j.params["n_arms"], j.params["delta_i_target_deg"]): j.key for j in s.jobs}
    g = GridNeighbours(s)
    assert set(g[by[8, 2.0]]) == {by[6, 2.0], by[10, 2.0], by[8, 1.0], by[8, 3.0]}
    assert set(g[by[6, 1.0]]) == {by[8, 1.0], by[6, 2.0]}
    w = GridNeighbours(s, WARM_INCOMPATIBLE_AXES)  # n_arms changes the number of controls: no warm start across
    assert set(w[by[8, 2.0]]) == {by[8, 1.0], by[8, 3.0]}


@settings(max_examples=30, deadline=None)
@given(st.lists(st.integers(1, 4), min_size=1, max_size=4))
def test_neighbour_graph_properties(sizes):
    axes = ["delta_i_target_deg", "arm_length_m", "nose_radius_m", "mass_kg"][:len(sizes)]
    vals = {"delta_i_target_deg": [1, 2, 3, 4], "arm_length_m": [1, 2, 3, 4],
            "nose_radius_m": [0.1, 0.2, 0.3, 0.4], "mass_kg": [100, 200, 300, 400]}
    text = BASE + "[grid]\n" + "".join(f"{a} = {vals[a][:n]}\n" for a, n in zip(axes, sizes, strict=False))
    s = _study(text)
    g = GridNeighbours(s)
    by_key = s.by_key
    assert len(g) == s.n_jobs == len(s.jobs)
    n_edges = sum(len(v) for v in g.values())
    expected = 2 * sum((n - 1) * s.n_jobs // n for n in sizes)
    assert n_edges == expected
    for k, nbrs in g.items():
        for n in nbrs:
            assert k in g[n]                      # symmetric
            diff = [abs(a - b) for a, b in zip(by_key[k].coords, by_key[n].coords, strict=True)]
            assert sorted(diff)[-1] == 1 and sum(diff) == 1  # one step along one axis


def test_study_summary_mentions_axes():
    s = load_study(STUDIES / "geometry_trade.toml")
    text = S.study_summary(s)
    assert "288 jobs" in text and "axis n_arms: 4 values [6, 8, 10, 12]" in text
