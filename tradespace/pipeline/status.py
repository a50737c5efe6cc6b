"""What a store holds of a study (``tradespace status``) and what a run would do
(``run --dry-run``)."""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..store.schema import INFEASIBLE_PREFIX
from ..study import Study, job_axis_values

#: A number in a failure message (masked in its reason class).
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
#: Longest reason class shown [characters].
CLASS_CHARS = 120


def failure_class(solver_status: str | None, message: str | None) -> str:
    """The reason class of a failure: the solver status and the first clause of the
    message (up to its first ``;``) with every number masked as ``…``, so failures that
    differ only in their target, the values they reached or the attempts they list
    (``Infeasible_Problem_Detected: target delta_i = … deg not reached``) fall in one
    class. A target proven unreachable is classed by its binding limits and their
    values alone (``infeasible: the 90 W/cm² heat-rate limit binds``), whatever IPOPT's
    status."""
    first = (message or "").split(";", 1)[0].strip()
    if first.startswith(INFEASIBLE_PREFIX):
        return first   # a target proven unreachable: its binding limits are the class
    first = _NUMBER.sub("…", first)
    if len(first) > CLASS_CHARS:
        first = first[:CLASS_CHARS - 1].rstrip() + "…"
    status = solver_status or "unknown"
    return f"{status}: {first}" if first else status


@dataclass
class StudyStatus:
    study: str
    store: str
    n_jobs: int
    ok: int
    failed: int
    pending: int
    not_in_study: int
    failures: list[dict]
    #: the Monte Carlo of a study with [dispersions] (:func:`sample_status`), else None
    samples: dict | None = None

    def to_dict(self) -> dict:
        out = dict(self.__dict__)
        if out["samples"] is None:
            del out["samples"]
        return out

    def _sample_lines(self) -> list[str]:
        s = self.samples
        if s is None:
            return []
        fails = ", ".join(f"{o} {n}" for o, n in sorted(s["by_outcome"].items()) if o != "ok")
        return [f"  samples ({s['n']} per ok design, settings {s['mc_key']}): "
                f"{s['stored']}/{s['total']} stored: {s['by_outcome'].get('ok', 0)} ok"
                + (f", failed: {fails}" if fails else "")
                + (f"; {s['total'] - s['stored']} pending" if s["total"] > s["stored"] else "")
                + (f" ({s['other_settings']} samples of other settings kept)"
                   if s["other_settings"] else "")]

    def format(self, max_groups: int = 20, width: int | None = None) -> str:
        """The counts, then the failures grouped by reason class (:func:`failure_class`;
        the largest groups first, at most ``max_groups``), each with up to three keys and
        the full message of the first (``e.g. …``) when the class shortens it; reasons and
        keys wrapped at words to ``width``
        (:func:`~tradespace.store.query.wrap_text`). ``show KEY`` prints one failure's
        full message."""
        from ..store.query import wrap_text

        lines = [f"study {self.study} in {self.store}: {self.n_jobs} jobs: {self.ok} ok, "
                 f"{self.failed} failed, {self.pending} pending"]
        if self.not_in_study:
            lines.append(f"  ({self.not_in_study} stored rows have keys outside this grid: "
                         "a changed study file or model version)")
        lines += self._sample_lines()
        groups: dict[str, list[dict]] = {}
        for f in self.failures:
            groups.setdefault(f["reason_class"], []).append(f)
        if groups:
            lines.append("  failures:")
        ranked = sorted(groups.items(), key=lambda kv: -len(kv[1]))
        for reason, fs in ranked[:max_groups]:
            sample = ", ".join(f"{f['key']} ({f['label']})" for f in fs[:3])
            more = f", … {len(fs) - 3} more" if len(fs) > 3 else ""
            head = f"    {len(fs)} × "
            lines += wrap_text(reason, head, " " * len(head), width)
            lines += wrap_text(f"{sample}{more}", " " * 6, " " * 6, width)
            example = fs[0]["message"] or ""
            if example and f"{fs[0]['solver_status']}: {example}" != reason \
                    and example != reason:
                lines += wrap_text(f"e.g. {example}", " " * 6, " " * 8, width)
        if len(ranked) > max_groups:
            lines.append(f"    … {len(ranked) - max_groups} more reason classes "
                         "(--json lists every failure)")
        if groups:
            lines.append("  (`tradespace show KEY` prints a failure's message and best iterate)")
        return "\n".join(lines)


