"""The designs ``tradespace refine`` added to a sampled study, stored beside its tables:
``STORE/NAME/designs/refine-NNNN.json``, one file per round, written atomically."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

from .files import atomic_file
from .layout import fsync_dir

#: Directory of a study's added designs, inside its store directory.
DESIGNS_DIR = "designs"


def designs_dir(store, study_name: str):
    """``STORE/NAME/designs``: the designs ``tradespace refine`` added to a study."""
    if hasattr(store, "study_dir"):   # a Store (a Path's .root is its anchor)
        store = store.root
    return Path(store) / study_name / DESIGNS_DIR


def read_refined(store, study_name: str) -> list[dict]:
    """The stored refinement rounds of a study, in round order (each the JSON of
    :func:`write_refined`)."""
    d = designs_dir(store, study_name)
    if not d.is_dir():
        return []
    out = []
    for f in sorted(d.glob("refine-*.json")):
        try:
            out.append(json.loads(f.read_text(encoding="utf-8")))
        except (OSError, ValueError) as exc:
            raise ValueError(f"{f}: unreadable refinement round ({exc}); move it away "
                             "to drop the round") from None
    return out


def write_refined(store, study_name: str, record: dict) -> str:
    """Write one refinement round atomically (a temporary file, fsync, rename) as
    ``designs/refine-NNNN.json``; ``record`` has at least ``round``, ``parameters`` and
    ``designs``. Returns the path."""
    d = designs_dir(store, study_name)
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
    (rounds whose sampled parameters differ from the study's are left out). A study
    without a ``[design]`` is returned as is."""
    if study.design is None:
        return study
    for rec in read_refined(store, study.name):
        if tuple(rec.get("parameters", ())) != study.design.names:
            continue
        study = study.with_designs(rec["designs"], refine_origin(int(rec["round"])))
    return study
