"""Hypervolume of the (ΔV, peak heat) front from three ways of spending 64 solves on one
design space (arm length 3.5–5.5 m, nose radius 0.3–0.8 m, mass 800–1700 kg at
Δi = 10°, max-L/D mode, 8 arms):

  (i)   a 4 × 4 × 4 grid (64 runs),
  (ii)  a 64-run scrambled Sobol design,
  (iii) a 32-run Sobol design refined by 32 (``tradespace refine STUDY --n 32``; with
        ``--batch 16``, two calls of 16).

    .venv/bin/python benchmarks/bench_refine.py [--jobs 2] [--batch 32] [--keep DIR]
    .venv/bin/python benchmarks/bench_refine.py --solver tradespace.pipeline.standin:closed_form_solve

Runs the real CLI (``tradespace run``, ``tradespace refine``) on study files written to a
temporary directory (``--keep DIR`` keeps them and the store), then reads the store.
The second form uses the closed-form stand-in solver (seconds in total; its peak heat
is a constant, so its "front" is one point: it checks the plumbing, not the rule).

The hypervolume (minimisation of both objectives) needs a reference point; it is the
same for the three designs and printed: ``--ref DV,HEAT`` sets it, else it is the worst
value of each objective over all successful runs of the three designs plus 10 % of
that objective's range. ``hv_fraction`` is the hypervolume divided by the area of the
box between the ideal point (best of each objective over all runs) and the reference.
Prints a table and one JSON object (``--json`` only the JSON).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tradespace.pipeline.refine import DEFAULT_OBJECTIVES, hypervolume_2d
from tradespace.store import Store

BOUNDS = {"arm_length_m": (3.5, 5.5), "nose_radius_m": (0.3, 0.8), "mass_kg": (800.0, 1700.0)}
HEADER = """
[vehicle]
n_arms = 8

[mission]
mode = "max_ld"
parking_alt_km = 500.0
delta_i_target_deg = 10.0

[solver]
n_intervals = 50
max_wall_s = 120.0
"""


def grid_study(name: str, levels: int = 4) -> str:
    axes = "\n".join(f"{p} = [{', '.join(f'{v:g}' for v in np.linspace(lo, hi, levels))}]"
                     for p, (lo, hi) in BOUNDS.items())
    return f'name = "{name}"\n{HEADER}\n[grid]\n{axes}\n'


def sobol_study(name: str, n: int, seed: int = 11) -> str:
    bounds = "\n".join(f"{p} = [{lo:g}, {hi:g}]" for p, (lo, hi) in BOUNDS.items())
    return (f'name = "{name}"\n{HEADER}\n[design]\nkind = "sobol"\nn = {n}\nseed = {seed}\n'
            f"\n[design.bounds]\n{bounds}\n")


def _cli(args: list[str], solver: str | None, log) -> float:
    cmd = [sys.executable, "-m", "tradespace.cli", *args]
    env = dict(os.environ)
    if solver:
        env["TRADESPACE_SOLVER"] = solver
    t0 = time.perf_counter()
    res = subprocess.run(cmd, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    log(f"$ tradespace {' '.join(args)}  ({dt:.1f} s, exit {res.returncode})")
    if res.returncode != 0:
        sys.stderr.write(res.stdout[-4000:] + res.stderr[-4000:])
        raise SystemExit(f"command failed: tradespace {' '.join(args)}")
    return dt


def _objectives(store: Path, name: str, objectives) -> tuple[np.ndarray, int, int]:
    runs = Store(store).read_runs(name)
    ok = runs[runs.status == "ok"]
    Y = ok[list(objectives)].to_numpy(dtype=float)
    Y = Y[np.all(np.isfinite(Y), axis=1)]
    return Y, len(ok), int(len(runs) - len(ok))


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--solver", default=None, help="solver plugin MODULE:FUNCTION")
    ap.add_argument("--batch", type=int, default=32, help="refine in calls of this many")
    ap.add_argument("--ref", default=None, help="hypervolume reference point DV,HEAT")
    ap.add_argument("--objectives", default=",".join(DEFAULT_OBJECTIVES))
    ap.add_argument("--keep", type=Path, default=None, help="keep studies and store here")
    ap.add_argument("--json", action="store_true", help="print only the JSON")
    a = ap.parse_args(argv)
    log = (lambda s: None) if a.json else print
    objectives = tuple(a.objectives.split(","))
    work = a.keep or Path(tempfile.mkdtemp(prefix="bench_refine_"))
    work.mkdir(parents=True, exist_ok=True)
    store = work / "store"
    common = ["--store", str(store), "--jobs", str(a.jobs)]  # the solver goes by env
    studies = {"grid_64": grid_study("bench_refine_grid64"),
               "sobol_64": sobol_study("bench_refine_sobol64", 64),
               "sobol_32_refined_32": sobol_study("bench_refine_sobol32", 32)}
    names = {"grid_64": "bench_refine_grid64", "sobol_64": "bench_refine_sobol64",
             "sobol_32_refined_32": "bench_refine_sobol32"}
    wall = {}
    try:
        for label, text in studies.items():
            path = work / f"{names[label]}.toml"
            path.write_text(text, encoding="utf-8")
            wall[label] = _cli(["run", str(path), *common], a.solver, log)
        path = work / f"{names['sobol_32_refined_32']}.toml"
        left = 32
        while left > 0:
            n = min(a.batch, left)
            wall["sobol_32_refined_32"] += _cli(
                ["refine", str(path), "--n", str(n), "--objectives", ",".join(objectives),
                 *common], a.solver, log)
            left -= n
        data = {label: _objectives(store, names[label], objectives) for label in studies}
    finally:
        if a.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    allY = np.vstack([Y for Y, _, _ in data.values() if len(Y)])
    lo, hi = allY.min(axis=0), allY.max(axis=0)
    if a.ref:
        ref = np.array([float(v) for v in a.ref.split(",")])
        ref_rule = "given (--ref)"
    else:
        ref = hi + 0.1 * np.where(hi > lo, hi - lo, np.abs(hi) + 1.0)
        ref_rule = "worst of each objective over all runs + 10 % of its range"
    box = float(np.prod(ref - lo))
    out = {"objectives": list(objectives), "reference_point": ref.tolist(),
           "reference_rule": ref_rule, "ideal_point": lo.tolist(),
           "solver": a.solver or "default (CasADi/IPOPT)", "designs": {}}
    for label, (Y, n_ok, n_failed) in data.items():
        hv = hypervolume_2d(Y, ref)
        out["designs"][label] = {"ok": n_ok, "failed": n_failed, "hypervolume": hv,
                                 "hv_fraction": hv / box if box > 0 else None,
                                 "wall_s": round(wall[label], 1)}
    if not a.json:
        print(f"\nreference point ({', '.join(objectives)}) = "
              f"({', '.join(f'{v:.6g}' for v in ref)}): {ref_rule}")
        print(f"{'design':22s} {'ok':>4s} {'failed':>6s} {'hypervolume':>14s} "
              f"{'hv_fraction':>11s} {'wall_s':>8s}")
        for label, r in out["designs"].items():
            frac = "—" if r["hv_fraction"] is None else f"{r['hv_fraction']:.4f}"
            print(f"{label:22s} {r['ok']:4d} {r['failed']:6d} {r['hypervolume']:14.6g} "
                  f"{frac:>11s} {r['wall_s']:8.1f}")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
