"""The run's ETA: per-class job costs, jobs near a failure (same or looser limits, no
harder target) predicted at the failed jobs' cost, time already spent subtracted. Checked
against hand-computed values and, in a run with a fake clock where the hard jobs come
last, against the true remaining time read off the clock."""

from __future__ import annotations

import pytest

from tradespace.pipeline import run as run_mod
from tradespace.pipeline import tasks as tasks_mod
from tradespace.pipeline.eta import RemainingTime, no_harder
from tradespace.pipeline.progress import Progress, TextProgress
from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import as_failure, closed_form_solve
from tradespace.study import load_study


class Clock:
    """A fake clock (seconds), standing in for ``time`` where the run reads it."""

    def __init__(self):
        self.t = 1000.0

    def time(self) -> float:
        return self.t

    monotonic = time

    def sleep(self, s: float) -> None:
        self.t += s


LINE = "abcdef"   # six jobs on a line: each one's neighbours are the letters beside it


def _line(params: dict, n_workers: int = 1, clock=None) -> RemainingTime:
    nb = {k: [LINE[j] for j in (i - 1, i + 1) if 0 <= j < len(LINE)]
          for i, k in enumerate(LINE)}
    return RemainingTime(len(LINE), nb, params.__getitem__, n_workers, clock=clock)


SAME = {k: {"max_heat_rate_w_cm2": 90.0, "delta_i_target_deg": 14.0} for k in LINE}


def test_jobs_beside_a_failure_cost_the_failed_median():
    clock = Clock()
    eta = _line(SAME, clock=clock.time)
    assert eta.estimate() is None                  # nothing finished: no estimate
    eta.finished("a", True, 1.0)
    eta.finished("b", True, 3.0)
    eta.finished("c", False, 20.0)
    # ok median 2 s; d beside the failure on the same limit line: 20 s; e, f: 2 s each
    assert eta.likely_failed == {"d"}
    assert eta.estimate() == pytest.approx(20 + 2 + 2)
    eta.started("d")
    clock.sleep(5.0)                               # d has run 5 s of its 20
    assert eta.estimate() == pytest.approx(15 + 2 + 2)
    # two workers: the 19 s of work over two, but d alone still needs 15 s
    two = _line(SAME, n_workers=2)
    for k, ok, c in (("a", True, 1.0), ("b", True, 3.0), ("c", False, 20.0)):
        two.finished(k, ok, c)
    assert two.estimate() == pytest.approx(20.0)
    # an attempt of e failed (it is retried): e is likely to fail, its 6 s spent, and
    # so is its neighbour f
    eta.attempt("e", 6.0, ok=False, final=False)
    assert eta.likely_failed == {"d", "e", "f"}
    assert eta.estimate() == pytest.approx(15 + (20 - 6) + 20)
    # an attempt needs at least one more failed attempt (6 s) once it spent its share
    late = _line(SAME)
    late.finished("a", True, 1.0)
    late.attempt("b", 30.0, ok=False, final=False)
    # no job failed for good: a failed job costs 3 attempts of 30 s; b spent one
    assert late.estimate() == pytest.approx(60 + 90 + 3 * 1)


def test_only_a_failure_that_asked_no_more_marks_its_neighbour():
    looser = {"max_heat_rate_w_cm2": None, "delta_i_target_deg": 14.0}
    tighter = {"max_heat_rate_w_cm2": 80.0, "delta_i_target_deg": 14.0}
    harder = {"max_heat_rate_w_cm2": 90.0, "delta_i_target_deg": 16.0}
    this = SAME["d"]
    assert no_harder(looser, this) and no_harder(this, this)
    assert not no_harder(tighter, this) and not no_harder(harder, this)
    for failed, marked in ((looser, {"d"}), (tighter, set()), (harder, set())):
        eta = _line({**SAME, "c": failed})
        eta.finished("a", True, 2.0)
        eta.finished("b", True, 2.0)
        eta.finished("c", False, 20.0)
        assert eta.likely_failed == marked
        # e, f at 2 s; d at 20 s only when marked
        assert eta.estimate() == pytest.approx(4 + (20 if marked else 2))


STUDY = """name = "slowfail"
[mission]
max_heat_rate_w_cm2 = 90
[solver]
n_intervals = 10
[grid]
delta_i_target_deg = [8, 11, 14]
arm_length_m = [3.5, 4.2, 4.9, 5.6]
"""
OK_S, FAIL_S = 1.0, 30.0


class Recorder(Progress):
    """Keeps (clock time, jobs resolved, ETA shown) of every update."""

    def __init__(self, clock):
        self.clock, self.seen = clock, []

    def update(self, ok, failed, running, eta_s=None):
        self.seen.append((self.clock.t, ok + failed, failed, eta_s))


def test_eta_of_a_run_whose_hard_jobs_come_last(tmp_path, monkeypatch):
    clock = Clock()
    monkeypatch.setattr(tasks_mod, "time", clock)
    monkeypatch.setattr(run_mod, "time", clock)

    def slow_failures(params, warm=None, *, cache=None):
        out = closed_form_solve(params, warm, cache=cache)
        if params["delta_i_target_deg"] > 12 and params["arm_length_m"] > 4:
            clock.sleep(FAIL_S)
            return as_failure(out, "target not reached")
        clock.sleep(OK_S)
        return out

    (tmp_path / "s.toml").write_text(STUDY)
    rec = Recorder(clock)
    s = run_study(load_study(tmp_path / "s.toml"), tmp_path / "store", executor="serial",
                  solver=slow_failures, progress=rec)
    assert (s.ok, s.failed) == (9, 3)
    end, t0 = clock.t, rec.seen[0][0]
    # the updates from the end of the first failed attempt (after the 9 ok jobs but 3
    # solved the first) to the last before the end
    first = next(i for i, u in enumerate(rec.seen) if u[0] - t0 >= FAIL_S)
    ours, naive = [], []
    for t, done, _, eta in rec.seen[first:-1]:
        truth = end - t
        ours.append(abs(eta - truth))
        naive.append(abs((t - t0) / done * (12 - done) - truth))
    # the elapsed time per job times the jobs left: far too low when the hard jobs
    # come last (36 s shown with 243 s left)
    assert naive[0] > 0.8 * (end - rec.seen[first][0])
    assert all(o < n for o, n in zip(ours, naive, strict=True))
    assert sum(ours) < 0.5 * sum(naive)
    assert rec.seen[-1][3] == pytest.approx(0.0)   # at the end nothing is left


def test_text_line_shows_the_given_eta():
    import io

    p = TextProgress(io.StringIO())
    p.start(10, 0, 0)
    p.update(2, 1, 1, eta_s=125.0)
    assert "ETA 0:02:05" in p._line()


def test_text_line_shows_what_the_failures_were():
    import io

    from tradespace.pipeline.montecarlo import SampleSummary

    s = SampleSummary(by_outcome={"ok": 5, "skip_out": 3, "crash": 1})
    p = TextProgress(io.StringIO())
    p.start(10, 0, 0)
    p.update(5, s.failed, 1, detail=s.failure_detail())
    assert "ok 5 failed 4 (crash 1, skip_out 3) running 1" in p._line()
    p.update(5, 0, 1)
    assert "failed 0 running 1" in p._line()
