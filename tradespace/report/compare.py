"""Compare two studies' stored results: matching runs side by side, a differences table
and overlaid figures, written to ``reports/compare_A_vs_B/`` (``index.md``,
self-contained ``index.html``, ``figures/``, ``tables/``).

    tradespace compare A.toml B.toml [--store-a data] [--store-b data] [--out DIR]

**Matching.** A run of A and a run of B match when they agree on every *match
parameter*: a parameter swept (a grid axis) in either study and set in both (not
"none" in every run of one of them). E.g. two sweeps over Δi with different nose radii
match by Δi; a study sweeping a heat-rate limit against one without a limit matches by
the other axes only (each limited run is paired with the unlimited one). The report
lists the match parameters, the fixed values that differ between the studies (e.g.
``nose_radius_m 0.5 vs 0.3``) and every successful run left without a partner.
Nothing is re-solved: both studies are read from their stores.

**Results.** The key results, and the entry mass when either study sizes its mass
(:func:`compared_results`); a percentage (the savings) is differenced in points and has
no relative difference. The overlay draws one panel per result, coloured by the swept
design axis (:func:`colour_axis`), A solid and B dashed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import typer

from ..store import Store
from ..study import Job, Study
from ..study.parameters import PARAMS, canon_float
from . import tables as T
from .data import ReportError, fmt_value, short_label
from .document import Bullets, Figure, Heading, Para, Table, to_html, to_markdown
from .style import FULL_WIDTH_IN, case_color, plt, save, style

FIG_DIR, TAB_DIR = "figures", "tables"

#: The key results compared: column, display name, decimals.
KEY_RESULTS = (
    ("dv_total_mps", "ΔV total (m/s)", 1),
    ("savings_parking_pct", "saving vs parking (%)", 2),
    ("dv_mission_mps", "ΔV mission (m/s)", 1),
    ("peak_heat_rate_w_cm2", "q̇_max (W/cm²)", 2),
    ("heat_load_kj_cm2", "heat load (kJ/cm²)", 2),
    ("peak_load_factor_g", "n_max (g)", 3),
    ("peak_dynamic_pressure_kpa", "max-Q (kPa)", 3),
    ("duration_s", "duration (s)", 1),
)
#: Compared as well when either study sizes its mass (``mass_model = "sized"``).
ENTRY_MASS = ("entry_mass_kg", "entry mass (kg)", 1)


def compared_results(ra: pd.DataFrame, rb: pd.DataFrame) -> tuple:
    """The results compared: :data:`KEY_RESULTS`, and the entry mass when either
    study's runs are sized (its mass is an outcome there, not an input)."""
    sized = any("mass_model" in r and r.mass_model.astype(object).eq("sized").any()
                for r in (ra, rb))
    return KEY_RESULTS + ((ENTRY_MASS,) if sized else ())


def pair_results(pairs: pd.DataFrame) -> tuple:
    """The results the pairs frame holds (:func:`compared_results` of its runs)."""
    return tuple(r for r in KEY_RESULTS + (ENTRY_MASS,) if f"{r[0]}_a" in pairs)
# ---------------------------------------------------------------- parameter values

def _norm(v):
    """A parameter value made comparable across studies (floats to 12 digits)."""
    if v is None:
        return None
    if isinstance(v, tuple):
        return tuple(_norm(x) for x in v)
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return canon_float(v)
    return v


def _value(job: Job, name: str):
    p = PARAMS[name]
    if p.kind == "band":
        lo_col, hi_col = p.columns
        lo = job.params.get(lo_col)
        return None if lo is None else _norm((lo, job.params.get(hi_col)))
    return _norm(job.params.get(name))


def _values(study: Study, name: str) -> list:
    """Distinct values of ``name`` over the study's jobs (grid order)."""
    if name in study.axes:
        seen = []
        for j in study.jobs:
            v = _value(j, name)
            if v not in seen:
                seen.append(v)
        return seen
    return [_value(study.jobs[0], name)]


def _fmt_values(values: list, swept: bool) -> str:
    text = ", ".join(fmt_value(v) for v in values)
    return text + (" (swept)" if swept else "")


