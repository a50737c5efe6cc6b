"""Assemble a study's report from the store, section by section (header, results against
the swept parameters, ΔV, trajectories, Table 3 or the results table, Pareto fronts,
which parameters matter, the paper comparison, failed runs, the explorer), into
``index.md`` and ``index.html`` with ``figures/`` and ``tables/`` under
``reports/NAME/``."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..model.constants import EARTH
from ..store import Store
from ..store.schema import RENAMES
from ..store.summaries import SUMMARY_NAMES
from ..study import Study
from ..study.parameters import PARAMS
from . import effects as E
from . import figures as F
from . import indices as IX
from . import limits as LM
from . import sampled as SM
from . import tables as T
from .atmospheres import atmospheres_section
from .codesign import codesign_section
from .data import StudyData, axis_label, fmt_value, load_study_data, short_label, value_text
from .document import Bullets, Figure, Heading, Para, Table, to_html, to_markdown
from .paper import PAPER_POINTS, PAPER_SOURCE, PAPER_VEHICLE, paper_point_for
from .pareto import PARETO_COSTS, non_dominated, pareto_table
from .robustness import robustness_section
from .sensitivity import AERO_FILE, SENSITIVITY_FILE
from .style import save, style

FIG_DIR, TAB_DIR = "figures", "tables"


@dataclass
class ReportResult:
    out: Path
    figures: list[str] = field(default_factory=list)
    tables: list[str] = field(default_factory=list)
    sensitivity: bool = False

    def files(self) -> list[Path]:
        return sorted(p for p in self.out.rglob("*") if p.is_file())


class _Builder:
    def __init__(self, data: StudyData, out: Path):
        self.data, self.out = data, out
        self.blocks: list = []
        self.result = ReportResult(out)
        (out / FIG_DIR).mkdir(parents=True, exist_ok=True)
        (out / TAB_DIR).mkdir(parents=True, exist_ok=True)
        # figures/ and tables/ hold only what this build writes: a section the study no
        # longer has (e.g. after a change of its axes) leaves no stale file behind
        for sub, exts in ((FIG_DIR, (".png", ".pdf")), (TAB_DIR, (".csv", ".md", ".tex"))):
            for f in (out / sub).iterdir():
                if f.is_file() and f.suffix in exts:
                    f.unlink()

    def add(self, *blocks):
        self.blocks.extend(blocks)

    def figure(self, fig, name: str, caption: str):
        png, pdf = save(fig, self.out / FIG_DIR, name)
        self.result.figures.append(name)
        self.add(Figure(name, caption, f"{FIG_DIR}/{png}", f"{FIG_DIR}/{pdf}"))

    def table(self, frame, cols, name, caption, display=None):
        files = T.write_table(frame, cols, self.out / TAB_DIR, name, caption)
        self.result.tables.append(name)
        self.add(Table(display if display is not None else T.display(frame, cols), caption,
                       files))


def _range(values, decimals: int) -> str:
    lo, hi = f"{min(values):.{decimals}f}", f"{max(values):.{decimals}f}"
    return lo if lo == hi else f"{lo}–{hi}"


def _pct(x) -> str:
    return T.fmt(x, 1)


def _header(b: _Builder):
    d = b.data
    s = d.study
    b.add(Heading(1, f"Report: {s.name}"))
    if s.description:
        b.add(Para(s.description))
    fin = pd.to_datetime(d.runs.finished_at.dropna())
    versions = sorted(set(d.ok.code_version.dropna()))
    lines = [
        f"Study file `{s.source}`; results read from the store `{d.store.root}/{s.name}` "
        f"(Parquet; nothing is re-solved to draw this report).",
        f"Grid of {d.n_jobs} jobs: **{len(d.ok) + len(d.suspect)} ok**"
        + (f" ({len(d.suspect)} of them suspect, left out of the headlines, ranges, fronts "
           "and the decision: see [Suspect results](#suspect-results))" if len(d.suspect)
           else "")
        + f", {d.n_failed} failed, {d.n_pending} not run yet"
        + (f"; {d.n_outside_grid} stored rows of other keys (e.g. an older model version) "
           "are ignored" if d.n_outside_grid else "") + ".",
    ]
    if len(fin):
        lines.append(f"Results recorded {fin.min():%Y-%m-%d %H:%M} – {fin.max():%Y-%m-%d %H:%M} "
                     f"UTC, model version {s.model_version}, code "
                     + ", ".join(f"`{v}`" for v in versions[:3])
                     + (" …" if len(versions) > 3 else "") + ".")
    fixed = {k: v for k, v in s.fixed.items() if k in (
        "mode", "n_arms", "arm_length_m", "nose_radius_m", "mass_kg", "mid_alt_band_km",
        "parking_alt_km", "n_intervals") and v is not None}
    if fixed:
        lines.append("Fixed parameters: " + ", ".join(
            value_text(k, v) for k, v in fixed.items()) + ".")
    if d.design_axes:
        lines.append(f"Design axes: {', '.join(short_label(a) for a in d.design_axes)}"
                     f" ({len(d.designs)} designs). Single-design figures show "
                     f"{d.reference_design} ({d.design_label(d.reference_design)}).")
    b.add(Bullets(lines))
    b.add(Heading(2, "Constraints and tolerances"))
    b.add(Bullets(LM.constraint_lines(d.runs, d.ok)))


def _decision_section(b: _Builder):
    """For each target value (and swept limit level) the best feasible design, its
    margins, the runner-up and what separates them; the designs feasible nowhere."""
    from .decision import OBJECTIVE, decision, design_columns, study_objective

    d = b.data
    if not design_columns(d.study):
        return
    objective = study_objective(d.study)
    table, nowhere = decision(d.study, d.runs, objective)
    table.to_csv(b.out / TAB_DIR / "decision.csv", index=False)
    groups = [c for c in table.columns if c in PARAMS]
    text = table.astype(object).where(table.notna(), "")
    disp = pd.DataFrame({
        **{short_label(c): [fmt_value(v) for v in table[c]] for c in groups},
        "feasible": [f"{f} of {n}" for f, n in zip(table.feasible, table.designs,
                                                    strict=True)],
        "best design": text.best.replace("", "none"),
        **({"gross mass (kg)": [T.fmt(v, 1) for v in table[f"best_{objective}"]]}
           if objective != OBJECTIVE else {}),
        "ΔV (m/s)": [T.fmt(v, 1) for v in
                     d.runs.set_index("key").dv_total_mps.reindex(table.best_key)],
        "margins (limit − peak)": text.best_margins,
        "runner-up": text.runner_up,
        "what separates them": text.separated_by,
        "infeasible here": text.infeasible,
        **({"suspect (left out)": text.suspect} if text.suspect.astype(bool).any() else {}),
    })
    b.add(Heading(2, "Decision: the best feasible design"))
    b.add(Para("For each target value (and each level of a swept design limit): the "
               "feasible design (an ok run: target met under the limits) of least "
               + ("gross mass" if objective != OBJECTIVE else "total ΔV") + ", "
               "its margins to the limits, and the runner-up with what separates them. "
               "The same from the command line: `tradespace best STUDY.toml`."))
    b.add(Table(disp, "Best feasible design per target", {"CSV": "tables/decision.csv"}))
    b.add(Para("Designs feasible nowhere (every run failed): "
               + (", ".join(nowhere) if nowhere else "none") + "."))


def _dv_section(b: _Builder):
    d = b.data
    r = d.reference
    b.add(Heading(2, "ΔV vs Δi" + (" (the paper's Fig. 2)" if _paper(d) else "")))
    with style():
        b.figure(F.fig_dv(d), "dv_vs_di",
                 "Skip-entry ΔV (interface budget: de-orbit burn at the 130 km entry state "
                 "plus re-circularisation at the 130 km exit state, the paper's eqs. 26–27), "
                 "its two parts, the mission budget from and back to the parking orbit, and "
                 "the pure propulsive plane change 2V sin(Δi/2) at 130 km and at the parking "
                 "altitude; below, the savings in %.")
    i_best = int(np.nanargmax(r.savings_parking_pct.to_numpy()))
    text = (f"Savings against a pure plane change at {r.parking_alt_km.iloc[0]:g} km range "
            f"from {_pct(r.savings_parking_pct.min())} % to "
            f"{_pct(r.savings_parking_pct.max())} % (best at "
            f"{d.case_label(r.case.iloc[i_best])}); against 130 km from "
            f"{_pct(r.savings_pct.min())} % to {_pct(r.savings_pct.max())} %.")
    sm = r.savings_mission_pct
    if sm.notna().any():
        pos = r[sm > 0]
        text += (" The mission budget (which also pays for the transfer from the parking "
                 "orbit down to the entry state and back up) "
                 + (f"beats the parking-orbit plane change only from {d.case_label(pos.case.min())}"
                    f" (best {_pct(sm.max())} %)." if len(pos) else
                    f"never beats the parking-orbit plane change here (best {_pct(sm.max())} %)."))
        if sm.isna().any():
            text += (" The mission budget is missing (null in the store) at "
                     + ", ".join(d.case_label(c) for c in r.case[sm.isna()]) + ".")
    b.add(Para(text))
    b.table(r, T.dv_columns(d.target), "dv",
            "ΔV budget per Δi" + (f" ({d.reference_design})" if d.has_designs else ""))


def _trajectory_sections(b: _Builder):
    d = b.data
    labels = ", ".join(d.case_label(c) for c in d.cases)
    b.add(Heading(2, "Trajectories" + (" (the paper's Fig. 3)" if _paper(d) else "")))
    with style():
        b.figure(F.fig_trajectories(d), "trajectories",
                 f"Altitude, ground track, speed and flight-path angle at the {len(d.cases)}"
                 f" plotted cases ({labels}); stored multiple-shooting nodes.")
    high = []
    for _, row in d.case_rows().iterrows():
        t = d.trajectories.get(row.key)
        if t is not None and len(t):
            h0, hf = t.alt_km.iloc[0], t.alt_km.iloc[-1]
            if max(h0, hf) > 130.5:
                high.append(f"{d.case_label(row.case)}: entry {h0:.1f} km, exit {hf:.1f} km")
    if high:
        b.add(Para("Note: problem (28) only bounds the boundary altitudes from below "
                   "(r ≥ 130 km + R⊕), and here the optimiser moved them up ("
                   + "; ".join(high) + "). The \"interface\" burns of these runs are made at "
                   "those altitudes, not at 130 km."))
    b.add(Heading(2, "Heating" + (" (the paper's Fig. 4)" if _paper(d) else "")))
    with style():
        b.figure(F.fig_heating(d), "heating",
                 "Stagnation-point convective heat rate q̇ = k √(ρ/r_n) V³ (Sutton–Graves, "
                 "k = 1.83e-4 as in the paper's eq. 29) along each trajectory; the legend's "
                 "peak and heat load are the stored "
                 + ("Table 3 values" if _paper(d) else "results")
                 + " (from the dense re-integration, so the peak can exceed the highest "
                 "node).")
    b.add(Heading(2, "Loads"))
    with style():
        b.figure(F.fig_loads(d), "loads",
                 "Dynamic pressure and aerodynamic load factor n = √(L² + D² + Y²)/(m g₀), "
                 "g₀ = 9.798 m/s², along each trajectory.")
    b.add(Heading(2, "Controls"))
    with style():
        b.figure(F.fig_controls(d), "controls",
                 "Arm deflections, angle of attack and bank angle, piecewise constant on "
                 "each shooting interval; arms at the same deflection draw on top of each "
                 "other (in max-L/D mode the two side arms sit near 70° and the others near "
                 "18°).")


def _paper(d: StudyData) -> bool:
    """Whether the study asks for the paper's framing (``[report] compare = "paper"``)."""
    return d.study.report.get("compare") == "paper"


