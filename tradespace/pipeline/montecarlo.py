"""The Monte Carlo of a study: every solved design flown ``n`` times, dispersed and
under closed-loop guidance, each flight a task on the executors the runs use.

A study with a ``[dispersions]`` table (:class:`~tradespace.study.montecarlo.MonteCarlo`)
gets, after its runs, one task per (ok run, sample index) not stored yet under the
study's settings (``samples.mc_key``): finished samples never fly again, and a killed
Monte Carlo loses nothing written (a sample whose flight raised, timed out or crashed
its worker, outcome ``error``, flies again on the next run). A task carries the job's
parameters and the run's stored nominal trajectory; the worker (:func:`fly_sample`) rebuilds the problem from the
parameters (:class:`~tradespace.pipeline.config.JobConfig`, as the job solver does) and
the nominal plan from the trajectory (:func:`~tradespace.pipeline.jobsolve.
warm_from_trajectory`), draws case ``sample`` from (seed, sample) alone and flies it
(:func:`tradespace.ocp.guidance.fly`). The result is the same on any worker, in any
order: the same seed gives the same samples bit for bit on 1 or 2 workers.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..model.constants import DEG
from ..study.montecarlo import sample_key
from .executors.base import Executor
from .executors.choose import executor_for, kill_margin
from .progress import Progress, make_progress
from .rows import code_version
from .tasks import JobResult, Outcome, SolveFn, Task

#: The sample solver the executors load in their workers ("module:function").
SAMPLE_SOLVER = "tradespace.pipeline.montecarlo:fly_sample"
#: Outcome of a sample whose flight raised, timed out or crashed its worker (the
#: flight core's outcomes are those of ``tradespace.ocp.guidance.OUTCOMES``).
ERROR_OUTCOME = "error"


def fly_sample(params: dict, warm: dict | None = None, *, cache: dict | None = None
               ) -> JobResult:
    """Fly one sample in a worker: ``params`` holds the job's parameters (``job``), the
    settings (``mc``) and the ``sample`` index; ``warm`` is the nominal plan (built from
    the run's stored trajectory by the executor). Returns its samples-row fields and
    flown nodes; raises when the sample cannot be flown (no nominal, bad settings)."""
    from ..model.dispersions import Dispersions
    from ..ocp.guidance import Guidance, fly
    from ..ocp.solution import WarmStart
    from .config import JobConfig
    from .jobsolve import job_build_cache

    if warm is None:
        raise ValueError("the run has no stored nominal trajectory to fly")
    config = JobConfig.from_params(params["job"])
    case = Dispersions(**params["mc"]["dispersions"]).case(int(params["sample"]))
    guidance = Guidance(**params["mc"]["guidance"])
    solver = config.solver(job_build_cache(cache)) if guidance.kind == "replan" else None
    flown = fly(flown_problem(config.problem, params.get("entry_mass_kg")),
                WarmStart.from_dict(warm), case, guidance, solver=solver,
                planet=config.planet)
    run = flown.columns()
    run["sample"] = int(run.pop("index"))
    run.update({c: float(getattr(case, c)) for c in DRAWS})
    return JobResult(run, sample_nodes(flown.trajectory, config.planet.radius))


def flown_problem(problem, entry_mass_kg):
    """The problem a sample flies: a sized design with the entry mass its run was
    solved with (the sized fixed point, the run's ``entry_mass_kg``), not the study's
    unused ``mass_kg``; a fixed-mass problem as it is."""
    if problem.sized_mass is None:
        return problem
    if entry_mass_kg is None or not math.isfinite(float(entry_mass_kg)):
        raise ValueError("a sized design's run has no entry_mass_kg to fly with")
    return problem.at_mass(float(entry_mass_kg))


def warm_from_trajectory(traj) -> dict:
    """The nominal plan from a run's stored trajectory: the job solver's warm start
    (:func:`tradespace.pipeline.jobsolve.warm_from_trajectory`; the executors find it
    here as the sample solver's companion)."""
    from .jobsolve import warm_from_trajectory as from_trajectory

    return from_trajectory(traj)


#: The draws of a dispersed case stored with each sample (``samples`` columns).
DRAWS = ("density_factor", "entry_fpa_offset_deg", "entry_speed_offset_mps", "lift_factor",
         "drag_factor")
_STATES = (("lon_deg", "theta"), ("lat_deg", "phi"), ("speed_mps", "v"),
           ("fpa_deg", "gamma"), ("heading_deg", "psi"))


def sample_nodes(traj: dict, radius_m: float) -> dict | None:
    """The flown trajectory (the flight core's arrays: t, r, θ, φ, V, γ, ψ, the controls,
    the plan index) as ``sample_trajectories`` columns; None without points."""
    if not traj or len(traj.get("t", ())) == 0:
        return None
    base = {"t", "r", "theta", "phi", "v", "gamma", "psi", "replan"}
    controls = [k for k in traj if k not in base]   # u1 … uN, alpha, bank, in order
    out = {"t_s": np.asarray(traj["t"], float),
           "alt_km": (np.asarray(traj["r"], float) - radius_m) / 1e3}
    for col, name in _STATES:
        v = np.asarray(traj[name], float)
        out[col] = v if col == "speed_mps" else v / DEG
    U = np.stack([np.asarray(traj[k], float) for k in controls], 1) / DEG
    out["controls_deg"] = [row for row in U]
    if "replan" in traj:
        out["plan"] = np.asarray(traj["replan"], np.int64)
    return out


# ---------------------------------------------------------------- the main process

@dataclass
class SampleSummary:
    """What a Monte Carlo did: samples stored before, flown now (by outcome), pending."""

    total: int = 0
    already: int = 0
    flown: int = 0
    pending: int = 0
    by_outcome: dict[str, int] = field(default_factory=dict)
    designs: int = 0
    wall_s: float = 0.0
    interrupted: bool = False

    @property
    def failed(self) -> int:
        return sum(n for o, n in self.by_outcome.items() if o != "ok")

    def failure_detail(self) -> str:
        """The outcomes other than ok flown so far, e.g. ``crash 1, skip_out 3``."""
        return ", ".join(f"{o} {n}" for o, n in sorted(self.by_outcome.items()) if o != "ok")

    def format(self) -> str:
        if not self.total:
            return "  samples: none (no solved design to fly)"
        fails = self.failure_detail()
        line = (f"  samples: {self.already + self.flown}/{self.total} of {self.designs} "
                f"design(s) ({self.already} stored before; this run {self.flown} flown, "
                f"{self.by_outcome.get('ok', 0)} ok" + (f", failed: {fails}" if fails else "")
                + f") in {self.wall_s:.1f} s")
        if self.pending:
            line += f"\n  samples pending: {self.pending}" + (
                "  (interrupted: run again to resume)" if self.interrupted else "")
        return line


def sample_tasks(study, store, mc) -> tuple[list[tuple[str, dict]], int, int]:
    """The samples still to fly, as (sample key, task parameters) in study order, the
    total number of samples and the number of designs flown (the study's ok runs). A
    stored sample of outcome ``error`` is flown again (the new row replaces it)."""
    keys = list(study.iter_keys())
    runs = store.read_runs_table(study.name, ["key", "status", "params_json",
                                              "entry_mass_kg"]).to_pylist()
    ok = {r["key"]: r for r in runs if r["status"] == "ok"}
    stored = store.read_samples_table(study.name, mc.key, ["key", "outcome"]).to_pydict()
    # a sample whose flight raised, timed out or crashed its worker flies again
    done = {k for k, o in zip(stored["key"], stored["outcome"], strict=True)
            if o != ERROR_OUTCOME}
    todo = []
    designs = [k for k in keys if k in ok]
    for run_key in designs:
        job = json.loads(ok[run_key]["params_json"])
        for i in range(mc.n):
            skey = sample_key(run_key, mc.key, i)
            if skey not in done:
                todo.append((skey, {"job": job, "mc": mc.settings, "sample": i,
                                    "run_key": run_key,
                                    "entry_mass_kg": ok[run_key].get("entry_mass_kg")}))
    return todo, len(designs) * mc.n, len(designs)


def run_samples(study, store, *, executor: str | Executor = "local",
                n_workers: int | None = None, solver: str | SolveFn | None = None,
                progress: Progress | str | bool = False, executor_options: dict | None = None,
                kill_margin_s: float | None = None) -> SampleSummary:
    """Fly and store the study's samples not stored yet (nothing without
    ``[dispersions]``). ``solver``: the sample solver (default :data:`SAMPLE_SOLVER`;
    tests give another "module:function"). Ctrl-C stops cleanly: every flown sample is
    kept and the summary says what is pending."""
    summary = SampleSummary()
    mc = study.montecarlo
    if mc is None:
        return summary
    t0 = time.monotonic()
    todo, summary.total, summary.designs = sample_tasks(study, store, mc)
    summary.already = summary.total - len(todo)
    summary.pending = len(todo)
    if not todo:
        return summary
    reporter = progress if isinstance(progress, Progress) else make_progress(progress)
    exe = executor_for(executor, solver or SAMPLE_SOLVER, n_workers, len(todo),
                    executor_options or {})
    with store.open(study.name, n_arm_columns=study.max_n_arms) as writer:
        state = _SampleState(study, mc, writer, summary, kill_margin_s)
        reporter.start(summary.total, summary.already, 0)
        try:
            with exe:
                _fly_all(exe, todo, state, reporter)
        except KeyboardInterrupt:
            summary.interrupted = True
        finally:
            writer.flush()
            reporter.stop()
    summary.pending = summary.total - summary.already - summary.flown
    summary.wall_s = time.monotonic() - t0
    return summary


def _fly_all(exe: Executor, todo: list, state: _SampleState, reporter: Progress) -> None:
    """Submit the samples while the executor has room; store each as it comes back."""
    todo = list(reversed(todo))   # popped from the end: study order
    while todo or exe.running():
        while todo and exe.capacity() > 0:
            exe.submit(state.task(*todo.pop()))
        for out in exe.wait(timeout=0.5):
            state.record(out)
        s = state.summary
        reporter.update(s.already + s.by_outcome.get("ok", 0), s.failed, exe.running(),
                        detail=s.failure_detail())
        state.writer.maybe_compact()


class _SampleState:
    """The main process's bookkeeping of a Monte Carlo: nominal trajectories of the
    designs in flight, the metadata of each submitted sample, the counts."""

    def __init__(self, study, mc, writer, summary: SampleSummary, kill_margin_s):
        self.study, self.mc, self.writer, self.summary = study, mc, writer, summary
        self.kill_margin_s = kill_margin_s
        self.nominal: dict[str, object] = {}
        self.meta: dict[int, tuple[str, dict]] = {}
        self.next_id = 0

    def _nominal(self, run_key: str, n_arms: int):
        if run_key not in self.nominal:
            self.nominal.clear()      # samples come in study order: one design at a time
            df = self.writer.stored_trajectory(run_key)
            if df is not None and not df.empty:
                drop = [c for c in df.columns if c.startswith("arm") and c.endswith("_deg")
                        and int(c[3:-4]) > n_arms]
                df = df.drop(columns=drop + ["key"])
            self.nominal[run_key] = None if df is None or df.empty else df
        return self.nominal[run_key]

    def task(self, skey: str, params: dict) -> Task:
        job = params["job"]
        traj = self._nominal(params["run_key"], int(job["n_arms"]))
        limit = float(job["max_wall_s"])
        guidance = params["mc"]["guidance"]
        if guidance["kind"] == "replan" and traj is not None:
            # one solve per re-plan, at most the nominal duration / replan_s of them, twice
            limit *= 2.0 * (1.0 + float(traj["t_s"].iloc[-1]) / float(guidance["replan_s"]))
        margin = self.kill_margin_s if self.kill_margin_s is not None else kill_margin(limit)
        self.next_id += 1
        self.meta[self.next_id] = (skey, params)
        return Task(self.next_id, skey, params, None, traj, params["run_key"],
                    limit + margin)

    def record(self, out: Outcome) -> None:
        skey, params = self.meta.pop(out.task_id)
        row, nodes = sample_row(self.study, self.mc, skey, params, out)
        try:
            self.writer.write_sample(row, nodes)
        except ValueError as exc:   # invalid nodes from the flight: keep the row
            row["message"] = f"{row['message']} (nodes not stored: {exc})"
            self.writer.write_sample(row, None)
        s = self.summary
        s.flown += 1
        s.by_outcome[row["outcome"]] = s.by_outcome.get(row["outcome"], 0) + 1


def _utc(t: float) -> dt.datetime:
    return dt.datetime.fromtimestamp(t, dt.timezone.utc)


def sample_row(study, mc, skey: str, params: dict, out: Outcome) -> tuple[dict, dict | None]:
    """The ``samples`` row of a finished task and its flown nodes (None if none): the
    flight's columns, or for a flight that raised, timed out or crashed its worker
    outcome ``error`` with the reason and null results."""
    from ..store.schema import SAMPLE_RESULTS

    g = mc.guidance
    row = {"key": skey, "run_key": params["run_key"], "mc_key": mc.key,
           "sample": int(params["sample"]), "study": study.name,
           "mc_json": json.dumps(mc.settings, sort_keys=True, separators=(",", ":")),
           "seed": int(mc.dispersions["seed"]), "guidance_kind": g["kind"],
           "replan_s": float(g["replan_s"]), "estimate_density": bool(g["estimate_density"]),
           "worker": out.worker, "code_version": code_version(),
           "started_at": _utc(out.started), "finished_at": _utc(out.finished)}
    nodes = None
    if out.kind == "done" and out.result is not None:
        row.update({k: v for k, v in out.result.run.items() if k != "sample"})
        nodes = out.result.trajectory
    else:
        row.update(outcome=ERROR_OUTCOME, message=f"{out.kind}: {out.error}")
    missing = [c for c in SAMPLE_RESULTS if not _finite(row.get(c))]
    if missing:
        why = (row["message"] if row["outcome"] == ERROR_OUTCOME else
               f"the flight ended {row['outcome']}: {row.get('message') or 'no message'}"
               if row["outcome"] != "ok" else "not given by the flight")
        row["null_reason"] = f"{', '.join(missing)}: {why}"
    return row, nodes


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