@dataclass
class Matching:
    """How the runs of A and B are matched."""

    on: tuple[str, ...]                 # match parameters (PARAMS order)
    only_a: tuple[str, ...]             # swept in A, not set in B
    only_b: tuple[str, ...]             # swept in B, not set in A
    differs: list[tuple[str, str, str]]  # (parameter, A's values, B's values)


def matching(a: Study, b: Study) -> Matching:
    """The match parameters of two studies and the parameters whose values differ."""
    swept = [n for n in PARAMS if n in a.axes or n in b.axes]
    va = {n: _values(a, n) for n in PARAMS}
    vb = {n: _values(b, n) for n in PARAMS}

    def is_set(vals):
        return any(v is not None for v in vals)

    on = tuple(n for n in swept if is_set(va[n]) and is_set(vb[n]))
    only_a = tuple(n for n in a.axes if n not in on)
    only_b = tuple(n for n in b.axes if n not in on)
    differs = []
    for n, p in PARAMS.items():
        if n in on or not p.in_key:
            continue
        if sorted(map(repr, va[n])) != sorted(map(repr, vb[n])):
            differs.append((n, _fmt_values(va[n], n in a.axes), _fmt_values(vb[n], n in b.axes)))
    return Matching(on, only_a, only_b, differs)


# ---------------------------------------------------------------- runs