def study_status(study: Study, store="data") -> StudyStatus:
    """Done / failed / pending counts of a study and the reasons of its failures.

    Walks the study's keys lazily (the grid is never expanded in memory); memory grows
    with the number of stored rows only.
    """
    from ..store import Store

    store = store if isinstance(store, Store) else Store(store)
    runs = store.read_runs_table(study.name, ["key", "status", "solver_status", "message"])
    rows = {r["key"]: r for r in runs.to_pylist()}
    del runs
    ok = in_study = 0
    failures = []
    for job in study.iter_jobs():
        r = rows.get(job.key)
        if r is None:
            continue
        in_study += 1
        if r["status"] == "ok":
            ok += 1
        else:
            failures.append(dict(key=r["key"], label=job.label(),
                                 solver_status=r["solver_status"], message=r["message"],
                                 reason_class=failure_class(r["solver_status"],
                                                            r["message"])))
    ok_keys = [k for k in study.iter_keys() if rows.get(k, {}).get("status") == "ok"]
    return StudyStatus(study.name, str(store.root), study.n_jobs, ok, len(failures),
                       study.n_jobs - in_study, len(rows) - in_study, failures,
                       sample_status(study, store, ok_keys))


def sample_status(study: Study, store, ok_keys: list[str]) -> dict | None:
    """The Monte Carlo of a study with [dispersions]: samples expected (n per ok
    design), stored under the study's settings, by outcome (None without
    [dispersions])."""
    mc = study.montecarlo
    if mc is None:
        return None
    t = store.read_samples_table(study.name, columns=["run_key", "mc_key", "sample",
                                                      "outcome"]).to_pandas()
    mine = t[(t.mc_key == mc.key) & t.run_key.isin(set(ok_keys)) & (t["sample"] < mc.n)]
    return {"mc_key": mc.key, "n": mc.n, "total": mc.n * len(ok_keys), "stored": len(mine),
            "by_outcome": {str(o): int(n) for o, n in
                           mine.outcome.astype(str).value_counts().sort_index().items()},
            "other_settings": int((t.mc_key != mc.key).sum())}


def timing_estimate(store, study: Study, n_to_run: int, n_workers: int | None = None,
                    n_retry: int = 0) -> str | None:
    """An estimate of the wall time of ``n_to_run`` jobs, ``n_retry`` of them failed
    jobs run again, from the stored runs' timings; None if the store holds none.

    A new job costs the mean wall time of the stored runs (failed ones included, so a
    study whose failures are slow is not under-estimated by the ok jobs' median); a
    retried failure the mean of the stored failures."""
    import math

    from ..store import Store
    from .executors.local import default_workers

    store = store if isinstance(store, Store) else Store(store)
    t = store.read_runs_table(study.name, ["wall_s", "status"]).to_pylist()
    rows = [(r["wall_s"], r["status"] == "ok") for r in t if r["wall_s"] is not None
            and math.isfinite(r["wall_s"]) and r["wall_s"] >= 0]
    if not rows or n_to_run == 0:
        return None
    walls = [w for w, _ in rows]
    failed = sorted(w for w, ok in rows if not ok)
    mean = sum(walls) / len(walls)
    per_retry = sum(failed) / len(failed) if failed else mean
    workers = max(1, min(n_workers or default_workers(), n_to_run))
    total = (mean * (n_to_run - n_retry) + per_retry * n_retry) / workers
    ok_w = sorted(w for w, ok in rows if ok)
    split = (f", {len(failed)} failed: median {_median(failed):.3g} s against "
             f"{_median(ok_w):.3g} s ok" if failed and ok_w else "")
    n_new = n_to_run - n_retry
    jobs = " + ".join(([f"{n_new} × mean {mean:.3g} s"] if n_new else [])
                      + ([f"{n_retry} failed again × mean {per_retry:.3g} s"] if n_retry
                         else []))
    return (f"estimated run time: ~{_duration(total)} ({n_to_run} jobs: {jobs} per job "
            f"over {len(rows)} stored runs{split} / {workers} worker(s); excludes start-up)")


def _median(vals: list[float]) -> float:
    vals = sorted(vals)
    n = len(vals)
    return vals[n // 2] if n % 2 else 0.5 * (vals[n // 2 - 1] + vals[n // 2])


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 172800:
        return f"{s / 3600:.1f} h"
    return f"{s / 86400:.1f} days"


def plan_text(study: Study, store="data", *, retry_failed: bool = False,
              sample: int = 5, n_workers: int | None = None) -> str:
    """What ``run --dry-run`` prints: the grid, what the store holds, a sample of jobs
    and, when the store holds timings, an estimate of the run time."""
    from ..study import study_summary

    st = study_status(study, store)
    to_run = st.pending + (st.failed if retry_failed else 0)
    lines = [study_summary(study),
             f"store {st.store}/{study.name}: {st.ok} ok, {st.failed} failed, "
             f"{st.pending} pending → would run {to_run} jobs"]
    estimate = timing_estimate(store, study, to_run, n_workers,
                               n_retry=st.failed if retry_failed else 0)
    if estimate:
        lines.append(estimate)
    lines.append(f"sample of jobs ({min(sample, study.n_jobs)} of {study.n_jobs}):")
    n = study.n_jobs
    picks = sorted({round(i * (n - 1) / max(sample - 1, 1)) for i in range(sample)})
    for i in picks[:sample]:
        j = study.job_at(i)
        vals = job_axis_values(j)
        lines.append(f"  {j.key}  {j.label() if vals else ''}".rstrip())
    return "\n".join(lines)
