"""One plotting style for every report figure: fonts, grid, colours, and saving as
PNG (for the index and the README) and PDF (for papers)."""

from __future__ import annotations

import contextlib
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

#: Okabe–Ito colour-blind-safe palette, used in this order for the Δi cases.
CASE_COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
               "#F0E442")
#: Fixed roles in the ΔV figures.
COLORS = {
    "total": "#000000",
    "deorbit": "#0072B2",
    "recirc": "#E69F00",
    "mission": "#CC79A7",
    "pc_interface": "#D55E00",
    "pc_parking": "#8B0000",
    "paper": "#000000",
}
PAPER_MARKER = dict(marker="*", s=130, facecolor="#FFD700", edgecolor="black", linewidth=0.8,
                    zorder=6)

#: Widest figure [in] whose 8 pt text is still >= 8 pt where it is shown: GitHub renders
#: README/index.md images about 880 CSS px wide (``index.html`` at most 1100 px,
#: :mod:`tradespace.report.document`) and a figure W inches wide is designed for 96·W px,
#: so 880 / (96 · 8.8) = 1.04; use it for full-width figures.
FULL_WIDTH_IN = 8.8

RC = {
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 8.5,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.6,
    "lines.markersize": 4,
    "legend.framealpha": 0.9,
    "legend.edgecolor": "#cccccc",
    "pdf.fonttype": 42,
    "figure.constrained_layout.use": True,
}


def case_color(i: int) -> str:
    return CASE_COLORS[i % len(CASE_COLORS)]


@contextlib.contextmanager
def style():
    with plt.rc_context(RC):
        yield


def fit_suptitle(fig) -> None:
    """Wrap the figure's title onto more lines when it is wider than the figure."""
    title = getattr(fig, "_suptitle", None)
    if title is None or not title.get_text().strip():
        return
    width = title.get_window_extent(fig.canvas.get_renderer()).width
    room = 0.96 * fig.bbox.width
    if width > room:
        text = " ".join(title.get_text().split())
        title.set_text(textwrap.fill(text, max(20, int(len(text) * room / width))))


def save(fig, directory: Path, name: str) -> tuple[str, str]:
    """Save ``fig`` as ``directory/NAME.png`` and ``.pdf``; close it; return the names.
    A title wider than the figure is wrapped first."""
    fit_suptitle(fig)
    directory.mkdir(parents=True, exist_ok=True)
    png, pdf = directory / f"{name}.png", directory / f"{name}.pdf"
    fig.savefig(png, metadata={"Software": None})
    fig.savefig(pdf, metadata={"Creator": None, "Producer": None, "CreationDate": None})
    plt.close(fig)
    return png.name, pdf.name