_SAMPLED_EFFECTS_TEXT = (
    "A sampled parameter is continuous: its panels show every run as a point against it "
    "(designs the refinement added as hollow diamonds, failed runs as × on the axis) and "
    "the partial dependence of a Gaussian-process surrogate fitted to the successful "
    "runs (its prediction averaged over the other inputs as the runs hold them; one "
    "curve per level of the line axis), not means over bins.")


def _sampled_effect(b: _Builder, a: str, runs: pd.DataFrame, surrogates) -> None:
    """The figure and CSV of a continuous sampled parameter (:mod:`.sampled`)."""
    d = b.data
    SM.partial_dependence_frame(d, a, surrogates).to_csv(
        b.out / TAB_DIR / f"effects_{a}.csv", index=False)
    with style():
        b.figure(SM.fig_sampled_effect(d, a, runs, surrogates), f"effects_{a}",
                 f"Key results against {axis_label(a)}: the runs and the surrogate's "
                 "partial dependence.")
    b.add(Para(f"Data: [effects_{a}.csv]({TAB_DIR}/effects_{a}.csv) (the partial-"
               "dependence curves drawn)."))


def _effects_sections(b: _Builder):
    """Every key result against every swept axis, and two-axis interaction maps."""
    d = b.data
    axes = E.swept_axes(d)
    if not axes:
        return
    runs = E.runs_with_axes(d)
    b.add(Heading(2, "Results against each swept parameter"))
    b.add(Para("Each panel is one result against one swept parameter, averaged over the "
               "levels of the other swept parameters (a main effect); with another axis "
               "swept, one line per level of it. × marks a point where every run failed; "
               "where only some failed, the mean is over the successful ones and the point "
               "is drawn hollow, labelled ok/runs (`n_failed` in the CSV): it averages over "
               "other runs than its neighbours, so compare it with care. For a design "
               "limit, the dashed line is the tightest limit the line still met."))
    continuous = SM.continuous_axes(d)
    if continuous:
        b.add(Para(_SAMPLED_EFFECTS_TEXT))
        surrogates = SM.Surrogates(d.ok, SM.surrogate_inputs(d, d.ok))
    for a in axes:
        if a in continuous:
            _sampled_effect(b, a, runs, surrogates)
            continue
        frame = E.main_effect_frame(d, a, runs)
        frame.to_csv(b.out / TAB_DIR / f"effects_{a}.csv", index=False)
        with style():
            b.figure(E.fig_main_effect(d, a, runs), f"effects_{a}",
                     f"Key results against {axis_label(a)}"
                     + (f", one line per {axis_label(la)}" if (la := E.line_axis(d, a))
                        else "") + ".")
        b.add(Para(f"Data: [effects_{a}.csv]({TAB_DIR}/effects_{a}.csv) (the means drawn, "
                   "with the number of runs and of failures at each point)."))
    _modes_section(b, E.mode_comparison(d, runs))
    pairs = E.interaction_pairs(d)
    if pairs:
        b.add(Heading(3, "Interactions"))
        with style():
            b.figure(E.fig_interactions(d, runs=runs), "interactions",
                     "Total ΔV at each pair of levels of two swept parameters, averaged "
                     "over the others: non-parallel contours mean the two interact. × marks "
                     "a cell where every run failed; a dashed outline (with ok/runs) a "
                     "mean over only some of its runs, which is not comparable with its "
                     "neighbours.")


