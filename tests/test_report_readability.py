"""Report figures readable where they are shown, and ``index.html`` navigable.

Every figure the report builder saves (captured at ``savefig`` time from a small
closed-form study) is checked as it will be seen: a PNG of width W inches at the saved
dpi is shown at min(W·dpi, 880) CSS px on GitHub (README, index.md), i.e. scaled by
s = min(W·dpi, 880) / (96·W) against its design size, so each visible text of f pt is
seen at f·s pt and must be at least 8 pt. Legends lie inside the figure, do not overlap
each other and cover no data point of their axes and no other text. Then ``index.html`` in a real
headless Chromium: no console errors, a table of contents whose every link targets an
existing id, and every figure/table file link points at an existing file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote, urlparse

import matplotlib
import matplotlib.figure
import matplotlib.legend
import matplotlib.text
import numpy as np
import pandas as pd
import pytest
from browser import launch_chromium, require_browser

from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.report import build_report
from tradespace.store import Store
from tradespace.study import loads_study

#: GitHub's width for README / index.md images (CSS px), and the smallest text allowed.
PAGE_PX = 880
MIN_PT = 8.0

STUDY = """
name = "readable_trade"
description = "A small design trade around the Table 2 vehicle, for the readability tests"
[vehicle]
mass_kg = 1250.0
nose_radius_m = 0.5
[mission]
mode = "max_ld"
[solver]
n_intervals = 20
[grid]
delta_i_target_deg = [5.0, 10.0, 15.0]
arm_length_m = [3.5, 4.52]
n_arms = [6, 8]
"""


@dataclass
class Saved:
    """What one saved figure looks like: its size, dpi, texts and legend boxes."""

    name: str
    width_in: float
    dpi: float
    texts: list[tuple[float, str, object]]   # (font size pt, text, window extent)
    legends: list[object]                    # window extents (display px)
    fig_box: object
    legend_hits: list[str]                   # legends covering data points or other text


def _legend_hits(fig, renderer) -> list[str]:
    """Data points (line vertices, scatter offsets) of an axes inside its own legend."""
    hits = []
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None or not leg.get_visible():
            continue
        box = leg.get_window_extent(renderer)
        pts = []
        for line in ax.get_lines():
            if line.get_visible() and len(line.get_xydata()):
                xy = line.get_xydata()
                pts.append(line.get_transform().transform(xy[np.isfinite(xy).all(axis=1)]))
        for coll in ax.collections:
            off = coll.get_offsets()
            if coll.get_visible() and len(off):
                off = np.asarray(off, dtype=float)
                pts.append(coll.get_offset_transform().transform(
                    off[np.isfinite(off).all(axis=1)]))
        if not pts:
            continue
        p = np.concatenate(pts)
        inside = ((p[:, 0] > box.x0) & (p[:, 0] < box.x1) & (p[:, 1] > box.y0)
                  & (p[:, 1] < box.y1))
        if inside.any():
            hits.append(f"legend of axes {ax.get_title()!r} covers {int(inside.sum())} "
                        "data points")
    return hits


def _undrawn_tick_labels(fig) -> set[int]:
    """Tick labels matplotlib keeps but does not draw (ticks outside the view limits)."""
    out = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            tol = 1e-9 * max(abs(lo), abs(hi), 1.0)
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                if not lo - tol <= tick.get_loc() <= hi + tol:
                    out.update({id(tick.label1), id(tick.label2)})
    return out


def _capture(fig, fname, kwargs) -> Saved:
    fig.draw_without_rendering()  # the layout as drawn at the figure's dpi
    renderer = fig.canvas.get_renderer()
    undrawn = _undrawn_tick_labels(fig)
    texts = [(t.get_fontsize(), t.get_text(), t.get_window_extent(renderer))
             for t in fig.findobj(matplotlib.text.Text)
             if t.get_visible() and t.get_text().strip() and id(t) not in undrawn]
    legs = [leg for leg in fig.findobj(matplotlib.legend.Legend) if leg.get_visible()]
    legends = [leg.get_window_extent(renderer) for leg in legs]
    hits = _legend_hits(fig, renderer)
    own = {id(t) for leg in legs for t in [*leg.get_texts(), leg.get_title()]}
    for box in legends:  # a legend box covers no other text
        for t in fig.findobj(matplotlib.text.Text):
            if (id(t) not in own and id(t) not in undrawn and t.get_visible()
                    and t.get_text().strip()
                    and _overlap(box, t.get_window_extent(renderer).padded(-1.0))):
                hits.append(f"a legend covers the text {t.get_text()[:30]!r}")
    dpi = kwargs.get("dpi") or matplotlib.rcParams["savefig.dpi"]
    if dpi == "figure":
        dpi = fig.dpi
    return Saved(Path(str(fname)).stem, fig.get_figwidth(), float(dpi), texts, legends,
                 fig.bbox, hits)


def _sensitivity_rows(study_name: str) -> pd.DataFrame:
    rows = []
    for v, scale in (("baseline", 1.0), ("no_nose", 0.8), ("cp_max_1.839", 0.9),
                     ("n_intervals_100", 1.01)):
        for di in (5.0, 10.0, 15.0):
            rows.append({"variant": v, "description": v, "delta_i_target_deg": di,
                         "dv_total_mps": 500 * di * scale, "dv_deorbit_mps": 250 * di,
                         "dv_recirc_mps": 250 * di * scale,
                         "savings_parking_pct": 20 / scale, "peak_dynamic_pressure_kpa": di * scale,
                         "peak_load_factor_g": 0.1 * di, "peak_heat_rate_w_cm2": 9 * di,
                         "heat_load_kj_cm2": 20.0, "duration_s": 800.0, "study": study_name,
                         "created_at": "2025-01-01T00:00:00+00:00"})
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """The report of a 12-job closed-form trade; every figure captured as it is saved."""
    root = tmp_path_factory.mktemp("readable")
    study = loads_study(STUDY)
    store = Store(root / "store")
    run_study(study, store, executor="serial", solver=closed_form_solve)
    out = root / "out"
    out.mkdir()
    _sensitivity_rows(study.name).to_csv(out / "sensitivity.csv", index=False)
    saved: dict[str, Saved] = {}
    original = matplotlib.figure.Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        result = original(self, fname, *args, **kwargs)
        if str(fname).endswith(".png"):
            saved[Path(str(fname)).stem] = _capture(self, fname, kwargs)
        return result

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(matplotlib.figure.Figure, "savefig", savefig)
        result = build_report(study, store, out)
        if "sensitivity" not in saved:  # the paper sections are not in this report
            from tradespace.report import figures as F
            from tradespace.report.style import save, style

            with style():
                save(F.fig_sensitivity(_sensitivity_rows(study.name)), root / "extra",
                     "sensitivity")
    return {"out": out, "saved": saved, "result": result}


def test_every_report_figure_was_captured(report):
    """Every figure the builder wrote is checked below (whatever sections the study
    gets), plus the sensitivity figure of the paper comparison."""
    saved = report["saved"]
    assert set(report["result"].figures) <= set(saved)
    assert len(report["result"].figures) >= 4 and "sensitivity" in saved
    assert any(n.startswith("pareto") for n in saved)


def _shown_pt(s: Saved, size: float) -> float:
    scale = min(s.width_in * s.dpi, PAGE_PX) / (s.width_in * 96.0)
    return size * scale


def test_no_text_under_8pt_at_the_page_width(report):
    small = []
    for s in report["saved"].values():
        size, text, _ = min(s.texts, key=lambda t: t[0])
        shown = _shown_pt(s, size)
        if shown < MIN_PT - 1e-9:
            n = sum(_shown_pt(s, f) < MIN_PT - 1e-9 for f, _, _ in s.texts)
            small.append(f"{s.name}: {n} texts under {MIN_PT:g} pt, smallest {text[:40]!r} "
                         f"{size:g} pt at W = {s.width_in:g} in, shown at {shown:.2f} pt")
    assert not small, "\n".join(small)


def _inside(inner, outer, tol: float = 1.0) -> bool:
    return (inner.x0 >= outer.x0 - tol and inner.y0 >= outer.y0 - tol
            and inner.x1 <= outer.x1 + tol and inner.y1 <= outer.y1 + tol)


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_legends_inside_the_figure_and_apart(report):
    bad = []
    for s in report["saved"].values():
        for i, box in enumerate(s.legends):
            if not _inside(box, s.fig_box):
                bad.append(f"{s.name}: legend {i} {box.bounds} outside the figure "
                           f"{s.fig_box.bounds}")
            for j in range(i):
                if _overlap(box, s.legends[j]):
                    bad.append(f"{s.name}: legends {j} and {i} overlap")
        bad += [f"{s.name}: {h}" for h in s.legend_hits]
    assert not bad, "\n".join(bad)


def test_all_text_inside_the_figure(report):
    bad = [f"{s.name}: {text[:50]!r} {tuple(round(float(x)) for x in box.bounds)} outside "
           f"{tuple(round(float(x)) for x in s.fig_box.bounds)}"
           for s in report["saved"].values() for _, text, box in s.texts
           if not _inside(box, s.fig_box)]
    assert not bad, "\n".join(bad)


# ---------------------------------------------------------------- index.html in Chromium

@pytest.fixture(scope="module")
def browser():
    require_browser()
    with launch_chromium() as b:
        yield b


def test_index_html_navigable_in_chromium(report, browser):
    out = report["out"]
    page = browser.new_page(viewport={"width": 1280, "height": 1000})
    errors = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto((out / "index.html").as_uri())
    page.wait_for_load_state("load")
    info = page.evaluate("""() => {
        const ids = new Set([...document.querySelectorAll('[id]')].map(e => e.id));
        const heads = [...document.querySelectorAll('h2, h3')].map(h => h.id);
        const toc = [...document.querySelectorAll('nav.toc a')].map(a => a.getAttribute('href'));
        const files = [...document.querySelectorAll('a.file')].map(a => a.getAttribute('href'));
        const links = [...document.querySelectorAll('a[href]')].map(a => a.getAttribute('href'))
            .filter(h => !h.startsWith('#') && !/^[a-z]+:/i.test(h));
        const inner = [...document.querySelectorAll('a[href^="#"]')].map(
            a => a.getAttribute('href'));
        const imgs = [...document.querySelectorAll('figure img')].map(
            i => i.complete && i.naturalWidth > 0);
        return {ids: [...ids], heads, toc, files, links, inner, imgs};
    }""")
    page.close()
    assert not errors, errors
    ids = set(info["ids"])
    # every h2/h3 has an id and is in the table of contents; every TOC link resolves
    assert info["heads"] and all(info["heads"]), info["heads"]
    assert [h[1:] for h in info["toc"]] == info["heads"]
    assert all(h.startswith("#") and h[1:] in ids for h in info["toc"])
    # each figure links its PNG and PDF, each written table its CSV, Markdown and LaTeX;
    # every relative link (those and the data files named in the text) exists
    files = info["files"]
    for name in report["result"].figures:
        assert f"figures/{name}.png" in files and f"figures/{name}.pdf" in files, name
    for name in report["result"].tables:
        for ext in ("csv", "md", "tex"):
            assert f"tables/{name}.{ext}" in files, (name, ext)
    assert all(h[1:] in ids for h in info["inner"])
    missing = [f for f in info["links"] if not (out / unquote(urlparse(f).path)).is_file()]
    assert not missing, missing
    assert info["imgs"] and all(info["imgs"])


def test_index_md_and_html_link_the_same_files(report):
    """index.html links every file index.md links (figures, tables, data files)."""
    import re

    out = report["out"]
    md = (out / "index.md").read_text(encoding="utf-8")
    html = (out / "index.html").read_text(encoding="utf-8")
    md_links = {u for u in re.findall(r"\]\(([^)\s]+)\)", md) if not u.startswith("#")}
    html_links = set(re.findall(r"href=['\"]([^'\"#][^'\"]*)['\"]", html))
    assert md_links and md_links <= html_links, md_links - html_links


def test_no_two_texts_collide(report):
    """Tick labels, axis labels, titles, annotations and legend entries do not overlap
    (boxes shrunk by 1 px: touching is allowed)."""
    bad = []
    for s in report["saved"].values():
        boxes = [(text, box.padded(-1.0)) for _, text, box in s.texts]
        for i, (ta, a) in enumerate(boxes):
            for tb, b in boxes[:i]:
                if _overlap(a, b):
                    bad.append(f"{s.name}: {ta[:30]!r} overlaps {tb[:30]!r}")
    assert not bad, "\n".join(bad)
