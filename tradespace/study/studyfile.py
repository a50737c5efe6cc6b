"""Study files: a TOML description of a trade study, read and validated into a
:class:`~tradespace.study.jobs.Study` (its jobs and their keys: :mod:`tradespace.study.jobs`),
and the summary ``run --dry-run`` prints of it.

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

A ``[design]`` table samples numeric parameters instead (:mod:`tradespace.study.design`).
Every parameter is defined once, with its default, unit and allowed range, in the
registry :data:`tradespace.study.parameters.PARAMS` (reference: ``docs/studies.md``); a
value is given either once in its section or as a ``[grid]`` axis, never both. Exactly
one of ``delta_i_target_deg`` and ``heading_target_deg`` must be set. Errors
(:class:`StudyError`) name the file, the key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import os
import re
import stat
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10: the backport
    import tomli as tomllib

from ..model.validation import InputError
from . import design as dz
from .jobs import MSIS_ONLY, REPORT_KEYS, Study, format_value, swept_axes
from .montecarlo import MonteCarlo
from .parameters import (
    MC_PARAMS,
    MC_SECTIONS,
    OPTIMIZABLE,
    OPTIMIZE_SECTION,
    PARAMS,
    SECTIONS,
    TARGETS,
    Param,
    job_params,
    optimize_bound_names,
)

#: A study name (its store directory), matched in full (``re.fullmatch``: no trailing
#: newline); it must not end in a dot either.
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")

#: Default cap on the number of jobs of a study (the product of its axis lengths); a
#: larger study is refused before anything is expanded (``--max-jobs`` raises it).
MAX_JOBS = 1_000_000

#: Parameters that are study-wide (how the run goes), never a [grid] axis.
FIXED_ONLY = frozenset({"warm_start", "nlp_solver"})

#: At most this many values per grid axis.
MAX_AXIS_VALUES = 100_000

#: Largest study file read [bytes] (a study file is a few kB; an axis of many values is
#: a {start, stop, step} range).
MAX_STUDY_BYTES = 1 << 20

#: At most this many parts in a dotted key or table header (a study file needs 3:
#: ``design.bounds.NAME``); deeper keys are refused before the TOML parser, whose time
#: grows with the square of a key's parts.
MAX_KEY_PARTS = 8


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


#: Top-level keys of a study file.
TOP_LEVEL = ("name", "description", *SECTIONS, "grid", "design", "optimize", "report",
             *MC_SECTIONS)


# ---------------------------------------------------------------- parsing

def load_study(path: str | Path, *, max_jobs: int | None = MAX_JOBS) -> Study:
    """Read and validate a study file (raises :class:`StudyError`).

    The file must be a regular file (not a device, FIFO or directory) of at most
    :data:`MAX_STUDY_BYTES` bytes of UTF-8 text (a byte-order mark is allowed). A study
    of more than ``max_jobs`` jobs is refused before anything is expanded (None: no
    cap).
    """
    path = Path(path)
    raw = _read_study_bytes(path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        bad = raw[exc.start:exc.start + 1]
        raise StudySyntaxError(str(path), f"not UTF-8 text (byte 0x{bad.hex()} at offset "
                               f"{exc.start}); save the file as UTF-8") from None
    study = loads_study(text, source=str(path), max_jobs=max_jobs)
    return dataclasses.replace(study, source_hash=hashlib.sha256(raw).hexdigest())


def _read_study_bytes(path: Path) -> bytes:
    """The bytes of the study file ``path``, which must be a regular file of at most
    :data:`MAX_STUDY_BYTES` bytes (a device or FIFO is refused without reading from it
    or waiting for it); any other problem is a :class:`StudyError`."""
    def refuse(why: str) -> StudyError:
        return StudyError(str(path), "<file>", str(path), why)

    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise refuse(f"cannot be read: {exc.strerror or exc}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            what = "a directory" if stat.S_ISDIR(mode) else "a device, FIFO or socket"
            raise refuse(f"not a regular file ({what}); give a study file (TOML)")
        with os.fdopen(fd, "rb", closefd=False) as f:
            raw = f.read(MAX_STUDY_BYTES + 1)
    except OSError as exc:
        raise refuse(f"cannot be read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if len(raw) > MAX_STUDY_BYTES:
        raise refuse(_too_large())
    return raw


def _too_large() -> str:
    return (f"too large: a study file may have at most {MAX_STUDY_BYTES} bytes (give long "
            "axes as {start, stop, step} ranges)")


def _check_key_depth(text: str, source: str) -> None:
    """Refuse a dotted key or table header of more than :data:`MAX_KEY_PARTS` parts,
    before the TOML parser sees it (linear in the text; it may also count a key-like
    text in a comment or string)."""
    for n, line in enumerate(text.splitlines(), 1):
        if line.count(".") < MAX_KEY_PARTS - 1:
            continue
        head = line.lstrip()
        keys = [head.split("]", 1)[0]] if head.startswith("[") else []
        keys += [seg.rpartition("{")[2].rpartition(",")[2] for seg in line.split("=")[:-1]]
        parts = max((k.count(".") + 1 for k in keys), default=0)
        if parts > MAX_KEY_PARTS:
            raise StudyError(source, f"<line {n}>", f"a dotted key of {parts} parts",
                             f"a key may have at most {MAX_KEY_PARTS} parts (a study file "
                             "needs at most 3: design.bounds.NAME)")


def loads_study(text: str, source: str = "<string>", *,
                max_jobs: int | None = MAX_JOBS) -> Study:
    """Parse and validate study TOML text; ``source`` names it in errors. Text of more
    than :data:`MAX_STUDY_BYTES` bytes, or with a dotted key of more than
    :data:`MAX_KEY_PARTS` parts, is refused before it is parsed."""
    if text.startswith("\ufeff"):   # a UTF-8 byte-order mark
        text = text[1:]
    if len(text) > MAX_STUDY_BYTES or len(text.encode("utf-8", "replace")) > MAX_STUDY_BYTES:
        raise StudyError(source, "<file>", f"{len(text)} characters", _too_large())
    _check_key_depth(text, source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudySyntaxError(source, str(exc)) from None
    except (ValueError, RecursionError, OverflowError) as exc:  # e.g. nesting too deep
        raise StudySyntaxError(source, f"{type(exc).__name__}: {exc}") from None
    return parse_study(data, source, max_jobs=max_jobs)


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
    except OverflowError:
        raise StudyError(source, field, _clip(value), "too large to be a number") from None


def _finite(v) -> bool:
    """A finite real number (bools excluded); huge integers are not."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def _clip(v, n: int = 40):
    """``v`` for an error message, long texts (e.g. a 400-digit integer) shortened."""
    text = repr(v)
    return v if len(text) <= n else text[:n] + "…"


