"""Plain Parquet readers while a sweep writes: failed reads and duplicate keys.

    .venv/bin/python benchmarks/bench_readers.py [--jobs 20000]

Runs ``tradespace run`` on a grid of ``--jobs`` jobs with the closed-form stand-in solver
(``tradespace.pipeline.standin:closed_form_solve``, 2 workers) in a temporary store while this
process reads the study's runs table in a loop, two ways: ``pd.read_parquet`` of the
``runs`` path (a symlink into the current version; a merge that switches the version
between a reader's listing and its opening of a file makes that read fail) and of its
``os.path.realpath`` (a version directory, kept for 120 s after it is replaced: never
fails). Prints, for each way, the reads that returned a table, the reads that raised
(by exception type) and the reads that showed a key twice. Reads before the first
batch is written return a table without columns and are counted apart.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=20_000)
    args = ap.parse_args(argv)
    n_di = max(1, args.jobs // 100)
    step = 50.0 / n_di
    d = Path(tempfile.mkdtemp(prefix="bench_readers_"))
    (d / "r.toml").write_text(
        'name = "r"\n[solver]\nn_intervals = 10\n[grid]\n'
        f"delta_i_target_deg = {{start = {step}, stop = {50.0 + step / 2}, step = {step}}}\n"
        "arm_length_m = {start = 1.0, stop = 10.95, step = 0.1}\n", encoding="utf-8")
    env = dict(os.environ, TRADESPACE_SOLVER="tradespace.pipeline.standin:closed_form_solve")
    exe = str(Path(sys.executable).with_name("tradespace"))
    proc = subprocess.Popen([exe, "run", str(d / "r.toml"), "--store", str(d), "--jobs",
                             "2", "--no-progress"], env=env, stdout=subprocess.DEVNULL)
    runs = d / "r" / "runs"
    out = {w: {"tables": 0, "before_first_batch": 0, "duplicates": 0, "raised": {}}
           for w in ("symlink", "realpath")}
    while proc.poll() is None:
        if not runs.exists():
            continue
        for way in out:
            st = out[way]
            try:
                df = pd.read_parquet(runs if way == "symlink" else os.path.realpath(runs))
            except Exception as exc:  # noqa: BLE001 - counted by type
                st["raised"][type(exc).__name__] = st["raised"].get(type(exc).__name__, 0) + 1
                continue
            if "key" not in df:
                st["before_first_batch"] += 1
                continue
            st["tables"] += 1
            st["duplicates"] += int(not df.key.is_unique)
    final = pd.read_parquet(runs)
    print(json.dumps({"jobs": args.jobs, "run_exit": proc.returncode,
                      "stored": len(final), "unique": bool(final.key.is_unique),
                      "reads": out}, indent=1))


if __name__ == "__main__":
    main()
