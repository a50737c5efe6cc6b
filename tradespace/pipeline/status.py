"""What a store holds of a study (``tradespace status``) and what a run would do
(``run --dry-run``)."""

from __future__ import annotations

from dataclasses import dataclass

from ..study import Study, job_axis_values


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

    def to_dict(self) -> dict:
        return dict(self.__dict__)

    def format(self, max_groups: int = 20) -> str:
        lines = [f"study {self.study} in {self.store}: {self.n_jobs} jobs: {self.ok} ok, "
                 f"{self.failed} failed, {self.pending} pending"]
        if self.not_in_study:
            lines.append(f"  ({self.not_in_study} stored rows have keys outside this grid: "
                         "a changed study file or model version)")
        groups: dict[str, list[dict]] = {}
        for f in self.failures:
            groups.setdefault(f"{f['solver_status']}: {f['message']}", []).append(f)
        if groups:
            lines.append("  failures:")
        for reason, fs in sorted(groups.items(), key=lambda kv: -len(kv[1]))[:max_groups]:
            sample = ", ".join(f"{f['key']} ({f['label']})" for f in fs[:3])
            more = f", … {len(fs) - 3} more" if len(fs) > 3 else ""
            lines.append(f"    {len(fs)} × {reason}\n      {sample}{more}")
        return "\n".join(lines)


def study_status(study: Study, store="data") -> StudyStatus:
    """Done / failed / pending counts of a study and the reasons of its failures."""
    from ..store import Store

    store = store if isinstance(store, Store) else Store(store)
    runs = store.read_runs_table(study.name, ["key", "status", "solver_status", "message"])
    rows = runs.to_pylist()
    in_study = [r for r in rows if r["key"] in study.by_key]
    ok = sum(r["status"] == "ok" for r in in_study)
    failures = [dict(key=r["key"], label=study.by_key[r["key"]].label(),
                     solver_status=r["solver_status"], message=r["message"])
                for r in in_study if r["status"] != "ok"]
    return StudyStatus(study.name, str(store.root), study.n_jobs, ok, len(failures),
                       study.n_jobs - len(in_study), len(rows) - len(in_study), failures)


def plan_text(study: Study, store="data", *, retry_failed: bool = False,
              sample: int = 5) -> str:
    """What ``run --dry-run`` prints: the grid, what the store holds, a sample of jobs."""
    from ..study import study_summary

    st = study_status(study, store)
    to_run = st.pending + (st.failed if retry_failed else 0)
    lines = [study_summary(study),
             f"store {st.store}/{study.name}: {st.ok} ok, {st.failed} failed, "
             f"{st.pending} pending → would run {to_run} jobs",
             f"sample of jobs ({min(sample, study.n_jobs)} of {study.n_jobs}):"]
    jobs = study.jobs
    picks = sorted({round(i * (len(jobs) - 1) / max(sample - 1, 1)) for i in range(sample)})
    for i in picks[:sample]:
        j = jobs[i]
        vals = job_axis_values(j)
        lines.append(f"  {j.key}  {j.label() if vals else ''}".rstrip())
    return "\n".join(lines)
