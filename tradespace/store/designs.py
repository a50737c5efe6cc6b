"""The designs ``tradespace refine`` added to a sampled study, stored beside its tables:
``STORE/NAME/designs/refine-NNNN.json``, one file per round, written atomically.

A stored round is used only if it is what :func:`write_refined` writes: a JSON object
whose ``round`` is the number in its file name, ``parameters`` a list of names and
``designs`` a list of designs of one value per parameter; when its parameters are the
study's sampled ones, each value must pass the parameter registry's check
(:data:`tradespace.study.parameters.PARAMS`) and lie within the study's
``[design.bounds]``. Anything else is refused with one line naming the file, the field
and what is allowed (:class:`DesignRoundError`, a bad input: exit 2); the file is never
changed (move it out of ``designs/`` to drop the round)."""

from __future__ import annotations

import contextlib
import json
import math
import re
from pathlib import Path

from ..model.validation import InputError
from ..study.parameters import PARAMS
from ..study.studyfile import StudyError
from .files import atomic_file, refuse_escapes
from .layout import fsync_dir

#: Directory of a study's added designs, inside its store directory.
DESIGNS_DIR = "designs"
_ROUND_FILE = re.compile(r"^refine-(\d{4,})\.json$")
_DROP_HINT = "move the file out of designs/ to drop the round"


class DesignRoundError(StudyError):
    """A stored refinement round that cannot be used: names the file, the field, the
    value and what is allowed (and how to drop the round)."""

    def __init__(self, source, field: str, value, allowed: str):
        super().__init__(source, field, value, f"{allowed}; {_DROP_HINT}")


class DesignFileError(DesignRoundError):
    """A stored refinement round that is not a JSON object at all."""

    def __init__(self, source, detail: str):
        super().__init__(source, "<file>", None, detail)
        self.args = (f"{self.source}: not a refinement round ({detail}); {_DROP_HINT}",)


def designs_dir(store, study_name: str):
    """``STORE/NAME/designs``: the designs ``tradespace refine`` added to a study."""
    if hasattr(store, "study_dir"):   # a Store (a Path's .root is its anchor)
        store = store.root
    return Path(store) / study_name / DESIGNS_DIR


def _load_round(f: Path) -> dict:
    """The record of one round file, its form checked (not yet its values)."""
    try:
        rec = json.loads(f.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise DesignFileError(f, f"not UTF-8 text: {exc.reason}") from None
    except ValueError as exc:
        raise DesignFileError(f, f"not valid JSON: {exc}") from None
    if not isinstance(rec, dict):
        raise DesignFileError(f, f"a JSON {type(rec).__name__}, not a JSON object")
    number = int(_ROUND_FILE.match(f.name).group(1))
    r = rec.get("round")
    if isinstance(r, bool) or r != number:
        raise DesignRoundError(f, "round", r, f"must be {number}, the number in the "
                               "file's name")
    names = rec.get("parameters")
    if not isinstance(names, list) or not names or \
            not all(isinstance(n, str) and n in PARAMS for n in names):
        raise DesignRoundError(f, "parameters", names, "must be a list of the sampled "
                               "parameters' names")
    designs = rec.get("designs")
    if not isinstance(designs, list):
        raise DesignRoundError(f, "designs", designs, "must be a list of designs")
    for i, d in enumerate(designs):
        if not isinstance(d, list) or len(d) != len(names):
            raise DesignRoundError(f, f"designs[{i}]", d, f"must be a list of "
                                   f"{len(names)} values (one per parameter: "
                                   f"{', '.join(names)})")
    return rec


def _rounds(store, study_name: str) -> list[tuple[Path, dict]]:
    """(file, record) of each stored round, in round order, its form checked."""
    d = designs_dir(store, study_name)
    refuse_escapes(d.parent)
    if not d.is_dir():
        return []
    out = []
    for f in sorted(d.glob("refine-*.json"), key=lambda f: (len(f.name), f.name)):
        if not _ROUND_FILE.match(f.name):
            continue
        try:
            out.append((f, _load_round(f)))
        except OSError as exc:
            raise DesignFileError(f, f"cannot be read: {exc.strerror or exc}") from None
    return out


def read_refined(store, study_name: str) -> list[dict]:
    """The stored refinement rounds of a study, in round order (each the JSON of
    :func:`write_refined`, its form checked: a :class:`DesignRoundError` otherwise)."""
    return [rec for _, rec in _rounds(store, study_name)]


def _check_value(f: Path, field: str, name: str, raw, bounds: tuple):
    """``raw`` as the registry's check returns it, within ``bounds`` (the study's)."""
    lo, hi = bounds
    p = PARAMS[name]
    unit = f" {p.unit}" if p.unit else ""
    within = f"must be in [{lo:g}, {hi:g}]{unit} (the study's [design.bounds].{name})"
    real = isinstance(raw, int | float) and not isinstance(raw, bool) and math.isfinite(raw)
    try:
        v = p.check(field, raw)
    except InputError as exc:
        if real and not lo <= raw <= hi:
            raise DesignRoundError(f, field, raw, within) from None
        raise DesignRoundError(f, field, raw, exc.allowed) from None
    if v is None or not lo <= v <= hi:
        raise DesignRoundError(f, field, raw, within)
    return v


def checked_designs(f: Path, rec: dict, design) -> list[tuple]:
    """The designs of round ``rec`` (file ``f``) for a study's ``design``, every value
    checked (:class:`DesignRoundError` naming the first bad one)."""
    bounds = dict(zip(design.names, design.bounds, strict=True))
    return [tuple(_check_value(f, f"designs[{i}].{n}", n, v, bounds[n])
                  for n, v in zip(rec["parameters"], row, strict=True))
            for i, row in enumerate(rec["designs"])]


def write_refined(store, study_name: str, record: dict) -> str:
    """Write one refinement round atomically (a temporary file, fsync, rename) as
    ``designs/refine-NNNN.json``; ``record`` has at least ``round``, ``parameters`` and
    ``designs``. Returns the path."""
    d = designs_dir(store, study_name)
    refuse_escapes(d.parent)
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{refine_origin(record['round'])}.json"
    if path.exists():
        raise FileExistsError(f"{path} exists already (another refine ran at once?)")
    text = json.dumps(record, indent=1, sort_keys=True) + "\n"
    with atomic_file(d, path.name, durable=True) as fh:
        fh.write(text.encode("utf-8"))
    with contextlib.suppress(OSError):  # e.g. a file system without directory fsync
        fsync_dir(d)
    return str(path)


def refine_origin(round_: int) -> str:
    return f"refine-{round_:04d}"


def include_refined(study, store):
    """``study`` with the designs ``tradespace refine`` stored for it under ``store``
    (rounds whose sampled parameters differ from the study's are left out; a bad round
    raises :class:`DesignRoundError`). A study without a ``[design]`` is returned as
    is."""
    if study.design is None:
        return study
    for f, rec in _rounds(store, study.name):
        if tuple(rec["parameters"]) != study.design.names:
            continue
        study = study.with_designs(checked_designs(f, rec, study.design),
                                   refine_origin(int(rec["round"])))
    return study