def parse_study(data: dict, source: str = "<dict>", *,
                max_jobs: int | None = MAX_JOBS) -> Study:
    """Validate a parsed study table (the TOML document as a dict).

    Raises :class:`StudyError` for every invalid input (never another exception), and
    for a study of more than ``max_jobs`` jobs (None: no cap).
    """
    try:
        study = _parse_study(data, source, max_jobs)
        text = json.dumps(data, sort_keys=True, ensure_ascii=False, separators=(",", ":"),
                          default=str)
        return dataclasses.replace(study, source_hash=hashlib.sha256(text.encode()).hexdigest())
    except StudyError:
        raise
    except (TypeError, ValueError, OverflowError, ArithmeticError, RecursionError) as exc:
        raise StudyError(source, "<file>", None, f"a value cannot be used "
                         f"({type(exc).__name__}: {exc})") from None


def _parse_study(data: dict, source: str, max_jobs: int | None) -> Study:
    if not isinstance(data, dict):
        raise StudyError(source, "<file>", None, "must be a TOML table")
    name, description = _name_and_description(source, data)
    fixed = _fixed_values(source, data)
    axes = _grid_axes(source, data.get("grid", {}), fixed)
    design = None
    if "design" in data:
        design, design_axes = _parse_design(source, data["design"], fixed, axes)
        axes.update(design_axes)
    _check_target(source, fixed, axes, design)
    _check_msis_applies(source, fixed, axes, design)
    _check_mass_model(source, fixed, axes, design)
    if "optimize" in data:
        fixed.update(_parse_optimize(source, data["optimize"], fixed, axes, design))
    _check_gross_mass(source, fixed, axes)
    # canonical order of axes, independent of the order in the file
    ordered = {n: axes[n] for n in PARAMS if n in axes}
    _check_size(source, ordered, design, max_jobs)
    report = _report_options(source, data.get("report", {}))
    mc = _montecarlo(source, data)
    if design is None:
        return Study(name=name, fixed=fixed, axes=ordered, description=description,
                     source=source, report=report, montecarlo=mc)
    return Study(name=name, fixed=fixed, axes=swept_axes(ordered, design),
                 description=description, source=source, report=report, design=design,
                 grid_axes=ordered, montecarlo=mc)


