"""Co-design against a grid of fixed designs: cost and answer of one NLP with the design
variables against a grid over the same box that a designer would otherwise solve.

    .venv/bin/python benchmarks/bench_codesign.py [--di 10] [--n-arms 8] [--grid 7 5]

One case (sized mass, 1000 kg payload, gross-mass objective at I_sp 320 s, max-L/D mode,
30 intervals, the box of studies/codesign.toml): the co-design job (arm length and nose
radius chosen by the optimizer, ``--multistart`` start designs) and a ``--grid``
L × r_n grid of ordinary fixed-design jobs (warm-started along the grid, as a study
runs them). Prints one JSON object: the best gross mass of each, the co-design's
saving against the grid's best, where its optimum lies, and the wall times of both
in this run with their ratio (builds counted apart: each NLP is built once per
process, the co-design variant too). Timings are ratios of the same run only.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from tradespace.pipeline.jobsolve import solve_job
from tradespace.study.parameters import job_params

BOX = {"arm_length_m": (3.0, 7.0), "nose_radius_m": (0.2, 1.0)}


def _base(args) -> dict:
    return {"delta_i_target_deg": args.di, "n_arms": args.n_arms, "n_intervals": 30,
            "mass_model": "sized", "payload_mass_kg": 1000.0, "objective": "gross_mass",
            "isp_s": 320.0, "parking_alt_km": 500.0}


def _timed(params: dict, warm, scratch) -> tuple[dict, dict | None, float]:
    t0 = time.perf_counter()
    out = solve_job(job_params(params), warm, cache=scratch)
    return out.run, out.warm, time.perf_counter() - t0


def grid_scan(args, scratch) -> dict:
    """The fixed-design grid, warm-started along it: its best ok gross mass and time."""
    Ls = np.linspace(*BOX["arm_length_m"], args.grid[0])
    rns = np.linspace(*BOX["nose_radius_m"], args.grid[1])
    best, wall, build, failed, warm = None, 0.0, 0.0, 0, None
    for L in Ls:
        for rn in rns:
            run, w, dt = _timed({**_base(args), "arm_length_m": float(L),
                                 "nose_radius_m": float(rn)}, warm, scratch)
            wall += dt
            build += run.get("build_s", 0.0)
            if run["status"] != "ok":
                failed += 1
                continue
            warm = w
            if best is None or run["gross_mass_kg"] < best["gross_mass_kg"]:
                best = {"gross_mass_kg": run["gross_mass_kg"], "arm_length_m": float(L),
                        "nose_radius_m": float(rn)}
    return {"jobs": len(Ls) * len(rns), "failed": failed, "best": best, "wall_s": wall,
            "build_s": build}


def codesign(args, scratch) -> dict:
    params = {**_base(args), "optimize_multistart": args.multistart}
    for name, (lo, hi) in BOX.items():
        stem, unit = name.rsplit("_", 1)
        params[f"optimize_{stem}_min_{unit}"], params[f"optimize_{stem}_max_{unit}"] = lo, hi
    run, _, dt = _timed(params, None, scratch)
    return {"status": run["status"], "gross_mass_kg": run["gross_mass_kg"],
            "optimal_arm_length_m": run["optimal_arm_length_m"],
            "optimal_nose_radius_m": run["optimal_nose_radius_m"], "wall_s": dt,
            "build_s": run.get("build_s", 0.0)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--di", type=float, default=10.0)
    ap.add_argument("--n-arms", type=int, default=8)
    ap.add_argument("--grid", type=int, nargs=2, default=(7, 5), metavar=("NL", "NRN"))
    ap.add_argument("--multistart", type=int, default=3)
    args = ap.parse_args()
    scratch: dict = {}
    g = grid_scan(args, scratch)
    c = codesign(args, scratch)
    solve = lambda r: r["wall_s"] - r["build_s"]  # noqa: E731
    out = {"case": {"delta_i_deg": args.di, "n_arms": args.n_arms, "grid": list(args.grid),
                    "multistart": args.multistart},
           "grid": g, "codesign": c,
           "saving_vs_grid_best_pct": (100.0 * (g["best"]["gross_mass_kg"] - c["gross_mass_kg"])
                                       / g["best"]["gross_mass_kg"] if g["best"] else None),
           "wall_ratio_grid_over_codesign": g["wall_s"] / c["wall_s"],
           "solve_ratio_grid_over_codesign": solve(g) / solve(c)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
