"""Mutation testing: does the test suite notice a realistic one-line bug?

Each mutant below is one plausible bug (a flipped sign, a dropped factor, the wrong
neighbour, a value never passed on), given as the exact source snippet it replaces, so
it survives line moves. For each mutant, one at a time, the script applies it to a
temporary copy of the repository (never the working tree), runs the test files that
cover that code (``pytest -x -q``, with a per-mutant time limit) and reports whether a
test failed (*killed*, and by which test), none did (*survived*: a bug the suite would
ship) or the run hit the time limit (*timeout*). The kill rate counts killed and
timed-out mutants.

    .venv/bin/python benchmarks/mutation.py               # every mutant (CPU-heavy)
    .venv/bin/python benchmarks/mutation.py --list        # the mutants and their tests
    .venv/bin/python benchmarks/mutation.py --only aero-normal-y-sign,refine-front-not-updated
    .venv/bin/python benchmarks/mutation.py --jobs 2 --timeout 600

``make mutation`` runs it (``nice``d). Before any mutant runs, every snippet is checked to
occur exactly once in its file (else the script stops with exit code 2, naming the
mutant: the code moved on and the mutant must be rewritten), and the unmutated copy must
pass the selected test files (``--no-baseline`` skips that run). Exit code 0 when the
kill rate reaches ``--goal`` (default 90 %), 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: Top-level paths not copied: generated outputs no test reads.
COPY_EXCLUDE = ("reports/",)


@dataclass(frozen=True)
class Mutant:
    """One bug: in ``path``, the snippet ``old`` (occurring exactly once) becomes ``new``;
    ``tests`` are the test files (or node ids) that should notice it."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    what: str


def _m(name, path, old, new, tests, what) -> Mutant:
    return Mutant(name, path, old, new, tuple(tests.split()), what)


AERO = "tests/test_aero.py tests/test_side_force.py"
ORBIT = "tests/test_orbit.py"
SIZING = "tests/test_sizing.py"
HEAT = "tests/test_heating.py tests/test_stored_heat_rate.py"
WARM = "tests/test_warm_seed.py"
SURROGATE = "tests/test_surrogate.py"
REFINE = "tests/test_refine.py tests/test_surrogate.py"
FIGURES = "tests/test_figure_data.py"