def _ok_runs(study: Study, store: Store, cols: tuple[str, ...]
             ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Successful and failed grid runs of ``study`` with the values of ``cols``
    (normalised, ``p:`` columns)."""
    runs = store.read_runs(study.name)
    if len(runs):
        runs = runs[runs.key.isin(study.by_key)]
    if not len(runs) or not (runs.status == "ok").any():
        where = f"{store.root}/{study.name}"
        state = ("the store holds no run of its grid" if not len(runs) else
                 f"all {len(runs)} stored runs of its grid failed")
        raise ReportError(f"no successful runs of study {study.name!r} in {where} ({state}). "
                          f"Run `tradespace run {study.source}` first.")
    ok = _keyed(study, runs[runs.status == "ok"], cols)
    return ok, _keyed(study, runs[runs.status != "ok"], cols)


def _keyed(study: Study, runs: pd.DataFrame, cols: tuple[str, ...]) -> pd.DataFrame:
    """``runs`` (grid runs of ``study``) with the values of ``cols`` (``p:`` columns) and
    each job's label, in grid order."""
    runs = runs.copy()
    jobs = [study.by_key[k] for k in runs.key]
    for c in cols:
        runs[f"p:{c}"] = [_value(j, c) for j in jobs]
    runs["label"] = [j.label() for j in jobs]
    order = {k: i for i, k in enumerate(study.by_key)}
    runs = runs.iloc[np.argsort(runs.key.map(order).to_numpy(), kind="stable")]
    return runs.reset_index(drop=True)


def _match_key(row, on) -> tuple:
    return tuple(row[f"p:{c}"] for c in on)


@dataclass
class CompareResult:
    out: Path
    matching: Matching
    pairs: pd.DataFrame                  # one row per matched pair (wide, A and B)
    unmatched_a: pd.DataFrame
    unmatched_b: pd.DataFrame
    figures: list[str] = field(default_factory=list)
    tables: list[str] = field(default_factory=list)


def _pairs(ra: pd.DataFrame, rb: pd.DataFrame, m: Matching) -> pd.DataFrame:
    ia = {}
    for i, row in ra.iterrows():
        ia.setdefault(_match_key(row, m.on), []).append(i)
    rows = []
    results = compared_results(ra, rb)
    for j, row_b in rb.iterrows():
        for i in ia.get(_match_key(row_b, m.on), []):
            row_a = ra.loc[i]
            r = {c: row_a[f"p:{c}"] for c in m.on}
            r.update({f"{c} (A)": row_a[f"p:{c}"] for c in m.only_a})
            r.update({f"{c} (B)": row_b[f"p:{c}"] for c in m.only_b})
            r.update(key_a=row_a.key, key_b=row_b.key, _ia=i, _ib=j)
            for col, _, _ in results:
                va, vb = float(row_a.get(col, math.nan)), float(row_b.get(col, math.nan))
                r[f"{col}_a"], r[f"{col}_b"] = va, vb
                r[f"{col}_diff"] = vb - va   # a percentage: in points
                # a percentage is never divided by itself ((B − A)/A of a % is no change)
                r[f"{col}_diff_pct"] = (100.0 * (vb - va) / va
                                        if va and not col.endswith("_pct") else math.nan)
            rows.append(r)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------- tables

def _param_cols(m: Matching) -> list[tuple[str, str]]:
    """(column in the pairs frame, display header) of the parameters of a pair."""
    return ([(c, short_label(c)) for c in m.on]
            + [(f"{c} (A)", f"{short_label(c)} (A)") for c in m.only_a]
            + [(f"{c} (B)", f"{short_label(c)} (B)") for c in m.only_b])


def differences_frame(pairs: pd.DataFrame, m: Matching) -> pd.DataFrame:
    """Long format: one row per pair and key result (A, B, B − A, (B − A)/A in %)."""
    rows = []
    pcols = _param_cols(m)
    for _, r in pairs.iterrows():
        for col, label, dec in pair_results(pairs):
            row = {c: r[c] for c, _ in pcols}
            row.update(quantity=col, label=label, a=r[f"{col}_a"], b=r[f"{col}_b"],
                       diff=r[f"{col}_diff"], diff_pct=r[f"{col}_diff_pct"],
                       key_a=r.key_a, key_b=r.key_b, _dec=dec)
            rows.append(row)
    return pd.DataFrame(rows)


def _write_differences(diff: pd.DataFrame, m: Matching, out: Path, caption: str
                       ) -> tuple[dict[str, str], pd.DataFrame]:
    """tables/differences.{csv,md,tex}; returns the files and the display frame."""
    pcols = _param_cols(m)
    csv = diff.drop(columns=["label", "_dec"]).rename(columns=dict(pcols))
    for c, h in pcols:  # tuples (bands) and None as text in the CSV
        csv[h] = [fmt_value(v) for v in diff[c]]
    out.mkdir(parents=True, exist_ok=True)
    csv.to_csv(out / "differences.csv", index=False)
    disp = pd.DataFrame({h: [fmt_value(v) for v in diff[c]] for c, h in pcols})
    disp["quantity"] = diff.label.to_numpy()
    for name, head in (("a", "A"), ("b", "B"), ("diff", "B − A")):
        disp[head] = [T.fmt(v, int(d)) for v, d in zip(diff[name], diff._dec, strict=True)]
    disp["(B − A)/A (%)"] = [T.fmt(v, 2) for v in diff.diff_pct]
    from .document import markdown_table

    (out / "differences.md").write_text(f"{caption}\n\n{markdown_table(disp)}\n",
                                        encoding="utf-8")
    tex_frame = disp.copy()
    tex_frame.columns = [f"c{i}" for i in range(len(disp.columns))]
    cols = tuple(T.Col(f"c{i}", h, T._tex_escape(h).replace("−", "$-$"), None)
                 for i, h in enumerate(disp.columns))
    (out / "differences.tex").write_text(
        T.to_latex(tex_frame, cols, caption, "tab:differences").replace("−", "$-$")
        .replace("²", "$^2$").replace("q̇", r"$\dot q$").replace("ΔV", r"$\Delta V$")
        .replace("Δi", r"$\Delta i$"), encoding="utf-8")
    return ({"CSV": f"{TAB_DIR}/differences.csv", "Markdown": f"{TAB_DIR}/differences.md",
             "LaTeX": f"{TAB_DIR}/differences.tex"}, disp)


def _side_by_side(pairs: pd.DataFrame, m: Matching) -> pd.DataFrame:
    disp = pd.DataFrame({h: [fmt_value(v) for v in pairs[c]] for c, h in _param_cols(m)})
    disp["run A"] = [f"`{k}`" for k in pairs.key_a]
    disp["run B"] = [f"`{k}`" for k in pairs.key_b]
    mass = tuple(r for r in pair_results(pairs) if r == ENTRY_MASS)
    for col, label, dec in KEY_RESULTS[:2] + KEY_RESULTS[3:4] + mass:
        disp[f"{label} A"] = [T.fmt(v, dec) for v in pairs[f"{col}_a"]]
        disp[f"{label} B"] = [T.fmt(v, dec) for v in pairs[f"{col}_b"]]
    return disp


# ---------------------------------------------------------------- figure

def _x_axis(pairs: pd.DataFrame, m: Matching) -> str | None:
    """The first match parameter that takes several values among the pairs."""
    for c in m.on:
        if pairs[c].map(repr).nunique() > 1:
            return c
    return m.on[0] if m.on else None


def _plot_x(v):
    if v is None:
        return "none"
    if isinstance(v, tuple):
        return fmt_value(v)
    return v


def _level_text(names, values) -> str:
    return ", ".join(f"{short_label(n).split(' (')[0]} = {fmt_value(v)}"
                     for n, v in zip(names, values, strict=True))


def colour_axis(pairs: pd.DataFrame, m: Matching, x: str | None) -> str | None:
    """The axis the overlay colours by: the first swept design (vehicle) parameter of
    the match besides ``x`` with several values among the pairs, else the first other
    match parameter with several values (None: one colour)."""
    others = [c for c in m.on if c != x and pairs[c].map(repr).nunique() > 1]
    design = [c for c in others if c in PARAMS and PARAMS[c].section == "vehicle"]
    return (design or others or [None])[0]


def _colours(pairs: pd.DataFrame, axis: str | None) -> dict:
    """Level of the colour axis → colour (the report's palette up to 8 levels, viridis
    by rank beyond)."""
    if axis is None:
        return {None: case_color(0)}
    levels = sorted(dict.fromkeys(pairs[axis]), key=lambda v: (v is None, repr(v))
                    if not isinstance(v, (int, float)) else (False, v))
    cmap = plt.get_cmap("viridis")
    return {lv: (case_color(i) if len(levels) <= 8 else cmap(i / max(len(levels) - 1, 1)))
            for i, lv in enumerate(levels)}


def _overlay_xs(g: pd.DataFrame, x: str | None, numeric: bool):
    """The x values of a group of runs and the order to draw them in."""
    if numeric:
        xs = np.array([np.nan if v is None else v for v in g[f"p:{x}"]], dtype=float)
        return xs, np.argsort(xs, kind="stable")
    xs = np.array([str(_plot_x(v)) for v in g[f"p:{x}"]] if x else ["all runs"] * len(g),
                  dtype=object)
    return xs, np.arange(len(g))


def fig_overlay(ra: pd.DataFrame, rb: pd.DataFrame, pairs: pd.DataFrame, m: Matching,
                label_a: str, label_b: str):
    """One panel per key result against the first matched swept axis: A solid, B
    dashed, coloured by the swept design axis (:func:`colour_axis`), one line per level
    of the other match parameters (same colour), one marker per level of an axis swept
    in one study only. The legend names the colours and the two line styles."""
    x = _x_axis(pairs, m)
    caxis = colour_axis(pairs, m, x)
    others = [c for c in m.on if c != x]
    results = pair_results(pairs)
    nrows = math.ceil(len(results) / 2)
    fig, axs = plt.subplots(nrows, 2, figsize=(FULL_WIDTH_IN, 2.3 * nrows + 1.2),
                            squeeze=False)
    for ax in axs.flat[len(results):]:
        ax.set_visible(False)
    colour = _colours(pairs, caxis)
    markers = "osd^vP<>X*"
    numeric_x = x is not None and PARAMS[x].numeric
    for runs, idx, extra, ls, who in ((ra, "_ia", m.only_a, "-", "A"),
                                      (rb, "_ib", m.only_b, "--", "B")):
        sub = runs.loc[sorted(set(pairs[idx]))]
        groups: dict = {}
        for i, r in sub.iterrows():
            groups.setdefault((tuple(r[f"p:{c}"] for c in others),
                               tuple(r[f"p:{c}"] for c in extra)), []).append(i)
        extras = list(dict.fromkeys(ex for _, ex in groups))
        for (lv, ex), rows in groups.items():
            g = sub.loc[rows]
            xs, order = _overlay_xs(g, x, numeric_x)
            c = colour.get(lv[others.index(caxis)] if caxis else None, "black")
            for ax, (col, label, _) in zip(axs.flat, results, strict=False):
                y = g[col].to_numpy(dtype=float) if col in g else np.full(len(g), np.nan)
                ax.plot(xs[order], y[order], ls=ls, color=c,
                        marker=markers[extras.index(ex) % len(markers)],
                        lw=1.5 if who == "A" else 1.3, ms=4.5 if who == "A" else 4,
                        mfc="none" if who == "B" else None)
                ax.set_title(label, fontsize=9.5)
    for ax in axs[-1]:
        ax.set_xlabel(short_label(x) if x else "")
    handles = [plt.Line2D([], [], color="#444444", ls="-", label=f"A: {label_a}"),
               plt.Line2D([], [], color="#444444", ls="--", label=f"B: {label_b}")]
    if caxis is not None:
        handles += [plt.Line2D([], [], color=col, lw=2.5,
                               label=f"{short_label(caxis).split(' (')[0]} = {fmt_value(v)}")
                    for v, col in colour.items()]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4),
               fontsize=8.5, frameon=False)
    fig.suptitle("Key results of the matched runs" + (f" against {short_label(x)}" if x
                                                      else ""))
    return fig


