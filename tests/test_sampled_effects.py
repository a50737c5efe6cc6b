"""A sampled study's continuous parameters in the report: the runs as a scatter and the
surrogate's partial-dependence curve (not 8 bins), refine designs marked apart from the
Sobol' sample, failures on the axis. The curve is checked against the closed form of an
additive response, PD_L(v) = f(v) + mean over the runs of g(r)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import as_failure, closed_form_solve
from tradespace.report import sampled as SM
from tradespace.report.data import load_study_data
from tradespace.study import loads_study

STUDY = """
name = "sampled_pd"
[solver]
n_intervals = 10
[grid]
delta_i_target_deg = [8, 12]
[design]
kind = "sobol"
n = 32
seed = 3
[design.bounds]
arm_length_m = [3.5, 5.5]
nose_radius_m = [0.3, 0.8]
"""


def f_arm(L):
    return 80 * (L - 4.5) ** 2


def additive(params, warm=None, *, cache=None):
    """ΔV = 500 + 80 (L − 4.5)² + 30 r_n + 10 Δi (additive; below the plane change at
    130 km); r_n > 0.78 fails."""
    out = closed_form_solve(params, warm, cache=cache)
    L, r, di = params["arm_length_m"], params["nose_radius_m"], params["delta_i_target_deg"]
    out.run["dv_total_mps"] = 500 + f_arm(L) + 30 * r + 10 * di
    if r > 0.78:
        return as_failure(out, "target not reached")
    return out


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("sampled")
    study = loads_study(STUDY)
    run_study(study, root / "store", executor="serial", solver=additive)
    return load_study_data(study, root / "store")


def test_partial_dependence_equals_the_closed_form(data):
    assert SM.continuous_axes(data) == ["arm_length_m", "nose_radius_m"]
    inputs = SM.surrogate_inputs(data, data.ok)
    assert inputs == ["arm_length_m", "nose_radius_m", "delta_i_target_deg"]
    sur = SM.Surrogates(data.ok, inputs)
    frame = SM.partial_dependence_frame(data, "arm_length_m", sur)
    assert sorted(frame.delta_i_target_deg.unique()) == [8, 12]   # one curve per Δi
    ok = data.ok
    for di, g in frame.groupby("delta_i_target_deg"):
        # the curve at Δi fixed: f(L) + 30 mean(r_n over the runs) + 10 Δi
        want = 500 + f_arm(g.arm_length_m) + 30 * ok.nose_radius_m.mean() + 10 * di
        assert np.max(np.abs(g.dv_total_mps - want)) < 0.5     # of an 80 m/s range
        assert g.arm_length_m.min() == pytest.approx(ok.arm_length_m.min())
        assert g.arm_length_m.max() == pytest.approx(ok.arm_length_m.max())


def _gid(fig, gid):
    return [c for ax in fig.axes for c in ax.collections + ax.lines if c.get_gid() == gid]


def test_figure_scatters_runs_marks_refine_designs_and_failures(data):
    runs = data.runs.copy()
    ok_keys = runs.key[runs.status == "ok"].tolist()
    refined = ok_keys[:3]
    runs.loc[runs.key.isin(refined), "design_origin"] = "refine-0001"
    sur = SM.Surrogates(data.ok, SM.surrogate_inputs(data, data.ok))
    fig = SM.fig_sampled_effect(data, "arm_length_m", runs, sur)
    ax = fig.axes[0]                                        # ΔV total
    assert ax.get_title().startswith("ΔV total")
    sample = [c for c in _gid(fig, SM.SAMPLE_GID) if c.axes is ax]
    refine = [c for c in _gid(fig, SM.REFINE_GID) if c.axes is ax]
    n_sample = sum(len(c.get_offsets()) for c in sample)
    got = sorted(float(x) for c in refine for x, _ in c.get_offsets())
    want = sorted(runs.set_index("key").loc[refined].arm_length_m)
    assert got == pytest.approx(want)
    assert n_sample + len(got) == len(ok_keys)             # every ok run, once
    failed = runs[runs.status != "ok"]
    assert len(failed) > 0 and (data.runs.nose_radius_m[data.runs.status != "ok"] > 0.78).all()
    crosses = [c for c in _gid(fig, SM.FAILED_GID) if c.axes is ax]
    assert sorted(x for c in crosses for x, _ in c.get_offsets()) == \
        pytest.approx(sorted(failed.arm_length_m))
    curves = [c for c in _gid(fig, SM.PD_GID) if c.axes is ax]
    assert len(curves) == 2 and len(curves[0].get_xdata()) == SM.PD_POINTS
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_report_section_draws_sampled_parameters_continuously(data, tmp_path, monkeypatch):
    import matplotlib.figure
    from test_report_readability import MIN_PT, _capture, _inside, _shown_pt

    from tradespace.report.build import _Builder, _effects_sections
    from tradespace.report.document import to_markdown

    saved = {}
    original = matplotlib.figure.Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        result = original(self, fname, *args, **kwargs)
        if str(fname).endswith(".png"):
            saved[str(fname)] = _capture(self, fname, kwargs)
        return result

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    b = _Builder(data, tmp_path)
    (tmp_path / "tables").mkdir(exist_ok=True)
    (tmp_path / "figures").mkdir(exist_ok=True)
    _effects_sections(b)
    md = to_markdown(b.blocks)
    assert "partial dependence" in md and "hollow diamonds" in md
    csv = pd.read_csv(tmp_path / "tables" / "effects_arm_length_m.csv")
    assert list(csv.columns[:2]) == ["arm_length_m", "dv_total_mps"]
    assert len(csv) == 2 * SM.PD_POINTS
    # the grid axis keeps its means
    grid = pd.read_csv(tmp_path / "tables" / "effects_delta_i_target_deg.csv")
    assert "n_runs" in grid
    # readable where shown: no text under 8 pt on an 880 px page, legend inside
    (s,) = [v for k, v in saved.items() if k.endswith("effects_arm_length_m.png")]
    assert min(_shown_pt(s, f) for f, _, _ in s.texts) >= MIN_PT
    assert s.legends and all(_inside(bx, s.fig_box) for bx in s.legends)


def test_a_sampled_parameter_never_gives_one_curve_per_sample(tmp_path):
    """Without a [grid] axis there is one curve per panel, whichever sampled parameter
    the panel is against: the other sampled parameter's values are samples, not levels
    (drawing one curve per sampled value made the panels unreadable)."""
    study = loads_study(STUDY.replace("delta_i_target_deg = [8, 12]", "")
                        .replace("[grid]\n", "[mission]\ndelta_i_target_deg = 10\n"))
    run_study(study, tmp_path / "store", executor="serial", solver=additive)
    d = load_study_data(study, tmp_path / "store")
    sur = SM.Surrogates(d.ok, SM.surrogate_inputs(d, d.ok))
    import matplotlib.pyplot as plt

    for axis in ("arm_length_m", "nose_radius_m"):
        fig = SM.fig_sampled_effect(d, axis, d.runs, sur)
        curves = [c for c in _gid(fig, SM.PD_GID) if c.axes is fig.axes[0]]
        assert len(curves) == 1
        plt.close(fig)
