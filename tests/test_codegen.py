"""Compiled interval derivatives (tradespace.ocp.codegen) against the interpreted SX.

Everything compiles into one temporary cache directory per session (each library
once), so the compile time is paid once: about 3-5 s for the 8-arm interval pieces.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import warnings

import casadi as ca
import numpy as np
import pytest

from tradespace.model.aero import MorphingAeroshell
from tradespace.model.constants import EARTH
from tradespace.ocp import BuildCache, ControlBands, SkipEntrySolver, SolveOptions, Target, codegen
from tradespace.ocp.skip import skip_entry_spec
from tradespace.ocp.transcription import MultipleShooting

BANDS = ControlBands(arm_deg=2.0, alpha_deg=1.0)
OPTS = SolveOptions(n_intervals=30)


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    """A session-wide TRADESPACE_CACHE with compilation switched on."""
    d = tmp_path_factory.mktemp("tradespace-cache")
    old = {k: os.environ.get(k) for k in ("TRADESPACE_CACHE", "TRADESPACE_CODEGEN",
                                          "TRADESPACE_CC")}
    os.environ["TRADESPACE_CACHE"] = str(d)
    os.environ.pop("TRADESPACE_CODEGEN", None)
    os.environ.pop("TRADESPACE_CC", None)
    yield d
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(scope="session")
def solved(cache_dir):
    """One case-1 point solved compiled and interpreted (cold, then warm)."""
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    out = {}
    for name, flag in (("compiled", "1"), ("interpreted", "0")):
        os.environ["TRADESPACE_CODEGEN"] = flag
        try:
            s = SkipEntrySolver(MorphingAeroshell(), options=OPTS, cache=BuildCache())
            cold = s.solve(Target("delta_i", 10.0), mode="max_ld", bands=BANDS)
            warm = s.solve(Target("delta_i", 11.0), mode="max_ld", bands=BANDS, warm=cold)
        finally:
            os.environ.pop("TRADESPACE_CODEGEN", None)
        out[name] = (s.ms, cold, warm)
    return out


def test_compiled_and_interpreted_give_the_same_solution(solved):
    ms_c, cold_c, warm_c = solved["compiled"]
    ms_i, cold_i, warm_i = solved["interpreted"]
    assert ms_c.compiled and not ms_i.compiled
    for a, b in ((cold_c, cold_i), (warm_c, warm_i)):
        assert a.success and b.success
        assert a.iterations == b.iterations
        assert a.dv_total_mps == pytest.approx(b.dv_total_mps, rel=1e-8)
        np.testing.assert_allclose(a.X, b.X, rtol=1e-7, atol=1e-9)


def test_compiled_derivatives_equal_the_sx_ones(solved):
    """IPOPT's functions (constraints, their Jacobian, the Lagrangian Hessian),
    compiled vs the SX graph's, at a solution."""
    ms_c, cold, _ = solved["compiled"]
    ms_i = solved["interpreted"][0]
    w = ms_c.pack(cold.X, cold.U, cold.tf)
    p = ms_c.spec.param_vector(None)
    lam_g = np.linspace(-1.0, 1.0, ms_c.solver.get_function("nlp_g").size1_out(0))
    np.testing.assert_allclose(np.asarray(ms_c.solver.get_function("nlp_g")(w, p)),
                               np.asarray(ms_i.solver.get_function("nlp_g")(w, p)),
                               rtol=1e-12, atol=1e-12)
    for name, args in (("nlp_jac_g", (w, p)), ("nlp_hess_l", (w, p, 1.0, lam_g))):
        a = ca.densify(ms_c.solver.get_function(name)(*args)[-1] if name == "nlp_jac_g"
                       else ms_c.solver.get_function(name)(*args))
        b = ca.densify(ms_i.solver.get_function(name)(*args)[-1] if name == "nlp_jac_g"
                       else ms_i.solver.get_function(name)(*args))
        a, b = np.asarray(a), np.asarray(b)
        if name == "nlp_hess_l":  # both upper triangles; compare the symmetric matrices
            a, b = np.triu(a) + np.triu(a, 1).T, np.triu(b) + np.triu(b, 1).T
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9 * np.abs(b).max())


def _interval_functions(n_arms=8, n_intervals=30, substeps=1):
    spec = skip_entry_spec(MorphingAeroshell(n_arms=n_arms), EARTH, ())
    return list(MultipleShooting(spec, n_intervals, substeps, compiled=False).interval_functions())