# ---------------------------------------------------------------- the report

def _study_label(study: Study, store: Store, other: Study) -> str:
    return study.name if study.name != other.name else f"{study.name} in {store.root}"


def default_out(a: Study, b: Study) -> Path:
    na, nb = a.name, b.name
    if na == nb and a.source != b.source:
        na, nb = Path(a.source).stem, Path(b.source).stem
    return Path("reports") / f"compare_{na}_vs_{nb}"


def _unmatched(ra, rb, pairs) -> tuple[pd.DataFrame, pd.DataFrame]:
    ua = ra[~ra.index.isin(set(pairs._ia))] if len(pairs) else ra
    ub = rb[~rb.index.isin(set(pairs._ib))] if len(pairs) else rb
    return ua, ub


@dataclass
class _Compared:
    """Two studies' successful runs, matched: what the report shows."""

    a: Study
    b: Study
    store_a: Store
    store_b: Store
    m: Matching
    ra: pd.DataFrame                    # successful runs of A (p: columns of the match)
    rb: pd.DataFrame
    fa: pd.DataFrame                    # failed stored grid runs of A (p: columns)
    fb: pd.DataFrame
    pairs: pd.DataFrame                 # with the row indices _ia, _ib into ra, rb
    ua: pd.DataFrame                    # runs without a partner
    ub: pd.DataFrame
    label_a: str
    label_b: str
    on_text: str                        # the match parameters in words


