"""The CLI end to end: CliRunner for every command, a real subprocess killed with
SIGKILL (and interrupted with SIGINT) mid-sweep and resumed, lazy command plugins,
and (once it exists) the real solver on a tiny study."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import duckdb
import pandas as pd
import pytest
from typer.testing import CliRunner

from tradespace import cli
from tradespace.cli import app
from tradespace.study import load_study

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
CLOSED_FORM = "tradespace.pipeline.standin:closed_form_solve"
runner = CliRunner()


def write_study(tmp_path: Path, grid: str, name: str = "mini", extra: str = "") -> Path:
    f = tmp_path / f"{name}.toml"
    f.write_text(f'name = "{name}"\n[solver]\nn_intervals = 10\nmax_wall_s = 5\n{extra}'
                 f"[grid]\n{grid}\n")
    return f


def invoke(*args: str):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def hello_cmd(name: str = "world"):
    """Say hello (a plugin command for the lazy-loading test)."""
    print(f"hello {name}")


# ---------------------------------------------------------------- help

@pytest.mark.parametrize("cmd", [[], ["run"], ["status"], ["show"], ["query"]])
def test_help_everywhere(cmd):
    res = invoke(*cmd, "--help")
    assert res.exit_code == 0 and "Usage" in res.output
    if cmd == ["run"]:
        for opt in ("--store", "--jobs", "--executor", "--retry-failed", "--dry-run"):
            assert opt in res.output
        assert "--solver" not in res.output   # hidden: for tests and plugins


def test_console_script_entry_point():
    exe = Path(sys.executable).with_name("tradespace")
    res = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and "query" in res.stdout


# ---------------------------------------------------------------- commands

def test_dry_run_prints_grid_and_sample(tmp_path):
    res = invoke("run", ROOT / "studies" / "geometry_trade.toml", "--store", tmp_path,
                 "--dry-run")
    assert res.exit_code == 0
    assert "geometry_trade" in res.output and "288 jobs" in res.output
    assert "would run 288 jobs" in res.output
    first = load_study(ROOT / "studies" / "geometry_trade.toml").jobs[0]
    assert first.key in res.output
    assert not (tmp_path / "geometry_trade").exists()


def test_dry_run_refuses_a_sized_study_without_payload(tmp_path):
    """The payload of a sized vehicle is checked when the study is read, so --dry-run
    fails too (exit 2) naming the key, and no job runs."""
    f = write_study(tmp_path, "delta_i_target_deg = [2, 4]",
                    extra='[vehicle]\nmass_model = "sized"\n')
    res = runner.invoke(app, ["run", str(f), "--store", str(tmp_path / "s"), "--dry-run"])
    assert res.exit_code == 2
    assert "vehicle.payload_mass_kg" in res.output and "would run" not in res.output
    assert not (tmp_path / "s").exists()


def test_run_status_show_query(tmp_path):
    f = write_study(tmp_path, "delta_i_target_deg = [2, 4, 6]\nmass_kg = [900, 1250]")
    store = tmp_path / "store"
    res = invoke("run", f, "--store", store, "--executor", "serial", "--solver", CLOSED_FORM,
                 "--no-progress")
    assert res.exit_code == 0, res.output
    assert "6 jobs (6 ok, 0 failed; 5 warm-started" in res.output

    res = invoke("status", f, "--store", store)
    assert res.exit_code == 0 and "6 ok, 0 failed, 0 pending" in res.output
    st = json.loads(invoke("status", f, "--store", store, "--json").output)
    assert (st["ok"], st["failed"], st["pending"]) == (6, 0, 0)

    runs = pd.read_parquet(store / "mini" / "runs")
    key = runs.key.iloc[0]
    res = invoke("show", key[:8], "--store", store)
    assert res.exit_code == 0 and key in res.output and "dv_total_mps" in res.output
    assert "m/s" in res.output and "trajectory: 11 nodes" in res.output
    rec = json.loads(invoke("show", key, "--store", store, "--json").output)
    assert rec["key"] == key and rec["status"] == "ok"
    res = invoke("show", key, "--store", store, "--trajectory")
    assert "alt_km" in res.output and "arm9_deg" not in res.output
    res = runner.invoke(app, ["show", "ffffffffffff", "--store", str(store)])
    assert res.exit_code == 1 and "no run with key" in res.output

    res = invoke("query", f, "--store", store, "--where", "mass_kg = 900 AND status = 'ok'",
                 "--columns", "key,delta_i_target_deg", "--columns", "dv_total_mps",
                 "--sort", "delta_i_target_deg DESC")
    assert res.exit_code == 0, res.output
    lines = res.output.strip().splitlines()
    assert lines[0].split() == ["key", "delta_i_target_deg", "dv_total_mps"]
    assert [ln.split()[1] for ln in lines[1:]] == ["6.0", "4.0", "2.0"]
    res = invoke("query", f, "--store", store)   # default columns include the axes
    assert "mass_kg" in res.output.splitlines()[0] and "savings_pct" in res.output
    out = tmp_path / "q.csv"
    res = invoke("query", f, "--store", store, "--csv", out)
    assert res.exit_code == 0 and "wrote 6 rows" in res.output
    csv = pd.read_csv(out)
    assert len(csv) == 6 and "peak_heat_rate_w_cm2" in csv.columns
    res = runner.invoke(app, ["query", str(f), "--store", str(store), "--columns", "dv"])
    assert res.exit_code == 2 and "unknown column 'dv'" in res.output
    res = runner.invoke(app, ["query", str(f), "--store", str(store), "--where", "nope > 1"])
    assert res.exit_code == 2 and "invalid query" in res.output


def test_invalid_study_gives_its_error(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('name = "bad"\n[vehicle]\nn_arms = 30\n[mission]\ndelta_i_target_deg = 5\n')
    for cmd in ("run", "status", "query"):
        res = runner.invoke(app, [cmd, str(f), "--store", str(tmp_path)])
        assert res.exit_code == 2
        assert f"{f}: vehicle.n_arms = 30 is not allowed: must be an integer in [3, 24]" \
            in res.output
    res = runner.invoke(app, ["run", str(tmp_path / "missing.toml")])
    assert res.exit_code == 2


def test_lazy_plugin_commands(monkeypatch):
    monkeypatch.setitem(cli.LAZY_COMMANDS, "hello", "test_cli:hello_cmd")
    monkeypatch.setitem(cli.LAZY_COMMANDS, "ghost", "no_such_module_xyz:cmd")
    res = invoke("--help")
    assert "hello" in res.output and "ghost" not in res.output
    res = invoke("hello", "--name", "aeroshell")
    assert res.exit_code == 0 and "hello aeroshell" in res.output
    monkeypatch.setitem(cli.LAZY_COMMANDS, "broken", "test_cli:no_such_function")
    res = runner.invoke(app, ["broken"])
    assert res.exit_code == 1 and "cannot be loaded" in res.output


# ---------------------------------------------------------------- real processes

_STARTED: list[subprocess.Popen] = []


def _default_sigint():
    """In the child before exec: SIGINT back to its default. A shell starting a command
    in the background (`make test &`, CI runners) sets it to ignored, which a child
    inherits and Python then keeps: Ctrl-C would never reach the CLI under test."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cli(*args, extra_env: dict | None = None, **kw):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), str(ROOT)]))
    for k in ("TRADESPACE_TEST_DIR", "TRADESPACE_TEST_TOKENS"):
        env.pop(k, None)
    env.update(extra_env or {})
    proc = subprocess.Popen([sys.executable, "-m", "tradespace.cli", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, preexec_fn=_default_sigint, **kw)
    _STARTED.append(proc)
    return proc


@pytest.fixture(autouse=True)
def _no_process_left():
    """A CLI process a failed test left running is killed (its workers follow it)."""
    yield
    while _STARTED:
        p = _STARTED.pop()
        if p.poll() is None:
            p.kill()
            p.communicate(timeout=30)


def _rows_on_disk(store: Path, name: str) -> int:
    d = store / name / "runs"
    return sum(pq_rows(p) for p in d.glob("*.parquet")) if d.is_dir() else 0


def pq_rows(p: Path) -> int:
    import pyarrow.parquet as pq
    try:
        return pq.ParquetFile(p).metadata.num_rows
    except (FileNotFoundError, OSError):
        return 0


def _wait_until_held(store, name, n_rows, gate: Path, proc, n_workers=2, timeout=120):
    """Wait until the gated sweep (dask_solvers.gated_solve) has stored its n_rows and
    every worker is blocked mid-job: from then on nothing changes until a signal. The
    timeout only turns a hang into a failure; it decides nothing about the outcome."""
    t_end = time.monotonic() + timeout
    while not (_rows_on_disk(store, name) == n_rows
               and len(list(gate.glob("blocked-*"))) == n_workers):
        assert proc.poll() is None, proc.communicate()
        assert _rows_on_disk(store, name) <= n_rows
        assert time.monotonic() < t_end, "the sweep did not reach its gate"
        time.sleep(0.02)


def _gated(tmp_path: Path, tag: str, tokens: int) -> dict:
    gate = tmp_path / f"gate-{tag}"
    gate.mkdir()
    return {"TRADESPACE_TEST_DIR": str(gate), "TRADESPACE_TEST_TOKENS": str(tokens)}


GATED = "dask_solvers:gated_solve"


def test_kill_and_resume_for_real(tmp_path):
    """kill -9 mid-sweep, then Ctrl-C mid-sweep, then resume: exactly one row per key,
    every result finished before a kill kept unchanged, no orphan trajectory.

    Deterministic: the gated solver lets exactly 6 jobs through per run and blocks the
    rest, and the signal is sent only once those 6 are stored and both workers are
    blocked mid-job (so the sweep cannot finish before the signal)."""
    f = write_study(tmp_path, "delta_i_target_deg = {start = 1, stop = 20, step = 1}",
                    name="killme").resolve()
    f.write_text(f.read_text().replace("max_wall_s = 5", "max_wall_s = 600"))
    store = tmp_path / "store"
    args = ("run", f, "--store", store, "--jobs", "2", "--oversubscribe", "--solver", GATED,
            "--no-progress")

    env = _gated(tmp_path, "1", 6)
    proc = _cli(*args, extra_env=env)
    _wait_until_held(store, "killme", 6, Path(env["TRADESPACE_TEST_DIR"]), proc)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    before = pd.read_parquet(store / "killme" / "runs")
    assert before.key.is_unique and len(before) == 6

    env = _gated(tmp_path, "2", 6)
    proc = _cli(*args, extra_env=env)
    _wait_until_held(store, "killme", 12, Path(env["TRADESPACE_TEST_DIR"]), proc)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted: run again to resume" in out
    middle = pd.read_parquet(store / "killme" / "runs")
    assert middle.key.is_unique and len(middle) == 12
    assert set(before.key) <= set(middle.key)

    proc = _cli(*args)   # no gate: every job solves
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    after = pd.read_parquet(store / "killme" / "runs")
    study = load_study(f)
    assert len(after) == 20 and after.key.is_unique and set(after.key) == set(study.by_key)
    assert (after.status == "ok").all()
    kept = after.set_index("key").finished_at
    for df in (before, middle):   # nothing finished was lost or re-run
        assert (kept.loc[df.key].values == df.set_index("key").finished_at.values).all()
    con = duckdb.connect()
    n, n_keys = con.execute(f"SELECT count(*), count(DISTINCT key) FROM read_parquet("
                            f"'{store}/killme/runs/*.parquet')").fetchone()
    assert n == n_keys == 20
    traj = pd.read_parquet(store / "killme" / "trajectories")
    assert set(traj.key) == set(after.key) and traj.groupby("key").size().eq(11).all()
    assert "skipped (already stored): 12 ok, 0 failed" in out
    assert "this run: 8 jobs (8 ok, 0 failed" in out


def test_sigterm_stops_the_sweep_like_ctrl_c(tmp_path):
    """SIGTERM (what a batch scheduler sends) mid-sweep: exit code 130, the finished
    rows kept, the message says how to resume; the resume completes the sweep."""
    f = write_study(tmp_path, "delta_i_target_deg = [1, 2, 3, 4, 5, 6, 7, 8]",
                    name="term").resolve()
    f.write_text(f.read_text().replace("max_wall_s = 5", "max_wall_s = 600"))
    store = tmp_path / "store"
    args = ("run", f, "--store", store, "--jobs", "2", "--oversubscribe", "--solver", GATED,
            "--no-progress")
    env = _gated(tmp_path, "t", 3)
    proc = _cli(*args, extra_env=env)
    _wait_until_held(store, "term", 3, Path(env["TRADESPACE_TEST_DIR"]), proc)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted: run again to resume" in out
    runs = pd.read_parquet(store / "term" / "runs")
    assert len(runs) == 3 and (runs.status == "ok").all()
    proc = _cli(*args)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert len(pd.read_parquet(store / "term" / "runs")) == 8


def test_subprocess_end_to_end_local_pool(tmp_path):
    f = write_study(tmp_path, "delta_i_target_deg = [3, 6, 9, 12]\nnose_radius_m = [0.3, 0.5]")
    store = tmp_path / "store"
    proc = _cli("run", f, "--store", store, "--jobs", "2", "--oversubscribe", "--solver",
                CLOSED_FORM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "8 jobs (8 ok, 0 failed" in out and "on 2 local worker(s)" in out
    assert "ETA" in err   # the progress line
    proc = _cli("status", f, "--store", store)
    out, _ = proc.communicate(timeout=60)
    assert "8 ok, 0 failed, 0 pending" in out


# ---------------------------------------------------------------- the real solver

def test_real_solver_tiny_study(tmp_path):
    """The default solver through `tradespace run`: both jobs converge on their
    targets, the second is warm-started from the first, each costs less than the pure
    plane change 2 V_c sin(Δi/2) at 130 km and more for the larger Δi, and each has its
    21-node trajectory."""
    import math

    from tradespace.model.constants import EARTH

    f = write_study(tmp_path, "delta_i_target_deg = [5, 6]", name="real",
                    extra="max_iter = 500\n")
    f.write_text(f.read_text().replace("n_intervals = 10", "n_intervals = 20")
                 .replace("max_wall_s = 5", "max_wall_s = 60"))
    store = tmp_path / "store"
    res = invoke("run", f, "--store", store, "--executor", "serial", "--no-progress")
    assert res.exit_code == 0, res.output
    assert "2 jobs (2 ok, 0 failed; 1 warm-started" in res.output
    runs = pd.read_parquet(store / "real" / "runs").set_index("delta_i_target_deg")
    assert len(runs) == 2 and (runs.status == "ok").all(), runs[["status", "message"]]
    assert (runs.iterations > 0).all()
    assert runs.loc[6.0, "warm_start_from"] == runs.loc[5.0, "key"]
    assert pd.isna(runs.loc[5.0, "warm_start_from"])
    v130 = math.sqrt(EARTH.mu / (EARTH.radius + 130e3))
    for di in (5.0, 6.0):
        assert runs.loc[di, "delta_i_deg"] == pytest.approx(di, abs=1e-6)
        pc = 2 * v130 * math.sin(math.radians(di) / 2)
        assert 0 < runs.loc[di, "dv_total_mps"] < pc
    assert runs.loc[6.0, "dv_total_mps"] > runs.loc[5.0, "dv_total_mps"]
    traj = pd.read_parquet(store / "real" / "trajectories")
    assert set(traj.key) == set(runs.key) and traj.groupby("key").size().eq(21).all()


def test_validate_exit_codes():
    """`tradespace validate` exits 0 when every case is within its tolerance and 1 when
    one is not. The failing case is a real one: the shuttle at 25 intervals, where the
    80 s RK4 step lands 4° short of Betts' 34.1412° (tolerance 0.02°)."""
    res = runner.invoke(app, ["validate", "--case", "shuttle_crossrange"])
    assert res.exit_code == 0, res.output
    assert "PASS" in res.output and "1/1 cases within tolerance" in res.output
    coarse = ["validate", "--case", "shuttle_crossrange", "--intervals", "25"]
    res = runner.invoke(app, coarse)
    assert res.exit_code == 1, res.output
    assert "FAIL" in res.output and "0/1 cases within tolerance" in res.output
    res = runner.invoke(app, [*coarse, "--json"])
    assert res.exit_code == 1
    (row,) = json.loads(res.stdout)
    assert row["passed"] is False and row["n_intervals"] == 25
    assert abs(row["ours"] - 34.1412) > 0.02


def test_query_limit_all_and_every_column(tmp_path):
    f = write_study(tmp_path, "delta_i_target_deg = [2, 4, 6]")
    store = tmp_path / "store"
    assert invoke("run", f, "--store", store, "--executor", "serial", "--solver", CLOSED_FORM,
                  "--no-progress").exit_code == 0
    stored = pd.read_parquet(store / "mini" / "runs")

    def rows(res):
        return res.output.strip().splitlines()[1:]

    res = invoke("query", f, "--store", store, "--limit", "2", "--sort", "delta_i_target_deg")
    assert res.exit_code == 0 and len(rows(res)) == 2
    assert [ln.split()[0] for ln in rows(res)] == list(
        stored.sort_values("delta_i_target_deg").key[:2])
    out = tmp_path / "all.csv"
    res = invoke("query", f, "--store", store, "--columns", "all", "--csv", out)
    assert res.exit_code == 0
    assert set(pd.read_csv(out).columns) == set(stored.columns)
    res = invoke("query", f, "--store", store, "--columns", "all", "--limit", "1")
    header = res.output.splitlines()[0].split()
    assert {"finished_at", "code_version", "n_arms", "dv_mission_mps"} <= set(header)
    # a stored row whose key left the grid: shown with --all only
    f.write_text(f.read_text().replace("[2, 4, 6]", "[2, 4]"))
    assert len(rows(invoke("query", f, "--store", store))) == 2
    res = invoke("query", f, "--store", store, "--all", "--columns", "key,delta_i_target_deg")
    assert len(rows(res)) == 3 and "6.0" in res.output


def test_run_retry_failed_through_the_cli(tmp_path, monkeypatch):
    """Failed rows stay failed on a plain re-run; `--retry-failed` runs them again (the
    failures go to the history table) once the cause is gone."""
    gate = tmp_path / "gate"
    gate.mkdir()
    monkeypatch.setenv("TRADESPACE_TEST_DIR", str(gate))
    monkeypatch.syspath_prepend(str(TESTS))
    (gate / "fail").touch()   # dask_solvers.switch_solve fails Δi < 4 while this exists
    f = write_study(tmp_path, "delta_i_target_deg = [2, 3, 4, 5]")
    store = tmp_path / "store"
    run = ("run", f, "--store", store, "--executor", "serial", "--solver",
           "dask_solvers:switch_solve", "--no-progress")
    res = invoke(*run)
    # exit 1: some jobs failed (docs: `run` exit codes)
    assert res.exit_code == 1 and "4 jobs (2 ok, 2 failed" in res.output
    (gate / "fail").unlink()
    res = invoke(*run)
    assert res.exit_code == 1          # nothing re-run: the stored failures still stand
    assert invoke(*run, "--allow-failures").exit_code == 0
    runs = pd.read_parquet(store / "mini" / "runs")
    assert sorted(runs.delta_i_target_deg[runs.status == "failed"]) == [2.0, 3.0]
    res = invoke(*run, "--retry-failed")
    assert res.exit_code == 0, res.output
    runs = pd.read_parquet(store / "mini" / "runs")
    assert len(runs) == 4 and runs.key.is_unique and (runs.status == "ok").all()
    hist = pd.read_parquet(store / "mini" / "history")
    assert sorted(hist.delta_i_target_deg) == [2.0, 3.0] and (hist.status == "failed").all()
    st = json.loads(invoke("status", f, "--store", store, "--json").output)
    assert (st["ok"], st["failed"], st["pending"]) == (4, 0, 0)


def test_jobs_capped_at_the_cores(tmp_path):
    """`--jobs` above the machine's cores starts one worker per core, with a one-line
    note; --oversubscribe starts as many as asked (never more than pending jobs)."""
    cores = len(os.sched_getaffinity(0))
    values = ", ".join(str(i) for i in range(1, cores + 4))
    f = write_study(tmp_path, f"delta_i_target_deg = [{values}]")
    run = ("run", f, "--solver", CLOSED_FORM, "--no-progress")
    res = invoke(*run, "--store", tmp_path / "a", "--jobs", "10000")
    assert res.exit_code == 0, res.output
    assert f"on {cores} local worker(s)" in res.stdout
    (note,) = res.stderr.splitlines()
    assert "--jobs 10000" in note and f"{cores} cores" in note and "--oversubscribe" in note
    res = invoke(*run, "--store", tmp_path / "b", "--jobs", str(cores + 1),
                 "--oversubscribe")
    assert res.exit_code == 0, res.output
    assert f"on {cores + 1} local worker(s)" in res.stdout and res.stderr == ""
    res = invoke(*run, "--store", tmp_path / "c", "--jobs", "10000", "--dry-run")
    assert res.exit_code == 0 and f"{cores} cores" in res.stderr


def test_a_burst_of_interrupts_stops_the_run_cleanly(tmp_path):
    """Four Ctrl-C within 0.2 s mid-sweep (an impatient user): the run still stops
    cleanly, keeps the finished rows, prints its summary, says so on stderr too, and
    exits 130; the resume completes the sweep."""
    f = write_study(tmp_path, "delta_i_target_deg = [1, 2, 3, 4, 5, 6, 7, 8]",
                    name="burst").resolve()
    f.write_text(f.read_text().replace("max_wall_s = 5", "max_wall_s = 600"))
    store = tmp_path / "store"
    args = ("run", f, "--store", store, "--jobs", "2", "--oversubscribe", "--solver", GATED,
            "--no-progress")
    env = _gated(tmp_path, "b", 3)
    proc = _cli(*args, extra_env=env)
    _wait_until_held(store, "burst", 3, Path(env["TRADESPACE_TEST_DIR"]), proc)
    for _ in range(4):
        proc.send_signal(signal.SIGINT)
        time.sleep(0.05)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    assert "Traceback" not in err, err
    assert "this run: 3 jobs (3 ok, 0 failed" in out and "pending: 5" in out, out
    assert "interrupted: run again to resume" in out
    (line,) = err.splitlines()
    assert "interrupted" in line and "5 jobs pending" in line, err
    assert len(pd.read_parquet(store / "burst" / "runs")) == 3
    out, err = _cli(*args).communicate(timeout=120)
    assert len(pd.read_parquet(store / "burst" / "runs")) == 8