def _montecarlo(source: str, data: dict) -> MonteCarlo | None:
    """The checked ``[dispersions]`` and ``[guidance]`` tables (None without
    ``[dispersions]``; ``[guidance]`` alone is refused: it guides dispersed flights, and
    so is ``[dispersions]`` beside ``[optimize]``: the replans fly a fixed design)."""
    if "dispersions" not in data:
        if "guidance" in data:
            raise StudyError(source, "guidance", data["guidance"], "[guidance] sets how "
                             "dispersed flights are guided: it needs a [dispersions] table")
        return None
    if "optimize" in data:
        raise StudyError(source, "dispersions", data["dispersions"], "a Monte Carlo flies "
                         "fixed designs; a study with [optimize] finds them: fly its optimal "
                         "designs (the optimal_* columns) as the [vehicle] or grid of a "
                         "study of their own")
    values = {}
    for section in MC_SECTIONS:
        table = data.get(section, {})
        if not isinstance(table, dict):
            raise StudyError(source, section, table, f"must be a table [{section}]")
        allowed = [n for n, p in MC_PARAMS.items() if p.section == section]
        for k, v in table.items():
            if k not in allowed:
                raise _unknown(source, f"{section}.{k}", v, allowed, k)
            values[k] = _check(source, f"{section}.{k}", MC_PARAMS[k].check, v)
    return MonteCarlo.from_values(values)


def _name_and_description(source: str, data: dict) -> tuple[str, str]:
    """The study's ``name`` and ``description``, after refusing unknown top-level keys."""
    for k, v in data.items():
        if k not in TOP_LEVEL:
            raise _unknown(source, k, v, TOP_LEVEL, k)
    name = data.get("name")
    if name is None:
        raise StudyError(source, "name", None, "required: the study's name (its store "
                         "directory), e.g. name = \"my_trade\"")
    if not isinstance(name, str) or not NAME_RE.fullmatch(name):
        raise StudyError(source, "name", name, "must be a string of letters, digits, '_', "
                         "'-' or '.', starting with a letter or digit")
    if name.endswith("."):
        raise StudyError(source, "name", name, "must not end in '.' (it names the store "
                         "directory, and some file systems drop trailing dots)")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise StudyError(source, "description", description, "must be a string")
    return name, description


def _fixed_values(source: str, data: dict) -> dict[str, Any]:
    """The checked values of the ``[vehicle]``, ``[mission]`` and ``[solver]`` tables,
    each key in its own section."""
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
    return fixed


def _grid_axes(source: str, grid, fixed: dict[str, Any]) -> dict[str, tuple]:
    """The ``[grid]`` axes (file order), none of them also a fixed value."""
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
        if PARAMS[k].section == OPTIMIZE_SECTION:
            raise StudyError(source, field_name, spec, f"{k} is set through the "
                             "[optimize] table (variables, bounds, multistart), not an axis")
        if k in FIXED_ONLY:
            raise StudyError(source, field_name, spec, f"{k} is a fixed value of "
                             f"[{PARAMS[k].section}] (it applies to the whole run), not an axis")
        axes[k] = _axis_values(source, field_name, PARAMS[k], spec)
    return axes


def _check_target(source: str, fixed: dict, axes: dict, design: dz.Design | None) -> None:
    """Exactly one of the targets (Δi or heading) is set, fixed, swept or sampled."""
    given = [t for t in TARGETS if fixed.get(t) is not None or t in axes
             or (design is not None and t in design.names)]
    if len(given) != 1:
        raise StudyError(source, "mission.delta_i_target_deg", None if not given else given,
                         "give exactly one of delta_i_target_deg / heading_target_deg "
                         "(in [mission], as a [grid] axis or in [design.bounds])")