def _compare(study_a: Study, study_b: Study, sa: Store, sb: Store) -> _Compared:
    """Read both studies' successful runs and pair them; raises :class:`ReportError`
    when no run of A matches one of B."""
    m = matching(study_a, study_b)
    cols = tuple(dict.fromkeys(m.on + m.only_a + m.only_b))
    ra, fa = _ok_runs(study_a, sa, cols)
    rb, fb = _ok_runs(study_b, sb, cols)
    pairs = _pairs(ra, rb, m)
    label_a, label_b = _study_label(study_a, sa, study_b), _study_label(study_b, sb, study_a)
    on_text = ", ".join(short_label(c) for c in m.on) or "nothing (neither study sweeps a "\
        "parameter set in both)"
    if pairs.empty:
        raise ReportError(
            f"no matching successful runs: {len(ra)} ok runs of {label_a} and {len(rb)} of "
            f"{label_b} agree on no value of the match parameters ({on_text})")
    ua, ub = _unmatched(ra, rb, pairs)
    return _Compared(study_a, study_b, sa, sb, m, ra, rb, fa, fb, pairs, ua, ub,
                     label_a, label_b, on_text)


def _summary_lines(c: _Compared) -> list[str]:
    """The two studies, what their runs are matched on and what else differs."""
    a, b, m = c.a, c.b, c.m
    lines = [
        f"A: `{a.source}` ({a.n_jobs} jobs; {len(c.ra)} ok, {len(c.fa)} failed in "
        f"the store `{c.store_a.root}`)" + (f": {a.description}" if a.description else ""),
        f"B: `{b.source}` ({b.n_jobs} jobs; {len(c.rb)} ok, {len(c.fb)} failed in "
        f"the store `{c.store_b.root}`)" + (f": {b.description}" if b.description else ""),
        f"Matched on: **{c.on_text}** (parameters swept in either study and set in both): "
        f"**{len(c.pairs)} matched pairs**; {len(c.ua)} ok runs of A and {len(c.ub)} of B "
        "without a partner.",
    ]
    if m.only_a or m.only_b:
        lines.append("Swept in one study only (not set in the other, so not matched on): "
                     + "; ".join([f"{short_label(n)} in A" for n in m.only_a]
                                 + [f"{short_label(n)} in B" for n in m.only_b]) + ".")
    if m.differs:
        lines.append("Differ between the studies: " + "; ".join(
            f"`{n}` {va} vs {vb}" for n, va, vb in m.differs) + ".")
    else:
        lines.append("No other parameter differs between the studies.")
    return lines


