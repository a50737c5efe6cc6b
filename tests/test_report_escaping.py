"""Text from a study file or a solver reaches the report pages as text, never as markup,
seen as a person sees them in a real headless Chromium: a study ``description`` and
failed runs' ``message`` made of HTML and link payloads run no script in ``index.html``,
``explorer.html``, the compare page or ``index.md`` rendered by a Markdown viewer; no
live ``javascript:`` link is made; the explorer still starts and shows every run; and
each payload is still there to read, as the characters it is made of."""

from __future__ import annotations

import json
import math

import pytest
from browser import launch_chromium, require_browser

from tradespace.pipeline.run import run_study
from tradespace.pipeline.standin import closed_form_solve
from tradespace.report import build_report
from tradespace.report.compare import compare_studies
from tradespace.store.schema import RESULT_FIELDS
from tradespace.study import load_study

pytestmark = pytest.mark.end_to_end

#: Payloads, each the text of a description part and of one failed run's message.
PAYLOADS = {
    # a link URL that closes its href and adds an autofocused onfocus handler
    "attribute": "[x](a\"/tabindex=\"1\"/autofocus/onfocus=\"document.title='XSS')",
    # a link that runs script when followed
    "javascript": "[x](javascript:alert(1))",
    "data": "[x](data:text/html,<script>alert(1)</script>)",
    # a comment opener that swallows the closing tag of a <script> block
    "comment": "<!--<script>",
    "script": "<script>document.title='XSS'</script>",
    "img": "<img src=x onerror=\"document.title='XSS'\">",
}
#: Δi of the ok runs; the failed runs are at 10°, 20°, … one per payload.
OK_DI = (4.0, 6.0)
#: The solver status of the ok runs (a plugin solver's words: markup and an entity).
OK_STATUS = "Solve_Succeeded <b>x</b> &amp; <i>y</i>"
FAILED_DI = {10.0 * (i + 1): name for i, name in enumerate(PAYLOADS)}
DESCRIPTION = " ".join(PAYLOADS.values())
NAME = "escaping"
BAD_PROTOCOLS = ("javascript:", "data:", "vbscript:")


def payload_solve(params, warm=None, *, cache=None):
    """The stand-in solver, failing the job at each Δi of :data:`FAILED_DI` with that
    payload as its message; the others succeed with :data:`OK_STATUS`."""
    out = closed_form_solve(params, warm, cache=cache)
    out.run["solver_status"] = OK_STATUS
    name = FAILED_DI.get(params["delta_i_target_deg"])
    if name is not None:
        out.run.update({k: math.nan for k in RESULT_FIELDS if k in out.run})
        out.run.update(status="failed", solver_status="Infeasible_Problem_Detected",
                       message=PAYLOADS[name])
        out.trajectory = None
    return out


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    """One study with every payload in its description and its failure messages, its
    report and its comparison with itself."""
    root = tmp_path_factory.mktemp("escaping")
    f = root / "escaping.toml"
    grid = ", ".join(f"{v:g}" for v in (*OK_DI, *FAILED_DI))
    # a TOML basic string: JSON's escapes of these characters are TOML's
    f.write_text(f"name = \"{NAME}\"\ndescription = {json.dumps(DESCRIPTION)}\n"
                 f"[solver]\nn_intervals = 10\n[grid]\ndelta_i_target_deg = [{grid}]\n",
                 encoding="utf-8")
    study = load_study(f)
    run_study(study, root / "store", executor="serial", solver=payload_solve)
    build_report(study, root / "store", root / "report")
    compare_studies(study, study, root / "store", root / "store", root / "compare")
    return root


@pytest.fixture(scope="module")
def browser():
    require_browser()
    with launch_chromium() as b:
        yield b


class Visit:
    """A page opened in its own tab, with every dialog it opened recorded."""

    def __init__(self, browser, path):
        self.page = browser.new_page(viewport={"width": 1400, "height": 1600})
        self.dialogs = []
        self.errors = []
        self.page.on("dialog", lambda d: (self.dialogs.append(d.message), d.dismiss()))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(path.as_uri())
        self.page.wait_for_load_state("load")
        self.settled()

    def settled(self):
        """Wait two animation frames: autofocus (and its focus handlers) has run."""
        self.page.evaluate("new Promise(r => requestAnimationFrame("
                           "() => requestAnimationFrame(r)))")

    def bad_links(self) -> list[str]:
        """Links that would run script or load a made-up document when followed."""
        return self.page.evaluate(
            "p => [...document.links].map(a => a.protocol).filter(x => p.includes(x))",
            list(BAD_PROTOCOLS))

    def cell_texts(self) -> list[str]:
        return self.page.eval_on_selector_all("td", "tds => tds.map(t => t.innerText)")

    def close(self):
        self.page.close()