def _modes_section(b: _Builder, modes: pd.DataFrame):
    """What morphing buys: the sentence and the table of each mode's ΔV (a suspect
    result in brackets) and free's saving."""
    if not len(modes):
        return
    b.add(Heading(3, "What morphing buys"))
    b.add(Para(E.morphing_sentence(modes)))
    modes.to_csv(b.out / TAB_DIR / "modes.csv", index=False)
    cols = [c for c in modes.columns if c in PARAMS]
    disp = pd.DataFrame({axis_label(c): [fmt_value(E._level(v)) for v in modes[c]]
                         for c in cols})
    for m in b.data.study.axes["mode"]:
        disp[f"ΔV {m} (m/s)"] = [
            T.fmt(v, 1) if v == v or w != w else f"({T.fmt(w, 1)} suspect)"
            for v, w in zip(modes[f"dv_{m}_mps"], modes[f"dv_{m}_suspect_mps"], strict=True)]
    disp["free saves (m/s)"] = [T.fmt(v, 1) for v in modes.saving_mps]
    disp["free saves (%)"] = [T.fmt(v, 2) for v in modes.saving_pct]
    b.add(Table(disp, "Total ΔV of each mode at each point of the other axes, and what "
                      "free morphing saves against the best of the others",
                {"CSV": f"{TAB_DIR}/modes.csv"}))


def _results_table_section(b: _Builder):
    """Key results of every successful run (the paper's Table 3 only when asked)."""
    d = b.data
    cols = ["key", *[c for a in d.study.axes for c in PARAMS[a].columns],
            *[c for c, _ in E.KEY_RESULTS]]
    if "entry_mass_kg" in d.ok and d.ok.mass_model.astype(object).eq("sized").any():
        cols.append("entry_mass_kg")     # the sized model's mass (mass_kg is ignored)
    cols += [c for c in SUMMARY_NAMES if c in d.ok]   # the Monte Carlo summaries
    margins = [s.margin for s in LM.set_limits(d.ok)]
    rows = pd.concat([d.ok, d.suspect]) if len(d.suspect) else d.ok
    order = {k: i for i, k in enumerate(d.study.by_key)}
    rows = rows.sort_values("key", key=lambda k: k.map(order))
    ok = LM.with_margins(rows)
    ok = ok[[c for c in cols if c in ok] + margins + ["quality"]]
    ok.to_csv(b.out / TAB_DIR / "results.csv", index=False)
    b.add(Heading(2, "Results"))
    b.add(Para(f"Key results of the {len(ok)} successful runs: [results.csv](tables/results.csv)"
               " (full precision, equal to the store; `quality` is `ok`, `suspect: …` or "
               "empty for a row not graded)."))


def _table3_section(b: _Builder):
    d = b.data
    b.add(Heading(2, "Table 3: loads, heating and duration"))
    cap = ("Max dynamic pressure, max load factor, peak convective heat rate, integrated "
           "heat load and skip duration per Δi"
           + (f" ({d.reference_design}: {d.design_label(d.reference_design)})"
              if d.has_designs else ""))
    b.table(d.reference, T.table3_columns(d.target), "table3", cap)


def _front_keys(d: StudyData, case) -> list[str]:
    g = d.ok[d.ok.case == case]
    keys = set()
    for cost, _, _ in PARETO_COSTS:
        keys |= set(g.key[non_dominated(g[["dv_total_mps", cost]].to_numpy())])
    return sorted(keys)