def feasibility_changes(c: _Compared) -> dict[str, list[str]]:
    """Matched points (same values of the match parameters) by how their feasibility
    changed from A to B: ``feasible_in_both``, ``became_feasible`` (failed in A, ok in
    B), ``became_infeasible`` (ok in A, failed in B), ``infeasible_in_both``; each a
    list of the points' labels (A's job labels, B's where A has none)."""
    def status(ok, failed):
        out = {}
        for frame, state in ((failed, False), (ok, True)):
            for _, r in frame.iterrows():
                k = _match_key(r, c.m.on)
                out[k] = (out.get(k, (False, r.label))[0] or state, r.label)
        return out

    sa, sb = status(c.ra, c.fa), status(c.rb, c.fb)
    names = {(True, True): "feasible_in_both", (False, True): "became_feasible",
             (True, False): "became_infeasible", (False, False): "infeasible_in_both"}
    out: dict[str, list[str]] = {n: [] for n in names.values()}
    for k in [k for k in sa if k in sb]:
        out[names[(sa[k][0], sb[k][0])]].append(sa[k][1])
    return out


def result_summary(pairs: pd.DataFrame) -> pd.DataFrame:
    """Per key result over the matched pairs: the median and the largest (by size)
    difference B − A, in the result's unit (percentage points for a percentage, which
    is never divided by itself), and the pair of the largest."""
    rows = []
    for col, label, dec in pair_results(pairs):
        d = pairs[f"{col}_diff"].astype(float)
        if d.notna().sum() == 0:
            continue
        i = d.abs().idxmax()
        unit = "pp" if col.endswith("_pct") else label[label.rfind("(") + 1:-1]
        rows.append(dict(quantity=col, label=label, unit=unit, median_diff=float(d.median()),
                         largest_diff=float(d[i]), largest_key_a=pairs.key_a[i],
                         largest_key_b=pairs.key_b[i], _dec=dec))
    return pd.DataFrame(rows)


