"""The report's sensitivity re-solves use the job's own configuration: for a study with
a binding heat-rate limit the re-solved baseline equals the stored row (the limit is
not dropped), and it obeys the limit on the re-integrated trajectory."""

from __future__ import annotations

import math

import pytest

from tradespace.pipeline.config import JobConfig
from tradespace.pipeline.run import run_study
from tradespace.report.data import load_study_data
from tradespace.report.sensitivity import VARIANTS, measure_sensitivity, variant_config
from tradespace.study import loads_study

#: Δi = 10° with the reference vehicle peaks near 79 W/cm² unconstrained (max-L/D bands);
#: 72 W/cm² binds and raises the ΔV (the heating-limit trade's measured curve).
LIMITED = """
name = "sens_limit"
[mission]
delta_i_target_deg = 10.0
max_heat_rate_w_cm2 = 72.0
"""


def test_variant_config_keeps_limits_and_boxes():
    params = loads_study(LIMITED + "interface_alt_max_km = 130\n").jobs[0].params
    base = JobConfig.from_params(params)
    assert base.problem.limits.heat_rate_w_cm2 == 72.0
    assert base.problem.boxes.interface_alt_max_m == 130e3
    no_nose = next(v for v in VARIANTS if v.name == "no_nose")
    cfg = variant_config(params, no_nose)
    assert cfg.problem.vehicle.nose is False and base.problem.vehicle.nose is True
    assert cfg.problem.limits == base.problem.limits and cfg.problem.boxes == base.problem.boxes
    assert cfg.options == base.options and cfg.problem.target == base.problem.target


def test_sensitivity_baseline_equals_store_with_a_heat_rate_limit(tmp_path):
    study = loads_study(LIMITED)
    summary = run_study(study, tmp_path / "store", executor="serial", progress=False)
    assert summary.ok == 1
    data = load_study_data(study, tmp_path / "store")
    row = data.ok.iloc[0]
    # the limit binds: the stored peak is at the limit (nodes; dense ≤ 0.5 % above)
    assert row.peak_heat_rate_w_cm2 == pytest.approx(72.0, rel=5e-3)
    baseline = tuple(v for v in VARIANTS if v.name == "baseline")
    frame = measure_sensitivity(data, tmp_path / "out", variants=baseline, log=lambda *_: None)
    b = frame[frame.variant == "baseline"].iloc[0]
    assert bool(b.success)
    for col in ("dv_total_mps", "delta_i_deg", "peak_heat_rate_w_cm2", "heat_load_kj_cm2"):
        assert b[col] == pytest.approx(float(row[col]), rel=1e-6), col
    assert not math.isnan(b.dv_total_mps)


def test_no_nose_resolve_raises_the_savings(tmp_path):
    """The README's explanation of the gap to the paper's savings: without the nose's
    drag the shell's L/D is higher (the hemisphere adds drag only, docs/model.md §3)
    and the re-solved skip saves more. Checked on the re-solve itself: the no-nose
    variant's solve succeeds on the same target, costs less ΔV, saves more, and the
    aero table's L/D for it is the shell's alone, C_L / (C_D − ΔC_D_nose), computed
    here from the baseline's coefficients."""
    from tradespace.model.aero import aeroshell_coefficients
    from tradespace.model.constants import DEG

    study = loads_study('name = "sens_nose"\n[mission]\ndelta_i_target_deg = 10.0\n')
    assert run_study(study, tmp_path / "store", executor="serial", progress=False).ok == 1
    data = load_study_data(study, tmp_path / "store")
    chosen = tuple(v for v in VARIANTS if v.name in ("baseline", "no_nose"))
    frame = measure_sensitivity(data, tmp_path / "out", variants=chosen, log=lambda *_: None)
    b = frame[frame.variant == "baseline"].iloc[0]
    n = frame[frame.variant == "no_nose"].iloc[0]
    assert bool(b.success) and bool(n.success)
    assert n.delta_i_deg == pytest.approx(10.0, abs=1e-6)
    assert n.dv_total_mps < b.dv_total_mps
    assert n.savings_pct > b.savings_pct and n.savings_parking_pct > b.savings_parking_pct
    import pandas as pd

    aero = pd.read_csv(tmp_path / "out" / "aero_reference.csv")
    u = [70 * DEG if k in (0, 4) else 18 * DEG for k in range(8)]
    c = aeroshell_coefficients(u, 10 * DEG)
    ld_shell = float(c.CL) / (float(c.CD) - float(c.CD_nose))
    row = aero[(aero.variant == "no_nose") & (aero.alpha_deg == 10.0)].iloc[0]
    assert row.LD == pytest.approx(ld_shell, rel=1e-9)
    base = aero[(aero.variant == "baseline") & (aero.alpha_deg == 10.0)].iloc[0]
    assert base.LD == pytest.approx(float(c.CL) / float(c.CD), rel=1e-9) and base.LD < row.LD
