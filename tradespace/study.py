"""Study files: a TOML description of a trade study, expanded into solver jobs.

A study file names the study, fixes the base vehicle, mission and solver options,
and lists grid axes; every combination of axis values is one job::

    name = "paper_case1"

    [vehicle]                      # the paper's Table 2 vehicle
    n_arms = 8
    arm_length_m = 4.52
    nose_radius_m = 0.5
    mass_kg = 1250.0

    [mission]
    mode = "max_ld"                # or "free"

    [solver]
    n_intervals = 50

    [grid]                         # any parameter may be an axis
    delta_i_target_deg = { start = 1, stop = 25, step = 1 }   # stop included
    # n_arms = [6, 8, 10]
    # mid_alt_band_km = [[50, 60], [60, 70], "none"]

Every parameter has a default (:data:`PARAMS`); a value is given either once in its
section or as a ``[grid]`` axis, never both. Exactly one of ``delta_i_target_deg``
and ``heading_target_deg`` must be set. Errors (:class:`StudyError`) name the file,
the key, the value and what is allowed.

Each job has a stable key (:func:`job_key`): the first 16 hex digits of the SHA-256
of the canonical JSON of its problem parameters and :data:`MODEL_VERSION`. The
effort limits ``max_iter`` and ``max_wall_s`` are not part of the key, so raising
them and running ``--retry-failed`` re-runs only the failures.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10: the backport
    import tomli as tomllib

from .validation import InputError, check_choice, check_int, check_range

#: Version of the physical model and solver formulation. Part of every job key: bump it
#: when a change to the physics or the solver changes results, so that stored results
#: of the old model are not mistaken for current ones (they stay in the store, as rows
#: whose keys are no longer in the study).
MODEL_VERSION = "1"

#: Number of hex digits of a job key (64 bits: collisions are negligible below 10^8 jobs).
KEY_LENGTH = 16

MODES = ("max_ld", "free")
OBJECTIVES = ("interface", "interface_sum", "mission")
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")


class StudyError(InputError):
    """An invalid study file: names the file, the key, the value and what is allowed."""

    def __init__(self, source: str, field: str, value: Any, allowed: str):
        super().__init__(field, value, allowed)
        self.source = str(source)
        self.args = (f"{self.source}: {self.args[0]}",)

    def __str__(self) -> str:
        return self.args[0]


class StudySyntaxError(StudyError):
    """The file is not valid TOML."""

    def __init__(self, source: str, detail: str):
        super().__init__(source, "<file>", None, f"not valid TOML: {detail}")
        self.args = (f"{self.source}: not valid TOML: {detail}",)


# ---------------------------------------------------------------- parameters

def _float_in(lo, hi, *, lo_open=False, hi_open=False, unit=""):
    def check(field, value):
        return _canon_float(check_range(field, value, lo, hi, lo_open=lo_open, hi_open=hi_open,
                                        unit=unit))
    check.numeric = True
    return check


def _optional(check):
    """Accept None (or "none") as "unset", else apply ``check``."""
    def opt(field, value):
        if value is None or (isinstance(value, str) and value.lower() == "none"):
            return None
        return check(field, value)
    opt.numeric = getattr(check, "numeric", False)
    return opt


def _int_in(lo, hi):
    def check(field, value):
        if isinstance(value, float) and not value.is_integer():
            raise InputError(field, value, "must be an integer")
        return check_int(field, value, lo, hi)
    check.numeric = True
    check.integer = True
    return check


def _choice(choices):
    def check(field, value):
        if not isinstance(value, str):
            raise InputError(field, value, f"must be a string, one of {list(choices)}")
        return check_choice(field, value, choices)
    return check


def _bool(field, value):
    if not isinstance(value, bool):
        raise InputError(field, value, "must be true or false")
    return value


def _band(field, value):
    """A midpoint altitude band: [min_km, max_km] in 20–130 km, or "none"."""
    if value is None or value == "none":
        return None
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise InputError(field, value, 'must be [min_km, max_km] or "none"')
    lo = _canon_float(check_range(f"{field}[0]", value[0], 20.0, 130.0, unit="km"))
    hi = _canon_float(check_range(f"{field}[1]", value[1], 20.0, 130.0, unit="km"))
    if not lo < hi:
        raise InputError(field, list(value), "needs min < max (both in [20 km, 130 km])")
    return (lo, hi)


@dataclass(frozen=True)
class Param:
    """A study parameter: its section, default, check (→ canonical value) and role."""

    name: str
    section: str
    default: Any
    check: Callable[[str, Any], Any]
    doc: str
    in_key: bool = True
    #: False for optional parameters added after keys were first issued: while unset
    #: (None) they are left out of the key, so adding them changed no existing key
    key_when_unset: bool = True

    @property
    def numeric(self) -> bool:
        return getattr(self.check, "numeric", False)

    @property
    def integer(self) -> bool:
        return getattr(self.check, "integer", False)


#: Every study parameter, in canonical order.
PARAMS: dict[str, Param] = {p.name: p for p in (
    Param("mode", "mission", "max_ld", _choice(MODES),
          '"max_ld": controls banded around the max-L/D shape; "free": full control box'),
    Param("delta_i_target_deg", "mission", None, _float_in(0, 60, lo_open=True, unit="deg"),
          "target inclination change, (0, 60] deg"),
    Param("heading_target_deg", "mission", None, _float_in(-180, 180, unit="deg"),
          "target final heading, [-180, 180] deg (0 = east, + toward north)"),
    Param("n_arms", "vehicle", 8, _int_in(3, 24), "number of arms, integer in [3, 24]"),
    Param("arm_length_m", "vehicle", 4.52, _float_in(0.5, 20, lo_open=True, unit="m"),
          "arm length, (0.5, 20] m"),
    Param("nose_radius_m", "vehicle", 0.5, _float_in(0.05, 3, unit="m"),
          "nose radius, [0.05, 3] m"),
    Param("mass_kg", "vehicle", 1250.0, _float_in(10, 1e5, lo_open=True, unit="kg"),
          "vehicle mass, (10, 1e5] kg"),
    Param("mid_alt_band_km", "mission", None, _band,
          'midpoint altitude band [min, max] in 20-130 km, or "none"'),
    Param("parking_alt_km", "mission", 500.0, _float_in(130, 40000, lo_open=True, unit="km"),
          "parking-orbit altitude, (130, 40000] km"),
    Param("objective", "mission", "interface", _choice(OBJECTIVES),
          '"interface": minimise dv_deorbit^2 + dv_recirc^2 at 130 km (paper); '
          '"interface_sum": dv_deorbit + dv_recirc; "mission": the squares of the mission '
          "budget's burns from/to the parking orbit"),
    Param("interface_alt_max_km", "mission", None, _optional(_float_in(130, 300, unit="km")),
          "upper bound of the entry and exit interface altitude, [130, 300] km; unset = "
          "(28)'s r >= R + 130 km with a 300 km guard; 130 fixes the interface at Table 2's "
          "130 km", key_when_unset=False),
    Param("max_heat_rate_w_cm2", "mission", None, _optional(_float_in(0, 1e5, lo_open=True,
          unit="W/cm^2")), "limit on the stagnation heat rate, (0, 1e5] W/cm^2, or unset",
          key_when_unset=False),
    Param("max_dynamic_pressure_kpa", "mission", None, _optional(_float_in(0, 1e4, lo_open=True,
          unit="kPa")), "limit on the dynamic pressure, (0, 1e4] kPa, or unset",
          key_when_unset=False),
    Param("max_load_factor_g", "mission", None, _optional(_float_in(0, 100, lo_open=True,
          unit="g")), "limit on the aerodynamic load factor, (0, 100] g, or unset",
          key_when_unset=False),
    Param("max_heat_load_kj_cm2", "mission", None, _optional(_float_in(0, 1e4, lo_open=True,
          unit="kJ/cm^2")), "limit on the total heat load, (0, 1e4] kJ/cm^2, or unset",
          key_when_unset=False),
    Param("n_intervals", "solver", 50, _int_in(10, 200),
          "multiple-shooting intervals, integer in [10, 200]"),
    Param("multistart", "solver", False, _bool, "try several initial guesses, keep the best"),
    Param("arm_band_deg", "solver", 2.0, _float_in(0, 52, lo_open=True, unit="deg"),
          "max_ld: half-width of the arm band around 70/18 deg, (0, 52] deg"),
    Param("alpha_band_deg", "solver", 1.0, _float_in(0, 20, lo_open=True, unit="deg"),
          "max_ld: half-width of the alpha band around max-L/D alpha, (0, 20] deg"),
    Param("bank_band_deg", "solver", 30.0, _float_in(0, 180, lo_open=True, unit="deg"),
          "max_ld: half-width of the bank band around 90 deg, (0, 180] deg"),
    Param("max_iter", "solver", 1000, _int_in(1, 100000),
          "IPOPT iteration limit (not part of the key)", in_key=False),
    Param("max_wall_s", "solver", 120.0, _float_in(0, 86400, lo_open=True, unit="s"),
          "per-job wall-time limit, (0, 86400] s (not part of the key)", in_key=False),
)}

SECTIONS = ("vehicle", "mission", "solver")
TOP_LEVEL = ("name", "description", *SECTIONS, "grid")
TARGETS = ("delta_i_target_deg", "heading_target_deg")

#: Names of the parameters passed to the solver, in canonical order (the band is split).
JOB_PARAMS: tuple[str, ...] = tuple(itertools.chain.from_iterable(
    ("mid_alt_min_km", "mid_alt_max_km") if n == "mid_alt_band_km" else (n,) for n in PARAMS))
#: Parameters the key is computed from.
KEY_PARAMS: tuple[str, ...] = tuple(
    n for n in JOB_PARAMS if PARAMS.get(n, PARAMS["mid_alt_band_km"]).in_key)

#: Axes along which a neighbour's solution cannot seed a warm start, because the NLP's
#: dimensions differ (number of arm controls, number of intervals).
WARM_INCOMPATIBLE_AXES = frozenset({"n_arms", "n_intervals"})


def _canon_float(v) -> float:
    """Round to 12 significant digits so that 0.1 + 0.2 and 0.3 give one key."""
    x = float(f"{float(v):.12g}")
    return 0.0 if x == 0.0 else x


def job_params(values: dict[str, Any]) -> dict[str, Any]:
    """Solver parameters (canonical order) from study-level values (band as a pair)."""
    out = {}
    for n in PARAMS:
        v = values.get(n, PARAMS[n].default)
        if n == "mid_alt_band_km":
            out["mid_alt_min_km"], out["mid_alt_max_km"] = (None, None) if v is None else v
        else:
            out[n] = v
    return out


def canonical_json(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def job_key(params: dict[str, Any], model_version: str = MODEL_VERSION) -> str:
    """Stable key of a job: sha256 of the canonical problem parameters + model version."""
    problem = {n: params.get(n) for n in KEY_PARAMS
               if n in params or PARAMS.get(n) is None or PARAMS[n].key_when_unset}
    problem = {n: v for n, v in problem.items()
               if not (v is None and n in PARAMS and not PARAMS[n].key_when_unset)}
    text = canonical_json({"model_version": model_version, "params": problem})
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_LENGTH]


# ---------------------------------------------------------------- study and jobs

@dataclass(frozen=True, eq=False)
class Job:
    """One solve: its key, position in the grid and canonical solver parameters."""

    key: str
    index: int
    coords: tuple[int, ...]
    params: dict[str, Any]
    axes: tuple[str, ...] = ()

    def label(self) -> str:
        """The job's axis values, e.g. ``delta_i_target_deg=5 n_arms=8``."""
        vals = job_axis_values(self)
        return " ".join(f"{a}={_fmt(v)}" for a, v in vals.items()) or "(single job)"


