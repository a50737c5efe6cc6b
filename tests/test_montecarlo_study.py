"""The [dispersions] and [guidance] sections of a study file: validated like every
other section (a bad value names its field and the allowed range, exit 2 in the CLI),
keyed apart from the jobs (a study keeps its job keys when they are added), and in
agreement with the flight core that consumes them."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from tradespace.cli import app
from tradespace.model.dispersions import Dispersions
from tradespace.ocp import guidance as G
from tradespace.store.schema import SAMPLE_OUTCOMES
from tradespace.study import StudyError, load_study, loads_study
from tradespace.study.montecarlo import MonteCarlo, sample_key
from tradespace.study.parameters import GUIDANCE_KINDS, MC_PARAMS

pytestmark = pytest.mark.property

ROOT = Path(__file__).resolve().parents[1]
BASE = """
name = "mc"
[mission]
delta_i_target_deg = 10.0
[grid]
mode = ["rigid", "max_ld"]
"""
MC = """
[dispersions]
n = 8
density_bias_sigma = 0.2
[guidance]
kind = "open_loop"
"""


def _without_montecarlo(text: str) -> str:
    return text.split("[dispersions]")[0]


@pytest.mark.parametrize("name", ["robustness"])
def test_the_sections_change_no_job_key(name):
    text = (ROOT / "studies" / f"{name}.toml").read_text()
    with_mc = loads_study(text)
    without = loads_study(_without_montecarlo(text))
    assert with_mc.montecarlo is not None and without.montecarlo is None
    assert list(with_mc.iter_keys()) == list(without.iter_keys())
    assert len(set(with_mc.iter_keys())) == 12


def test_a_committed_study_without_the_sections_keeps_its_keys():
    # the keys the paper's case 1 was stored under: computed from its parameters alone
    from tradespace.study import job_key

    study = load_study(ROOT / "studies" / "paper_case1.toml")
    assert study.montecarlo is None
    assert [j.key for j in study.jobs] == [job_key(j.params) for j in study.jobs]


@pytest.mark.parametrize("section, key, value, allowed", [
    ("dispersions", "n", 0, "[1, 100000]"),
    ("dispersions", "lift_sigma", 0.3, "[0, 0.25]"),
    ("dispersions", "entry_fpa_sigma_deg", -0.1, "[0 deg, 5 deg]"),
    ("dispersions", "density_correlation_km", 0.01, "[0.1 km, 1000 km]"),
    ("dispersions", "seed", 1.5, "integer"),
    ("guidance", "kind", '"closed"', "['open_loop', 'replan']"),
    ("guidance", "replan_s", 0, "(0 s, 600 s]"),
    ("guidance", "estimate_density", 1, "true or false"),
    ("dispersions", "sigma", 0.1, "unknown key"),
])
def test_bad_values_are_refused_naming_the_field(section, key, value, allowed):
    other = "guidance" if section == "dispersions" else "dispersions"
    text = BASE + f"\n[{section}]\n{key} = {value}\n[{other}]\n"
    with pytest.raises(StudyError) as exc:
        loads_study(text)
    assert f"{section}.{key}" in str(exc.value)
    assert allowed in str(exc.value)


def test_guidance_without_dispersions_is_refused():
    with pytest.raises(StudyError, match=r"guidance.*needs a \[dispersions\] table"):
        loads_study(BASE + '\n[guidance]\nkind = "replan"\n')


def test_the_cli_exits_2_naming_the_field(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(BASE + "\n[dispersions]\ndrag_sigma = 2.0\n")
    res = CliRunner().invoke(app, ["run", str(f), "--dry-run", "--store", str(tmp_path)])
    assert res.exit_code == 2
    assert "dispersions.drag_sigma" in res.output and "[0, 0.25]" in res.output


def test_the_settings_key_follows_every_setting_but_n():
    base = loads_study(BASE + MC).montecarlo
    more = loads_study(BASE + MC.replace("n = 8", "n = 50")).montecarlo
    other_sigma = loads_study(BASE + MC.replace("0.2", "0.25")).montecarlo
    other_law = loads_study(BASE + MC.replace('"open_loop"', '"replan"')).montecarlo
    assert more.n == 50 and more.key == base.key          # raising n keeps the samples
    assert len({base.key, other_sigma.key, other_law.key}) == 3
    keys = {sample_key(r, m, i) for r in ("a", "b") for m in (base.key, other_sigma.key)
            for i in range(3)}
    assert len(keys) == 12


def test_defaults_are_the_registrys_and_the_flight_core_accepts_them():
    mc = MonteCarlo.from_values()
    assert mc.dispersions == {n: p.default for n, p in MC_PARAMS.items()
                              if p.section == "dispersions"}
    assert Dispersions(**mc.dispersions).n == 200
    g = G.Guidance(**mc.guidance)
    assert (g.kind, g.replan_s, g.estimate_density) == ("replan", 20.0, False)


def test_the_choices_agree_with_the_flight_core():
    assert GUIDANCE_KINDS == G.GUIDANCE_KINDS
    assert SAMPLE_OUTCOMES == G.OUTCOMES


def test_dry_run_names_the_monte_carlo(tmp_path):
    f = tmp_path / "mc.toml"
    f.write_text(BASE + MC)
    res = CliRunner().invoke(app, ["run", str(f), "--dry-run", "--store", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "Monte Carlo: 8 dispersed flights per ok design (up to 16)" in res.output


def test_a_codesign_study_with_dispersions_is_refused():
    """The replans fly one fixed design; a study with [optimize] finds a design per job,
    so its Monte Carlo is refused, naming the section."""
    text = (ROOT / "studies" / "codesign.toml").read_text() + MC
    with pytest.raises(StudyError, match=r"dispersions.*a Monte Carlo flies fixed designs"):
        loads_study(text)