def _summary_blocks(c: _Compared, result: CompareResult) -> list:
    """The summary first: feasibility changes, and the median and largest difference of
    each key result (tables/summary.csv)."""
    ch = feasibility_changes(c)

    def some(names):
        return "" if not names else ": " + "; ".join(names[:5]) + (
            f"; … {len(names) - 5} more" if len(names) > 5 else "")

    lines = [f"Feasible in both: {len(ch['feasible_in_both'])}; infeasible in both: "
             f"{len(ch['infeasible_in_both'])}.",
             f"Became feasible in B: {len(ch['became_feasible'])}{some(ch['became_feasible'])}.",
             f"Became infeasible in B: {len(ch['became_infeasible'])}"
             f"{some(ch['became_infeasible'])}."]
    summ = result_summary(c.pairs)
    summ.drop(columns="_dec").to_csv(result.out / TAB_DIR / "summary.csv", index=False)
    result.tables.append("summary")
    disp = pd.DataFrame({
        "result": summ.label,
        "median B − A": [f"{T.fmt(v, d)} {u}" for v, d, u in zip(summ.median_diff, summ._dec,
                                                                summ.unit, strict=True)],
        "largest B − A": [f"{T.fmt(v, d)} {u}" for v, d, u in zip(summ.largest_diff, summ._dec,
                                                                 summ.unit, strict=True)],
        "at (A key → B key)": [f"`{a}` → `{b}`" for a, b in zip(
            summ.largest_key_a, summ.largest_key_b, strict=True)],
    })
    return [Heading(2, "Summary"), Bullets(lines),
            Table(disp, f"Differences over the {len(c.pairs)} matched pairs (percentages "
                  "in percentage points)", {"CSV": f"{TAB_DIR}/summary.csv"})]


def _overlay_blocks(c: _Compared, result: CompareResult) -> list:
    """figures/overlay.png|pdf and its place in the report."""
    out = result.out
    with style():
        png, pdf = save(fig_overlay(c.ra, c.rb, c.pairs, c.m, c.label_a, c.label_b),
                        out / FIG_DIR, "overlay")
    result.figures.append("overlay")
    return [Heading(2, "Key results overlaid"),
            Figure("overlay", f"Key results of the matched runs of A ({c.label_a}, "
                   f"solid) and B ({c.label_b}, dashed).", f"{FIG_DIR}/{png}",
                   f"{FIG_DIR}/{pdf}")]


def _pairs_blocks(c: _Compared, result: CompareResult) -> list:
    """tables/pairs.csv (every key result of both runs of a pair) and the side-by-side
    table of the headline results."""
    wide = result.pairs.copy()
    for col in wide.columns:
        if wide[col].map(lambda v: isinstance(v, tuple)).any():
            wide[col] = wide[col].map(fmt_value)
    wide.to_csv(result.out / TAB_DIR / "pairs.csv", index=False)
    result.tables.append("pairs")
    return [Heading(2, "Matched runs side by side"),
            Table(_side_by_side(c.pairs, c.m), f"{len(c.pairs)} matched pairs: run keys "
                  "and headline results (every key result of A and B: pairs.csv)",
                  {"CSV": f"{TAB_DIR}/pairs.csv"})]


def _differences_blocks(c: _Compared, result: CompareResult) -> list:
    """tables/differences.csv|md|tex and their table."""
    caption = ("Key results of each matched pair: A, B, B − A and (B − A)/A (a percentage "
               "is differenced in points, B − A, and never divided by itself: —)")
    files, disp = _write_differences(differences_frame(c.pairs, c.m), c.m,
                                     result.out / TAB_DIR, caption)
    result.tables.append("differences")
    return [Heading(2, "Differences"), Table(disp, caption, files)]


def _unmatched_blocks(c: _Compared, result: CompareResult) -> list:
    """tables/unmatched.csv and its table, when some successful runs have no partner."""
    ua, ub = c.ua, c.ub
    if not (len(ua) or len(ub)):
        return []
    un = pd.concat([pd.DataFrame({"study": "A", "key": ua.key, "run": ua.label}),
                    pd.DataFrame({"study": "B", "key": ub.key, "run": ub.label})])
    un.to_csv(result.out / TAB_DIR / "unmatched.csv", index=False)
    result.tables.append("unmatched")
    return [Heading(2, "Unmatched runs"),
            Para(f"{len(ua)} successful runs of A and {len(ub)} of B have no "
                 f"partner with the same {c.on_text}."),
            Table(un.assign(key=[f"`{k}`" for k in un.key]), "Unmatched runs",
                  {"CSV": f"{TAB_DIR}/unmatched.csv"})]