def _check_msis_applies(source: str, fixed: dict, axes: dict,
                        design: dz.Design | None) -> None:
    """The NRLMSIS inputs are given only where they apply: with ``atmosphere =
    "nrlmsis"`` fixed, or beside an ``atmosphere`` [grid] axis that has "nrlmsis" (its
    other atmospheres' jobs leave them unset); never sampled beside an atmosphere axis."""
    sampled = design.names if design is not None else ()
    given = [(f"{PARAMS[k].section}.{k}", fixed[k]) for k in MSIS_ONLY
             if fixed.get(k) is not None]
    given += [(f"grid.{k}", list(axes[k])) for k in MSIS_ONLY if k in axes]
    given += [(f"design.bounds.{k}", None) for k in MSIS_ONLY if k in sampled]
    if not given:
        return
    field_name, value = given[0]
    rule = 'applies only with atmosphere = "nrlmsis"'
    if "atmosphere" in axes:
        if "nrlmsis" not in axes["atmosphere"]:
            names = [a or "exponential" for a in axes["atmosphere"]]
            raise StudyError(source, field_name, value, f"{rule}, which the atmosphere "
                             f"axis {names} does not have")
        if any(k in sampled for k in MSIS_ONLY):
            raise StudyError(source, field_name, value, f"{rule}: sample it with "
                             'atmosphere = "nrlmsis" fixed, not beside an atmosphere axis')
        return
    atmosphere = fixed.get("atmosphere") or "exponential"
    if atmosphere != "nrlmsis":
        raise StudyError(source, field_name, value, f"{rule} (this study's atmosphere is "
                         f'"{atmosphere}"): remove it, or set atmosphere = "nrlmsis"')


def _check_mass_model(source: str, fixed: dict, axes: dict, design: dz.Design | None) -> None:
    """A study with sized jobs (``mass_model = "sized"``, fixed or on an axis) gives every
    one of them a ``payload_mass_kg`` and does not vary ``mass_kg``, which the sized model
    ignores (a ``mass_kg`` axis would only repeat the same solve under several keys)."""
    sampled = design.names if design is not None else ()
    if fixed.get("mass_model") != "sized" and "sized" not in axes.get("mass_model", ()):
        return
    where = ("[vehicle] mass_model = \"sized\"" if fixed.get("mass_model") == "sized"
             else "the [grid] axis mass_model has \"sized\"")
    if "payload_mass_kg" in axes and None in axes["payload_mass_kg"]:
        raise StudyError(source, "grid.payload_mass_kg", list(axes["payload_mass_kg"]),
                         f"{where}: every sized job needs a payload, so the axis must not "
                         "contain \"none\"")
    if (fixed.get("payload_mass_kg") is None and "payload_mass_kg" not in axes
            and "payload_mass_kg" not in sampled):
        raise StudyError(source, "vehicle.payload_mass_kg", None, f"required: {where}, and "
                         "a sized vehicle is its payload plus the sized components; give "
                         "payload_mass_kg in [vehicle] (kg, > 0), as a [grid] axis or in "
                         "[design.bounds]")
    varied = ([("grid.mass_kg", list(axes["mass_kg"]))] if "mass_kg" in axes else []) + (
        [("design.bounds.mass_kg", list(design.bounds[design.names.index("mass_kg")]))]
        if "mass_kg" in sampled else [])
    if varied:
        field_name, value = varied[0]
        raise StudyError(source, field_name, value, f"{where}: the sized "
                         "model sets the entry mass itself and ignores mass_kg, so "
                         "varying it repeats the same solve under several keys; vary "
                         "payload_mass_kg instead (or use mass_model = \"fixed\")")


#: The optional ``[report]`` key naming a grid study a co-design study's report compares
#: its optima with (a study file relative to this one; absent: no comparison).
REPORT_BASELINE = "baseline"

#: Keys of the ``[optimize]`` table.
OPTIMIZE_KEYS = ("variables", "bounds", "multistart")


