"""The study-parameter registry is the one definition of every parameter: each has a
check, a description and a runs column of the right type, the committed docs list it,
and nothing in the schema or the study parser exists without it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pyarrow as pa
import pytest

from tradespace.model.validation import InputError
from tradespace.store import schema as sch
from tradespace.study import loads_study
from tradespace.study import parameters as P

ROOT = Path(__file__).resolve().parents[1]
ARROW = {"double": pa.float64(), "int32": pa.int32(), "bool": pa.bool_(),
         "string": pa.string(), "dictionary": pa.dictionary(pa.int32(), pa.string())}
#: a value no parameter accepts, per kind
BAD = {"float": "text", "int": 2.5, "bool": "yes", "choice": 3, "band": [1, 2, 3],
       "datetime": "2024-13-01"}


def registry_problems(params: dict, columns, studies_md: str, database_md: str) -> list[str]:
    """Every disagreement between a registry, the runs columns and the committed docs."""
    problems = []
    by_name = {c.name: c for c in columns}
    for p in params.values():
        if not callable(p.check):
            problems.append(f"{p.name}: no check")
        if not p.description.strip() or not p.allowed.strip():
            problems.append(f"{p.name}: no description or allowed range")
        if f"`{p.name}`" not in studies_md:
            problems.append(f"{p.name}: missing from docs/studies.md")
        for col in p.columns:
            c = by_name.get(col)
            if c is None:
                problems.append(f"{p.name}: no runs column {col}")
                continue
            if c.type != ARROW[P.KINDS[p.kind]]:
                problems.append(f"{col}: column type {c.type} for a {p.kind} parameter")
            if c.unit != p.unit:
                problems.append(f"{col}: column unit {c.unit!r} != parameter unit {p.unit!r}")
            if c.group != ("parameter" if p.in_key else "effort"):
                problems.append(f"{col}: group {c.group} but in_key={p.in_key}")
            if f"`{col}`" not in database_md:
                problems.append(f"{col}: missing from docs/database.md")
    owned = {col for p in params.values() for col in p.columns}
    for c in columns:
        if c.group in ("parameter", "effort") and c.name != "params_json" and c.name not in owned:
            problems.append(f"runs column {c.name} has no registry parameter")
    return problems


def _docs():
    return ((ROOT / "docs" / "studies.md").read_text(encoding="utf-8"),
            (ROOT / "docs" / "database.md").read_text(encoding="utf-8"))


def test_registry_columns_and_docs_agree():
    assert registry_problems(P.PARAMS, sch.RUNS_COLUMNS, *_docs()) == []


def test_a_parameter_without_column_or_doc_is_caught():
    """The check above can fail: a parameter added only to the registry (with the schema
    and docs as committed), and a parameter column with no registry entry."""
    new = P.Param("wing_span_m", "vehicle", "float", "m", 2.0, "[1 m, 3 m]", "Span.", lo=1,
                  hi=3)
    problems = registry_problems({**P.PARAMS, new.name: new}, sch.RUNS_COLUMNS, *_docs())
    assert "wing_span_m: missing from docs/studies.md" in problems
    assert "wing_span_m: no runs column wing_span_m" in problems
    orphan = sch.Column("old_knob", pa.float64(), "", "A removed parameter.", "parameter")
    problems = registry_problems(P.PARAMS, (*sch.RUNS_COLUMNS, orphan), *_docs())
    assert problems == ["runs column old_knob has no registry parameter"]
    wrong = dataclasses.replace(P.PARAMS["n_arms"], kind="float")
    problems = registry_problems({**P.PARAMS, "n_arms": wrong}, sch.RUNS_COLUMNS, *_docs())
    assert problems == ["n_arms: column type int32 for a float parameter"]


@pytest.mark.parametrize("name", list(P.PARAMS))
def test_each_check_accepts_its_default_and_names_the_field(name):
    p = P.PARAMS[name]
    if p.default is not None:
        assert p.check(f"x.{name}", p.default) == p.default
    with pytest.raises(InputError) as err:
        p.check(f"x.{name}", BAD[p.kind])
    assert err.value.field.startswith(f"x.{name}")


@pytest.mark.parametrize("name", [n for n, p in P.PARAMS.items() if p.numeric])
def test_numeric_range_ends(name):
    """The allowed range is the one the docs state: the ends in, just outside out."""
    p = P.PARAMS[name]
    span = p.hi - p.lo
    inside_lo = p.lo + (span * 1e-6 if p.lo_open else 0.0)
    if p.integer:
        inside_lo = int(p.lo)
    assert p.check(name, inside_lo) is not None
    assert p.check(name, p.hi) is not None or p.hi == p.unset_value  # the unset value: null
    below = p.lo if p.lo_open else p.lo - max(1.0, span * 1e-3)
    for bad in (below, p.hi + max(1.0, span * 1e-3)):
        with pytest.raises(InputError, match=name):
            p.check(name, int(bad) if p.integer else bad)


def test_study_defaults_are_the_registry_defaults():
    s = loads_study('name = "d"\n[mission]\ndelta_i_target_deg = 5\n')
    params = s.jobs[0].params
    for name, p in P.PARAMS.items():
        for col in p.columns:
            if name != "delta_i_target_deg":
                expected = p.default if p.kind != "band" else None
                assert params[col] == expected, col


def test_model_defaults_come_from_the_registry():
    """The model dataclasses' defaults are the registry's (one place for each value)."""
    from tradespace.model.aero import MorphingAeroshell
    from tradespace.ocp import ControlBands, SolveOptions

    v = MorphingAeroshell()
    for name in ("n_arms", "arm_length_m", "nose_radius_m", "mass_kg"):
        assert getattr(v, name) == P.default(name), name
    b = ControlBands()
    assert (b.arm_deg, b.alpha_deg, b.bank_deg) == (
        P.default("arm_band_deg"), P.default("alpha_band_deg"), P.default("bank_band_deg"))
    o = SolveOptions()
    assert o.n_intervals == P.default("n_intervals")
    assert o.max_iter == P.default("max_iter")
    assert o.parking_alt_m == P.default("parking_alt_km") * 1e3
    assert o.objective == P.default("objective")
