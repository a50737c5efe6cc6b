"""Sampled designs ([design]), nearest-design warm starts and `tradespace refine`
(closed-form solver: fast, no CasADi)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from tradespace.pipeline.refine import refine_study
from tradespace.pipeline.run import run_study
from tradespace.pipeline.scheduler import Scheduler
from tradespace.pipeline.standin import closed_form_solve
from tradespace.store.designs import include_refined, read_refined
from tradespace.study import StudyError, loads_study


def text(n=16, kind="sobol", seed=11, bounds=None, grid="", extra=""):
    bounds = bounds or ('arm_length_m = [3.5, 5.5]\nnose_radius_m = [0.3, 0.8]\n'
                        'n_arms = [6, 12]\n')
    return (f'name = "d"\n[mission]\ndelta_i_target_deg = 10\n{extra}'
            f'[solver]\nn_intervals = 10\n'
            f'[design]\nkind = "{kind}"\nn = {n}\nseed = {seed}\n[design.bounds]\n{bounds}'
            + (f"[grid]\n{grid}" if grid else ""))


def keys(study):
    return list(study.iter_keys())


# ---------------------------------------------------------------- the [design] section

@pytest.mark.parametrize("kind", ["sobol", "lhs", "random"])
def test_same_file_same_jobs_and_keys(kind):
    a, b = loads_study(text(kind=kind)), loads_study(text(kind=kind))
    assert keys(a) == keys(b) and len(set(keys(a))) == 16
    assert [j.params for j in a.jobs] == [j.params for j in b.jobs]
    assert keys(loads_study(text(kind=kind, seed=12))) != keys(a)


@pytest.mark.parametrize("kind", ["sobol", "random"])
def test_raising_n_keeps_the_first_designs(kind):
    small = keys(loads_study(text(n=12, kind=kind)))   # not a power of two
    big = keys(loads_study(text(n=40, kind=kind)))
    assert big[:12] == small


def test_lhs_of_another_size_is_another_design():
    assert keys(loads_study(text(n=12, kind="lhs")))[0] not in keys(
        loads_study(text(n=16, kind="lhs")))


def test_samples_are_in_bounds_and_integers_sample_integers():
    s = loads_study(text(n=64))
    arms = [j.params["n_arms"] for j in s.jobs]
    assert all(isinstance(a, int) for a in arms) and set(arms) == set(range(6, 13))
    lengths = [j.params["arm_length_m"] for j in s.jobs]
    assert 3.5 <= min(lengths) and max(lengths) <= 5.5
    # the sampled parameters are swept axes for the reports
    assert set(s.axes) == {"n_arms", "arm_length_m", "nose_radius_m"}
    assert s.jobs[0].origin == "sobol" and "arm_length_m=" in s.jobs[0].label()


def test_samples_times_grid_job_count():
    s = loads_study(text(n=8, grid="mass_kg = [800, 1250, 1700]\n"
                         "delta_i_target_deg = [5, 10]\n", extra="").replace(
        "delta_i_target_deg = 10\n", "", 1))
    assert s.n_jobs == 8 * 3 * 2 == len(set(keys(s)))
    assert s.shape == (8, 2, 3) and s.dims == ("@design", "delta_i_target_deg", "mass_kg")
    per_design = {}
    for j in s.jobs:
        d = (j.params["arm_length_m"], j.params["n_arms"])
        per_design.setdefault(d, set()).add((j.params["mass_kg"],
                                             j.params["delta_i_target_deg"]))
    assert len(per_design) == 8 and all(len(v) == 6 for v in per_design.values())


def test_grid_kind_equals_the_hand_written_grid():
    g = loads_study(text(n=9, kind="grid", bounds="arm_length_m = [3.5, 5.5]\n"
                         "mass_kg = [800, 1700]\n"))
    hand = loads_study('name = "d"\n[mission]\ndelta_i_target_deg = 10\n[solver]\n'
                       'n_intervals = 10\n[grid]\narm_length_m = [3.5, 4.5, 5.5]\n'
                       'mass_kg = [800, 1250, 1700]\n')
    assert g.design is None and keys(g) == keys(hand)
    with pytest.raises(StudyError, match=r"n = k\^2"):
        loads_study(text(n=10, kind="grid", bounds="arm_length_m = [3.5, 5.5]\n"
                         "mass_kg = [800, 1700]\n"))


@pytest.mark.parametrize("bounds, match", [
    ("arm_length_m = [0.1, 5]\n", r"design\.bounds\.arm_length_m\[0\].*0\.1.*\(0\.5 m, 20 m\]"),
    ("n_arms = [6, 40]\n", r"design\.bounds\.n_arms\[1\].*40"),
    ("arm_lenght_m = [3, 5]\n", r"design\.bounds\.arm_lenght_m.*did you mean 'arm_length_m'"),
    ("arm_length_m = [5, 5]\n", r"design\.bounds\.arm_length_m.*lo < hi"),
    ("arm_length_m = [5, 4]\n", r"lo < hi"),
    ("arm_length_m = 4\n", r"\[lo, hi\]"),
    ("mode = [0, 1]\n", r"design\.bounds\.mode.*choice parameter.*numeric"),
    ("multistart = [0, 1]\n", r"bool parameter"),
])
def test_bounds_errors(bounds, match):
    with pytest.raises(StudyError, match=match) as e:
        loads_study(text(bounds=bounds), "x.toml")
    assert str(e.value).startswith("x.toml: ")


def test_a_parameter_in_bounds_and_grid_or_fixed_is_an_error():
    with pytest.raises(StudyError, match=r"design\.bounds\.arm_length_m.*also a \[grid\]"):
        loads_study(text(grid="arm_length_m = [4, 5]\n"))
    with pytest.raises(StudyError, match=r"design\.bounds\.n_arms.*also set in \[vehicle\]"):
        loads_study(text(extra="[vehicle]\nn_arms = 8\n"))


@pytest.mark.parametrize("table, match", [
    ('kind = "halton"\nn = 4\n[design.bounds]\nmass_kg = [800, 900]\n', r"design\.kind"),
    ('kind = "sobol"\nn = 0\n[design.bounds]\nmass_kg = [800, 900]\n', r"design\.n"),
    ('kind = "sobol"\nn = 4\n', r"design\.bounds.*required"),
    ('kind = "sobol"\nn = 4\nsize = 3\n[design.bounds]\nmass_kg = [800, 900]\n',
     r"design\.size.*unknown key"),
    ('kind = "sobol"\nn = 20\n[design.bounds]\nn_arms = [6, 8]\n', r"coincide"),
])
def test_design_table_errors(table, match):
    with pytest.raises(StudyError, match=match):
        loads_study(f'name = "d"\n[mission]\ndelta_i_target_deg = 10\n[design]\n{table}')


def test_max_jobs_counts_designs_times_grid():
    with pytest.raises(StudyError, match="4000 jobs"):
        loads_study(text(n=1000, grid="mass_kg = [1, 2, 3, 4]\n".replace(
            "1, 2, 3, 4", "800, 900, 1000, 1100")), max_jobs=3000)


# ---------------------------------------------------------------- warm starts

def _drive(sched, slots=2):
    starts, running = [], []
    while sched.has_work():
        while len(running) < slots:
            nxt = sched.next_task()
            if nxt is None:
                break
            # the brute-force nearest solved design of the same arm count, at start
            key, seed = nxt
            i = sched.index[key]
            same = [sched.index[k] for k in sched.solved
                    if sched.group[sched.index[k]] == sched.group[i]]
            if same:
                d = np.abs(sched.pos[same] - sched.pos[i]).sum(axis=1)
                brute = min(zip(d.tolist(), same, strict=True))
            else:
                brute = None
            starts.append((key, seed, brute))
            running.append(key)
        sched.report(running.pop(0), True)
    return starts


def test_warm_start_source_is_the_nearest_solved_design():
    s = loads_study(text(n=128))
    sched = Scheduler(s, keys(s))
    starts = _drive(sched)
    assert len(starts) == 128
    n_warm = 0
    for key, seed, brute in starts:
        if seed is None:
            continue
        n_warm += 1
        assert brute is not None
        assert sched.distance(key, seed) == pytest.approx(brute[0], abs=1e-12)
        assert seed == sched.keys[brute[1]]
        assert s.job_at(sched.index[seed]).params["n_arms"] == \
            s.job_at(sched.index[key]).params["n_arms"]     # same arm count only
    assert n_warm >= 128 - 2 * 7   # at most a cold start or two per arm count


def test_allow_cold_false_offers_only_warm_starts():
    s = loads_study(text(n=16))
    sched = Scheduler(s, keys(s))
    assert sched.next_task(allow_cold=False) is None
    first, seed = sched.next_task()
    assert seed is None
    sched.report(first, True)
    nxt = sched.next_task(allow_cold=False)
    assert nxt is not None and nxt[1] is not None


def test_run_records_nearest_source_and_distance(tmp_path):
    s = loads_study(text(n=32))
    run_study(s, tmp_path, executor="serial", solver=closed_form_solve)
    runs = pd.read_parquet(tmp_path / "d" / "runs")
    assert len(runs) == 32 and (runs.status == "ok").all()
    assert set(runs.design_origin) == {"sobol"}
    warm = runs[runs.warm_start_from.notna()]
    assert len(warm) >= 25 and warm.warm_start_distance.notna().all()
    assert runs.warm_start_distance[runs.warm_start_from.isna()].isna().all()
    span = np.array([2.0, 0.5, 6])   # the bounds' widths
    x = runs.set_index("key")[["arm_length_m", "nose_radius_m", "n_arms"]]
    for r in warm.itertuples():
        d = float(np.abs((x.loc[r.key].to_numpy(float) - x.loc[r.warm_start_from]
                          .to_numpy(float)) / span).sum())
        assert r.warm_start_distance == pytest.approx(d, abs=1e-9)


# ---------------------------------------------------------------- refine

def test_refine_adds_exactly_n_keys_and_run_adds_none(tmp_path):
    s = loads_study(text(n=16, grid="mass_kg = [800, 1700]\n"))
    run_study(s, tmp_path, executor="serial", solver=closed_form_solve)
    before = set(keys(s))
    s1, path, added = refine_study(s, tmp_path, 4)
    assert added == 4 and path.endswith("designs/refine-0001.json")
    rec = json.loads(open(path, encoding="utf-8").read())
    assert rec["round"] == 1 and len(rec["designs"]) == 4
    assert rec["parameters"] == ["n_arms", "arm_length_m", "nose_radius_m"]
    new = set(keys(s1)) - before
    assert len(new) == 4 * 2 and before <= set(keys(s1))       # each design × grid
    summary = run_study(s1, tmp_path, executor="serial", solver=closed_form_solve)
    assert summary.ok == 8
    # a re-run of `run` with the file alone (the designs come from the store) adds none
    again = run_study(loads_study(text(n=16, grid="mass_kg = [800, 1700]\n")), tmp_path,
                      executor="serial", solver=closed_form_solve)
    assert (again.ok, again.failed, again.already_ok) == (0, 0, 40)
    s2, _, added2 = refine_study(s, tmp_path, 4)     # a second round: 2n designs in all
    assert added2 == 4 and len(read_refined(tmp_path, "d")) == 2
    assert len(set(keys(s2)) - before) == 2 * 4 * 2
    assert s2.design.origins[-1] == "refine-0002"
    run_study(s2, tmp_path, executor="serial", solver=closed_form_solve)
    runs = pd.read_parquet(tmp_path / "d" / "runs")
    assert runs.key.is_unique and len(runs) == 48
    assert runs.design_origin.value_counts().to_dict() == {
        "sobol": 32, "refine-0001": 8, "refine-0002": 8}
    # the loaded study includes the stored designs, in the same order, twice
    k1 = keys(include_refined(loads_study(text(n=16, grid="mass_kg = [800, 1700]\n")),
                              tmp_path))
    assert k1 == keys(s2)
    # ... and so does the report's data (report, explorer)
    from tradespace.report.data import load_study_data

    data = load_study_data(loads_study(text(n=16, grid="mass_kg = [800, 1700]\n")), tmp_path)
    assert set(data.runs.key) == set(runs.key)


def test_refine_needs_a_design_and_results(tmp_path):
    from tradespace.pipeline.refine import RefineError

    grid = loads_study('name = "g"\n[grid]\ndelta_i_target_deg = [1, 2]\n')
    with pytest.raises(RefineError, match=r"no \[design\]"):
        refine_study(grid, tmp_path, 2)
    with pytest.raises(RefineError, match="run `tradespace run"):
        refine_study(loads_study(text()), tmp_path, 2)


def test_cli_dry_run_lists_samples_and_refine_runs_them(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from tradespace.cli import app

    monkeypatch.setenv("TRADESPACE_SOLVER", "tradespace.pipeline.standin:closed_form_solve")
    f = tmp_path / "d.toml"
    f.write_text(text(n=8), encoding="utf-8")
    store = str(tmp_path / "store")
    r = CliRunner()
    out = r.invoke(app, ["run", str(f), "--store", store, "--dry-run"])
    assert out.exit_code == 0, out.output
    assert "design: sobol, n = 8, seed = 11" in out.output and "D8 " in out.output
    assert r.invoke(app, ["run", str(f), "--store", store, "--jobs", "1",
                          "--no-progress"]).exit_code == 0
    out = r.invoke(app, ["refine", str(f), "--n", "3", "--store", store, "--jobs", "1",
                         "--objectives", "dv_total_mps", "--no-progress"])
    assert out.exit_code == 0, out.output
    assert "added 3 designs (3 jobs)" in out.output and "3 jobs (3 ok" in out.output
    out = r.invoke(app, ["run", str(f), "--store", store, "--no-progress"])
    assert out.exit_code == 0 and "this run: 0 jobs" in out.output
    out = r.invoke(app, ["status", str(f), "--store", store])
    assert "11 jobs: 11 ok" in out.output
    out = r.invoke(app, ["run", str(f), "--store", store, "--dry-run"])
    assert "+ 3 refined" in out.output and "(refine-0001)" in out.output
    out = r.invoke(app, ["refine", str(f), "--n", "2", "--store", store, "--objectives",
                         "no_such_column", "--no-progress"])
    assert out.exit_code == 2 and "--objectives" in out.output and "no_such_column" in out.output


# ---------------------------------------------------------------- stored rounds and refine errors

def _cli_design_study(tmp_path, monkeypatch, bounds=None, n=4):
    """A sampled study run once (closed-form solver) through the CLI: (file, store)."""
    from typer.testing import CliRunner

    from tradespace.cli import app

    monkeypatch.setenv("TRADESPACE_SOLVER", "tradespace.pipeline.standin:closed_form_solve")
    f = tmp_path / "d.toml"
    f.write_text(text(n=n, bounds=bounds), encoding="utf-8")
    store = tmp_path / "store"
    res = CliRunner().invoke(app, ["run", str(f), "--store", str(store), "--jobs", "1",
                                   "-e", "serial", "--no-progress"])
    assert res.exit_code == 0, res.output
    return f, store


def _cli(*args):
    from typer.testing import CliRunner

    from tradespace.cli import app

    return CliRunner().invoke(app, [str(a) for a in args], catch_exceptions=False)


def _one_line(res, code, *words):
    out = res.output.strip()
    assert res.exit_code == code, res.output
    assert "Traceback" not in out and out.startswith("error:") and "\n" not in out, out
    for w in words:
        assert w in out, out


ROUND = {"round": 1, "study": "d", "parameters": ["n_arms", "arm_length_m", "nose_radius_m"],
         "designs": [[8, 4.0, 0.5]], "objectives": ["dv_total_mps"]}


@pytest.mark.parametrize("content, words", [
    ("garbage{", ("refine-0001.json", "JSON")),
    (json.dumps(dict(ROUND, designs=[["eight", 4.0, 0.5]])),
     ("refine-0001.json", "designs[0].n_arms", "integer")),
    (json.dumps(dict(ROUND, designs=[[8, -50, 0.5]])),
     ("refine-0001.json", "designs[0].arm_length_m", "[3.5, 5.5]")),
    (json.dumps(dict(ROUND, designs=[[8, 9.0, 0.5]])),             # allowed, not sampled
     ("refine-0001.json", "designs[0].arm_length_m", "[3.5, 5.5]")),
    (json.dumps(dict(ROUND, designs=[[8, 4.0]])),
     ("refine-0001.json", "designs[0]", "3 values")),
    (json.dumps(dict(ROUND, round="one")), ("refine-0001.json", "round", "1")),
    (json.dumps([1, 2]), ("refine-0001.json", "JSON object")),
], ids=["garbage", "string", "negative", "outside-bounds", "short", "round", "list"])
def test_a_bad_stored_round_is_refused_in_one_line(tmp_path, monkeypatch, content, words):
    f, store = _cli_design_study(tmp_path, monkeypatch)
    d = store / "d" / "designs"
    d.mkdir()
    (d / "refine-0001.json").write_text(content, encoding="utf-8")
    for args in (("status", f), ("query", f),
                 ("run", f, "-e", "serial", "--no-progress"),
                 ("refine", f, "--n", "1", "-e", "serial", "--no-progress")):
        _one_line(_cli(*args, "--store", store), 2, *words)
    assert len(pd.read_parquet(store / "d" / "runs")) == 4       # nothing was run


def test_refine_refuses_bad_input_with_exit_2(tmp_path, monkeypatch):
    # only an integer parameter is sampled: 7 levels, 4 of them solved
    f, store = _cli_design_study(tmp_path, monkeypatch, bounds="n_arms = [6, 12]\n", n=4)
    base = ("--store", store, "-e", "serial", "--no-progress")
    _one_line(_cli("refine", f, "--n", "100000", *base), 2, "--n", "[1, 3]")
    _one_line(_cli("refine", f, "--n", "2", "--objectives", "status,message", *base), 2,
              "--objectives", "status", "dv_total_mps")
    _one_line(_cli("refine", f, "--n", "2", "--objectives", "nope", *base), 2,
              "--objectives", "nope", "dv_total_mps")
    g = tmp_path / "g.toml"
    g.write_text('name = "g"\n[grid]\ndelta_i_target_deg = [1, 2]\n', encoding="utf-8")
    _one_line(_cli("refine", g, "--n", "2", *base), 2, "[design]")
    assert len(pd.read_parquet(store / "d" / "runs")) == 4
    assert not (store / "d" / "designs").exists()
    res = _cli("refine", f, "--n", "3", *base)                   # the whole range is fine
    assert res.exit_code == 0 and "added 3 designs" in res.output, res.output