def job_axis_values(job: Job) -> dict[str, Any]:
    out = {}
    for a in job.axes:
        if a == "mid_alt_band_km":
            lo = job.params["mid_alt_min_km"]
            out[a] = None if lo is None else (lo, job.params["mid_alt_max_km"])
        else:
            out[a] = job.params[a]
    return out


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, tuple):
        return "[" + ",".join(_fmt(x) for x in v) + "]"
    if v is None:
        return "none"
    return str(v)


@dataclass(frozen=True, eq=False)
class Study:
    """A validated study: fixed values and grid axes (each axis sorted)."""

    name: str
    fixed: dict[str, Any]
    axes: dict[str, tuple]
    description: str = ""
    source: str = "<study>"
    model_version: str = MODEL_VERSION

    @cached_property
    def jobs(self) -> tuple[Job, ...]:
        """All jobs, in grid order (the last axis varies fastest)."""
        return expand_grid(self)

    @property
    def n_jobs(self) -> int:
        return math.prod(len(v) for v in self.axes.values())

    @cached_property
    def by_key(self) -> dict[str, Job]:
        return {j.key: j for j in self.jobs}

    @cached_property
    def max_n_arms(self) -> int:
        return max(j.params["n_arms"] for j in self.jobs)

    def neighbours(self, exclude_axes=()) -> dict[str, tuple[str, ...]]:
        """Neighbour graph: key → keys of jobs one step away along one axis."""
        return neighbour_graph(self, exclude_axes)

    @cached_property
    def warm_neighbours(self) -> dict[str, tuple[str, ...]]:
        """Neighbours whose solution can seed a warm start (same NLP dimensions)."""
        return neighbour_graph(self, WARM_INCOMPATIBLE_AXES)