def _parse_optimize(source: str, table, fixed: dict, axes: dict,
                    design: dz.Design | None) -> dict[str, Any]:
    """The ``[optimize]`` table (co-design): the job parameters of its variables' bounds
    (``optimize_<stem>_min/max_<unit>``) and of ``multistart``. A variable is one of
    :data:`OPTIMIZABLE`, given nowhere else, with ``[lo, hi]`` (lo <= hi; equal bounds
    fix it) inside its allowed range."""
    if not isinstance(table, dict):
        raise StudyError(source, "optimize", table, "must be a table [optimize]")
    for k, v in table.items():
        if k not in OPTIMIZE_KEYS:
            raise _unknown(source, f"optimize.{k}", v, list(OPTIMIZE_KEYS), k)
    names = table.get("variables")
    if (not isinstance(names, list) or not names or len(set(map(str, names))) != len(names)
            or not all(isinstance(n, str) for n in names)):
        raise StudyError(source, "optimize.variables", names, "required: a list of distinct "
                         f"parameter names, each one of {list(OPTIMIZABLE)}")
    bounds = table.get("bounds")
    if not isinstance(bounds, dict):
        raise StudyError(source, "optimize.bounds", bounds, "required: a table "
                         "[optimize.bounds] of name = [lo, hi] for every variable")
    for k, v in bounds.items():
        if k not in names:
            raise StudyError(source, f"optimize.bounds.{k}", v, f"{k} is not in "
                             f"optimize.variables {names}")
    out: dict[str, Any] = {}
    for name in names:
        out.update(_optimize_variable(source, name, bounds.get(name), fixed, axes, design))
    ms = table.get("multistart", 1)
    out["optimize_multistart"] = _check(source, "optimize.multistart",
                                        PARAMS["optimize_multistart"].check, ms)
    return out


def _optimize_variable(source: str, name: str, spec, fixed: dict, axes: dict,
                       design: dz.Design | None) -> dict[str, Any]:
    """The bound parameters of one ``[optimize]`` variable (see :func:`_parse_optimize`)."""
    f = f"optimize.bounds.{name}"
    if name not in OPTIMIZABLE:
        kind = PARAMS[name].kind if name in PARAMS else "unknown"
        raise StudyError(source, "optimize.variables", name, f"{name} ({kind}) cannot be "
                         f"optimised: one of {list(OPTIMIZABLE)} (an integer parameter such "
                         "as n_arms stays a [grid] axis)")
    p = PARAMS[name]
    where = ("set in [vehicle]" if name in fixed else "a [grid] axis" if name in axes
             else "sampled in [design.bounds]" if design is not None and name in design.names
             else None)
    if where is not None:
        raise StudyError(source, f, spec, f"{name} is also {where}; an optimised parameter "
                         f"is given only by its bounds, each {p.allowed}")
    if not isinstance(spec, list) or len(spec) != 2:
        raise StudyError(source, f, spec, f"required: [lo, hi] with lo <= hi, each {p.allowed}")
    lo, hi = (_check(source, f, p.check, v) for v in spec)
    if lo is None or hi is None or not lo <= hi:
        raise StudyError(source, f, spec, f"needs numbers lo <= hi, each {p.allowed}")
    return dict(zip(optimize_bound_names(name), (lo, hi), strict=True))


def _check_gross_mass(source: str, fixed: dict, axes: dict) -> None:
    """``objective = "gross_mass"`` (fixed or on an axis) needs a sized mass and
    ``isp_s``; a sized study with [optimize] needs the gross-mass objective (the sizing
    closure is inside the NLP only there), a fixed-mass one another objective."""
    objectives = axes.get("objective", (fixed.get("objective"),))
    sized = fixed.get("mass_model") == "sized" and "mass_model" not in axes
    if "gross_mass" in objectives:
        if not sized:
            raise StudyError(source, "mission.objective", "gross_mass", "needs [vehicle] "
                             'mass_model = "sized" (the entry mass is sized in the NLP)')
        if fixed.get("isp_s") is None and "isp_s" not in axes:
            raise StudyError(source, "mission.isp_s", None, 'required by objective = '
                             f'"gross_mass": {PARAMS["isp_s"].allowed}')
    if fixed.get("optimize_multistart") is None:
        return
    if sized and set(objectives) != {"gross_mass"}:
        raise StudyError(source, "mission.objective", list(objectives), 'a sized study with '
                         '[optimize] needs objective = "gross_mass" (the sized mass enters '
                         "the NLP there)")
    if "mass_model" in axes:
        raise StudyError(source, "grid.mass_model", list(axes["mass_model"]), "with "
                         "[optimize] the mass model is fixed in [vehicle]")


