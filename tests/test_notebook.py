"""The worked notebook ``examples/trade_study.ipynb`` runs from top to bottom in a fresh
kernel (nbclient), solving its six jobs into a temporary store, and writes nothing into
the repository; it is committed without outputs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
NOTEBOOK = EXAMPLES / "trade_study.ipynb"


def _tree(root: Path) -> dict[str, float]:
    return {str(p.relative_to(root)): p.stat().st_mtime for p in root.rglob("*")}


def test_the_notebook_is_committed_without_outputs():
    nbformat = pytest.importorskip("nbformat")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)


def test_the_notebook_runs_and_writes_nothing_into_the_repository(monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    before = _tree(EXAMPLES)
    nb = nbformat.read(NOTEBOOK, as_version=4)
    path = os.environ.get("PYTHONPATH")           # the kernel imports this checkout
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(EXAMPLES.parent)] + ([path] if path else [])))
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(EXAMPLES)}}).execute()
    text = "\n".join(o.get("text", "") + str(o.get("data", {}).get("text/plain", ""))
                     for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "6 jobs (6 ok, 0 failed" in text             # it solved what it shows
    assert "solved at Δi = 12.5°: success True" in text
    assert _tree(EXAMPLES) == before