def _pareto_files(b: _Builder, dtab: pd.DataFrame):
    """``tables/pareto.csv`` (every front), ``designs.csv`` (the design ids' axis values)
    and ``all_designs.csv`` (every successful run's key results with its design)."""
    d = b.data
    pareto_table(d.ok, d.designs).to_csv(b.out / TAB_DIR / "pareto.csv", index=False)
    dtab.to_csv(b.out / TAB_DIR / "designs.csv", index=False)
    summary = LM.with_margins(d.ok).merge(dtab, on="design", how="left",
                                          suffixes=("", "_design"))
    keep = ["design", *d.design_axes, "case", "key", "dv_total_mps", "savings_parking_pct",
            "peak_dynamic_pressure_kpa", "peak_load_factor_g", "peak_heat_rate_w_cm2",
            "heat_load_kj_cm2", "duration_s", "entry_mass_kg",
            *[s.margin for s in LM.set_limits(d.ok)]]
    summary[[c for c in keep if c in summary]].to_csv(b.out / TAB_DIR / "all_designs.csv",
                                                      index=False)


def _pareto_case(b: _Builder, case: float):
    """The fronts at one target value: the figure and the table of the non-dominated
    designs (with the costs each is non-dominated in)."""
    d = b.data
    g = d.ok[d.ok.case == case]
    name = f"pareto_{d.case_label(case).split('=')[0].strip().replace('Δi', 'di')}" \
           f"{case:g}".replace(".", "p").replace("ψ_f", "psi")
    b.add(Heading(3, f"{d.case_label(case)} ({len(g)} designs)"))
    c_axis, m_axis = E._encoding_axes(d)
    enc = ", ".join(x for x in (
        f"colour = {axis_label(c_axis)}" if c_axis else "",
        f"marker = {axis_label(m_axis)}" if m_axis else "") if x)
    with style():
        b.figure(E.fig_pareto_designs(d, case, PARETO_COSTS), name,
                 f"ΔV against peak heat rate, max load factor and heat load at "
                 f"{d.case_label(case)}; grey: dominated designs; the non-dominated "
                 f"front's designs" + (f" by {enc}" if enc else "")
                 + ", labelled with their design ids (parameters in the table below).")
    on = {}
    for cost, _, short in PARETO_COSTS:
        m = non_dominated(g[["dv_total_mps", cost]].to_numpy())
        for k in g.key[m]:
            on.setdefault(k, []).append(short)
    rows = LM.with_margins(g[g.key.isin(on)].sort_values("dv_total_mps"))
    disp = pd.DataFrame({
        "design": rows.design,
        "parameters": [d.design_label(x, short=True) for x in rows.design],
        "ΔV (m/s)": [T.fmt(v, 1) for v in rows.dv_total_mps],
        "saving vs 500 km (%)": [T.fmt(v, 1) for v in rows.savings_parking_pct],
        "q̇_max (W/cm²)": [T.fmt(v, 1) for v in rows.peak_heat_rate_w_cm2],
        "n_max (g)": [T.fmt(v, 2) for v in rows.peak_load_factor_g],
        "heat load (kJ/cm²)": [T.fmt(v, 2) for v in rows.heat_load_kj_cm2],
        **_mass_and_margins(rows),
        "non-dominated in ΔV vs": [", ".join(on[k]) for k in rows.key],
    })
    b.add(Table(disp, f"Non-dominated designs at {d.case_label(case)}",
                {"CSV": "tables/pareto.csv"}))


def _mass_and_margins(rows: pd.DataFrame) -> dict:
    """Display columns of the entry mass (sized runs: the mass flown) and of the margin
    to each limit set (limit − peak)."""
    out = {}
    if "entry_mass_kg" in rows and rows.mass_model.astype(object).eq("sized").any():
        out["entry mass (kg)"] = [T.fmt(v, 0) for v in rows.entry_mass_kg]
    for s in LM.set_limits(rows):
        out[f"{s.words.removesuffix(' limit')} margin ({s.unit})"] = [
            T.fmt(v, 2) for v in rows[s.margin]]
    return out


def _front_bounds(b: _Builder):
    """Where the fronts (all targets, all costs) sit on the bounds of the design axes."""
    d = b.data
    front_keys = {k for case in d.ok.case.unique() for k in _front_keys(d, case)}
    bounds = E.front_bounds(d, sorted(front_keys))
    if not len(bounds):
        return
    sentence = E.bounds_sentence(bounds)
    if sentence:
        b.add(Para(sentence))
    b.add(Table(pd.DataFrame({
        "design axis": bounds.label, "range": bounds.low + " – " + bounds.high,
        "front entries": bounds.n_front, "at the lowest": bounds.at_low,
        "at the highest": bounds.at_high}),
        "Where the non-dominated designs (all targets, all three costs) sit in the "
        "design space"))


def _pareto_section(b: _Builder):
    """The Pareto fronts of a study with several designs: per target value a figure and
    the front's designs, where the fronts sit in the design space, and the design ids."""
    d = b.data
    if not d.has_designs:
        return
    b.add(Heading(2, "Pareto fronts of the design trade"))
    dtab = d.designs.reset_index()
    _pareto_files(b, dtab)
    b.add(Para(
        f"At each {('Δi' if d.target == 'delta_i_target_deg' else 'target')}, every design "
        "is a point (ΔV, cost) for three costs: peak heat rate, max load factor and heat "
        "load. A design is **non-dominated** when no other design has both a lower-or-equal "
        "ΔV and a lower-or-equal cost, one of them strictly lower; these form the front "
        "(highlighted and labelled with the design id). Full front data: "
        "[pareto.csv](tables/pareto.csv); every design's results: "
        "[all_designs.csv](tables/all_designs.csv)."))
    for case in sorted(d.ok.case.unique()):
        _pareto_case(b, case)
    _front_bounds(b)
    ids = pd.DataFrame({"design": dtab.design, **{
        short_label(a): [fmt_value(v) for v in dtab[a]] for a in d.design_axes}})
    b.add(Heading(3, "Design ids"))
    b.add(Table(ids, "Designs of the grid and their parameters", {"CSV": "tables/designs.csv"}))


