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
flags.

A cached library is never trusted by its name alone: loading a damaged shared
library can crash the process (a truncated one is a SIGBUS in the dynamic loader),
so every library has a record next to it (``<name>.json``: its size and SHA-256,
written when it is built) and is loaded only when it matches its record. A library
that is missing, damaged or has no record is rebuilt: compiled in a temporary
directory of the cache and renamed into place (atomic on POSIX), then its record
renamed into place, so a reader sees a whole library or none, and several processes
building the same library at once all end with a valid one. An advisory lock
(``flock``) on a ``.lock`` file next to it makes the others wait for the first
instead of compiling the same code again (where locks are not supported they all
compile, still safely: the build is deterministic, compiled from a fixed file name).

Environment:

- ``TRADESPACE_CODEGEN=0`` switches compilation off (interpreted SX, as before);
- ``TRADESPACE_CC`` is the C compiler (default ``cc``, else ``gcc``);
- ``TRADESPACE_CFLAGS`` its optimisation flags (default ``-Og``);
- ``TRADESPACE_CACHE`` the cache directory.

When compilation is off, no compiler is found, the build fails or the library does not
load, :func:`compile_functions` returns None (silently when switched off, else after one
warning line: the compiler it looked for, or the library and why) and the caller keeps
the interpreted functions.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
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


class CodegenError(Exception):
    """A library could not be built or loaded; the message is one line, without the
    library's path (the warning names it)."""


_warned: set[str] = set()


def _warn_once(msg: str) -> None:
    if msg not in _warned:
        _warned.add(msg)
        warnings.warn(msg, CodegenWarning, stacklevel=3)


def _record_path(lib: Path) -> Path:
    """Where the record (size and SHA-256) of library ``lib`` is kept."""
    return lib.with_suffix(".json")


def _fingerprint(path: Path) -> dict:
    """The size and SHA-256 of the file at ``path``, read through one open file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return {"size": size, "sha256": h.hexdigest()}


def _verified(lib: Path) -> bool:
    """Whether ``lib`` exists and is, byte for byte, the library its record describes
    (its size and SHA-256); False when either file is missing or unreadable or the
    record is not one. Only a verified library is ever loaded."""
    try:
        record = json.loads(_record_path(lib).read_text())
        if lib.stat().st_size != record["size"]:  # the cheap test first
            return False
        return _fingerprint(lib) == {"size": record["size"], "sha256": record["sha256"]}
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _first_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return lines[0][:300] if lines else ""


def _build(lib: Path, funcs, cc: list[str], flags: list[str]) -> None:
    """Generate and compile ``funcs`` into ``lib`` and write its record. Compiled in a
    temporary directory next to ``lib`` from a fixed file name (the same code gives
    the same bytes), renamed into place, then the record renamed into place: a reader
    sees no library, an unrecorded one (which it rebuilds) or a whole recorded one.
    (``store/files.py`` has the store's atomic writer; ``ocp/`` does not import it.)"""
    lib.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{lib.stem}.", dir=lib.parent))
    try:
        cg = ca.CodeGenerator("tradespace_cg", {"with_header": False})
        for f in funcs:
            cg.add(f)
        src, out = f"{lib.stem}.c", f"{lib.stem}.so"
        (work / src).write_text(cg.dump())
        cmd = [*cc, *flags, "-fPIC", "-shared", src, "-o", out, "-lm"]
        res = subprocess.run(cmd, cwd=work, capture_output=True, text=True)
        if res.returncode != 0:
            raise CodegenError(f"{Path(cc[0]).name} exited with status {res.returncode}: "
                               f"{_first_line(res.stderr) or 'no message'}")
        if not (work / out).is_file():
            raise CodegenError(f"{Path(cc[0]).name} wrote no library")
        record = json.dumps(_fingerprint(work / out))
        (work / "record").write_text(record)
        os.replace(work / out, lib)  # atomic: readers see no library or a whole one
        os.replace(work / "record", _record_path(lib))
    finally:
        shutil.rmtree(work, ignore_errors=True)


@contextlib.contextmanager
def _build_lock(lib: Path):
    """Hold the advisory lock on ``lib``'s ``.lock`` file (no-op where unsupported)."""
    with open(lib.with_suffix(".lock"), "a") as lock:
        with contextlib.suppress(OSError):  # no locking here (some network file systems)
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        yield


def _ensure_built(lib: Path, funcs, cc: list[str], flags: list[str]) -> None:
    """On return ``lib`` is verified: built now when it was missing, damaged or had no
    record (the bad file is replaced unread)."""
    if _verified(lib):
        return
    lib.parent.mkdir(parents=True, exist_ok=True)
    with _build_lock(lib):
        if not _verified(lib):  # another process may have built it meanwhile
            _build(lib, funcs, cc, flags)
    if not _verified(lib):  # only when another process replaced it meanwhile, unlocked
        raise CodegenError("it does not match its record after the build")


def _load(lib: Path, funcs) -> list[ca.Function]:
    """The external functions of the (verified) library ``lib``."""
    try:
        return [ca.external(f.name(), str(lib)) for f in funcs]
    except RuntimeError:  # CasADi's message is 20 lines and names the path twice
        raise CodegenError("built, but CasADi cannot load it (check TRADESPACE_CC)") from None


def _reason(exc: Exception) -> str:
    """One line on why a build or load failed, without the library's path."""
    if isinstance(exc, CodegenError):
        return str(exc)
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return f"{type(exc).__name__}: {_first_line(str(exc))}"


def compile_functions(name: str, funcs: list[ca.Function]) -> list[ca.Function] | None:
    """The compiled (external) twins of ``funcs``, from the disk cache (verified) or
    compiled now; None (with one warning line) when compilation is off or impossible."""
    if not enabled():
        return None
    cc = compiler()
    if cc is None:
        what = os.environ.get("TRADESPACE_CC") or "cc/gcc"
        _warn_once(f"tradespace: no C compiler ({what}) found: using interpreted CasADi "
                   "derivatives (slower); set TRADESPACE_CODEGEN=0 to silence")
        return None
    flags = cflags()
    lib = cache_dir() / "codegen" / f"{name}-{artifact_key(funcs, cc, flags)}.so"
    try:
        _ensure_built(lib, funcs, cc, flags)
        return _load(lib, funcs)
    except Exception as exc:  # a broken compiler or cache must not sink a sweep
        _warn_once(f"tradespace: compiled derivatives {lib} unavailable ({_reason(exc)}): "
                   "using interpreted CasADi derivatives (slower)")
        return None


__all__ = ["CodegenWarning", "artifact_key", "cache_dir", "compile_functions", "compiler",
           "enabled"]
