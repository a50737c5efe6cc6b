"""The Monte Carlo of a study end to end, with the real flight core: samples as tasks on
the runs' executors, the samples tables, resume after a kill, the per-design summaries
of the runs, the Robustness section of the report.

Tiny on purpose: two designs (rigid, max_ld) at 10 intervals, a handful of samples."""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest

from tradespace.ocp.guidance import OUTCOMES
from tradespace.pipeline.montecarlo import run_samples
from tradespace.pipeline.run import run_study
from tradespace.pipeline.status import study_status
from tradespace.store import Store
from tradespace.store.summaries import with_summaries
from tradespace.study import load_study, loads_study

ROOT = Path(__file__).resolve().parents[1]
STUDY = """
name = "mc_pipe"
[mission]
delta_i_target_deg = 10.0
[solver]
n_intervals = 10
[grid]
mode = ["rigid", "max_ld"]
"""
OPEN_LOOP = """
[dispersions]
n = 4
seed = 3
density_bias_sigma = 0.02
density_perturbation_sigma = 0.02
entry_fpa_sigma_deg = 0.01
entry_speed_sigma_mps = 1.0
lift_sigma = 0.005
drag_sigma = 0.005
[guidance]
kind = "open_loop"
"""
SECOND = """
[dispersions]
n = 2
seed = 5
entry_fpa_sigma_deg = 0.1
[guidance]
kind = "open_loop"
"""
#: Columns that say when and where a sample flew, not what it is.
WHEN_AND_WHERE = ["worker", "started_at", "finished_at", "solve_s", "code_version"]


@pytest.fixture(scope="module")
def nominal(tmp_path_factory) -> Path:
    """A store with the two designs solved (no samples yet)."""
    store = tmp_path_factory.mktemp("nominal") / "data"
    summary = run_study(loads_study(STUDY), store, executor="serial")
    assert summary.ok == 2
    return store


def _copy(src: Path, dst: Path) -> Store:
    shutil.copytree(src, dst, symlinks=True)
    return Store(dst)


@pytest.fixture(scope="module")
def killed_and_resumed(nominal, tmp_path_factory):
    """The open-loop Monte Carlo killed (SIGKILL) after its first stored samples, then
    resumed: (store, samples stored at the kill, samples after the resume, summary)."""
    tmp = tmp_path_factory.mktemp("killed")
    store = _copy(nominal, tmp / "data")
    study_file = tmp / "mc.toml"
    study_file.write_text(STUDY + OPEN_LOOP)
    code = ("import sys; from tradespace.study import load_study; "
            "from tradespace.store import Store; "
            "from tradespace.pipeline.montecarlo import run_samples; "
            "run_samples(load_study(sys.argv[1]), Store(sys.argv[2]), executor='serial')")
    env = dict(os.environ, PYTHONPATH=str(ROOT), TRADESPACE_STORE_BATCH_ROWS="1")
    proc = subprocess.Popen([sys.executable, "-c", code, str(study_file), str(store.root)],
                            env=env)
    try:
        deadline = time.monotonic() + 60
        while len(store.read_samples("mc_pipe")) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, "the Monte Carlo ended before it was killed"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    before = store.read_samples("mc_pipe")
    summary = run_samples(load_study(study_file), store, executor="serial")
    return store, before, store.read_samples("mc_pipe"), summary


@pytest.mark.fault
def test_a_killed_monte_carlo_resumes_without_rerunning_or_duplicates(killed_and_resumed):
    store, before, after, summary = killed_and_resumed
    assert 2 <= len(before) < 8
    assert len(after) == 8 and after.key.is_unique
    assert sorted(zip(after.run_key, after["sample"], strict=True)) == sorted(
        (k, i) for k in store.read_runs("mc_pipe").key for i in range(4))
    kept = after.set_index("key").loc[before.key]
    # the samples stored before the kill were not flown again
    assert (kept.finished_at.to_numpy() == before.finished_at.to_numpy()).all()
    assert summary.already == len(before) and summary.flown == 8 - len(before)
    # every stored sample has its flown nodes, none of a sample never committed
    nodes = store.read_sample_trajectories("mc_pipe")
    assert set(nodes.key) == set(after.key)
    assert set(after.outcome.astype(str)) <= set(OUTCOMES)


@pytest.mark.end_to_end
def test_same_seed_same_samples_on_1_and_2_workers(nominal, tmp_path):
    study = loads_study(STUDY + SECOND)
    tables = []
    for name, executor, n in (("one", "serial", 1), ("two", "local", 2)):
        store = _copy(nominal, tmp_path / name)
        s = run_samples(study, store, executor=executor, n_workers=n)
        assert s.flown == 4
        t = store.read_samples("mc_pipe").sort_values("key").reset_index(drop=True)
        nodes = store.read_sample_trajectories("mc_pipe")
        tables.append((t.drop(columns=WHEN_AND_WHERE), nodes, t))
    (a, na, ta), (b, nb, tb) = tables
    assert ta.worker.nunique() == 1 and tb.worker.nunique() == 2
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    pd.testing.assert_frame_equal(na, nb, check_exact=True)