def _check_size(source: str, axes: dict[str, tuple], design: dz.Design | None,
                max_jobs: int | None) -> None:
    """Refuse a study of more than ``max_jobs`` jobs (None: no cap), before expanding it."""
    n_jobs = math.prod(len(v) for v in axes.values()) * (
        design.n_designs if design is not None else 1)
    if max_jobs is not None and n_jobs > max_jobs:
        sizes = " × ".join(([f"{design.n_designs} designs"] if design is not None else [])
                           + [f"{a} {len(v)}" for a, v in axes.items()])
        raise StudyError(source, "grid", f"{n_jobs} jobs ({sizes})",
                         f"at most {max_jobs} jobs; shrink the grid or raise the cap "
                         "with --max-jobs")


def _parse_design(source, table, fixed, axes) -> tuple[dz.Design | None, dict[str, tuple]]:
    """The ``[design]`` table: a sampled :class:`~tradespace.study.design.Design`, or for
    ``kind = "grid"`` the grid axes it expands into."""
    kind, n, seed = _design_header(source, table)
    bounds = _design_bounds(source, table.get("bounds"), fixed, axes)
    names = tuple(n for n in PARAMS if n in bounds)
    bnds = tuple(bounds[n] for n in names)
    if kind == "grid":
        return None, _grid_design_axes(source, n, names, bnds)
    values = dz.sample_values(kind, n, seed, names, bnds)
    if len(set(values)) != len(values):
        raise StudyError(source, "design.n", n, "some sampled designs coincide (only "
                         "integer parameters are sampled and n exceeds their "
                         "combinations, or the bounds are too narrow): lower n, or use "
                         'kind = "grid"')
    return dz.Design(kind, n, seed, names, bnds, tuple(values), (kind,) * n), {}


def _design_header(source: str, table) -> tuple[str, int, int]:
    """``kind``, ``n`` and ``seed`` of the ``[design]`` table, after refusing unknown
    keys."""
    if not isinstance(table, dict):
        raise StudyError(source, "design", table, "must be a table [design]")
    for k, v in table.items():
        if k not in dz.DESIGN_KEYS:
            raise _unknown(source, f"design.{k}", v, list(dz.DESIGN_KEYS), k)
    kind = table.get("kind")
    if kind not in dz.KINDS:
        raise StudyError(source, "design.kind", kind, f"required: one of {list(dz.KINDS)}")
    n = table.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= dz.MAX_SAMPLES:
        raise StudyError(source, "design.n", _clip(n), f"required: the number of designs, "
                         f"an integer in [1, {dz.MAX_SAMPLES}]")
    seed = table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise StudyError(source, "design.seed", _clip(seed), "must be an integer >= 0 "
                         "(default 0)")
    return kind, n, seed