def test_artifact_key_changes_with_model_and_options():
    cc, fl = ["gcc"], ["-Og"]
    base = codegen.artifact_key(_interval_functions(), cc, fl)
    assert codegen.artifact_key(_interval_functions(), cc, fl) == base  # deterministic
    assert codegen.artifact_key(_interval_functions(n_arms=6), cc, fl) != base
    assert codegen.artifact_key(_interval_functions(n_intervals=40), cc, fl) != base
    assert codegen.artifact_key(_interval_functions(substeps=2), cc, fl) != base
    assert codegen.artifact_key(_interval_functions(), cc, ["-O2"]) != base
    assert codegen.artifact_key(_interval_functions(), ["clang"], fl) != base


_BUILD_ONE = textwrap.dedent("""
    import casadi as ca
    from tradespace.ocp import codegen
    x = ca.SX.sym("x", 3)
    f = ca.Function("race_f", [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[2] ** 3)])
    (g,) = codegen.compile_functions("race", [f])
    assert g.is_a("External"), g
    print(float(g([1.0, 2.0, 3.0])[1]))
""")


def test_two_processes_building_the_same_artifact_both_get_a_valid_one(cache_dir, tmp_path):
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    env = dict(os.environ, TRADESPACE_CACHE=str(tmp_path))
    procs = [subprocess.Popen([sys.executable, "-c", _BUILD_ONE], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        assert float(out.strip()) == 27.0
    files = sorted(f.name for f in (tmp_path / "codegen").iterdir())
    libs = [f for f in files if f.endswith(".so")]
    assert len(libs) == 1 and libs[0].startswith("race-")  # one library, no temporaries
    assert all(f.endswith((".so", ".lock", ".json")) for f in files), files


def test_no_compiler_falls_back_to_interpreted_and_says_so(cache_dir, monkeypatch):
    monkeypatch.setenv("TRADESPACE_CC", str(cache_dir / "no-such-cc"))
    monkeypatch.setattr(codegen, "_warned", set())
    spec = skip_entry_spec(MorphingAeroshell(), EARTH, ())
    with pytest.warns(codegen.CodegenWarning, match="no C compiler .*no-such-cc.* interpreted"):
        ms = MultipleShooting(spec, 30)
    assert not ms.compiled
    s = SkipEntrySolver(MorphingAeroshell(), options=OPTS, cache=BuildCache())
    sol = s.solve(Target("delta_i", 10.0), mode="max_ld", bands=BANDS)
    assert sol.success and not s.ms.compiled


def test_codegen_switched_off_is_silent(monkeypatch):
    monkeypatch.setenv("TRADESPACE_CODEGEN", "0")
    spec = skip_entry_spec(MorphingAeroshell(), EARTH, ())
    with warnings.catch_warnings():
        warnings.simplefilter("error", codegen.CodegenWarning)
        ms = MultipleShooting(spec, 30)
    assert not ms.compiled


def test_cache_dir_default(monkeypatch, tmp_path):
    monkeypatch.delenv("TRADESPACE_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert codegen.cache_dir() == tmp_path / "tradespace"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert codegen.cache_dir() == codegen.Path.home() / ".cache" / "tradespace"


# ------------------------------------------------- a damaged cache is rebuilt, never loaded

_SOLVE_ONE = textwrap.dedent("""
    import json
    import warnings
    from tradespace.model.aero import MorphingAeroshell
    from tradespace.ocp import (BuildCache, ControlBands, SkipEntrySolver, SolveOptions,
                                Target, codegen)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", codegen.CodegenWarning)
        s = SkipEntrySolver(MorphingAeroshell(), options=SolveOptions(n_intervals=30),
                            cache=BuildCache())
        sol = s.solve(Target("delta_i", 10.0), mode="max_ld",
                      bands=ControlBands(arm_deg=2.0, alpha_deg=1.0))
    print(json.dumps({"success": bool(sol.success), "compiled": s.ms.compiled,
                      "warnings": [str(w.message) for w in caught
                                   if issubclass(w.category, codegen.CodegenWarning)]}))
""")

HEALTHY = {"success": True, "compiled": True, "warnings": []}


def _solve_in_subprocess(cache, **env) -> dict:
    """One case-1 solve in a fresh interpreter on ``cache`` (a crash while loading a
    library, e.g. SIGBUS, shows as a negative exit code instead of killing pytest)."""
    p = subprocess.run([sys.executable, "-c", _SOLVE_ONE], capture_output=True, text=True,
                       env=dict(os.environ, TRADESPACE_CACHE=str(cache), **env), timeout=600)
    assert p.returncode == 0, f"exit code {p.returncode}: {p.stderr[-3000:]}"
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def clean_build(tmp_path_factory):
    """A cache filled by one solve, and the bytes of its compiled libraries."""
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    cache = tmp_path_factory.mktemp("clean-cache")
    assert _solve_in_subprocess(cache, TRADESPACE_CODEGEN="1") == HEALTHY
    libs = {f.name: f.read_bytes() for f in (cache / "codegen").glob("*.so")}
    assert libs
    return cache, libs


_CONSTRUCTOR_C = """
#include <fcntl.h>
#include <unistd.h>
__attribute__((constructor)) static void loaded(void) {
    int fd = open(MARKER, O_CREAT | O_WRONLY, 0644);
    if (fd >= 0) close(fd);
}
"""


def _foreign_library(tmp_path) -> bytes:
    """A valid shared library of other code that, once loaded, leaves a marker file."""
    src = tmp_path / "foreign.c"
    src.write_text(_CONSTRUCTOR_C)
    marker = tmp_path / "loaded-marker"
    subprocess.run([*codegen.compiler(), f'-DMARKER="{marker}"', "-fPIC", "-shared",
                    str(src), "-o", str(tmp_path / "foreign.so")], check=True)
    return (tmp_path / "foreign.so").read_bytes()


@pytest.mark.parametrize("damage", ["truncated", "empty", "random", "unrecorded"])
def test_a_damaged_cached_library_is_rebuilt_and_the_solve_runs_compiled(
        clean_build, tmp_path, damage):
    """A cached library cut short (the crash case: loading it is a SIGBUS), emptied,
    overwritten with random bytes of its own size, or replaced by a library the cache has
    no record of: the next solve rebuilds it whole, without loading the bad file, and
    runs compiled with no warning."""
    src, libs = clean_build
    cache = tmp_path / "cache"
    shutil.copytree(src, cache)
    lib_dir = cache / "codegen"
    for name, good in libs.items():
        bad = {"truncated": lambda b: b[: len(b) // 2],
               "empty": lambda b: b"",
               "random": lambda b: np.random.default_rng(7).bytes(len(b)),
               "unrecorded": lambda b: _foreign_library(tmp_path)}[damage](good)
        (lib_dir / name).write_bytes(bad)
    if damage == "unrecorded":  # no record of any library: none is trusted
        for f in lib_dir.iterdir():
            if f.suffix not in (".so", ".lock"):
                f.unlink()
    assert _solve_in_subprocess(cache, TRADESPACE_CODEGEN="1") == HEALTHY
    for name, good in libs.items():
        assert (lib_dir / name).read_bytes() == good
    assert not (tmp_path / "loaded-marker").exists()  # the foreign library was never loaded
    assert _solve_in_subprocess(cache, TRADESPACE_CODEGEN="1") == HEALTHY  # and it stays


_BROKEN_CC = {
    # a compiler that fails, with a message over several lines
    "fails": "#!/bin/sh\necho 'error: one' >&2\necho 'error: two' >&2\nexit 1\n",
    # a compiler that "succeeds" but writes garbage where the library should be
    "writes garbage": ('#!/bin/sh\nwhile [ "$#" -gt 0 ]; do\n'
                       '  if [ "$1" = -o ]; then head -c 4096 /dev/urandom > "$2"; fi\n'
                       '  shift\ndone\n'),
}


@pytest.mark.parametrize("broken", sorted(_BROKEN_CC))
def test_a_broken_compiler_costs_one_warning_line_and_the_solve_runs_interpreted(
        tmp_path, broken):
    cc = tmp_path / "cc"
    cc.write_text(_BROKEN_CC[broken])
    cc.chmod(0o755)
    cache = tmp_path / "cache"
    out = _solve_in_subprocess(cache, TRADESPACE_CODEGEN="1", TRADESPACE_CC=str(cc))
    assert out["success"] and not out["compiled"]
    (msg,) = out["warnings"]
    assert "\n" not in msg and "interpreted" in msg, msg
    assert msg.count(str(cache)) == 1, msg  # the library named once
