"""Explorer at scale: a 10,000-run study (closed-form stand-in solver), the time and size
of ``explorer.html``, and the time until the page is interactive in headless Chromium.

    .venv/bin/python benchmarks/bench_explorer.py [--runs 10000] [--repeats 3]

Needs Debian's ``chromium`` (``make browser``) for the page timing; prints medians.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from tradespace.pipeline.run import run_study  # noqa: E402
from tradespace.report.data import load_study_data  # noqa: E402
from tradespace.report.explorer import write_explorer  # noqa: E402
from tradespace.study import loads_study  # noqa: E402


def study_text(runs: int) -> str:
    n_di = 25
    n_len = max(1, math.ceil(runs / (n_di * 10)))
    return (f'name = "explorer_bench"\n[solver]\nn_intervals = 50\n[grid]\n'
            f"delta_i_target_deg = {{ start = 1, stop = 25, num = {n_di} }}\n"
            f"arm_length_m = {{ start = 3.0, stop = 6.0, num = {n_len} }}\n"
            f"nose_radius_m = {{ start = 0.3, stop = 0.8, num = 10 }}\n")


def page_ready_s(path: Path) -> float:
    from browser import launch_chromium

    with launch_chromium() as browser:
        page = browser.new_page(viewport={"width": 1400, "height": 1600})
        t0 = time.perf_counter()
        page.goto(path.as_uri())
        page.wait_for_function("window.tradespaceExplorer && window.tradespaceExplorer.state.ready",
                               timeout=60_000)
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        study = loads_study(study_text(args.runs))
        t0 = time.perf_counter()
        run_study(study, Path(tmp) / "store", solver="tradespace.pipeline.standin:closed_form_solve",
                  n_workers=2)
        print(f"study: {study.n_jobs} runs solved (closed form) in {time.perf_counter() - t0:.1f} s")
        data = load_study_data(study, Path(tmp) / "store")
        gen = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            path = write_explorer(data, Path(tmp))
            gen.append(time.perf_counter() - t0)
        print(f"explorer.html: generated in {statistics.median(gen):.2f} s (median of "
              f"{args.repeats}), {path.stat().st_size / 1e6:.1f} MB")
        try:
            ready = [page_ready_s(path) for _ in range(args.repeats)]
        except Exception as exc:  # no browser on this machine
            print(f"page timing skipped: {exc}")
            return
        print(f"page interactive after {statistics.median(ready):.2f} s (median of "
              f"{args.repeats}; headless Chromium, software GL)")


if __name__ == "__main__":
    main()