MUTANTS: tuple[Mutant, ...] = (
    # ------------------------------------------------------------ physics (model/)
    _m("aero-normal-y-sign", "tradespace/model/aero.py",
       "normal = (-c[0] / two_a, -c[1] / two_a, -c[2] / two_a)",
       "normal = (-c[0] / two_a, c[1] / two_a, -c[2] / two_a)", AERO,
       "the y component of a panel normal with its sign flipped"),
    _m("aero-nose-drag-full-cp", "tradespace/model/aero.py",
       "return 0.5 * cp_max * math.pi * nose_radius * nose_radius",
       "return cp_max * math.pi * nose_radius * nose_radius", AERO,
       "the hemisphere's drag area without the factor 1/2"),
    _m("aero-shadowed-panels-pushed", "tradespace/model/aero.py",
       "return B.where(cos_eta < 0.0, law(cos_eta, cp_max), 0.0 * cos_eta)",
       "return law(cos_eta, cp_max)", AERO,
       "leeward (shadowed) panels given Newtonian pressure too"),
    _m("aero-frontal-area-wetted", "tradespace/model/aero.py",
       "return Panel(area, normal, -area * normal[0])",
       "return Panel(area, normal, area)", AERO,
       "the reference area summed from wetted instead of frontal panel areas"),
    _m("aero-eq7-lift-row", "tradespace/model/aero.py",
       "        (-sa, 0.0, ca),\n    )\n\n\ndef _wind_rows_orthonormal",
       "        (sa, 0.0, ca),\n    )\n\n\ndef _wind_rows_orthonormal", AERO,
       "the lift row of eq. (7) with the sign of sin α flipped"),
    _m("heating-sqrt-rho-times-rn", "tradespace/model/heating.py",
       "return kk * B.sqrt(rho / nose_radius) * (v * v * v)",
       "return kk * B.sqrt(rho * nose_radius) * (v * v * v)", HEAT,
       "Sutton–Graves with √(ρ r_n) instead of √(ρ/r_n)"),
    _m("heating-load-factor-no-side-force", "tradespace/model/heating.py",
       "return B.sqrt(L * L + D * D + Y * Y) / (mass * g_sl)",
       "return B.sqrt(L * L + D * D) / (mass * g_sl)", "tests/test_heating.py",
       "the load factor without the side force"),
    _m("dynamics-gravity-inverse-r", "tradespace/model/dynamics.py",
       "return planet.g_sl * (planet.radius / r) ** 2",
       "return planet.g_sl * (planet.radius / r)", "tests/test_dynamics.py",
       "gravity falling as 1/r instead of 1/r²"),
    _m("dynamics-side-force-sign", "tradespace/model/dynamics.py",
       "        - F.Y / m * cb / cg\n", "        + F.Y / m * cb / cg\n",
       "tests/test_dynamics.py",
       "the side force turning the heading the wrong way (eq. (13))"),
    _m("orbit-plane-change-full-angle", "tradespace/model/orbit.py",
       "return 2.0 * circular_speed(planet.radius + altitude, planet) * B.sin(0.5 * delta_i)",
       "return 2.0 * circular_speed(planet.radius + altitude, planet) * B.sin(delta_i)", ORBIT,
       "the pure plane change 2 V sin Δi instead of 2 V sin(Δi/2)"),
    _m("orbit-circular-speed-of-diameter", "tradespace/model/orbit.py",
       "vc = circular_speed(B.norm(r_eci), planet)",
       "vc = circular_speed(2.0 * B.norm(r_eci), planet)", ORBIT,
       "ΔV to the circular orbit with V_c at the wrong radius"),
    _m("orbit-hohmann-apoapsis-burn", "tradespace/model/orbit.py",
       "return v_new - v1, math.sqrt(mu / r_p) - r1 * v_new * cos_gam / r_p, \"\"",
       "return v_new - v1, math.sqrt(mu / r_p) - v_new * cos_gam, \"\"", ORBIT,
       "the circularisation at the parking radius with the exit speed, not the "
       "apoapsis speed (angular momentum ignored)"),
    _m("sizing-nose-cap-area", "tradespace/model/sizing.py",
       "return nose_areal_density_kg_m2(heat_load_kj_cm2, c) * 2.0 * math.pi * nose_radius_m**2",
       "return nose_areal_density_kg_m2(heat_load_kj_cm2, c) * math.pi * nose_radius_m**2",
       SIZING, "the nose TPS over the frontal disc π r_n², not the cap 2π r_n²"),
    _m("sizing-ablator-margin-dropped", "tradespace/model/sizing.py",
       "return c.nose_backing_kg_m2 + c.ablator_margin * q_j_m2",
       "return c.nose_backing_kg_m2 + q_j_m2", SIZING,
       "the ablator's thickness margin left out"),
    _m("sizing-panel-angle-cos", "tradespace/model/sizing.py",
       "cos_t = math.cos(u) ** 2 + math.sin(u) ** 2 * math.cos(2.0 * math.pi / n_arms)",
       "cos_t = math.sin(u) ** 2 + math.cos(u) ** 2 * math.cos(2.0 * math.pi / n_arms)",
       SIZING, "the angle between two arms with sin and cos swapped"),
    # ------------------------------------------------------------ solver (ocp/)
    _m("solution-node-heat-fixed-nose", "tradespace/ocp/solution.py",
       "\"heat_rate_w_m2\": sutton_graves(rho, X[:, 3], self.vehicle.nose_radius_m,",
       "\"heat_rate_w_m2\": sutton_graves(rho, X[:, 3], 0.5,", HEAT,
       "the node heat rate computed with r_n = 0.5 m whatever the vehicle"),
    _m("solution-heat-constant-dropped", "tradespace/ocp/solution.py",
       "        k_heating=problem.k_heating,\n    )",
       "    )", HEAT,
       "the solution's heating constant left at the paper's (the stored trajectory's "
       "heat rate ignores heating_constant)"),
    _m("solution-dense-heat-fixed-nose", "tradespace/ocp/solution.py",
       "vehicle.nose_radius_m, planet.g_sl, k_heating)._asdict()",
       "0.5, planet.g_sl, k_heating)._asdict()", HEAT,
       "the stored peak heat rate and heat load computed with r_n = 0.5 m"),
    _m("solution-better-higher-objective", "tradespace/ocp/solution.py",
       "        return a.objective < b.objective\n",
       "        return a.objective > b.objective\n",
       "tests/test_solves.py::test_multistart_keeps_the_best_of_its_guesses",
       "the worse of two successful attempts kept"),
    _m("strategy-warm-duals-dropped", "tradespace/ocp/strategy.py",
       "return _ok(rec.run(rec.ms.pack(ws.X, ws.U, ws.tf), \"warm\", lam))",
       "return _ok(rec.run(rec.ms.pack(ws.X, ws.U, ws.tf), \"warm\", None))", WARM,
       "a neighbour's IPOPT multipliers never used (warm_duals ignored)"),
    _m("strategy-warm-start-skipped", "tradespace/ocp/strategy.py",
       "    if warm is not None and warm_start_step(solver, rec, warm):\n        return\n",
       "", WARM, "the warm-start step never tried"),
    # ------------------------------------------------------------ study/
    _m("surrogate-sigma-not-rescaled", "tradespace/study/surrogate.py",
       "return (mu, self.y_std * sd) if return_std else mu",
       "return (mu, sd) if return_std else mu", SURROGATE,
       "the predicted σ in standardised units (not rescaled by y_std)"),
    _m("surrogate-mean-offset-dropped", "tradespace/study/surrogate.py",
       "mu = self.y_mean + self.y_std * mu",
       "mu = self.y_std * mu", SURROGATE,
       "the predicted mean without the output's mean added back"),
    _m("surrogate-with-points-ignored", "tradespace/study/surrogate.py",
       "        X = np.vstack([self.X, np.atleast_2d(X_new)])\n"
       "        y = np.concatenate([self.y, np.atleast_1d(y_new)])\n",
       "        X, y = self.X, self.y\n", SURROGATE,
       "conditioning on new points silently does nothing"),
    _m("studyfile-range-unchecked", "tradespace/study/parameters.py",
       "_float(\"nose_radius_m\", \"vehicle\", \"m\", REF.NOSE_RADIUS_M, 0.05, 3,",
       "_float(\"nose_radius_m\", \"vehicle\", \"m\", REF.NOSE_RADIUS_M, 0.0, 30,",
       "tests/test_study.py", "the allowed range of nose_radius_m widened (a 0 m nose accepted)"),
    # ------------------------------------------------------------ store/
    _m("store-dedupe-keeps-oldest", "tradespace/store/files.py",
       "keep = df.sort_values([\"fin\", \"i\"]).drop_duplicates(\"key\", keep=\"last\")",
       "keep = df.sort_values([\"fin\", \"i\"]).drop_duplicates(\"key\", keep=\"first\")",
       "tests/test_schema_store.py", "of two rows of one key, the older one kept"),
    _m("store-nodes-keep-first", "tradespace/store/files.py",
       "dup = df.duplicated([\"key\", \"node\"], keep=\"last\").to_numpy()",
       "dup = df.duplicated([\"key\", \"node\"], keep=\"first\").to_numpy()",
       "tests/test_schema_store.py tests/test_store_rewrite.py",
       "of a trajectory written twice, the older nodes kept"),
    _m("store-lock-shared", "tradespace/store/writer.py",
       "fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)",
       "fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)",
       "tests/test_runner.py::test_store_locked_by_another_run",
       "two writers of one study let in at once (a shared lock)"),
    _m("store-unknown-columns-dropped", "tradespace/store/files.py",
       "unknown = [c for c in names if c not in _known_columns(kind)]", "unknown = []",
       "tests/test_store_layout.py::test_unknown_column_is_refused_never_dropped",
       "a file with columns of a newer version rewritten by this one (columns lost)"),
    # ------------------------------------------------------------ pipeline/
    _m("scheduler-farthest-seed", "tradespace/pipeline/scheduler.py",
       "return min(zip(d, idx, cands, strict=True))[2]",
       "return max(zip(d, idx, cands, strict=True))[2]", WARM,
       "the grid warm start taken from the farthest solved neighbour"),
    _m("scheduler-seed-tie-highest-index", "tradespace/pipeline/scheduler.py",
       "return min(zip(d, idx, cands, strict=True))[2]",
       "return min(zip(d, [-i for i in idx], cands, strict=True))[2]", WARM,
       "equally near seeds broken by the highest grid index"),
    _m("scheduler-cold-pick-nearest", "tradespace/pipeline/scheduler.py",
       "return int(self._cand[int(np.argmax(self._cand_d))])   # first max: lowest index",
       "return int(self._cand[int(np.argmin(self._cand_d))])", "tests/test_runner.py",
       "an idle worker's cold start next to the running jobs instead of far from them"),
    _m("scheduler-no-cold-retry", "tradespace/pipeline/scheduler.py",
       "        if kinds[-1] == \"warm\" and \"cold\" not in kinds:\n"
       "            self._set(key, WAIT_COLD)\n",
       "        if False:\n            self._set(key, WAIT_COLD)\n", "tests/test_runner.py",
       "a failed warm start never retried cold"),
    _m("jobsolve-warm-not-passed", "tradespace/pipeline/jobsolve.py",
       "sol = config.solve(config.solver(build_cache), warm)",
       "sol = config.solve(config.solver(build_cache), None)", WARM,
       "the warm start not passed to the solver"),
    _m("config-heating-constant-ignored", "tradespace/pipeline/config.py",
       "k_heating=SUTTON_GRAVES_K[param_value(params, \"heating_constant\")],",
       "k_heating=SUTTON_GRAVES_K[\"paper\"],", HEAT,
       "the job's heating_constant ignored"),
    _m("config-nose-radius-default", "tradespace/pipeline/config.py",
       "nose_radius_m=param_value(params, \"nose_radius_m\"),",
       "nose_radius_m=0.5,", HEAT, "the job's nose radius ignored"),
    _m("refine-front-not-updated", "tradespace/pipeline/refine.py",
       "        front = both[non_dominated_mask(both)]\n", "", REFINE,
       "the Kriging-believer front never updated within a batch"),
    _m("refine-believer-not-conditioned", "tradespace/pipeline/refine.py",
       "        gps = [gp.with_points(x[None], y[j]) for j, gp in enumerate(gps)]\n", "",
       REFINE, "the picked point never added to the surrogates (its σ stays)"),
    _m("refine-hypervolume-reference", "tradespace/pipeline/refine.py",
       "right = np.append(P[1:, 0], r1)", "right = np.append(P[1:, 0], r2)",
       "tests/test_refine.py tests/test_hypervolume.py", "the hypervolume's last strip ending at the wrong "
       "reference coordinate"),
    _m("jobsolve-peak-below-node", "tradespace/pipeline/jobsolve.py",
       "if math.isfinite(run[peak]) and node_max > run[peak]:",
       "if math.isfinite(run[peak]) and node_max < run[peak]:",
       "tests/test_stored_heat_rate.py",
       "a stored peak replaced by a lower node value"),
    # ------------------------------------------------------------ report/
    _m("controls-alpha-as-bank", "tradespace/report/figures.py",
       "axs[2, j].step(*_steps(tt, t.bank_deg), where=\"post\", color=\"black\", lw=1.4)",
       "axs[2, j].step(*_steps(tt, t.alpha_deg), where=\"post\", color=\"black\", lw=1.4)",
       FIGURES, "the controls figure plotting α as the bank angle"),
    _m("controls-arm-column-shifted", "tradespace/report/figures.py",
       "            col = f\"arm{k}_deg\"\n            if col in t:",
       "            col = f\"arm{k % n_arms + 1}_deg\"\n            if col in t:",
       FIGURES, "each arm's line drawn from its neighbour's column"),
    _m("indices-s1-draws-st", "tradespace/report/indices.py",
       "s1 = pd.to_numeric(t.S1, errors=\"coerce\").to_numpy(dtype=float)",
       "s1 = pd.to_numeric(t.ST, errors=\"coerce\").to_numpy(dtype=float)", FIGURES,
       "the S1 bars drawing ST"),
    _m("pareto-figure-cost-on-y", "tradespace/report/effects.py",
       "h = ax.scatter(rest[cost], rest.dv_total_mps, s=14, color=\"#B8B8B8\", zorder=2)",
       "h = ax.scatter(rest.dv_total_mps, rest[cost], s=14, color=\"#B8B8B8\", zorder=2)",
       FIGURES, "the Pareto figure's dominated designs with the axes swapped"),
    _m("pareto-ties-dominate", "tradespace/report/pareto.py",
       "            if gmin < best:\n", "            if gmin <= best:\n",
       "tests/test_report.py::test_non_dominated_equals_brute_force",
       "a design tying the front's best cost kept on the front"),
    _m("effects-every-panel-dv", "tradespace/report/effects.py",
       "(h,) = ax.plot(g._x, g[col], \"-o\", color=color, ms=3.5, lw=1.4, label=label)",
       "(h,) = ax.plot(g._x, g[\"dv_total_mps\"], \"-o\", color=color, ms=3.5, lw=1.4, "
       "label=label)", FIGURES, "every main-effect panel drawing ΔV, whatever its title"),
    _m("effects-interaction-max", "tradespace/report/effects.py",
       "grid[la.values.index(va), lb.values.index(vb)] = g[col].mean()",
       "grid[la.values.index(va), lb.values.index(vb)] = g[col].max()", FIGURES,
       "the interaction map showing the largest value of a cell, not its mean"),
)


