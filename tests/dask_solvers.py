"""Stand-in solve functions for tests/test_dask.py, imported by Dask worker processes
(which get ``tests/`` on their ``PYTHONPATH`` or, for a LocalCluster, the test process's
``sys.path``).

They are driven by environment variables of the worker processes, since a test cannot
flip a switch inside another process:

* ``TRADESPACE_TEST_DIR``: a directory for marker files (one per job start) and switch
  files;
* ``TRADESPACE_TEST_SLEEP``: seconds each :func:`slow_solve` job takes (default 0.3);
* ``TRADESPACE_TEST_HANG_AT``: the N-th job of this worker process hangs (120 s) after
  writing a ``hang-<pid>`` marker holding the job key, so a test can kill the worker
  while it is certainly mid-job.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from tradespace.pipeline.standin import closed_form_solve


def _marker(name: str, text: str = "") -> None:
    d = os.environ.get("TRADESPACE_TEST_DIR")
    if d:
        tmp = Path(d) / f".{name}.tmp"
        tmp.write_text(text)
        tmp.replace(Path(d) / name)   # atomic: a reader never sees it empty


def slow_solve(params, warm=None, *, cache=None):
    """The closed form, taking TRADESPACE_TEST_SLEEP s, with start markers and an
    optional hang (see the module docstring)."""
    cache["n"] = cache.get("n", 0) + 1
    di = params["delta_i_target_deg"]
    pid = os.getpid()
    _marker(f"start-{di:g}-{pid}-{cache['n']}", str(di))
    if os.environ.get("TRADESPACE_TEST_HANG_AT") == str(cache["n"]):
        _marker(f"hang-{pid}", str(di))
        time.sleep(120)
    time.sleep(float(os.environ.get("TRADESPACE_TEST_SLEEP", "0.3")))
    out = closed_form_solve(params, warm)
    out.run["message"] = f"pid={pid} n={cache['n']}"
    return out


def probe_solve(params, warm=None, *, cache=None):
    """The closed form; the message records the process and its cache's job count."""
    cache["n"] = cache.get("n", 0) + 1
    out = closed_form_solve(params, warm)
    out.run["message"] = f"pid={os.getpid()} n={cache['n']}"
    return out


def hanging_solve(params, warm=None, *, cache=None):
    """Δi 2 hangs (beyond any time limit); the others solve."""
    if params["delta_i_target_deg"] == 2:
        time.sleep(60)
    return closed_form_solve(params, warm)


def switch_solve(params, warm=None, *, cache=None):
    """Fails for Δi < 4 while the file TRADESPACE_TEST_DIR/fail exists."""
    out = closed_form_solve(params, warm)
    d = os.environ.get("TRADESPACE_TEST_DIR")
    if d and (Path(d) / "fail").exists() and params["delta_i_target_deg"] < 4:
        out.run.update(status="failed", solver_status="Restoration_Failed")
        out.warm = None
    return out


switch_solve.warm_from_trajectory = closed_form_solve.warm_from_trajectory


def crashing_solve(params, warm=None, *, cache=None):
    """Δi 5 kills its worker process; the others solve."""
    if params["delta_i_target_deg"] == 5:
        os._exit(7)
    return closed_form_solve(params, warm)


def gated_solve(params, warm=None, *, cache=None):
    """The closed form for as many jobs as there are tokens; every later job blocks.

    With ``TRADESPACE_TEST_DIR`` set, each job claims one of ``TRADESPACE_TEST_TOKENS``
    token files (atomically, O_EXCL) and solves; a job that finds none left writes a
    ``blocked-<pid>`` marker and blocks until its parent process (the run) is gone,
    then exits. So a sweep stores exactly that many rows and then holds still, with
    every worker mid-job, until the test signals it: no timing is involved.
    """
    d = os.environ.get("TRADESPACE_TEST_DIR")
    if d:
        n_tokens = int(os.environ.get("TRADESPACE_TEST_TOKENS", "0"))
        for i in range(n_tokens):
            try:
                os.close(os.open(Path(d) / f"token-{i}", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
                break
            except FileExistsError:
                continue
        else:
            parent = os.getppid()
            _marker(f"blocked-{os.getpid()}", str(params["delta_i_target_deg"]))
            while os.getppid() == parent:   # not a timing: the wait of a blocked job
                time.sleep(0.05)
            os._exit(0)
    return closed_form_solve(params, warm, cache=cache)


def two_worker_solve(params, warm=None, *, cache=None):
    """The closed form after TRADESPACE_TEST_SLEEP s (default 0.2: the Dask scheduler's
    estimate of a task's duration), with a ``worker-<pid>`` marker per worker process;
    from its second job on, a worker waits until a second worker process has started a
    job (at most 60 s, then it goes on: the test then fails on its assertions, not on
    a timing). So a run on an adaptive cluster of one worker cannot finish before the
    cluster has grown to two workers that both solve jobs."""
    cache["n"] = cache.get("n", 0) + 1
    d = Path(os.environ["TRADESPACE_TEST_DIR"])
    pid = os.getpid()
    _marker(f"worker-{pid}", str(pid))
    time.sleep(float(os.environ.get("TRADESPACE_TEST_SLEEP", "0.2")))
    t_end = time.monotonic() + 60.0
    while cache["n"] > 1 and len(list(d.glob("worker-*"))) < 2 and time.monotonic() < t_end:
        time.sleep(0.05)   # a bounded wait for the other worker, not a measured time
    out = closed_form_solve(params, warm)
    out.run["message"] = f"pid={pid} n={cache['n']}"
    return out


def raising_sample(params, warm=None, *, cache=None):
    """A Monte Carlo sample solver whose every flight raises (an ``error`` sample)."""
    raise RuntimeError("the flight raised")