def expand_grid(study: Study) -> tuple[Job, ...]:
    """Every combination of axis values, as jobs with stable keys."""
    names = tuple(study.axes)
    jobs = []
    ranges = [range(len(study.axes[a])) for a in names]
    for index, coords in enumerate(itertools.product(*ranges)):
        values = dict(study.fixed)
        values.update({a: study.axes[a][i] for a, i in zip(names, coords, strict=True)})
        params = job_params(values)
        jobs.append(Job(job_key(params, study.model_version), index, coords, params, names))
    keys = [j.key for j in jobs]
    if len(set(keys)) != len(keys):  # pragma: no cover - would need a hash collision
        raise RuntimeError(f"{study.source}: two jobs share a key")
    return tuple(jobs)


def neighbour_graph(study: Study, exclude_axes=()) -> dict[str, tuple[str, ...]]:
    """Adjacency along each axis: jobs whose coordinates differ by 1 on exactly one axis."""
    names = tuple(study.axes)
    by_coords = {j.coords: j.key for j in study.jobs}
    out = {}
    for j in study.jobs:
        nbrs = []
        for a, name in enumerate(names):
            if name in exclude_axes:
                continue
            for step in (-1, 1):
                c = list(j.coords)
                c[a] += step
                k = by_coords.get(tuple(c))
                if k is not None:
                    nbrs.append(k)
        out[j.key] = tuple(nbrs)
    return out