# ---------------------------------------------------------------- paper comparison

def _read_optional(path: Path) -> pd.DataFrame | None:
    """A CSV the report reads if present (column names of schema 1 renamed)."""
    if not path.is_file():
        return None
    try:
        return pd.read_csv(path).rename(columns=RENAMES["runs"])
    except (OSError, ValueError, pd.errors.ParserError):
        return None


def _sens_value(sens, variant, col, di):
    g = sens[(sens.variant == variant) & np.isclose(sens.delta_i_target_deg, di)]
    return float(g[col].iloc[0]) if len(g) and pd.notna(g[col].iloc[0]) else math.nan


@dataclass
class _Notes:
    """What the modelling notes compare: the study's rows at the paper's points and the
    re-solved sensitivity variants (``sensitivity.csv``)."""

    d: StudyData
    sens: pd.DataFrame | None
    aero: pd.DataFrame | None
    prs: list  # (runs row, PaperPoint) of the reference design

    @property
    def dis(self) -> list[float]:
        return [p.delta_i_deg for _, p in self.prs]

    @property
    def dis_s(self) -> str:
        return " / ".join(f"{x:g}" for x in self.dis)

    def has(self, variant: str) -> bool:
        return self.sens is not None and bool((self.sens.variant == variant).any())

    def value(self, variant: str, col: str, di: float) -> float:
        return _sens_value(self.sens, variant, col, di)

    def svals(self, variant: str, col: str = "savings_parking_pct", dec: int = 1) -> str:
        return " / ".join(T.fmt(self.value(variant, col, x), dec) for x in self.dis)

    @staticmethod
    def paper_saving(p) -> float:
        return p.savings_pct if p.case == 1 else p.savings_from_dv_pct

    @property
    def paper_s(self) -> str:
        return " / ".join(f"{self.paper_saving(p):.1f}" for _, p in self.prs)

    def effects(self) -> tuple[dict, dict]:
        """Per variant: mean |change of the savings| against the baseline, and mean
        |distance to the paper's savings| [pp]."""
        effect, closeness = {}, {}
        for v in dict.fromkeys(self.sens.variant):
            ds = [self.value(v, "savings_parking_pct", x)
                  - self.value("baseline", "savings_parking_pct", x) for x in self.dis]
            gap = [abs(self.value(v, "savings_parking_pct", p.delta_i_deg) - self.paper_saving(p))
                   for _, p in self.prs]
            effect[v], closeness[v] = float(np.nanmean(np.abs(ds))), float(np.nanmean(gap))
        return effect, closeness


def _note_baseline_altitude(c1) -> str:
    gap = [p.savings_pct - r.savings_parking_pct for r, p in c1]
    alt = [r.savings_pct - r.savings_parking_pct for r, _ in c1]
    return (
        "**Baseline altitude of the pure plane change.** The paper does not say at which "
        "altitude case 1's \"pure plane change\" is computed (case 2 uses 500 km). Both "
        "are stored: measuring against 130 km instead of 500 km raises our savings by "
        f"{min(alt):.1f}–{max(alt):.1f} percentage points (pp), while our savings are "
        f"{min(gap):.1f}–{max(gap):.1f} pp below the paper's (vs 500 km): the baseline "
        "altitude explains only a small part of the gap.")


def _note_nose(n: _Notes, effect: dict, closeness: dict) -> str:
    plausible = [v for v in effect if v not in ("baseline", "paper_literal")]
    largest = max(plausible, key=effect.get, default=None)
    closest = min(closeness, key=closeness.get)
    a = n.aero.set_index(["variant", "alpha_deg"]) if n.aero is not None else None
    nose_txt = ""
    if a is not None and ("baseline", 10.0) in a.index and ("no_nose", 10.0) in a.index:
        ab, an = a.loc[("baseline", 10.0)], a.loc[("no_nose", 10.0)]
        rn = float(n.prs[0][0].nose_radius_m)
        nose_txt = (f" The hemisphere nose (r_n = {rn:g} m) adds ΔC_D = {ab.CD_nose:.3f} "
                    f"on S = {ab.S_m2:.2f} m², so at α = 10° the banded max-L/D shape "
                    f"has L/D = {ab.LD:.2f} with the nose and {an.LD:.2f} without.")
    txt = ("**Nose drag.** Our model adds the Newtonian drag of the hemispherical nose "
           "(docs/model.md §3); the paper says its nose \"contributes to drag\" but does "
           f"not give the term.{nose_txt} Re-solving without it gives savings (vs "
           f"500 km) of {n.svals('no_nose')} % at Δi = {n.dis_s}° against our "
           f"{n.svals('baseline')} % and the paper's {n.paper_s} %")
    dvp = [(x, p) for x, (_, p) in zip(n.dis, n.prs, strict=True) if p.dv_total_mps]
    if dvp:
        txt += (" (ΔV " + " / ".join(
            f"{n.value('no_nose', 'dv_total_mps', x):.0f}" for x, _ in dvp)
            + " m/s against the paper's "
            + " / ".join(f"{p.dv_total_mps:.0f}" for _, p in dvp) + " m/s)")
    txt += ". " + ("Apart from the literal pressure rule below, it is the largest "
                   "effect we measured" if largest == "no_nose" else
                   f"The largest effect we measured is `{largest}`")
    txt += ("; without nose drag our savings come closest to the paper's, so the "
            "paper's results are consistent with little or no nose drag."
            if closest == "no_nose" else ".")
    return txt


