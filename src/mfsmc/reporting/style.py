"""One figure style for every figure mfsmc draws: reproduction, studies, sweeps.

- a title that names the case and the quantity; axis labels with the symbol in
  mathtext and the unit where there is one;
- the Okabe–Ito colours (safe for colour-blind readers), the reference dashed
  against the response;
- legends outside the data;
- the settling time marked where the metrics start;
- PNG by default, SVG or PDF on request.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib as mpl
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

# Okabe & Ito (2008): distinguishable with every common colour-vision deficiency.
BLUE, ORANGE, GREEN, VERMILION, PURPLE, SKY, YELLOW, BLACK = (
    "#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442", "#000000",
)  # fmt: skip
PALETTE = (BLUE, ORANGE, GREEN, VERMILION, PURPLE, SKY, BLACK)
GREY = "0.45"

FORMATS = ("png", "svg", "pdf")

RC = {
    "axes.prop_cycle": mpl.cycler(color=PALETTE),
    "axes.grid": True,
    "grid.linewidth": 0.3,
    "grid.alpha": 0.6,
    "axes.titlesize": 10.5,
    "axes.labelsize": 9.5,
    "xtick.labelsize": 8.5,
    "ytick.labelsize": 8.5,
    "legend.fontsize": 8.5,
    "legend.frameon": False,
    "agg.path.chunksize": 10_000,
    "svg.fonttype": "none",
}

SETTLE_LABEL = "settle"


def new_figure(rows: int = 1, height: float = 4.2, width: float = 6.6, **grid: Any) -> tuple[Figure, list[Any]]:
    """A figure with ``rows`` axes stacked (sharing nothing), in the package's style."""
    with mpl.rc_context(RC):
        fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
        FigureCanvasAgg(fig)
        axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)] if not grid else list(fig.subplots(**grid).flat)
    for ax in axes:
        ax.grid(True, linewidth=0.3, alpha=0.6)
        ax.set_prop_cycle(color=PALETTE)
    return fig, axes


def legend_outside(ax: Any, **kw: Any) -> None:
    """The legend to the right of the axes, off the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False, **kw)


def mark_settle(ax: Any, settle: float) -> None:
    """A dotted vertical line where the steady-state metrics start, labelled."""
    ax.axvline(settle, color=GREY, linestyle=":", linewidth=0.9, label=SETTLE_LABEL)


def save(fig: Figure, path: str | Path, fmt: str = "png") -> Path:
    """Write ``fig`` as ``fmt`` (png, svg or pdf) to ``path``."""
    if fmt not in FORMATS:
        raise ValueError(f"figure format must be one of {FORMATS}, got {fmt!r}")
    path = Path(path)
    with mpl.rc_context(RC):
        fig.savefig(path, format=fmt)
    return path