# ---------------------------------------------------------------- parsing

def load_study(path: str | Path) -> Study:
    """Read and validate a study file (raises :class:`StudyError`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise StudyError(str(path), "<file>", str(path), f"cannot be read: {exc}") from None
    return loads_study(text, source=str(path))


def loads_study(text: str, source: str = "<string>") -> Study:
    """Parse and validate study TOML text; ``source`` names it in errors."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudySyntaxError(source, str(exc)) from None
    return parse_study(data, source)


def _unknown(source, field, value, allowed, name):
    hint = difflib.get_close_matches(name, allowed, n=1)
    where = f"did you mean {hint[0]!r}? " if hint else ""
    return StudyError(source, field, value, f"unknown key; {where}allowed: {', '.join(allowed)}")


def _check(source, field, check, value):
    try:
        return check(field, value)
    except StudyError:
        raise
    except InputError as exc:
        raise StudyError(source, exc.field, exc.value, exc.allowed) from None


def parse_study(data: dict, source: str = "<dict>") -> Study:
    """Validate a parsed study table (the TOML document as a dict)."""
    for k, v in data.items():
        if k not in TOP_LEVEL:
            raise _unknown(source, k, v, TOP_LEVEL, k)
    name = data.get("name")
    if name is None:
        raise StudyError(source, "name", None, "required: the study's name (its store "
                         "directory), e.g. name = \"my_trade\"")
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise StudyError(source, "name", name, "must be a string of letters, digits, '_', "
                         "'-' or '.', starting with a letter or digit")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise StudyError(source, "description", description, "must be a string")

    fixed: dict[str, Any] = {}
    for section in SECTIONS:
        table = data.get(section, {})
        if not isinstance(table, dict):
            raise StudyError(source, section, table, f"must be a table [{section}]")
        allowed = [n for n, p in PARAMS.items() if p.section == section]
        for k, v in table.items():
            field_name = f"{section}.{k}"
            if k not in allowed:
                if k in PARAMS:
                    raise StudyError(source, field_name, v, f"{k} belongs in "
                                     f"[{PARAMS[k].section}] (or [grid])")
                raise _unknown(source, field_name, v, allowed, k)
            fixed[k] = _check(source, field_name, PARAMS[k].check, v)

    grid = data.get("grid", {})
    if not isinstance(grid, dict):
        raise StudyError(source, "grid", grid, "must be a table [grid] of axes")
    axes: dict[str, tuple] = {}
    for k, spec in grid.items():
        field_name = f"grid.{k}"
        if k not in PARAMS:
            raise _unknown(source, field_name, spec, list(PARAMS), k)
        if k in fixed:
            raise StudyError(source, field_name, spec, f"duplicate axis: {k} is also set in "
                             f"[{PARAMS[k].section}]; give it in one place")
        axes[k] = _axis_values(source, field_name, PARAMS[k], spec)

    given = [t for t in TARGETS if fixed.get(t) is not None or t in axes]
    if len(given) != 1:
        raise StudyError(source, "mission.delta_i_target_deg", None if not given else given,
                         "give exactly one of delta_i_target_deg / heading_target_deg "
                         "(in [mission] or as a [grid] axis)")
    # canonical order of axes, independent of the order in the file
    ordered = {n: axes[n] for n in PARAMS if n in axes}
    return Study(name=name, fixed=fixed, axes=ordered, description=description, source=source)


