"""Compiled CasADi functions, cached on disk.

:func:`compile_functions` turns a few (small) SX functions into C with CasADi's
code generator, compiles them with the system C compiler into one shared library
and loads them back with :func:`casadi.external`. The transcription uses it for the
per-interval pieces of the NLP (the interval map with its Jacobian, the Hessian of
the interval's Lagrangian term), which IPOPT evaluates hundreds of times a solve.

The library is cached under :func:`cache_dir` (``$TRADESPACE_CACHE``, else
``$XDG_CACHE_HOME/tradespace``, else ``~/.cache/tradespace``), in ``codegen/``,
named by a hash of everything that changes the generated code: the serialised
functions themselves (their whole expression graph, so any change of the model, its
constants, the arm count, the number of intervals or substeps changes the key, with
no model-version bookkeeping; limits and objective are not in these functions and
share a library), a recipe version, the CasADi version, the compiler and its
flags. A library is compiled to a temporary name in the cache directory and then
renamed into place (atomic on POSIX), so several processes building the same
library at once all end with a valid one; an advisory lock (``flock``) on a
``.lock`` file next to it makes the others wait for the first instead of compiling
the same code again (where locks are not supported they all compile, still safely).

Environment:

- ``TRADESPACE_CODEGEN=0`` switches compilation off (interpreted SX, as before);
- ``TRADESPACE_CC`` is the C compiler (default ``cc``, else ``gcc``);
- ``TRADESPACE_CFLAGS`` its optimisation flags (default ``-Og``);
- ``TRADESPACE_CACHE`` the cache directory.

When compilation is off or no compiler is found, :func:`compile_functions` returns
None after one warning line, and the caller keeps the interpreted functions.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

#: bump when the way the compiled pieces are derived changes (enters every key)
RECIPE_VERSION = "1"
#: gcc -Og: as fast as -O1/-O2 on these straight-line functions (0.62 vs 0.66 ms for
#: the 50-interval Hessian of an 8-arm vehicle) at a quarter of -O1's compile time;
#: -O0 compiles in half of -Og's time but runs 2x slower (benchmarks/bench_codegen.py)
DEFAULT_CFLAGS = "-Og"


class CodegenWarning(UserWarning):
    """Compiled derivatives are unavailable: the interpreted SX path is used."""


def cache_dir() -> Path:
    """The tradespace on-disk cache directory (not created)."""
    env = os.environ.get("TRADESPACE_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "tradespace"


def enabled() -> bool:
    """Whether compilation is switched on (``TRADESPACE_CODEGEN`` not 0/false/no/off)."""
    return os.environ.get("TRADESPACE_CODEGEN", "1").strip().lower() not in ("0", "false", "no",
                                                                             "off")


def compiler() -> list[str] | None:
    """The C compiler command (``TRADESPACE_CC``, else cc, else gcc), or None if the
    executable is not found."""
    env = os.environ.get("TRADESPACE_CC")
    cmd = shlex.split(env) if env else None
    if cmd is None:
        for name in ("cc", "gcc"):
            if shutil.which(name):
                cmd = [name]
                break
        else:
            return None
    exe = shutil.which(cmd[0])
    return [exe, *cmd[1:]] if exe else None


def cflags() -> list[str]:
    return shlex.split(os.environ.get("TRADESPACE_CFLAGS", DEFAULT_CFLAGS))


def artifact_key(funcs, cc: list[str], flags: list[str]) -> str:
    """Hash of everything that changes the compiled library (see the module doc)."""
    h = hashlib.sha256()
    for part in (RECIPE_VERSION, ca.__version__, " ".join(cc), " ".join(flags)):
        h.update(part.encode())
        h.update(b"\0")
    for f in funcs:
        h.update(f.name().encode())
        h.update(b"\0")
        h.update(f.serialize().encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


_warned: set[str] = set()


def _warn_once(msg: str) -> None:
    if msg not in _warned:
        _warned.add(msg)
        warnings.warn(msg, CodegenWarning, stacklevel=3)


def _build(path: Path, funcs, cc: list[str], flags: list[str]) -> None:
    """Generate, compile to a temporary name next to ``path``, rename into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_c = tempfile.mkstemp(prefix=path.stem + ".", suffix=".c", dir=path.parent)
    os.close(fd)
    tmp_so = tmp_c[:-2] + ".so"
    try:
        cg = ca.CodeGenerator("tradespace_cg", {"with_header": False})
        for f in funcs:
            cg.add(f)
        Path(tmp_c).write_text(cg.dump())
        cmd = [*cc, *flags, "-fPIC", "-shared", tmp_c, "-o", tmp_so, "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed: {res.stderr.strip()[:500]}")
        os.replace(tmp_so, path)  # atomic: readers see no library or a whole one
    finally:
        for t in (tmp_c, tmp_so):
            if os.path.exists(t):
                os.unlink(t)


def compile_functions(name: str, funcs: list[ca.Function]) -> list[ca.Function] | None:
    """The compiled (external) twins of ``funcs``, from the disk cache or compiled
    now; None (with one warning line) when compilation is off or impossible."""
    if not enabled():
        return None
    cc = compiler()
    if cc is None:
        what = os.environ.get("TRADESPACE_CC") or "cc/gcc"
        _warn_once(f"tradespace: no C compiler ({what}) found: using interpreted CasADi "
                   "derivatives (slower); set TRADESPACE_CODEGEN=0 to silence")
        return None
    flags = cflags()
    key = artifact_key(funcs, cc, flags)
    path = cache_dir() / "codegen" / f"{name}-{key}.so"
    try:
        if not path.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
            with open(path.with_suffix(".lock"), "a") as lock:
                try:
                    fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
                except OSError:  # no locking here (some network file systems)
                    pass
                if not path.exists():  # another process may have built it meanwhile
                    _build(path, funcs, cc, flags)
        return [ca.external(f.name(), str(path)) for f in funcs]
    except Exception as exc:  # a broken compiler must not sink a sweep
        _warn_once(f"tradespace: compiling {name} failed ({exc}): using interpreted CasADi "
                   "derivatives")
        return None


__all__ = ["CodegenWarning", "artifact_key", "cache_dir", "compile_functions", "compiler",
           "enabled"]
