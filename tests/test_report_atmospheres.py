"""The report's Atmospheres section: on a tiny store of real solves (exponential and
US 1976 at Δi = 5°, 10 intervals), its table against the store read with pandas, its sentences
against differences computed here, and nothing for a study of one atmosphere."""

from __future__ import annotations

import pandas as pd
import pytest

from tradespace.pipeline.run import run_study
from tradespace.report.atmospheres import atmosphere_sentences, atmospheres_section
from tradespace.report.build import _Builder, build_report
from tradespace.report.data import load_study_data
from tradespace.store import Store
from tradespace.study import loads_study

STUDY = """name = "atm"
[mission]
mode = "max_ld"
[solver]
n_intervals = 10
max_wall_s = 30.0
[grid]
delta_i_target_deg = [5.0]
atmosphere = ["exponential", "us76"]
"""


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("atm")
    study = loads_study(STUDY, "atm.toml")
    summary = run_study(study, root / "store", executor="serial", progress=False)
    assert summary.ok == 2
    build_report(study, root / "store", root / "report")
    runs = Store(root / "store").read_runs("atm")
    return root / "report", runs[runs.status == "ok"]


def test_table_equals_the_store(built):
    out, runs = built
    table = pd.read_csv(out / "tables" / "atmospheres.csv", float_precision="round_trip")
    assert len(table) == 2 and set(table.key) == set(runs.key)
    m = table.merge(runs, on="key", suffixes=("", "_store"))
    for c in ("dv_total_mps", "savings_pct", "peak_heat_rate_w_cm2", "peak_load_factor_g",
              "min_alt_km"):
        assert (m[c] == m[f"{c}_store"]).all(), c
    assert m.saving_mps.to_numpy() == pytest.approx(
        (m.dv_plane_change_mps_store - m.dv_total_mps_store).to_numpy(), rel=1e-12)
    names = runs.atmosphere.astype(object).where(runs.atmosphere.notna(), "exponential")
    assert sorted(m.variant) == sorted(names.map({"exponential": "exponential (paper)",
                                                  "us76": "US 1976"}))


def test_sentences_carry_the_differences(built):
    out, runs = built
    text = (out / "index.md").read_text()
    assert "## Atmospheres" in text and "figures/atmospheres.png" in text
    assert "(atmosphere = exponential)" in text      # the unset atmosphere by its name
    r = runs.assign(atm=runs.atmosphere.astype(object).fillna("exponential"))
    p = r.pivot(index="delta_i_target_deg", columns="atm")
    ddv = p.dv_total_mps.us76 - p.dv_total_mps.exponential
    heat = p.peak_heat_rate_w_cm2.us76 / p.peak_heat_rate_w_cm2.exponential
    dalt = p.min_alt_km.us76 - p.min_alt_km.exponential
    (ddv,), (heat,), (dalt,) = ddv, heat, dalt     # one Δi: one value, not a range
    assert f"US 1976: ΔV {ddv:+.1f} m/s" in text
    assert f"peak heat rate ×{heat:.2f}," in text
    assert f"lowest altitude {dalt:+.1f} km" in text


def test_no_section_for_one_atmosphere(tmp_path):
    study = loads_study('name = "one"\n[solver]\nn_intervals = 10\n[grid]\n'
                        "delta_i_target_deg = [5.0, 6.0]\n", "one.toml")
    run_study(study, tmp_path / "s", executor="serial", progress=False,
              solver="tradespace.pipeline.standin:closed_form_solve")
    b = _Builder(load_study_data(study, tmp_path / "s"), tmp_path / "r")
    atmospheres_section(b)
    assert b.blocks == [] and not (tmp_path / "r" / "tables" / "atmospheres.csv").exists()


def test_sentence_marks_a_skip_dearer_than_the_plane_change():
    frame = pd.DataFrame({
        "atmosphere": ["exponential", "nrlmsis", "nrlmsis"],
        "variant": ["exponential (paper)", "NRLMSIS F10.7 = 70", "NRLMSIS F10.7 = 250"],
        "delta_i_target_deg": [10.0, 10.0, 10.0],
        "dv_total_mps": [1000.0, 1400.0, 1250.0], "dv_plane_change_mps": [1364.0] * 3,
        "savings_pct": [26.7, -2.6, 8.4], "peak_heat_rate_w_cm2": [100.0, 150.0, 120.0],
        "peak_load_factor_g": [2.0, 5.0, 3.0], "min_alt_km": [80.0, 60.0, 65.0]})
    frame["saving_mps"] = frame.dv_plane_change_mps - frame.dv_total_mps
    text = atmosphere_sentences(frame, "delta_i_target_deg")
    assert "NRLMSIS F10.7 = 70: ΔV +400.0 m/s, saving -29.30 points, peak heat rate ×1.50, " \
           "peak load ×2.50, lowest altitude -20.0 km" in text
    assert "differ among themselves by at most 150.00 m/s in ΔV and 5.00 km" in text
    assert "costs more than the propulsive plane change at 130 km at NRLMSIS F10.7 = 70, " \
           "10° (-2.6 %)" in text
    assert "F10.7 = 250, 10°" not in text
