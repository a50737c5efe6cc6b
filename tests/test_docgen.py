"""The committed reference pages are exactly what :mod:`tradespace.docgen` generates from
the registries, and its command writes (or prints) them."""

from __future__ import annotations

from pathlib import Path

from tradespace import docgen

ROOT = Path(__file__).resolve().parents[1]


def test_committed_studies_doc_is_generated():
    committed = (ROOT / "docs" / "studies.md").read_text(encoding="utf-8")
    assert committed == docgen.studies_markdown(), (
        "docs/studies.md is stale: run `python -m tradespace.docgen`")


def test_docs_are_generated_from_the_registry():
    committed = (ROOT / "docs" / "database.md").read_text(encoding="utf-8")
    assert committed == docgen.database_markdown(), (
        "docs/database.md is stale: run `python -m tradespace.docgen`")


def test_the_command_writes_every_page_or_prints_one(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert docgen.main([]) == 2                      # no docs/ here
    (tmp_path / "docs").mkdir()
    assert docgen.main([]) == 0
    for name, (file, text) in docgen.PAGES.items():
        assert (tmp_path / "docs" / file).read_text(encoding="utf-8") == text()
        capsys.readouterr()
        assert docgen.main([name]) == 0
        assert capsys.readouterr().out == text()
    assert docgen.main(["nonsense"]) == 2