# ---------------------------------------------------------------- applying mutants

def check_mutants(mutants, root: Path) -> list[str]:
    """Why mutants cannot be applied (a snippet found zero or several times, an unknown
    file or test, a duplicate name): one line each; empty when all are fine."""
    problems, seen = [], set()
    for m in mutants:
        if m.name in seen:
            problems.append(f"{m.name}: duplicate name")
        seen.add(m.name)
        src = root / m.path
        if not src.is_file():
            problems.append(f"{m.name}: no file {m.path}")
            continue
        n = src.read_text(encoding="utf-8").count(m.old)
        if n != 1:
            problems.append(f"{m.name}: snippet found {n} times in {m.path} (must be once)")
        for t in m.tests:
            if not (root / t.split("::")[0]).is_file():
                problems.append(f"{m.name}: no test file {t}")
    return problems


def _files_to_copy(root: Path) -> list[str]:
    """The repository's files (tracked and untracked, not ignored) minus COPY_EXCLUDE."""
    out = subprocess.run(["git", "-C", str(root), "ls-files", "-z", "--cached", "--others",
                          "--exclude-standard"], capture_output=True, check=True).stdout
    names = [n for n in out.decode().split("\0") if n]
    return [n for n in names if not n.startswith(COPY_EXCLUDE) and (root / n).is_file()]