def _note_bands(n: _Notes) -> str:
    txt = ("**Control bands.** The paper holds σ \"near 90°\" without a width; we "
           f"allow ±30°. Holding σ within ±5° gives {n.svals('bank_5deg')} %.")
    cheaper, costlier = [], []
    for x in n.dis:
        b5 = n.value("bank_5deg", "dv_total_mps", x)
        b0 = n.value("baseline", "dv_total_mps", x)
        # (28) minimises ΔV_d² + ΔV_r²: compare the optimised cost, not the total
        c5 = sum(n.value("bank_5deg", k, x) ** 2 for k in ("dv_deorbit_mps", "dv_recirc_mps"))
        c0 = sum(n.value("baseline", k, x) ** 2 for k in ("dv_deorbit_mps", "dv_recirc_mps"))
        if b5 < b0 - 0.1:
            (cheaper if c5 < c0 * (1 - 1e-6) else costlier).append(
                f"{b5:.1f} vs {b0:.1f} m/s at Δi = {x:g}°")
    if cheaper:
        txt += (" **Local optimum:** the ±5° solution has a lower (28) cost than our "
                "±30° one (" + "; ".join(cheaper) + "); its controls are admissible "
                "in the ±30° problem, so the stored result there is a local optimum.")
    if costlier:
        txt += (" Its total ΔV is lower (" + "; ".join(costlier) + ") but its (28) "
                "cost ΔV_d² + ΔV_r² is higher: (28) does not minimise the total, it "
                "balances the two burns. The objective option `interface_sum` "
                "minimises the total itself (variant `objective_sum` below).")
    return txt


def _note_discretisation(n: _Notes) -> str:
    dvb = [n.value("baseline", "dv_total_mps", x) for x in n.dis]
    dvn = [n.value("n_intervals_100", "dv_total_mps", x) for x in n.dis]
    rel = [100 * (a / b - 1) for a, b in zip(dvn, dvb, strict=True)]
    txt = ("**Discretisation.** 100 shooting intervals instead of the paper's 50 "
           f"change ΔV by {min(rel):+.2f} to {max(rel):+.2f} %")
    return txt + (": the 50-interval results are converged well below the differences "
                  "discussed here." if max(abs(x) for x in rel) < 1.0 else
                  ", small against the differences to the paper, but more than "
                  "discretisation error alone (the finer grid lands in a nearby local "
                  "optimum).")


def _variant_notes(n: _Notes) -> list[str]:
    """One note per re-solved modelling variant present in ``sensitivity.csv``."""
    notes = []
    effect, closeness = n.effects()
    if n.has("no_nose"):
        notes.append(_note_nose(n, effect, closeness))
    if n.has("cp_max_1.839"):
        notes.append(
            "**C_p,max.** The paper's Table 2 gives C_p,max = 2 (what we use); the "
            f"modified Newtonian value 1.839 gives savings of {n.svals('cp_max_1.839')} %: "
            f"{effect['cp_max_1.839']:.1f} pp on average, a small effect: C_p,max scales "
            "every force (panels and nose) alike, so L/D is unchanged and it acts like a "
            "9 % heavier vehicle (2/1.839 = 1.088).")
    if n.has("paper_literal"):
        notes.append(
            "**Pressure rule.** Eqs. (3)–(5) print an extra factor (V̂·n̂)² inside the "
            f"integral. Taken literally it gives savings of {n.svals('paper_literal')} %, "
            "nowhere near the paper's, so the paper cannot have computed its results "
            "that way; we use standard Newtonian C_p (docs/model.md §3).")
    if n.has("bank_5deg"):
        notes.append(_note_bands(n))
    if n.has("objective_sum"):
        notes.append(
            "**Objective.** Problem (28) minimises ΔV_deorbit² + ΔV_recirc², while the "
            "paper (and we) report ΔV_deorbit + ΔV_recirc. Minimising the total itself "
            f"(objective `interface_sum`) gives savings of {n.svals('objective_sum')} % "
            f"against {n.svals('baseline')} %.")
    if n.has("n_intervals_100"):
        notes.append(_note_discretisation(n))
    if n.has("k_sutton_graves"):
        notes.append(
            "**Heating constant.** We use the paper's k = 1.83e-4 in q̇ = k √(ρ/r_n) V³; "
            "Sutton & Graves' own constant for air, 1.7415e-4, lowers q̇ and the heat "
            "load by exactly 4.8 %.")
    return notes


def _note_case2(c2) -> str:
    r0, _ = c2[0]
    return (
        "**Case 2 (midpoint band).** The paper states the 50–60 km midpoint band but not "
        "whether case 2 kept the max-L/D bands; our case 2 uses the full control box "
        f"(mode `{r0['mode']}`). Our ΔV is "
        + ", ".join(f"{r.dv_total_mps:.0f} m/s vs {p.dv_total_mps:.0f} m/s at Δi = "
                    f"{p.delta_i_deg:g}° ({100 * (r.dv_total_mps / p.dv_total_mps - 1):+.0f} %)"
                    for r, p in c2)
        + ". The paper reports that IPOPT often stopped in poor local optima; our case-2 "
        "loads (n_max " + " / ".join(f"{r.peak_load_factor_g:.1f}" for r, _ in c2) + " g vs the paper's "
        + " / ".join(f"{p.table3['peak_load_factor_g']:g}" for _, p in c2)
        + " g) show that the optimum found here pulls much harder through the band.")


_NOTE_BUDGET = (
    "**Interface vs mission budget.** The paper's ΔV (and our `dv_total_mps`) is the "
    "impulse at the 130 km interface only. Starting and ending in a circular parking "
    "orbit costs more (`dv_mission_mps`, docs/model.md §5); against a plane change made in "
    "that orbit the skip pays off only at large Δi (see the ΔV figure).")


def _modelling_notes(d: StudyData, comp: pd.DataFrame, sens, aero, lf) -> list[str]:
    notes = []
    prs = [(r, p) for _, r in d.reference.iterrows() if (p := paper_point_for(r)) is not None]
    c1 = [(r, p) for r, p in prs if p.case == 1]
    c2 = [(r, p) for r, p in prs if p.case == 2]
    if c1:
        notes.append(_note_baseline_altitude(c1))
    if sens is not None and prs:
        notes += _variant_notes(_Notes(d, sens, aero, prs))
    if lf is not None and len(lf):
        notes.append(_load_factor_note(lf, aero))
    if c2:
        notes.append(_note_case2(c2))
    notes.append(_NOTE_BUDGET)
    return notes


