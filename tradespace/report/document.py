"""A report as a list of blocks, rendered to Markdown (``index.md``) and to one
self-contained HTML file (``index.html``, figures embedded as base64 PNG).

Blocks carry display-ready text; the inline markup understood in text is a small
subset of Markdown: ``code``, **bold**, *italic* and [links](url), a link only to a
relative, ``http(s):`` or ``mailto:`` URL (:func:`safe_url`). Everything else in a text,
e.g. a study's description or a solver's message, reaches both outputs as the
characters it is made of: escaped for HTML (quotes included) and backslash-escaped for
Markdown, so neither carries markup, a script or a ``javascript:`` link from it.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd


@dataclass
class Heading:
    level: int
    text: str


@dataclass
class Para:
    text: str


@dataclass
class Bullets:
    items: list[str]


@dataclass
class Figure:
    """A figure saved as ``figures/NAME.png`` and ``figures/NAME.pdf``."""

    name: str
    caption: str
    png: str  # path relative to the report directory
    pdf: str


@dataclass
class Table:
    """A display table (strings) and the data files holding the full-precision values."""

    frame: pd.DataFrame
    caption: str = ""
    files: dict[str, str] = field(default_factory=dict)  # label → relative path


Block = Heading | Para | Bullets | Figure | Table

_CODE = re.compile(r"`([^`]+)`")
_LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")
#: URL schemes a link may use; a URL without a scheme (relative) is always allowed.
SAFE_SCHEMES = ("http", "https", "mailto")
_SCHEME = re.compile(r"([A-Za-z][A-Za-z0-9+.-]*):")


def safe_url(url: str) -> bool:
    """Whether a link may point at ``url``: relative or of a :data:`SAFE_SCHEMES` scheme
    (never ``javascript:``, ``data:``, ``vbscript:``, ...), and free of the characters
    that could end an attribute or that browsers drop before reading the scheme
    (quotes, angle brackets, backslash, backtick, control characters)."""
    if any(c in "\"'<>\\`" or ord(c) < 0x20 or ord(c) == 0x7F for c in url):
        return False
    m = _SCHEME.match(url)
    return m is None or m.group(1).lower() in SAFE_SCHEMES


# ---------------------------------------------------------------- Markdown

_MD_SPECIAL = re.compile(r"[\\`<>&\[\]!]")


def _md_escape(text: str) -> str:
    """``text`` with every character Markdown could read as markup or raw HTML
    backslash-escaped: a viewer shows exactly these characters."""
    return _MD_SPECIAL.sub(lambda m: "\\" + m.group(0), text)


def _md_code_and_text(text: str) -> str:
    """Code spans kept (their content is literal in Markdown), the rest escaped."""
    out, pos = [], 0
    for m in _CODE.finditer(text):
        out += [_md_escape(text[pos:m.start()]), m.group(0)]
        pos = m.end()
    return "".join(out) + _md_escape(text[pos:])


def md_inline(text: str) -> str:
    """Inline text as Markdown: its code spans, **bold**, *italic* and links to a
    :func:`safe_url`; any other link, raw HTML, entity or reference syntax is shown as
    the characters it is made of."""
    out, pos = [], 0
    for m in _LINK.finditer(text):
        label, url = m.groups()
        out.append(_md_code_and_text(text[pos:m.start()]))
        if safe_url(url):
            url_md = _md_escape(url).replace("(", "\\(").replace(")", "\\)")
            out.append(f"[{_md_code_and_text(label)}]({url_md})")
        else:
            out.append(_md_code_and_text(m.group(0)))
        pos = m.end()
    return "".join(out) + _md_code_and_text(text[pos:])


def _md_cell(v) -> str:
    return md_inline(str(v)).replace("|", "\\|").replace("\n", " ")


def markdown_table(frame: pd.DataFrame) -> str:
    cols = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(_md_cell(c) for c in cols) + " |",
             "|" + "|".join("---" for _ in cols) + "|"]
    for row in frame.itertuples(index=False):
        lines.append("| " + " | ".join(_md_cell(v) for v in row) + " |")
    return "\n".join(lines)


def _files_line(files: dict[str, str]) -> str:
    return ", ".join(f"[{label}]({path})" for label, path in files.items())


def to_markdown(blocks: list[Block]) -> str:
    out: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            out += ["#" * b.level + " " + md_inline(b.text), ""]
        elif isinstance(b, Para):
            out += [md_inline(b.text), ""]
        elif isinstance(b, Bullets):
            out += [f"- {md_inline(it)}" for it in b.items] + [""]
        elif isinstance(b, Figure):
            caption = md_inline(b.caption)
            out += [f"![{caption}]({b.png})", "",
                    f"*{caption}* ([PNG]({b.png}), [PDF]({b.pdf}))", ""]
        elif isinstance(b, Table):
            if b.caption:
                out += [f"*{md_inline(b.caption)}*"
                        + (f" ({_files_line(b.files)})" if b.files else ""), ""]
            elif b.files:
                out += [f"({_files_line(b.files)})", ""]
            out += [markdown_table(b.frame), ""]
    return "\n".join(out).rstrip() + "\n"


# ---------------------------------------------------------------- HTML

_CSS = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; max-width: 1100px;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { border-bottom: 2px solid #444; padding-bottom: .2em; }
h2 { border-bottom: 1px solid #bbb; padding-bottom: .15em; margin-top: 2em; }
figure { margin: 1.2em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption, .caption { font-style: italic; color: #444; margin: .3em 0; }
table { border-collapse: collapse; margin: .6em 0 1.2em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; text-align: right; }
th { background: #f0f0f0; }
td:first-child, th:first-child { text-align: left; }
code { background: #f4f4f4; padding: 0 .2em; }
nav.toc { background: #f7f7f7; border: 1px solid #ddd; padding: .4em 1.2em; margin: 1em 0; }
nav.toc .toc-title { font-weight: bold; margin: .2em 0; }
nav.toc ul { margin: .2em 0; padding-left: 1.3em; }
a.file { font-style: normal; }
"""