def _design_bounds(source: str, bounds_t, fixed: dict, axes: dict) -> dict[str, tuple]:
    """The ``[design.bounds]`` table: name → (lo, hi) of each sampled parameter, a
    numeric one given nowhere else, lo < hi both in its allowed range."""
    if not isinstance(bounds_t, dict) or not bounds_t:
        raise StudyError(source, "design.bounds", bounds_t, "required: a table "
                         "[design.bounds] of name = [lo, hi] for the sampled parameters")
    bounds = {}
    for k, spec in bounds_t.items():
        f = f"design.bounds.{k}"
        if k not in PARAMS:
            raise _unknown(source, f, spec, [n for n, p in PARAMS.items() if p.numeric], k)
        p = PARAMS[k]
        if p.section == OPTIMIZE_SECTION:
            raise StudyError(source, f, spec, f"{k} is set through the [optimize] table")
        if not p.numeric:
            raise StudyError(source, f, spec, f"{k} is a {p.kind} parameter; only numeric "
                             "(float or int) parameters can be sampled: give it in "
                             f"[{p.section}] or as a [grid] axis")
        if k in fixed:
            raise StudyError(source, f, spec, f"{k} is also set in [{p.section}]; give it "
                             "in one place")
        if k in axes:
            raise StudyError(source, f, spec, f"{k} is also a [grid] axis; give it in one "
                             "place")
        if not isinstance(spec, list) or len(spec) != 2:
            raise StudyError(source, f, spec, f"must be [lo, hi] with lo < hi, each "
                             f"{p.allowed}")
        lo = _check(source, f"{f}[0]", p.check, spec[0])
        hi = _check(source, f"{f}[1]", p.check, spec[1])
        if lo is None or hi is None:
            raise StudyError(source, f, spec, f"bounds must be numbers ({p.allowed})")
        if not lo < hi:
            raise StudyError(source, f, spec, "needs lo < hi")
        bounds[k] = (lo, hi)
    return bounds


def _grid_design_axes(source: str, n: int, names: tuple[str, ...],
                      bnds: tuple[tuple, ...]) -> dict[str, tuple]:
    """The grid axes of a ``kind = "grid"`` design: ``k`` levels of each bounded
    parameter, ``n = k^d``."""
    k = dz.grid_k(n, len(names))
    if k is None:
        raise StudyError(source, "design.n", n, f"a grid design of {len(names)} "
                         f"parameters needs n = k^{len(names)} (k levels each)")
    out = {}
    for name, (lo, hi) in zip(names, bnds, strict=True):
        levels = dz.grid_levels(name, lo, hi, k)
        if len(set(levels)) != len(levels):
            raise StudyError(source, f"design.bounds.{name}", [lo, hi],
                             f"{k} integer levels do not fit in [{lo}, {hi}]")
        out[name] = tuple(_check(source, f"design.bounds.{name}", PARAMS[name].check, v)
                          for v in levels)
    return out


def _report_options(source: str, table) -> dict:
    """The validated ``[report]`` table, defaults filled in."""
    if not isinstance(table, dict):
        raise StudyError(source, "report", table, "must be a table [report]")
    out = {k: v[0] for k, v in REPORT_KEYS.items()}
    for k, v in table.items():
        if k == REPORT_BASELINE:  # a study file, relative to this one (co-design reports)
            if not isinstance(v, str) or not v.endswith(".toml"):
                raise StudyError(source, f"report.{k}", v, "must be the file name of a "
                                 "study (.toml), relative to this study file")
            out[k] = v
            continue
        if k not in REPORT_KEYS:
            raise _unknown(source, f"report.{k}", v, [*REPORT_KEYS, REPORT_BASELINE], k)
        if v not in REPORT_KEYS[k]:
            raise StudyError(source, f"report.{k}", v,
                             f"must be one of {list(REPORT_KEYS[k])}")
        out[k] = v
    return out