def _axis_values(source, field, param: Param, spec) -> tuple:
    if isinstance(spec, dict):
        values = _range_values(source, field, param, spec)
    elif isinstance(spec, list):
        if param.name == "mid_alt_band_km" and len(spec) == 2 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in spec):
            raise StudyError(source, field, spec, "an axis of bands is a list of bands, e.g. "
                             "[[50, 60]] (a single band belongs in [mission])")
        values = [_check(source, f"{field}[{i}]", param.check, v) for i, v in enumerate(spec)]
    else:
        raise StudyError(source, field, spec, "a grid axis is a list of values or a "
                         "{start, stop, step} range (a single value belongs in "
                         f"[{param.section}])")
    if not values:
        raise StudyError(source, field, spec, "empty grid: an axis needs at least one value")
    seen = set()
    for v in values:
        if v in seen:
            raise StudyError(source, field, spec, f"duplicate value {_fmt(v)} in the axis")
        seen.add(v)
    if param.name in ("mode", "objective"):
        return tuple(values)           # categorical: keep the file's order
    return tuple(sorted(values, key=lambda v: (v is not None, v)))


def _range_values(source, field, param: Param, spec: dict) -> list:
    if not param.numeric:
        raise StudyError(source, field, spec, "a {start, stop, step} range needs a numeric "
                         "parameter; give a list")
    allowed = ("start", "stop", "step", "num")
    for k in spec:
        if k not in allowed:
            raise _unknown(source, f"{field}.{k}", spec[k], list(allowed), k)
    for k in ("start", "stop"):
        if k not in spec:
            raise StudyError(source, field, spec, "a range needs start, stop and one of step "
                             "or num")
        v = spec[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise StudyError(source, f"{field}.{k}", v, "must be a finite number")
    if ("step" in spec) == ("num" in spec):
        raise StudyError(source, field, spec, "a range needs exactly one of step or num")
    start, stop = float(spec["start"]), float(spec["stop"])
    if stop < start:
        raise StudyError(source, f"{field}.stop", spec["stop"], f"empty grid: stop must be "
                         f">= start = {spec['start']}")
    if "step" in spec:
        step = spec["step"]
        if isinstance(step, bool) or not isinstance(step, (int, float)) or not step > 0:
            raise StudyError(source, f"{field}.step", step, "must be a number > 0")
        n = math.floor((stop - start) / step + 1e-9) + 1
        raw = [start + i * step for i in range(min(n, 100_001))]
    else:
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise StudyError(source, f"{field}.num", num, "must be an integer >= 1")
        n = num
        raw = [start] if num == 1 else [start + (stop - start) * i / (num - 1)
                                        for i in range(min(num, 100_001))]
    if n > 100_000:
        raise StudyError(source, field, spec, "at most 100000 values per axis")
    if param.integer:
        raw = [round(v) if abs(v - round(v)) < 1e-9 else v for v in raw]
    return [_check(source, f"{field}[{i}]", param.check, v) for i, v in enumerate(raw)]


def study_summary(study: Study) -> str:
    """A few lines describing the study's grid (for --dry-run)."""
    lines = [f"study {study.name} ({study.source}): {study.n_jobs} jobs"]
    if study.description:
        lines.append(f"  {study.description}")
    for a, vals in study.axes.items():
        shown = ", ".join(_fmt(v) for v in vals[:8]) + (", …" if len(vals) > 8 else "")
        lines.append(f"  axis {a}: {len(vals)} values [{shown}]")
    fixed = job_params(study.fixed)
    skip = set(study.axes) | ({"mid_alt_min_km", "mid_alt_max_km"}
                              if "mid_alt_band_km" in study.axes else set())
    fixed_txt = " ".join(f"{k}={_fmt(v)}" for k, v in fixed.items()
                         if k not in skip and not (k in TARGETS and v is None))
    lines.append(f"  fixed: {fixed_txt}")
    return "\n".join(lines)
