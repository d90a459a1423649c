"""The thesis's figure set for one run (appendix 8), drawn with Matplotlib's object API."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mfsmc.reporting.decimate import minmax_decimate
from mfsmc.simulation.result import SimulationResult

DERIVATIVE_NAMES = ("Position", "Velocity", "Acceleration")
LABELS = ("x", "xdot", "xdotdot")
BUCKETS = 1200  # about twice the axes' width in pixels


@dataclass(frozen=True)
class FigureSpec:
    """One figure: its file stem and title (as the thesis's appendix names it)."""

    name: str
    title: str


def figure_set(result: SimulationResult) -> list[FigureSpec]:
    """The SPEC §3 figure set for a run: tracking errors and comparisons per derivative,
    control effort, sliding condition (sign) or boundary layer (layers), and the phase planes."""
    specs: list[FigureSpec] = []
    for j in range(min(result.order + 1, 3)):
        name = DERIVATIVE_NAMES[j]
        specs += [
            FigureSpec(f"{name.lower()}_error", f"{name} Tracking Error"),
            FigureSpec(f"{name.lower()}_comparison", f"{name} Comparison"),
        ]
    specs.append(FigureSpec("control_effort", "Control Effort"))
    if result.switching == "sign":
        specs.append(FigureSpec("sliding_condition", "Sliding Condition"))
    else:
        specs.append(FigureSpec("boundary_layer", "Boundary Layer"))
    specs += [
        FigureSpec("phase_plane_sliding", "Phase Plane for the Sliding System"),
        FigureSpec("phase_plane_system", "Phase Plane for the System"),
    ]
    return specs


def _series(ax, t: np.ndarray, y: np.ndarray, **kw) -> None:  # type: ignore[no-untyped-def]
    td, yd = minmax_decimate(t, y, BUCKETS)
    ax.plot(td, yd, linewidth=0.7, **kw)


def draw(result: SimulationResult, spec: FigureSpec, case_id: str) -> Figure:
    """Draw one figure of the set."""
    fig = Figure(figsize=(6.4, 4.2), dpi=100)
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.12, top=0.91)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    t, e = result.t, result.error
    name = spec.name
    if name.endswith("_error"):
        j = DERIVATIVE_NAMES.index(spec.title.split()[0])
        _series(ax, t, e[:, j], color="C0")
        ax.set_ylabel(f"{LABELS[j]}-{LABELS[j]}_d")
    elif name.endswith("_comparison"):
        j = DERIVATIVE_NAMES.index(spec.title.split()[0])
        _series(ax, t, result.x[:, j], color="C0", label=LABELS[j])
        _series(ax, t, result.x_d[:, j], color="C1", linestyle="--", label=f"{LABELS[j]}_d")
        ax.set_ylabel(f"{LABELS[j]} and {LABELS[j]}_d")
        ax.legend(loc="upper right")
    elif name == "control_effort":
        _series(ax, t, result.u, color="C0")
        ax.set_ylabel("u")
    elif name == "sliding_condition":
        _series(ax, t, -result.eta * np.abs(result.s), color="C1", label="-eta*abs(s)")
        _series(ax, t, result.s * result.sdot, color="C0", label="s*sdot")
        ax.set_ylabel("ssdot, sc")
        ax.legend(loc="upper right")
    elif name == "boundary_layer":
        _series(ax, t, np.abs(result.phi), color="C2", label="phi")
        _series(ax, t, result.s, color="C0", label="s")
        _series(ax, t, -np.abs(result.phi), color="C3", label="-phi")
        ax.set_ylabel("Response")
        ax.legend(loc="upper right")
    elif name == "phase_plane_sliding":
        if result.switching == "sign":
            # One pixel per sample: the chattering (s, ṡ) cloud renders fast, and exactly where it is.
            ax.plot(result.s, result.sdot, ",", color="C0")
        else:
            ax.plot(result.s, result.sdot, linewidth=0.6, color="C0")
        ax.plot(result.s[:1], result.sdot[:1], "o", color="C1", markersize=4, label="start")
        ax.legend(loc="upper right")
        ax.set_xlabel("s")
        ax.set_ylabel("sdot")
    elif name == "phase_plane_system":
        ax.plot(result.x[:, 0], result.x[:, 1], linewidth=0.6, color="C0")
        ax.set_xlabel("x")
        ax.set_ylabel("xdot")
    else:  # pragma: no cover - figure_set names only the above
        raise ValueError(f"unknown figure {name!r}")
    if not name.startswith("phase_plane"):
        ax.set_xlabel("Time (s)")
    ax.set_title(spec.title)
    ax.grid(True, linewidth=0.3, alpha=0.6)
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    fig.text(0.01, 0.99, case_id, fontsize=7, color="0.4", va="top")
    return fig


def write_figures(result: SimulationResult, case_id: str, directory: Path) -> Iterator[Path]:
    """Write the figure set as PNG files ``<directory>/<name>.png``; yields each path."""
    directory.mkdir(parents=True, exist_ok=True)
    for spec in figure_set(result):
        path = directory / f"{spec.name}.png"
        with mpl.rc_context({"agg.path.chunksize": 10_000}):
            draw(result, spec, case_id).savefig(path, format="png")
        yield path
