"""What CI (``CI`` set, as ``.ci/run`` does) demands of the machine.

A skipped test is a failed one, so a missing Chromium, C compiler or Dask cannot pass
unnoticed: checked on a small test tree that uses this suite's ``conftest.py`` and
``browser.py``, in a pytest run of its own whose PATH holds neither Chromium nor a C
compiler. And ``make install`` says when there is no C compiler (and stops, in CI)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

TESTS = Path(__file__).resolve().parent

#: the ways the suite's tests skip for a missing dependency, a skip of a kind no test
#: has yet, one skip that CI allows (conftest.MAY_SKIP_IN_CI) and a test that runs
NEEDS = textwrap.dedent("""
    import pytest
    from browser import require_browser

    from tradespace.ocp import codegen


    def test_needs_the_browser():
        require_browser()


    def test_needs_a_c_compiler():
        if codegen.compiler() is None:
            pytest.skip("no C compiler")


    def test_needs_something_new():
        pytest.skip("needs a tool no test needed before")


    @pytest.mark.skipif(True, reason="needs root and mount (tmpfs)")
    def test_real_mounts():
        pass


    def test_runs():
        pass
""")

#: a module that needs Dask, as tests/test_dask.py, with Dask made missing
NEEDS_DASK = textwrap.dedent("""
    import sys

    import pytest

    sys.modules["distributed"] = None  # not installed, as far as imports can tell
    distributed = pytest.importorskip("distributed")


    def test_on_a_cluster():
        pass
""")


def _pytest(tmp_path, test_file: str, source: str, ci: str | None):
    """Run pytest on a copy of the suite's conftest and browser helper plus ``source``,
    with a PATH that has no chromium and no cc; the exit code and the summary line."""
    tree = tmp_path / "tree"
    tree.mkdir(exist_ok=True)
    for helper in ("conftest.py", "browser.py"):
        shutil.copy(TESTS / helper, tree / helper)
    (tree / test_file).write_text(source)
    empty_bin = tmp_path / "bin"
    empty_bin.mkdir(exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "TRADESPACE_CC")}
    env.update(PATH=str(empty_bin), PYTHONPATH=os.pathsep.join(sys.path), COLUMNS="400")
    if ci is not None:
        env["CI"] = ci
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rfEs", "-p", "no:cacheprovider",
                        "--rootdir", str(tree), str(tree / test_file)],
                       cwd=tree, env=env, capture_output=True, text=True, timeout=300)
    return p.returncode, p.stdout


def _counts(out: str) -> dict[str, int]:
    summary = out.strip().splitlines()[-1]
    return {what: int(n) for n, what in re.findall(r"(\d+) (\w+)", summary)}


def test_locally_a_missing_dependency_skips(tmp_path):
    code, out = _pytest(tmp_path, "test_needs.py", NEEDS, ci=None)
    assert code == 0, out
    assert _counts(out) == {"passed": 1, "skipped": 4}, out


@pytest.mark.parametrize("ci", ["1", "true"])
def test_in_ci_a_skip_fails_unless_ci_allows_it(tmp_path, ci):
    code, out = _pytest(tmp_path, "test_needs.py", NEEDS, ci=ci)
    assert code == 1, out
    assert _counts(out) == {"failed": 3, "passed": 1, "skipped": 1}, out
    failed = {m.group(1): m.group(2) for m in re.finditer(r"^FAILED \S+::(\w+) - (.*)$", out,
                                                         re.M)}
    assert set(failed) == {"test_needs_the_browser", "test_needs_a_c_compiler",
                           "test_needs_something_new"}, out
    assert "chromium" in failed["test_needs_the_browser"]
    assert "no C compiler" in failed["test_needs_a_c_compiler"]
    assert all("CI" in why for why in failed.values()), failed
    assert re.search(r"^SKIPPED .*needs root and mount", out, re.M), out


def test_in_ci_a_module_that_cannot_import_dask_is_an_error(tmp_path):
    code, out = _pytest(tmp_path, "test_needs_dask.py", NEEDS_DASK, ci=None)
    assert code in (0, 5) and _counts(out) == {"skipped": 1}, out  # 5: no test ran
    code, out = _pytest(tmp_path, "test_needs_dask.py", NEEDS_DASK, ci="1")
    assert code != 0, out
    assert _counts(out).get("error") == 1, out
    assert re.search(r"^ERROR .*test_needs_dask\.py.*CI.*distributed", out, re.M), out


ROOT = TESTS.parent


def _make_install(tmp_path, **env):
    """``make install`` on an installed venv (nothing to reinstall), the exit code and
    stderr."""
    venv_bin = tmp_path / "venv" / "bin"
    venv_bin.mkdir(parents=True)
    (venv_bin / "python").write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')
    (venv_bin / "python").chmod(0o755)
    (venv_bin / "tradespace").touch()  # newer than pyproject.toml: installed
    run_env = {k: v for k, v in os.environ.items() if k not in ("CI", "TRADESPACE_CC")}
    run_env.update(PYTHONPATH=str(ROOT), **env)
    p = subprocess.run([shutil.which("make") or "make", "--no-print-directory", "-C", str(ROOT),
                        "install", f"VENV={tmp_path / 'venv'}"],
                       env=run_env, capture_output=True, text=True, timeout=120)
    return p.returncode, p.stderr


def test_make_install_says_when_there_is_no_c_compiler(tmp_path):
    code, err = _make_install(tmp_path, TRADESPACE_CC=str(tmp_path / "no-such-cc"))
    assert code == 0, err  # the package works without one, interpreted
    (line,) = err.splitlines()
    assert "no C compiler" in line and "interpreted" in line and "gcc" in line, line


def test_make_install_in_ci_stops_when_there_is_no_c_compiler(tmp_path):
    code, err = _make_install(tmp_path, TRADESPACE_CC=str(tmp_path / "no-such-cc"), CI="1")
    assert code != 0, err
    assert "no C compiler" in err and "CI" in err and "Traceback" not in err, err


def test_make_install_is_quiet_with_a_c_compiler(tmp_path):
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler")
    code, err = _make_install(tmp_path, CI="1")
    assert code == 0 and err == "", err


def _marks_a_test(marker: str) -> bool:
    """Whether some test in tests/ is marked ``marker`` in its source."""
    return any(re.search(rf"\bpytest\.mark\.{marker}\b", f.read_text())
               for f in TESTS.glob("test_*.py"))


def test_every_marker_a_make_target_or_pyproject_selects_marks_a_test():
    """A target like ``pytest -m slow`` with no test marked slow runs nothing and passes:
    every marker the Makefile selects by, or pyproject.toml registers, marks a test."""
    ini = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    names = {m.split(":", 1)[0].strip() for m in ini.get("markers", [])}
    names |= set(re.findall(r"pytest\b.*?-m\s+'?(\w+)", (ROOT / "Makefile").read_text()))
    unused = sorted(n for n in names if not _marks_a_test(n))
    assert not unused, f"markers no test carries: {unused}"