def _pandas_summaries(samples: pd.DataFrame) -> pd.DataFrame:
    """The per-design summaries computed with pandas from the samples table."""
    ok = samples[samples.outcome.astype(str) == "ok"]
    g = ok.groupby("run_key")
    return pd.DataFrame({
        "mc_samples": samples.groupby("run_key").size(),
        "mc_failed": samples.groupby("run_key").outcome.apply(
            lambda o: int((o.astype(str) != "ok").sum())),
        "dv_total_mps_p50": g.dv_total_mps.quantile(0.5),
        "dv_total_mps_p99": g.dv_total_mps.quantile(0.99),
        "delta_i_miss_deg_p99": g.delta_i_miss_deg.apply(lambda v: v.abs().quantile(0.99)),
        "peak_heat_rate_w_cm2_p99": g.peak_heat_rate_w_cm2.quantile(0.99),
        "peak_load_factor_g_p99": g.peak_load_factor_g.quantile(0.99),
    })


@pytest.mark.end_to_end
def test_runs_summaries_are_pandas_over_the_samples(killed_and_resumed):
    store, _, samples, _ = killed_and_resumed
    runs = store.read_runs("mc_pipe").set_index("key")
    want = _pandas_summaries(samples)
    got = runs.loc[want.index, want.columns]
    np.testing.assert_allclose(got.to_numpy(float), want.to_numpy(float), rtol=1e-12)
    from tradespace.store.query import query_runs

    q = query_runs(store, "mc_pipe", where="mc_samples = 4",
                   columns=["key", "dv_total_mps_p99"])
    assert len(q) == 2


@pytest.mark.end_to_end
def test_a_study_whose_n_was_lowered_counts_its_first_n_samples(killed_and_resumed):
    # 4 samples per design flown; the same settings with n = 3 count samples 0, 1, 2
    # (query through the study, the report's runs), the store read without the study
    # all 4; nothing is flown or dropped
    from tradespace.api import Study
    from tradespace.report.data import load_study_data

    store, _, samples, _ = killed_and_resumed
    lowered = loads_study(STUDY + OPEN_LOOP.replace("n = 4", "n = 3"))
    want = _pandas_summaries(samples[samples["sample"] < 3])
    assert (want.mc_samples == 3).all()
    via_query = Study(lowered, store).runs().set_index("key")
    via_report = load_study_data(lowered, store).ok.set_index("key")
    for got in (via_query, via_report):
        np.testing.assert_allclose(got.loc[want.index, want.columns].to_numpy(float),
                                   want.to_numpy(float), rtol=1e-12)
    assert (store.read_runs("mc_pipe").set_index("key").loc[want.index, "mc_samples"]
            == 4).all()
    assert run_samples(lowered, store, executor="serial").flown == 0
    assert len(store.read_samples("mc_pipe")) == len(samples)


@pytest.mark.end_to_end
def test_error_samples_fly_again_on_the_next_run(nominal, tmp_path):
    # every flight of the first run raises: error rows; the next run flies exactly
    # those again and its rows replace them (one row per sample key)
    sys.path.insert(0, str(ROOT / "tests"))
    store = _copy(nominal, tmp_path / "data")
    study = loads_study(STUDY + SECOND)
    first = run_samples(study, store, executor="serial",
                        solver="dask_solvers:raising_sample")
    assert first.by_outcome == {"error": 4}
    assert store.read_samples("mc_pipe").message.str.contains("the flight raised").all()
    again = run_samples(study, store, executor="serial")
    assert again.flown == 4 and "error" not in again.by_outcome
    df = store.read_samples("mc_pipe")
    assert len(df) == 4 and df.key.is_unique and (df.outcome.astype(str) != "error").all()
    assert run_samples(study, store, executor="serial").flown == 0


@pytest.mark.property
def test_a_design_whose_samples_all_failed_has_null_percentiles_with_the_reason():
    runs = pa.table({"key": ["a", "b"], "null_reason": [None, "x: y"]})
    samples = pa.table({
        "run_key": ["a", "a", "b"], "outcome": ["crash", "skip_out", "ok"],
        "dv_total_mps": [math.nan, math.nan, 1000.0], "delta_i_miss_deg": [1.0, 2.0, -0.5],
        "peak_heat_rate_w_cm2": [90.0, 80.0, 70.0], "peak_load_factor_g": [1.0, 1.0, 1.0]})
    t = with_summaries(runs, samples).to_pandas().set_index("key")
    assert t.loc["a", "mc_samples"] == 2 and t.loc["a", "mc_failed"] == 2
    assert t.loc["a", ["dv_total_mps_p50", "peak_heat_rate_w_cm2_p99"]].isna().all()
    assert "no sample of the 2 flown succeeded (crash 1, skip_out 1)" in t.loc["a", "null_reason"]
    assert t.loc["b", "null_reason"] == "x: y"
    assert t.loc["b", "delta_i_miss_deg_p99"] == 0.5