def _load_factor_note(lf: pd.DataFrame, aero) -> str:
    a = aero.set_index(["variant", "alpha_deg"]) if aero is not None else None
    ours = lf.ours_force_area_m2
    txt = ("**Load factor: which n_max is self-consistent?** n = q S C_R/(m g₀) with C_R = "
           "√(C_L² + C_D² + C_Y²), so n_max·m·g₀/max-Q is the force area S·C_R of the flown "
           "shape at the bottom of the dip (both peaks occur there when the shape is held "
           f"nearly fixed). Ours: {_range(ours, 2)} m²")
    c1 = lf[lf.case == 1]
    if a is not None and ("baseline", 10.0) in a.index and len(c1):
        ab = a.loc[("baseline", 10.0)]
        txt += (f" in case 1, equal to S·C_R = {ab.S_CR_m2:.2f} m² of the banded max-L/D "
                f"shape at α = 10° (S = {ab.S_m2:.2f} m², C_L = {ab.CL:.3f}, C_D = "
                f"{ab.CD:.3f}): our n_max and max-Q agree with each other and with the "
                "aerodynamics.")
    else:
        txt += "."
    if len(c1):
        pf = c1.paper_force_area_m2
        txt += (f" The paper's case-1 rows all give {_range(pf, 2)} m² (so its Table 3 used "
                "one fixed force coefficient)")
        if a is not None and ("baseline", 9.0) in a.index:
            ab9 = a.loc[("baseline", 9.0)]
            txt += (f", but that is C_R = {pf.mean() / ab9.S_m2:.3f} on the shell's "
                    f"S = {ab9.S_m2:.2f} m², less than the drag coefficient alone of the "
                    f"max-L/D shape (C_D = {ab9.CD:.3f} at α = 9°); the closest simple match "
                    f"is the shell's drag without nose and without lift, S·C_D = "
                    f"{ab9.S_CD_shell_m2:.2f} m²")
        n_ours = (c1.paper_peak_dynamic_pressure_kpa * 1e3 * c1.ours_force_area_m2.mean()
                  / (c1.mass_kg * EARTH.g_sl))
        txt += (". With our force area the paper's own max-Q values would give n_max = "
                + " / ".join(f"{x:.2f}" for x in n_ours) + " g instead of its "
                + " / ".join(f"{x:g}" for x in c1.paper_peak_load_factor_g)
                + " g. The paper's n_max is consistent with a load factor that leaves out "
                "the lift (the largest force at max L/D); that would explain why ours is "
                "about twice the paper's although our max-Q is lower.")
    c2 = lf[lf.case == 2]
    if len(c2):
        p1 = [p.table3["peak_load_factor_g"] * PAPER_VEHICLE["mass_kg"] * EARTH.g_sl / (p.table3["peak_dynamic_pressure_kpa"] * 1e3)
              for p in PAPER_POINTS if p.case == 1]
        txt += (f" The paper's case-2 rows give {_range(c2.paper_force_area_m2, 2)} m², "
                f"a third of ours and below its own case-1 value ({_range(p1, 2)} m²), "
                "although case 2 flies lower and harder: the paper's n_max is low against "
                "its max-Q in both cases.")
    return txt


def _read_sensitivity(b: _Builder) -> tuple[pd.DataFrame | None, pd.DataFrame | None]:
    """``sensitivity.csv`` and ``aero_reference.csv`` of the report directory, each None
    when missing; the sensitivities also when unreadable or another study's."""
    sens = _read_optional(b.out / SENSITIVITY_FILE)
    aero = _read_optional(b.out / AERO_FILE)
    if sens is not None and not {"variant", "delta_i_target_deg"} <= set(sens.columns):
        sens = None
    if sens is not None and "study" in sens and set(sens.study.dropna()) - {b.data.study.name}:
        sens = None  # another study's file
    return sens, aero


def _stale_baseline(d: StudyData, sens: pd.DataFrame) -> list[str]:
    """The paper's points where the re-solved baseline of ``sensitivity.csv`` differs
    from the stored run (by more than 0.1 % in ΔV), in words."""
    stale = []
    base = sens[sens.variant == "baseline"]
    for _, s_row in base.iterrows():
        r = d.reference[np.isclose(d.reference.case, s_row.delta_i_target_deg)]
        if len(r) and not np.isclose(s_row.dv_total_mps, r.dv_total_mps.iloc[0], rtol=1e-3):
            stale.append(f"Δi = {s_row.delta_i_target_deg:g}°: {s_row.dv_total_mps:.1f} "
                         f"vs {r.dv_total_mps.iloc[0]:.1f} m/s in the store")
    return stale


def _sensitivity_results(b: _Builder, sens: pd.DataFrame):
    """The measured effect of each modelling variant: figure, summary and every point."""
    d = b.data
    b.result.sensitivity = True
    stale = _stale_baseline(d, sens)
    if stale:
        b.add(Para("**Warning: `sensitivity.csv` is out of date** (its re-solved baseline "
                   "differs from the stored runs: " + "; ".join(stale) + "). Re-run "
                   f"`{_report_command(d, ' --sensitivity')}`."))
    created = sens.created_at.iloc[0] if "created_at" in sens else "?"
    b.add(Para(f"Measured by re-solving the points above under each variant "
               f"([{SENSITIVITY_FILE}]({SENSITIVITY_FILE}), written {created} by "
               f"`tradespace report --sensitivity`; each variant's solve starts from the "
               f"baseline solution at the same Δi, so it finds the nearby optimum of the "
               f"changed model)."))
    with style():
        b.figure(F.fig_sensitivity(sens), "sensitivity",
                 "Savings and Table 3 metrics of the paper's points under each model "
                 "variant, against the paper's published values (stars). The variant "
                 "`paper_literal` is left out (off scale: see the tables).")
    summ = T.sensitivity_summary(sens)
    b.table(summ, T.SENS_SUMMARY_COLS, "sensitivity_summary",
            "Effect of each modelling choice: savings at each Δi, mean change of each "
            "Table 3 metric against the baseline, and mean |ours − paper| over the paper's "
            "published numbers at these points")
    long = sens.sort_values(["variant", "delta_i_target_deg"], kind="stable")
    order = {v: i for i, v in enumerate(dict.fromkeys(sens.variant))}
    long = long.iloc[np.argsort(long.variant.map(order).to_numpy(), kind="stable")]
    b.table(long, T.SENS_LONG_COLS, "sensitivity_runs", "Every re-solved point")