def compare_studies(study_a: Study, study_b: Study, store_a: Store | str | Path = "data",
                    store_b: Store | str | Path = "data", out: Path | str | None = None,
                    ) -> CompareResult:
    """Write the comparison of ``study_a`` (in ``store_a``) and ``study_b`` (in
    ``store_b``) to ``out`` (default ``reports/compare_A_vs_B``).

    Raises :class:`~tradespace.store.StoreError` if a store directory is missing or not a
    directory, :class:`~tradespace.report.data.ReportError` if a study has no successful
    run, or no run of A matches one of B.
    """
    sa = store_a if isinstance(store_a, Store) else Store(store_a)
    sb = store_b if isinstance(store_b, Store) else Store(store_b)
    for st in (sa, sb):
        st.check_readable()
    c = _compare(study_a, study_b, sa, sb)
    out = Path(out) if out is not None else default_out(study_a, study_b)
    (out / FIG_DIR).mkdir(parents=True, exist_ok=True)
    (out / TAB_DIR).mkdir(parents=True, exist_ok=True)
    result = CompareResult(out, c.m, c.pairs.drop(columns=["_ia", "_ib"]), c.ua, c.ub)
    blocks = [Heading(1, f"Comparison: {c.label_a} (A) vs {c.label_b} (B)"),
              Bullets(_summary_lines(c)), *_summary_blocks(c, result),
              *_overlay_blocks(c, result),
              *_pairs_blocks(c, result), *_differences_blocks(c, result),
              *_unmatched_blocks(c, result), Heading(2, "Files"), Para(
                  "Tables in `tables/` (CSV at full precision, as stored), figures in "
                  "`figures/` (PNG, PDF). Regenerate with `tradespace compare "
                  f"{study_a.source} {study_b.source} --store-a {sa.root} --store-b "
                  f"{sb.root}` (reads the stores only).")]
    (out / "index.md").write_text(to_markdown(blocks), encoding="utf-8")
    (out / "index.html").write_text(
        to_html(blocks, out, f"Comparison: {c.label_a} vs {c.label_b}"), encoding="utf-8")
    return result


# ---------------------------------------------------------------- command

_A_ARG = typer.Argument(..., metavar="A.toml", help="First study file (A).", dir_okay=False)
_B_ARG = typer.Argument(..., metavar="B.toml", help="Second study file (B).", dir_okay=False)
_STORE_A = typer.Option(Path("data"), "--store-a", metavar="DIR",
                        help="Results store of A (A lives in DIR/NAME/).")
_STORE_B = typer.Option(Path("data"), "--store-b", metavar="DIR",
                        help="Results store of B (B lives in DIR/NAME/).")
_OUT = typer.Option(None, "--out", "-o", metavar="DIR",
                    help="Report directory, created if missing (default: "
                         "reports/compare_A_vs_B).")


def compare_cmd(study_a: Path = _A_ARG, study_b: Path = _B_ARG, store_a: Path = _STORE_A,
                store_b: Path = _STORE_B, out: Path | None = _OUT):
    """Compare two studies from their stores: matching runs side by side, differences
    (B − A and %), key results overlaid.

    Runs match when they agree on every parameter swept in either study and set in both.
    Writes OUT/index.md, OUT/index.html, OUT/figures/overlay.png|pdf and
    OUT/tables/differences.csv|md|tex, pairs.csv, unmatched.csv. Exits with 1 if no
    successful runs match, 2 on a bad study file or an OUT that is not a directory (a
    file, /dev/null), 3 on a store fault (missing, unreadable) or when OUT cannot be
    written (read-only, full).
    """
    from .cli_common import load_study_or_exit, out_dir_or_exit, report_errors

    studies = [load_study_or_exit(f) for f in (study_a, study_b)]
    out_dir = out_dir_or_exit(out if out is not None else default_out(*studies))
    with report_errors(out_dir):
        result = compare_studies(studies[0], studies[1], store_a, store_b, out_dir)
    typer.echo(f"wrote {result.out}/index.md and index.html: {len(result.pairs)} matched "
               f"pairs on {', '.join(result.matching.on) or 'no parameter'}, "
               f"{len(result.unmatched_a)} + {len(result.unmatched_b)} unmatched runs")