@pytest.mark.end_to_end
def test_status_counts_the_samples(killed_and_resumed):
    store, _, samples, _ = killed_and_resumed
    st = study_status(loads_study(STUDY + OPEN_LOOP), store)
    assert st.samples["stored"] == st.samples["total"] == 8
    assert sum(st.samples["by_outcome"].values()) == 8
    assert "samples (4 per ok design" in st.format()


@pytest.mark.end_to_end
def test_report_robustness_section_equals_the_store(killed_and_resumed, tmp_path):
    from tradespace.report.build import build_report
    from tradespace.report.data import load_study_data
    from tradespace.report.robustness import fig_dv_cdf, robustness_table

    store, _, samples, _ = killed_and_resumed
    study = loads_study(STUDY + OPEN_LOOP)
    res = build_report(study, store, tmp_path / "rep")
    text = (tmp_path / "rep" / "index.md").read_text()
    assert "## Robustness" in text and "dv_cdf" in res.figures
    table = pd.read_csv(tmp_path / "rep" / "tables" / "robustness.csv")
    want = _pandas_summaries(samples)
    runs = store.read_runs("mc_pipe").set_index("key")
    by_mode = {str(runs.loc[k, "mode"]): want.loc[k] for k in want.index}
    for _, row in table.iterrows():
        w = by_mode[row.design]
        assert row.dv_total_mps_p99 == pytest.approx(w.dv_total_mps_p99, rel=1e-12,
                                                     nan_ok=True)
        assert row.dv_total_mps_p50 == pytest.approx(w.dv_total_mps_p50, rel=1e-12,
                                                     nan_ok=True)
        assert row.failure_pct == pytest.approx(100 * w.mc_failed / w.mc_samples)
    # the CDF's lines are the sorted ok samples of each design
    d = load_study_data(study, store)
    fig = fig_dv_cdf(d, robustness_table(d), samples)
    lines = {ln.get_label().split(" (")[0]: ln for ln in fig.axes[0].get_lines()}
    ok = samples[samples.outcome.astype(str) == "ok"]
    assert len(lines) == ok.run_key.nunique() >= 1    # a line per design with ok samples
    for key in ok.run_key.unique():
        v = np.sort(ok.loc[ok.run_key == key, "dv_total_mps"].to_numpy(float))
        line = lines[str(runs.loc[key, "mode"])]
        np.testing.assert_array_equal(line.get_xdata()[1:], v)
        assert line.get_xdata()[0] == v[0] and line.get_ydata()[0] == 0.0
        np.testing.assert_allclose(line.get_ydata()[1:], np.arange(1, v.size + 1) / v.size)


@pytest.mark.end_to_end
def test_a_study_without_dispersions_reads_as_before(nominal):
    runs = Store(nominal).read_runs("mc_pipe")
    assert "mc_samples" not in runs
    assert Store(nominal).read_samples("mc_pipe").empty


SIZED = """
name = "mc_sized"
[vehicle]
mass_model = "sized"
payload_mass_kg = 800.0
[mission]
delta_i_target_deg = 10.0
mode = "rigid"
[solver]
n_intervals = 20
[dispersions]
n = 1
density_bias_sigma = 0.0
density_perturbation_sigma = 0.0
entry_fpa_sigma_deg = 0.0
entry_speed_sigma_mps = 0.0
lift_sigma = 0.0
drag_sigma = 0.0
[guidance]
kind = "open_loop"
"""


def test_a_sized_design_flies_with_the_entry_mass_its_run_was_solved_with(tmp_path):
    """Undispersed and open loop, a sized design's one sample retraces its nominal: Δi on
    target and the run's ΔV. The study's mass_kg (1250 kg, unused by a sized run) flown
    instead visibly misses: the ballistic coefficient, so the depth of the dip, differs."""
    from tradespace.model.dispersions import Dispersions
    from tradespace.ocp.guidance import Guidance, fly
    from tradespace.ocp.solution import WarmStart
    from tradespace.pipeline.config import JobConfig
    from tradespace.pipeline.jobsolve import warm_from_trajectory

    study = loads_study(SIZED)
    store = tmp_path / "data"
    summary = run_study(study, store, executor="serial")
    assert summary.ok == 1 and summary.samples.flown == 1
    s = Store(store)
    run = s.read_runs(study.name).iloc[0]
    sample = s.read_samples(study.name).iloc[0]
    assert abs(run.entry_mass_kg - 1250.0) > 50.0   # the sized mass is not the unused one
    assert sample.outcome == "ok"
    assert abs(sample.delta_i_miss_deg) < 0.01
    assert sample.dv_total_mps == pytest.approx(run.dv_total_mps, rel=1e-3)
    config = JobConfig.from_params(study.jobs[0].params)
    warm = WarmStart.from_dict(warm_from_trajectory(s.read_trajectory(study.name, run.key)))
    wrong = fly(config.problem, warm, Dispersions(n=1).case(0), Guidance(kind="open_loop"),
                planet=config.planet)
    assert abs(wrong.delta_i_miss_deg) > 10 * max(abs(sample.delta_i_miss_deg), 0.005)
