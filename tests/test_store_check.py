"""`tradespace store check` finds a truncated file; `store repair` quarantines it and
`run` re-runs exactly the jobs it held."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from typer.testing import CliRunner

from tradespace.cli import app

CLOSED_FORM = "tradespace.pipeline.standin:closed_form_solve"
runner = CliRunner()


def _study(directory: Path, grid: str) -> Path:
    f = directory / "chk.toml"
    f.write_text(f'name = "chk"\n[solver]\nn_intervals = 10\nmax_wall_s = 5\n[grid]\n{grid}\n')
    return f


def _invoke(*args):
    return runner.invoke(app, [str(a) for a in args], catch_exceptions=False)


def _run(f: Path, store: Path):
    return _invoke("run", f, "--store", store, "--solver", CLOSED_FORM, "-e", "serial",
                   "--no-progress")


def test_check_finds_truncated_file_and_repair_requeues_its_jobs(tmp_path):
    store = tmp_path / "store"
    assert _run(_study(tmp_path, "delta_i_target_deg = [1, 2, 3]"), store).exit_code == 0
    f = _study(tmp_path, "delta_i_target_deg = [1, 2, 3, 4, 5, 6]")
    assert _run(f, store).exit_code == 0
    res = _invoke("store", "check", f, "--store", store)
    assert res.exit_code == 0 and "ok" in res.output, res.output
    first = set(pd.read_parquet(store / "chk" / "runs").query(
        "delta_i_target_deg <= 3").key)
    files = sorted((store / "chk" / "runs").glob("*.parquet"))
    assert len(files) == 2                   # one batch file per run
    bad = files[-1]                          # the second run's batch: jobs 4, 5, 6
    bad_keys = set(pd.read_parquet(bad).key)
    bad.write_bytes(bad.read_bytes()[: bad.stat().st_size // 2])

    res = _invoke("store", "check", f, "--store", store)
    assert res.exit_code == 1 and bad.name in res.output and "unreadable" in res.output
    assert "store repair" in res.output
    assert _run(f, store).exit_code == 3     # run refuses a damaged store

    res = _invoke("store", "repair", f, "--store", store)
    assert res.exit_code == 0, res.output
    assert f"quarantined runs/{bad.name}" in res.output
    q = store / "chk" / "quarantine"
    assert (q / f"runs-{bad.name}").exists() and (q / f"runs-{bad.name}.txt").exists()
    # the trajectories of the quarantined rows went to quarantine too (nothing deleted)
    assert any(p.name.startswith("trajectories-rows-") for p in q.glob("*.parquet"))
    assert set(pd.read_parquet(store / "chk" / "runs").key) == first
    assert set(pd.read_parquet(store / "chk" / "trajectories").key) == first

    res = _run(f, store)
    assert res.exit_code == 0, res.output
    assert "skipped (already stored): 3 ok" in res.output and "this run: 3 jobs" in res.output
    after = pd.read_parquet(store / "chk" / "runs")
    assert after.key.is_unique and set(after.key) == first | bad_keys
    assert _invoke("store", "check", f, "--store", store).exit_code == 0


def test_check_reports_orphans_and_broken_node_counts(tmp_path):
    import pyarrow.parquet as pq

    store = tmp_path / "store"
    f = _study(tmp_path, "delta_i_target_deg = [1, 2]")
    assert _run(f, store).exit_code == 0
    tdir = store / "chk" / "trajectories"
    t = pq.read_table(next(tdir.glob("*.parquet")))
    k = t.column("key")[0].as_py()
    # a foreign-made file: an orphan key and a duplicate node of a committed key
    extra = t.filter(t.column("node").to_numpy() == 3).slice(0, 1)
    orphan = t.slice(0, 2).set_column(0, "key", [["zzzzzzzzzzzzzzzz"] * 2])
    import pyarrow as pa
    pq.write_table(pa.concat_tables([extra, orphan]), tdir / "0000-p-1-x.parquet")
    res = _invoke("store", "check", f, "--store", store)
    assert res.exit_code == 1
    assert "without a runs row" in res.output and "not 0 … n-1 once each" in res.output
    assert k in res.output or "e.g." in res.output
    res = _invoke("store", "repair", f, "--store", store)
    assert res.exit_code == 0, res.output
    assert _run(f, store).exit_code == 0
    assert _invoke("store", "check", f, "--store", store).exit_code == 0