def make_copy(root: Path, dest: Path) -> Path:
    """A copy of the repository's files in ``dest`` (created)."""
    for name in _files_to_copy(root):
        target = dest / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / name, target)
    return dest


@dataclass
class Outcome:
    name: str
    verdict: str      # killed, survived, timeout, error
    detail: str
    seconds: float


_FAILED = re.compile(r"^(?:FAILED|ERROR) (.+?)(?: - |$)", re.M)


def run_tests(copy: Path, tests, timeout: float, env: dict) -> tuple[str, str, float]:
    """(verdict, detail, seconds) of ``pytest -x -q`` on ``tests`` in ``copy``."""
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
           "-p", "no:randomly", *tests]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=copy, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        return "timeout", f"no verdict within {timeout:g} s", time.perf_counter() - t0
    dt = time.perf_counter() - t0
    if proc.returncode == 0:
        return "survived", "", dt
    hit = _FAILED.search(out)
    if proc.returncode in (1, 2) and hit:
        return "killed", hit.group(1), dt
    if proc.returncode == 2 and "error" in out.lower():
        return "killed", "collection error", dt
    tail = " | ".join(out.strip().splitlines()[-3:])
    return "error", f"pytest exit {proc.returncode}: {tail}"[:300], dt


def test_env(copy: Path, cache: Path) -> dict:
    """The environment of a test run in ``copy``: its package first on the path, the
    compiled-derivative cache shared by all runs (keyed by the generated code, so a
    mutant never reuses another's library), no writes to the user's caches."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(copy) + os.pathsep + env.get("PYTHONPATH", "")
    env["TRADESPACE_CACHE"] = str(cache)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env.setdefault("MPLBACKEND", "Agg")
    return env


def run_mutant(m: Mutant, copy: Path, timeout: float, env: dict) -> Outcome:
    """Apply ``m`` to ``copy``, run its tests, restore the file."""
    path = copy / m.path
    original = path.read_text(encoding="utf-8")
    assert original.count(m.old) == 1, m.name
    path.write_text(original.replace(m.old, m.new), encoding="utf-8")
    try:
        verdict, detail, dt = run_tests(copy, m.tests, timeout, env)
    finally:
        path.write_text(original, encoding="utf-8")
    return Outcome(m.name, verdict, detail, dt)


# ---------------------------------------------------------------- command line

def _select(names: list[str] | None) -> list[Mutant]:
    if not names:
        return list(MUTANTS)
    wanted = [n for arg in names for n in arg.split(",") if n]
    by_name = {m.name: m for m in MUTANTS}
    unknown = [n for n in wanted if n not in by_name]
    if unknown:
        sys.exit(f"mutation.py: unknown mutant(s) {', '.join(unknown)} (see --list)")
    return [by_name[n] for n in wanted]


def _list(mutants) -> None:
    for m in mutants:
        print(f"{m.name:36s} {m.path}\n{'':36s} {m.what}\n{'':36s} tests: {' '.join(m.tests)}")


def _baseline(mutants, copy: Path, timeout: float, env: dict) -> bool:
    """The unmutated copy passes every selected test file (else a 'killed' means nothing)."""
    tests = sorted({t for m in mutants for t in m.tests})
    verdict, detail, dt = run_tests(copy, tests, timeout * 2, env)
    print(f"baseline: {len(tests)} test files, {dt:.0f} s: "
          + ("pass" if verdict == "survived" else f"FAILED ({verdict}: {detail})"), flush=True)
    return verdict == "survived"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", action="append", metavar="NAME",
                    help="run only this mutant (repeatable, or comma-separated)")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--jobs", type=int, default=1, help="mutants run in parallel (default 1)")
    ap.add_argument("--timeout", type=float, default=420.0,
                    help="seconds per mutant's test run (default 420)")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the run of the unmutated copy")
    ap.add_argument("--goal", type=float, default=90.0, help="kill rate to reach, %% (90)")
    args = ap.parse_args(argv)
    mutants = _select(args.only)
    problems = check_mutants(mutants, ROOT)
    if problems:
        print("mutation.py: mutants that cannot be applied:\n  " + "\n  ".join(problems),
              file=sys.stderr)
        return 2
    if args.list:
        _list(mutants)
        print(f"{len(mutants)} mutants")
        return 0
    jobs = max(1, min(args.jobs, len(mutants)))
    with tempfile.TemporaryDirectory(prefix="tradespace-mutation-") as tmp:
        tmp = Path(tmp)
        cache = tmp / "cache"
        copies = [make_copy(ROOT, tmp / f"copy{k}") for k in range(jobs)]
        if not args.no_baseline and not _baseline(mutants, copies[0], args.timeout,
                                                  test_env(copies[0], cache)):
            return 2
        free = list(copies)
        lock = threading.Lock()

        def one(m: Mutant) -> Outcome:
            with lock:
                copy = free.pop()
            try:
                out = run_mutant(m, copy, args.timeout, test_env(copy, cache))
            finally:
                with lock:
                    free.append(copy)
            by = f" by {out.detail}" if out.verdict == "killed" else (
                f": {out.detail}" if out.detail else "")
            print(f"{out.verdict:8s} {m.name}{by} ({out.seconds:.0f} s)", flush=True)
            return out

        with ThreadPoolExecutor(jobs) as pool:
            outcomes = list(pool.map(one, mutants))
    counts = {v: sum(o.verdict == v for o in outcomes)
              for v in ("killed", "timeout", "survived", "error")}
    rate = 100.0 * (counts["killed"] + counts["timeout"]) / len(outcomes)
    print(f"\n{len(outcomes)} mutants: " + ", ".join(f"{n} {v}" for v, n in counts.items())
          + f"; kill rate {rate:.1f} % (killed + timeout; goal {args.goal:g} %)")
    for o in outcomes:
        if o.verdict in ("survived", "error"):
            print(f"  {o.verdict}: {o.name}")
    return 0 if rate >= args.goal else 1


if __name__ == "__main__":
    sys.exit(main())