def _comparison_section(b: _Builder):
    """Ours against the paper's published values, the load-factor check, the modelling
    notes and (from ``sensitivity.csv``) the measured effect of each modelling choice."""
    d = b.data
    comp = T.comparison_frame(d.reference)
    if comp.empty:
        return
    b.add(Heading(2, "Comparison with the paper"))
    b.add(Para(f"Source of the paper's values: {PAPER_SOURCE}. Ours are the stored runs of "
               "the Table 2 vehicle at the same Δi (savings against a pure plane change at "
               "500 km, the paper's stated baseline for case 2; case 2's paper saving is "
               "computed from its own ΔV numbers). Difference (%) = (ours − paper)/paper."))
    files = T.write_comparison(comp, b.out / TAB_DIR)
    b.result.tables.append("comparison")
    b.add(Table(T.display(comp, T.COMPARISON_COLS), "Ours vs Brown & Chou", files))
    lf = T.load_factor_check(d.reference)
    if len(lf):
        b.table(lf, T.LOAD_CHECK_COLS, "load_factor_check",
                "Self-consistency of n_max and max-Q: n_max·m·g₀/max-Q is the force area "
                "S·C_R (m²) at the bottom of the skip")
    sens, aero = _read_sensitivity(b)
    b.add(Heading(3, "Which modelling choices differ, and how much each matters"))
    b.add(Bullets(_modelling_notes(d, comp, sens, aero, lf)))
    if sens is None:
        b.add(Para(f"The measured effects are not in this report yet: run "
                   f"`{_report_command(d, ' --sensitivity')}` (re-solves the paper's points under "
                   f"each model variant, about a minute) to write `{SENSITIVITY_FILE}`."))
        return
    _sensitivity_results(b, sens)


def _failures_section(b: _Builder):
    d = b.data
    failed = d.runs[d.runs.status != "ok"]
    if failed.empty:
        return
    b.add(Heading(2, "Failed runs"))
    reasons = E.failure_reasons(d.runs)
    b.add(Table(pd.DataFrame({"runs": reasons.n, "solver status": reasons.solver_status,
                              "reason": reasons.reason, "e.g. key": reasons.example_key}),
                f"{len(failed)} failed runs by reason"))
    labels = [d.study.by_key[k].label() for k in failed.key]
    disp = pd.DataFrame({"key": failed.key, "job": labels,
                         "solver status": failed.solver_status.fillna(""),
                         "message": failed.message.fillna("").str.slice(0, 120)})
    b.add(Table(disp, f"{len(failed)} failed jobs (not in the figures and tables above)"))


def _suspect_section(b: _Builder):
    """The successful runs graded suspect, with the reasons: in the tables, not in the
    headlines, ranges, fronts and the decision."""
    d = b.data
    if not len(d.suspect):
        return
    b.add(Heading(2, "Suspect results"))
    n = len(d.suspect)
    b.add(Para(f"{n} successful run{' is' if n == 1 else 's are'} still implausible after "
               "the safeguards (re-solves from better nested solutions), graded "
               "`suspect` in the store's `quality` column: a skip costing more than the "
               "propulsive plane change it replaces, a spike off the chord through its grid "
               "neighbours, or a result worse than a nested problem's at the same point "
               "(docs/studies.md, *Quality of results*). They are in results.csv and in "
               "this table, and left out of everything above that compares or ranges "
               "results."))
    rows = d.suspect
    tab = pd.DataFrame({"key": rows.key,
                        "job": [d.study.by_key[k].label() for k in rows.key],
                        "dv_total_mps": rows.dv_total_mps, "quality": rows.quality})
    tab.to_csv(b.out / TAB_DIR / "suspect.csv", index=False)
    disp = tab.assign(dv_total_mps=[T.fmt(v, 1) for v in tab.dv_total_mps]).rename(
        columns={"dv_total_mps": "ΔV (m/s)"})
    b.add(Table(disp, f"{n} suspect result{'' if n == 1 else 's'}",
                {"CSV": f"{TAB_DIR}/suspect.csv"}))


def _report_command(d: StudyData, extra: str = "") -> str:
    """The command that regenerates this report (same study file and store)."""
    return f"tradespace report {d.study.source} --store {d.store.root}{extra}"


def build_report(study: Study, store: Store | str = "data", out: Path | str | None = None,
                 ) -> ReportResult:
    """Write the report of ``study`` from ``store`` to ``out`` (default reports/NAME).

    Raises :class:`tradespace.report.data.ReportError` if the store holds no successful
    run of the study.
    """
    data = load_study_data(study, store)
    out = Path(out) if out is not None else Path("reports") / study.name
    b = _Builder(data, out)
    paper = _paper(data)
    _header(b)
    _decision_section(b)
    codesign_section(b)
    if not paper:
        _effects_sections(b)
    if paper or len(study.axes.get(data.target, ())) >= 3:
        _dv_section(b)
    atmospheres_section(b)
    _trajectory_sections(b)
    if paper:
        _table3_section(b)
    else:
        _results_table_section(b)
    _pareto_section(b)
    if not paper:
        IX.which_parameters_matter(b)
    if paper:
        _comparison_section(b)
    _suspect_section(b)
    robustness_section(b)
    _failures_section(b)
    from .explorer import EXPLORER_FILE, write_explorer

    write_explorer(data, out)
    b.add(Heading(2, "Explore"))
    b.add(Para(f"[`{EXPLORER_FILE}`]({EXPLORER_FILE}): every run of the study in one "
               "offline page: parallel coordinates over the swept parameters and results "
               "(drag along an axis to filter), a linked scatter, the sortable and "
               "filterable runs table (failed runs with their reason, the selection as "
               "CSV), and each run's trajectory and controls on click."))
    b.add(Heading(2, "Files"))
    b.add(Para("Figures are in `figures/` as PNG and PDF; tables in `tables/` as CSV (full "
               "precision, equal to the store), Markdown and LaTeX (booktabs). Regenerate "
               f"with `{_report_command(data)}` (reads the store only)."))
    (out / "index.md").write_text(to_markdown(b.blocks), encoding="utf-8")
    (out / "index.html").write_text(to_html(b.blocks, out, f"Report: {study.name}"),
                                    encoding="utf-8")
    return b.result
