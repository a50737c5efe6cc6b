"""The sized-mass model (tradespace.model.sizing, docs/model.md §9) and its coupling to the
solve: component masses by hand, exact closure, monotonicity, consistency with the
run's heat load, and no key change for the fixed model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tradespace.model import sizing as Z
from tradespace.study import job_key
from tradespace.study.parameters import job_params

# the reference design (Table 2 geometry) with a 1000 kg payload and Q = 20 kJ/cm²
L, N, RN, PAYLOAD, Q = 4.52, 8, 0.5, 1000.0, 20.0


def _sum(payload, cols):
    """payload + the component columns, left to right in COMPONENTS order."""
    total = payload
    for k in Z.COMPONENTS:
        total += cols[f"mass_{k}_kg"]
    return total


@pytest.mark.closed_form
def test_component_masses_by_hand():
    m = Z.size_vehicle(PAYLOAD, N, L, RN, Q)
    assert m.arms == pytest.approx(8 * 2.0 * 4.52)                      # 72.32 kg
    # both arms at 70°: cos θ = cos²70° + sin²70° cos 45° = 0.741369, sin θ = 0.671105
    cos_t = math.cos(math.radians(70)) ** 2 + math.sin(math.radians(70)) ** 2 * math.sqrt(0.5)
    assert cos_t == pytest.approx(0.741369, abs=1e-6)
    panel = 0.5 * 4.52**2 * math.sqrt(1 - cos_t**2)                       # 6.8554 m²
    assert m.fabric == pytest.approx(8 * panel * 1.0) and m.fabric == pytest.approx(54.843, abs=1e-3)
    # σ_nose = 5 + 2 · (20 · 1e7 J/m²) / (50e6 J/kg) = 13 kg/m² over 2π 0.5² m²
    assert m.nose_tps == pytest.approx(13.0 * 2 * math.pi * 0.25)          # 20.42 kg
    assert m.actuators == 8 * 3.0
    assert m.entry_mass_kg == pytest.approx(1000 + 72.32 + 54.843 + 20.420 + 24.0, abs=2e-3)


@pytest.mark.closed_form
def test_fabric_area_is_the_panels_of_the_aero_model_at_full_extent():
    from tradespace.model.aero import aeroshell_panels

    u = [math.radians(70.0)] * N
    area = sum(float(p.area) for p in aeroshell_panels(u, L))
    assert Z.fabric_area_m2(L, N) == pytest.approx(area, rel=1e-12)


@pytest.mark.closed_form
def test_another_design_by_hand_and_its_exact_closure():
    """N = 6, L = 3.5 m, r_n = 0.3 m, Q = 35 kJ/cm², an 800 kg payload, by hand:
    arms 6 · 2.0 kg/m · 3.5 m = 42 kg; the angle θ between neighbouring arms at 70°:
    cos θ = cos²70° + sin²70° cos 60° = 0.116978 + 0.883022 · 0.5 = 0.558489, sin θ =
    0.829512, so the fabric is 6 · ½ · 3.5² · 0.829512 · 1.0 kg/m² = 30.4846 kg; the nose
    σ = 5 + 2 · (35 · 1e7 J/m²) / (50e6 J/kg) = 19 kg/m² over 2π · 0.3² = 0.565487 m²:
    10.7442 kg; actuators 6 · 3 = 18 kg; entry 800 + 42 + 30.4846 + 10.7442 + 18 =
    901.2288 kg. The stored columns add up to the stored entry mass exactly."""
    m = Z.size_vehicle(800.0, 6, 3.5, 0.3, 35.0)
    assert m.arms == pytest.approx(42.0, rel=1e-12)
    assert m.fabric == pytest.approx(30.4846, abs=1e-4)
    assert m.nose_tps == pytest.approx(19.0 * 2 * math.pi * 0.09, rel=1e-12)
    assert m.nose_tps == pytest.approx(10.7442, abs=1e-4)
    assert m.actuators == 18.0
    assert m.entry_mass_kg == pytest.approx(901.2288, abs=1e-4)
    c = m.columns()
    assert c["entry_mass_kg"] == _sum(800.0, c)
    assert c["payload_fraction"] == pytest.approx(800.0 / 901.2288, rel=1e-6)


def test_entry_mass_rises_with_arm_length_and_arm_count():
    by_length = [Z.size_vehicle(PAYLOAD, N, x, RN, Q).entry_mass_kg for x in (3.5, 4.5, 5.5)]
    by_count = [Z.size_vehicle(PAYLOAD, n, L, RN, Q).entry_mass_kg for n in (4, 6, 8, 12)]
    assert np.all(np.diff(by_length) > 0) and np.all(np.diff(by_count) > 0)
    heat = [Z.size_vehicle(PAYLOAD, N, L, RN, q).nose_tps for q in (0.0, 10.0, 30.0)]
    assert np.all(np.diff(heat) > 0)


def test_fixed_mass_model_changes_no_key():
    base = job_params({"delta_i_target_deg": 5.0})
    assert base["mass_model"] is None and base["payload_mass_kg"] is None
    from tradespace.study.parameters import PARAMS

    assert PARAMS["mass_model"].check("vehicle.mass_model", "fixed") is None
    assert job_key(dict(base, mass_model=None)) == job_key(
        {k: v for k, v in base.items() if k not in ("mass_model", "payload_mass_kg")})
    sized = dict(base, mass_model="sized", payload_mass_kg=1000.0)
    assert job_key(sized) != job_key(base)


def test_sized_mass_needs_a_payload():
    from tradespace.pipeline.config import JobConfig

    with pytest.raises(ValueError, match="payload_mass_kg"):
        JobConfig.from_params({"delta_i_target_deg": 5.0, "mass_model": "sized"})


@pytest.mark.end_to_end
def test_sized_run_is_consistent_with_its_heat_load():
    from tradespace.ocp import BuildCache
    from tradespace.pipeline.config import JobConfig
    from tradespace.pipeline.jobsolve import solution_result

    p = job_params({"delta_i_target_deg": 10.0, "mass_model": "sized", "payload_mass_kg": PAYLOAD,
                    "n_intervals": 30, "objective": "interface_sum"})
    cfg = JobConfig.from_params(p)
    sol = cfg.solve(cfg.solver(BuildCache()))
    assert sol.success, sol.message
    run = solution_result(sol).run
    q = run["heat_load_kj_cm2"]
    # the nose was sized for this run's own heat load, σ = 5 + 2 Q / (50 MJ/kg) over the
    # cap 2π r_n²; the heat-load-free components are the reference design's (by hand in
    # test_component_masses_by_hand), and the sum closes exactly
    assert run["mass_nose_tps_kg"] == pytest.approx(
        (5.0 + 2.0 * q * 1e7 / 50e6) * 2 * math.pi * RN**2, rel=1e-12)
    assert run["mass_arms_kg"] == pytest.approx(72.32, rel=1e-12)
    assert run["mass_fabric_kg"] == pytest.approx(54.843, abs=1e-3)
    assert run["mass_actuators_kg"] == 24.0
    assert run["entry_mass_kg"] == _sum(PAYLOAD, run)
    # the trajectory was flown with that mass, to the fixed point's tolerance (0.1 %)
    assert abs(sol.vehicle.mass_kg - run["entry_mass_kg"]) <= 1e-3 * run["entry_mass_kg"]
    assert run["sizing_iterations"] >= 2
    # the fixed model stores the given mass as the entry mass
    fixed = JobConfig.from_params(job_params({"delta_i_target_deg": 10.0, "n_intervals": 30}))
    fsol = fixed.solve(fixed.solver(BuildCache()))
    frun = solution_result(fsol).run
    assert frun["entry_mass_kg"] == 1250.0 and math.isnan(frun["payload_fraction"])