@pytest.fixture
def visit(browser):
    opened = []

    def open_(path):
        v = Visit(browser, path)
        opened.append(v)
        return v

    yield open_
    for v in opened:
        v.close()


def assert_no_script_ran(v: Visit, title: str):
    """The page kept its title, opened no dialog and holds no link that runs script."""
    assert v.page.title() == title
    assert v.dialogs == []
    assert v.bad_links() == []


# ---------------------------------------------------------------- index.html

def test_index_html_shows_the_description_as_text(reports, visit):
    v = visit(reports / "report" / "index.html")
    assert_no_script_ran(v, f"Report: {NAME}")
    assert v.page.locator("h1 + p").inner_text() == DESCRIPTION


def test_index_html_shows_failure_messages_as_text(reports, visit):
    v = visit(reports / "report" / "index.html")
    assert_no_script_ran(v, f"Report: {NAME}")
    cells = v.cell_texts()
    for name, text in PAYLOADS.items():
        assert text in cells, name


# ---------------------------------------------------------------- explorer.html

def test_explorer_starts_and_shows_the_payloads_as_text(reports, visit):
    v = visit(reports / "report" / "explorer.html")
    v.page.wait_for_function("window.tradespaceExplorer && tradespaceExplorer.state.ready",
                             timeout=20_000)
    assert_no_script_ran(v, f"Explorer: {NAME}")
    n_runs = len(OK_DI) + len(FAILED_DI)
    assert v.page.locator("#runs tbody tr").count() == n_runs
    assert v.page.locator("#runs tbody tr.failed").count() == len(FAILED_DI)
    assert v.page.inner_text("#subtitle").startswith(DESCRIPTION)
    cells = v.cell_texts()
    for name, text in PAYLOADS.items():
        assert text in cells, name
    assert v.errors == []


def test_explorer_hover_label_shows_the_solver_status_as_text(reports, visit):
    """The scatter's hover label of an ok run (Plotly reads <b>, <i>, &amp; in it)."""
    v = visit(reports / "report" / "explorer.html")
    v.page.wait_for_function("window.tradespaceExplorer && tradespaceExplorer.state.ready",
                             timeout=20_000)
    x, y = v.page.evaluate("""() => {
        const g = document.getElementById('scatter'), L = g._fullLayout;
        const t = g.data.find(d => d.x.length), r = g.getBoundingClientRect();
        return [r.left + L._size.l + L.xaxis.l2p(t.x[0]),
                r.top + L._size.t + L.yaxis.l2p(t.y[0])]; }""")
    v.page.mouse.move(x - 4, y - 4)
    v.page.mouse.move(x, y, steps=4)
    label = v.page.locator("#scatter .hoverlayer .hovertext")
    label.wait_for()
    assert f"solver_status = {OK_STATUS}" in label.text_content()


# ---------------------------------------------------------------- compare

def test_compare_page_shows_the_description_as_text(reports, visit):
    v = visit(reports / "compare" / "index.html")
    assert_no_script_ran(v, f"Comparison: {NAME} in {reports / 'store'} vs "
                            f"{NAME} in {reports / 'store'}")
    items = v.page.eval_on_selector_all("li", "ls => ls.map(l => l.innerText)")
    assert any(it.endswith(f": {DESCRIPTION}") for it in items), items


# ---------------------------------------------------------------- index.md

def _render_markdown(md_path, out_path):
    """``md_path`` as a Markdown viewer shows it: CommonMark with raw HTML rendered and
    links not filtered (as many viewers do), in a page of its own."""
    markdown_it = pytest.importorskip("markdown_it")
    md = markdown_it.MarkdownIt("commonmark", {"html": True}).enable("table")
    md.validateLink = lambda url: True
    body = md.render(md_path.read_text(encoding="utf-8"))
    out_path.write_text("<!DOCTYPE html><html><head><meta charset='utf-8'>"
                        f"<title>viewer</title></head><body>{body}</body></html>",
                        encoding="utf-8")
    return out_path


@pytest.mark.parametrize("page", ["report", "compare"])
def test_index_md_carries_no_markup_from_the_text(reports, visit, tmp_path, page):
    v = visit(_render_markdown(reports / page / "index.md", tmp_path / "viewer.html"))
    assert_no_script_ran(v, "viewer")
    text = v.page.inner_text("body")
    assert DESCRIPTION in text
    if page == "report":
        cells = v.cell_texts()
        for name, payload in PAYLOADS.items():
            assert payload in cells, name