def _html_link(m: re.Match) -> str:
    """A link of escaped text as ``<a>``, or as its text when its URL is not safe."""
    label, url = m.groups()
    return f'<a href="{url}">{label}</a>' if safe_url(html.unescape(url)) else m.group(0)


def _inline(text: str) -> str:
    """Inline text as HTML: every character escaped (quotes included, so the result is
    safe in an attribute too), then the markup of the subset made into tags."""
    s = html.escape(text, quote=True)
    s = _CODE.sub(r"<code>\1</code>", s)
    s = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", s)
    s = re.sub(r"(?<![\w*])\*([^*\s][^*]*)\*(?![\w*])", r"<em>\1</em>", s)
    return _LINK.sub(_html_link, s)


def html_table(frame: pd.DataFrame) -> str:
    head = "".join(f"<th>{_inline(str(c))}</th>" for c in frame.columns)
    rows = []
    for row in frame.itertuples(index=False):
        rows.append("<tr>" + "".join(f"<td>{_inline(str(v))}</td>" for v in row) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"


def _slug(text: str) -> str:
    """An id from a heading's text: lower case, letters/digits kept, the rest as '-'."""
    plain = re.sub(r"[`*]|\[([^\]]*)\]\([^)]*\)", r"\1", text).lower()
    return re.sub(r"[^\w]+", "-", plain, flags=re.UNICODE).strip("-") or "section"


def heading_ids(blocks: list[Block]) -> dict[int, str]:
    """Unique ids of every h2/h3 heading: block index → id (a repeated slug gets -2, -3…)."""
    ids, seen = {}, {}
    for i, b in enumerate(blocks):
        if isinstance(b, Heading) and b.level in (2, 3):
            base = _slug(b.text)
            n = seen.get(base, 0) + 1
            seen[base] = n
            ids[i] = base if n == 1 else f"{base}-{n}"
    return ids


def _toc(blocks: list[Block], ids: dict[int, str]) -> str:
    """Nested list of links to every h2 and h3."""
    out, open_sub = ["<nav class='toc'><p class='toc-title'>Contents</p><ul>"], False
    for i, hid in ids.items():
        b = blocks[i]
        link = f"<a href='#{hid}'>{_inline(b.text)}</a>"
        if b.level == 2:
            out.append("</ul></li>" if open_sub else "</li>" if len(out) > 1 else "")
            out.append(f"<li>{link}")
            open_sub = False
        else:
            if not open_sub:
                out.append("<ul>")
                open_sub = True
            out.append(f"<li>{link}</li>")
    if len(out) > 1:
        out.append("</ul></li>" if open_sub else "</li>")
    out.append("</ul></nav>")
    return "".join(out)


def _file_links(files: dict[str, str]) -> str:
    return ", ".join(f"<a class='file' href='{html.escape(path, quote=True)}'>"
                     f"{html.escape(label)}</a>" for label, path in files.items())


def to_html(blocks: list[Block], root: Path, title: str) -> str:
    """HTML with every PNG read from ``root`` and embedded (base64), a table of contents
    (every h2/h3, with ids) after the title, and the same file links as
    :func:`to_markdown`: each figure's PNG and PDF, each table's data files."""
    ids = heading_ids(blocks)
    out = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
           f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
           f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    toc_done = not ids
    for i, b in enumerate(blocks):
        if isinstance(b, Heading):
            if not toc_done and b.level > 1:
                out.append(_toc(blocks, ids))
                toc_done = True
            hid = f" id='{ids[i]}'" if i in ids else ""
            out.append(f"<h{b.level}{hid}>{_inline(b.text)}</h{b.level}>")
        elif isinstance(b, Para):
            out.append(f"<p>{_inline(b.text)}</p>")
        elif isinstance(b, Bullets):
            out.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, Figure):
            data = base64.b64encode((root / b.png).read_bytes()).decode("ascii")
            out.append(f"<figure><img alt='{html.escape(b.caption, quote=True)}' "
                       f"src='data:image/png;base64,{data}'>"
                       f"<figcaption>{_inline(b.caption)} "
                       f"({_file_links({'PNG': b.png, 'PDF': b.pdf})})</figcaption></figure>")
        elif isinstance(b, Table):
            links = f" ({_file_links(b.files)})" if b.files else ""
            if b.caption:
                out.append(f"<p class='caption'>{_inline(b.caption.strip())}{links}</p>")
            elif links:
                out.append(f"<p class='caption'>{links.strip()}</p>")
            out.append(html_table(b.frame))
    if not toc_done:
        out.append(_toc(blocks, ids))
    out.append("</body></html>")
    return "\n".join(out)
