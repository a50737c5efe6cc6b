"""Progress displays of a run: none, a text line, or a rich progress bar.

The ETA shown is the run's estimate (:class:`~tradespace.pipeline.eta.RemainingTime`:
per-class job costs, jobs near failures predicted costly) when it gives one, else the
elapsed time per finished job times the jobs left."""

from __future__ import annotations

import sys
import time


class Progress:
    """Progress display interface (this one shows nothing)."""

    def start(self, total: int, done: int, failed: int) -> None: ...

    def update(self, ok: int, failed: int, running: int,
               eta_s: float | None = None, detail: str = "") -> None:
        """The counts so far; ``eta_s``: the run's estimate of the remaining time [s]
        (None: none yet); ``detail``: what the failures were (e.g. a Monte Carlo's
        outcomes, ``skip_out 3, crash 1``), shown after the failed count."""

    def stop(self) -> None: ...


class TextProgress(Progress):
    """A dependency-free progress line on stderr (redrawn on a terminal, else a line
    every 10% or 30 s)."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = 0.0
        self._last_frac = -1.0

    def start(self, total: int, done: int, failed: int) -> None:
        self.total, self.base = total, done + failed
        self.t0 = time.monotonic()
        self.ok, self.failed, self.running = done, failed, 0
        self.eta_s: float | None = None
        self.detail = ""

    def _line(self) -> str:
        done = self.ok + self.failed
        n = done - self.base
        elapsed = time.monotonic() - self.t0
        remaining = self.total - done
        if self.eta_s is not None and remaining:
            eta = _hms(self.eta_s)
        else:
            eta = "?" if n == 0 else _hms(elapsed / n * remaining)
        width = 30
        filled = int(width * done / max(self.total, 1))
        detail = f" ({self.detail})" if self.detail else ""
        return (f"[{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} "
                f"ok {self.ok} failed {self.failed}{detail} running {self.running} "
                f"elapsed {_hms(elapsed)} ETA {eta}")

    def update(self, ok: int, failed: int, running: int,
               eta_s: float | None = None, detail: str = "") -> None:
        self.ok, self.failed, self.running = ok, failed, running
        self.eta_s, self.detail = eta_s, detail
        now = time.monotonic()
        frac = (ok + failed) / max(self.total, 1)
        if self.tty:
            if now - self._last >= 0.2:
                self.stream.write("\r" + self._line())
                self.stream.flush()
                self._last = now
        elif frac - self._last_frac >= 0.1 or now - self._last >= 30:
            self.stream.write(self._line() + "\n")
            self.stream.flush()
            self._last, self._last_frac = now, frac

    def stop(self) -> None:
        self.stream.write(("\r" if self.tty else "") + self._line() + "\n")
        self.stream.flush()


class RichProgress(Progress):
    """A rich progress bar on stderr (rich is installed with typer)."""

    def start(self, total: int, done: int, failed: int) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            TextColumn,
            TimeElapsedColumn,
        )
        from rich.progress import Progress as RichBar
        self._p = RichBar(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("ok {task.fields[ok]} failed {task.fields[failed]}"
                       "{task.fields[detail]} running {task.fields[running]}"),
            TimeElapsedColumn(), TextColumn("ETA {task.fields[eta]}"),
            console=Console(stderr=True), transient=False)
        self._p.start()
        self._t = self._p.add_task("jobs", total=total, completed=done + failed,
                                   ok=done, failed=failed, running=0, eta="?", detail="")
        self._total = total

    def update(self, ok: int, failed: int, running: int,
               eta_s: float | None = None, detail: str = "") -> None:
        eta = "0:00:00" if ok + failed >= self._total else (
            "?" if eta_s is None else _hms(eta_s))
        self._p.update(self._t, completed=ok + failed, ok=ok, failed=failed,
                       running=running, eta=eta, detail=f" ({detail})" if detail else "")

    def stop(self) -> None:
        self._p.stop()


def make_progress(kind: str | bool = "auto") -> Progress:
    """``"auto"``/True: rich on a terminal if installed, else text; False: none."""
    if kind is False or kind == "none":
        return Progress()
    if kind in ("auto", True) and sys.stderr.isatty():
        try:
            import rich.progress  # noqa: F401
            return RichProgress()
        except ImportError:  # pragma: no cover
            pass
    return TextProgress()


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
