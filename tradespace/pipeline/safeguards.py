"""After a sweep: re-solve rows from nested solutions that beat them, then grade them.

A solve that converged to a worse local optimum is mended where the sweep itself
proves a better answer exists: when the stored solution of a *nested* problem at the
same point (a mode whose feasible set lies inside this row's, rigid ⊂ free and max_ld ⊂
free, or tighter design limits: :func:`tradespace.pipeline.quality.nested_better`) is
feasible for the row and has a lower objective, the row is re-solved starting from that
solution and the better of the two answers is kept (a failed row is re-solved from any
ok nested row). The pass repeats (at most :data:`MAX_PASSES` times) while it mends
rows, since a mended row may in turn start a row it is nested in.

Then every row of the study is graded (:func:`tradespace.pipeline.quality.grade`):
a row of the writer's batch not written yet gets its grade in place, a row written
before whose ``quality`` changed is written again with its trajectory and its own
``finished_at`` (the later file's row of a key wins a tie). The re-solves run in the main process, one after another,
with the job's own solver and its time limit.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import pandas as pd

from ..study.keytable import KeyTable
from . import quality as Q
from .rows import build_row
from .tasks import Task, execute_task, resolve_solver

#: Passes of the nested re-solve: each may mend rows whose own nested rows it mended.
MAX_PASSES = 3


@dataclass
class SafeguardSummary:
    """What the pass after a sweep did: rows re-solved (key → what it gave), rows mended
    (re-solved to a better answer) and the quality counts."""

    resolved: dict = field(default_factory=dict)
    mended: list = field(default_factory=list)
    #: mended rows that had failed (now ok)
    recovered: list = field(default_factory=list)
    suspect: int = 0
    graded: int = 0
    wall_s: float = 0.0

    def format(self) -> str:
        return (f"  checks: {self.graded} ok rows graded, {self.suspect} suspect; "
                f"{len(self.resolved)} re-solved from a better nested solution, "
                f"{len(self.mended)} improved ({self.wall_s:.1f} s)")


def _runs(writer, study, keys) -> tuple[pd.DataFrame, list[dict], set]:
    """The study's rows (its keys only), stored or in the writer's unwritten batch (which
    wins), as a DataFrame and as Python rows (types kept, for writing a row again), and
    the keys of the batch's rows (updated in place rather than written again)."""
    t = writer.store.read_runs_table(study.name)
    buffered = {r["key"]: r for r in writer.buffered_rows() if r["key"] in keys}
    rows = [buffered.pop(r["key"], r) for r in t.to_pylist() if r["key"] in keys]
    rows += list(buffered.values())
    fresh = {r["key"] for r in writer.buffered_rows()}
    df = pd.DataFrame(rows, columns=list(dict.fromkeys([*t.column_names,
                                                         *(k for r in rows for k in r)])))
    return df, rows, fresh


def _trajectory_dict(writer, key: str) -> dict | None:
    df = writer.stored_trajectory(key)
    if df is None or df.empty:
        return None
    return {c: df[c].to_numpy() for c in df.columns if c != "key"}


def _better(new: dict, old: pd.Series) -> bool:
    """Whether a re-solve's row beats the stored one: ok where it failed, or a lower
    objective by more than the nested tolerance."""
    if new.get("status") != "ok":
        return False
    if str(old["status"]) != "ok":
        return True
    return Q.objective_value(new) < Q.objective_value(old) * (1 - Q.NESTED_RTOL)


def _resolve_one(study, writer, job, row: pd.Series, donor: pd.Series, solve, loader,
                 cache, distance) -> dict | None:
    """Re-solve ``row`` from ``donor``'s stored solution; its new row when better
    (written), else None."""
    key, dkey = str(row["key"]), str(donor["key"])
    traj = writer.stored_trajectory(dkey)
    if traj is None or traj.empty:
        return None
    task = Task(0, key, dict(job.params), None, traj.drop(columns=["key"], errors="ignore"),
                dkey, math.inf)
    out = execute_task(task, solve, loader, cache)
    if not out.ok:
        return None
    here = (f"{Q.objective_value(row):.2f} m/s" if str(row["status"]) == "ok"
            else "this job failed")
    reason = (f"safeguard: re-solved from the nested problem {dkey} "
              f"({Q.nested_differences(donor, row)}), whose stored solution is feasible "
              f"here and better ({Q.objective_name(donor)} {Q.objective_value(donor):.2f} "
              f"m/s vs {here})")
    attempts = int(row["attempts"]) + 1 if pd.notna(row.get("attempts")) else 1
    new, new_traj = build_row(study, job, out, attempts=attempts, retry_reason=reason,
                              warm_distance=distance(key, dkey))
    if not _better(new, row):
        return None
    writer.write(new, new_traj)
    return new


def mend_nested(study, writer, solver=None, distance=None,
                summary: SafeguardSummary | None = None) -> SafeguardSummary:
    """Re-solve every row a nested row beats (module docstring), keeping the better."""
    summary = summary or SafeguardSummary()
    solve, loader = resolve_solver(solver)
    cache: dict = {}
    distance = distance or (lambda a, b: None)
    params = Q.key_parameters()
    keys = KeyTable.of_study(study).index   # key → job index
    for _ in range(MAX_PASSES):
        df, _rows, _ = _runs(writer, study, keys)
        todo = Q.nested_better(df, params)
        changed = False
        for i, better in todo.items():
            key = str(df.loc[i, "key"])
            for j, _v in better:
                if (key, str(df.loc[j, "key"])) in summary.resolved:
                    continue
                new = _resolve_one(study, writer, study.job_at(keys[key]), df.loc[i],
                                   df.loc[j], solve, loader, cache, distance)
                summary.resolved[(key, str(df.loc[j, "key"]))] = new is not None
                if new is not None:
                    summary.mended.append(key)
                    if str(df.loc[i, "status"]) != "ok":
                        summary.recovered.append(key)
                    changed = True
                    break
        if not changed:
            break
    return summary


def grade_study(study, writer, summary: SafeguardSummary | None = None) -> SafeguardSummary:
    """Grade every row of the study and write those whose ``quality`` changed."""
    summary = summary or SafeguardSummary()
    df, rows, fresh = _runs(writer, study, KeyTable.of_study(study))
    if df.empty:
        return summary
    axes = {} if study.design is not None else dict(study.grid)
    q = Q.grade(df, axes)
    for i in df.index:
        row = rows[i]
        if q[i] == row.get("quality"):
            continue
        if row["key"] in fresh:       # not written yet: graded in the batch
            row["quality"] = q[i]
            continue
        # written before: the same row again with its grade (same finished_at; of two
        # rows of a key with equal finished_at the later file's wins)
        row = dict(row, quality=q[i])
        writer.write(row, _trajectory_dict(writer, row["key"]) if row.get("has_trajectory")
                     else None)
    writer.flush()
    summary.graded = int((df["status"].astype(str) == "ok").sum())
    summary.suspect = int(Q.is_suspect(q).sum())
    return summary


def safeguard_study(study, writer, solver=None, distance=None) -> SafeguardSummary:
    """:func:`mend_nested`, then :func:`grade_study`; the time it took is not counted in
    any row (each re-solve's row records its own)."""
    t0 = time.monotonic()
    summary = mend_nested(study, writer, solver, distance)
    grade_study(study, writer, summary)
    summary.wall_s = time.monotonic() - t0
    return summary


__all__ = ["MAX_PASSES", "SafeguardSummary", "grade_study", "mend_nested",
           "safeguard_study"]