def _axis_values(source, field, param: Param, spec) -> tuple:
    if isinstance(spec, dict):
        values = _range_values(source, field, param, spec)
    elif isinstance(spec, list):
        if param.kind == "band" and len(spec) == 2 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in spec):
            raise StudyError(source, field, spec, "an axis of bands is a list of bands, e.g. "
                             "[[50, 60]] (a single band belongs in [mission])")
        if len(spec) > MAX_AXIS_VALUES:
            raise StudyError(source, field, f"{len(spec)} values", f"at most "
                             f"{MAX_AXIS_VALUES} values per axis")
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
            raise StudyError(source, field, spec, f"duplicate value {format_value(v)} in the axis")
        seen.add(v)
    if param.categorical:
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
        if not _finite(v):
            raise StudyError(source, f"{field}.{k}", _clip(v), "must be a finite number")
    if ("step" in spec) == ("num" in spec):
        raise StudyError(source, field, spec, "a range needs exactly one of step or num")
    start, stop = float(spec["start"]), float(spec["stop"])
    if stop < start:
        raise StudyError(source, f"{field}.stop", spec["stop"], f"empty grid: stop must be "
                         f">= start = {spec['start']}")
    span = stop - start
    if not math.isfinite(span):
        raise StudyError(source, field, spec, "the range is too wide to be represented "
                         "(stop - start overflows)")
    if "step" in spec:
        step = spec["step"]
        if not _finite(step) or not step > 0:
            raise StudyError(source, f"{field}.step", _clip(step), "must be a finite "
                             "number > 0")
        count = (stop - start) / step + 1e-9
        if not math.isfinite(count) or count >= MAX_AXIS_VALUES:
            raise StudyError(source, field, spec, f"at most {MAX_AXIS_VALUES} values per "
                             f"axis (this range has about {count + 1:.3g}); use a larger "
                             "step")
        n = math.floor(count) + 1
        raw = [start + i * step for i in range(n)]
    else:
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise StudyError(source, f"{field}.num", _clip(num), "must be an integer >= 1")
        if num > MAX_AXIS_VALUES:
            raise StudyError(source, f"{field}.num", _clip(num), f"at most "
                             f"{MAX_AXIS_VALUES} values per axis")
        n = num
        raw = [start] if num == 1 else [start + span * i / (num - 1) for i in range(num)]
    if n > MAX_AXIS_VALUES:
        raise StudyError(source, field, spec, f"at most {MAX_AXIS_VALUES} values per axis")
    if param.integer:
        raw = [round(v) if abs(v - round(v)) < 1e-9 else v for v in raw]
    return [_check(source, f"{field}[{i}]", param.check, v) for i, v in enumerate(raw)]


def study_summary(study: Study) -> str:
    """A few lines describing the study's grid (for --dry-run)."""
    lines = [f"study {study.name} ({study.source}): {study.n_jobs} jobs"]
    if study.n_jobs < study.grid_size:
        lines.append(f"  ({study.grid_size} grid points; those of another atmosphere than "
                     "nrlmsis differ only in unset NRLMSIS inputs and are solved once)")
    if study.description:
        lines.append(f"  {study.description}")
    for a, vals in study.grid.items():
        shown = ", ".join(format_value(v) for v in vals[:8]) + (", …" if len(vals) > 8 else "")
        lines.append(f"  axis {a}: {len(vals)} values [{shown}]")
    lines += design_lines(study)
    fixed = job_params(study.fixed)
    skip = {c for a in study.axes for c in PARAMS[a].columns}
    fixed_txt = " ".join(f"{k}={format_value(v)}" for k, v in fixed.items()
                         if k not in skip and not (k in TARGETS and v is None))
    lines.append(f"  fixed: {fixed_txt}")
    mc = study.montecarlo
    if mc is not None:
        g = mc.guidance
        law = "open loop" if g["kind"] == "open_loop" else f"re-planned every {g['replan_s']:g} s"
        lines.append(f"  Monte Carlo: {mc.n} dispersed flights per ok design (up to "
                     f"{mc.n * study.n_jobs}), seed {mc.dispersions['seed']}, {law}; "
                     f"settings key {mc.key}")
    return "\n".join(lines)


def design_lines(study: Study, limit: int = 20) -> list[str]:
    """The sampled designs of a study, one line each (the first ``limit``; for
    --dry-run)."""
    d = study.design
    if d is None:
        return []
    bounds = ", ".join(f"{n} in [{format_value(lo)}, {format_value(hi)}]"
                       for n, (lo, hi) in zip(d.names, d.bounds, strict=True))
    added = d.n_designs - d.n
    lines = [f"  design: {d.kind}, n = {d.n}, seed = {d.seed}"
             + (f", + {added} refined" if added else "") + f"; {bounds}"]
    if study.grid:
        per = math.prod(len(v) for v in study.grid.values())
        lines.append(f"    each design at every grid point ({per} per design)")
    for i, (vals, origin) in enumerate(zip(d.values, d.origins, strict=True)):
        if i == limit:
            lines.append(f"    … and {d.n_designs - limit} more")
            break
        txt = " ".join(f"{n}={format_value(v)}" for n, v in zip(d.names, vals, strict=True))
        lines.append(f"    D{i + 1:<4d} {txt}" + ("" if origin == d.kind else f"  ({origin})"))
    return lines
