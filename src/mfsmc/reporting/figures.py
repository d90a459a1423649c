"""The thesis's figure set for one run (appendix 8), in the package's style (:mod:`.style`).

Every time plot of an error, the input, the sliding condition or the boundary
layer has two panels: the whole horizon, with the settling time marked, and
t ≥ settle on its own scale, so the sign law's chattering band and the
layer's smooth steady state are both visible. Long signals are drawn through
min/max envelope decimation (:mod:`.decimate`): the band is what it is, not
an aliasing pattern.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mfsmc.controllers.switching import BAND_CONDITION
from mfsmc.reporting import style
from mfsmc.reporting.decimate import minmax_decimate
from mfsmc.simulation.result import SimulationResult

QUANTITIES = ("position", "velocity", "acceleration")
SYMBOLS = (r"x", r"\dot{x}", r"\ddot{x}")
ERRORS = (r"$\tilde{x} = x - x_d$", r"$\dot{x} - \dot{x}_d$", r"$\ddot{x} - \ddot{x}_d$")
TIME = "$t$ (s)"
BUCKETS = 1200  # about twice the axes' width in pixels
STEADY = "steady"  # the label of a figure's steady-state panel


@dataclass(frozen=True)
class FigureSpec:
    """One figure: its file stem, what it shows, and what a reader should see in it."""

    name: str
    quantity: str
    caption: str


def figure_set(result: SimulationResult) -> list[FigureSpec]:
    """The thesis's figure set for a run: tracking errors and comparisons per derivative,
    control effort, sliding condition (sign) or boundary layer (layers), and the phase planes."""
    specs: list[FigureSpec] = []
    for j in range(min(result.order + 1, 3)):
        q = QUANTITIES[j]
        highest = j == result.order
        specs += [
            FigureSpec(f"{q}_error", f"{q} tracking error",
                       f"The {q} error over the run and, below, after settling on its own scale"
                       + (": the sign law chatters here, the boundary layer does not." if highest else ".")),
            FigureSpec(f"{q}_comparison", f"{q}: response and reference",
                       f"The {q} (solid) against the reference (dashed)."),
        ]  # fmt: skip
    specs.append(FigureSpec("control_effort", "control effort u",
                            "The input u: a chattering band under the sign law, a smooth signal under the layer."))
    if result.switching in BAND_CONDITION:
        specs.append(FigureSpec("sliding_condition", "sliding condition",
                                "s·ṡ against −η|s|: the condition holds where s·ṡ lies below −η|s|, but for the "
                                "quasi-sliding band of the sampled law."))  # fmt: skip
    else:
        specs.append(FigureSpec("boundary_layer", "boundary layer",
                                "s inside the layer ±φ: the condition of the boundary-layer law."))
    specs += [
        FigureSpec("phase_plane_sliding", "phase plane of the sliding system (s, ṡ)",
                   "The sliding variable against its rate; the start is marked."),
        FigureSpec("phase_plane_system", "phase plane of the system (x, ẋ)", "The state's trajectory."),
    ]
    return specs


def _series(ax: Any, t: np.ndarray, y: np.ndarray, **kw: Any) -> np.ndarray:
    """Draw y(t) through min/max decimation; returns the values drawn."""
    td, yd = minmax_decimate(t, y, BUCKETS)
    ax.plot(td, yd, linewidth=kw.pop("linewidth", 0.7), **kw)
    return yd


def _steady_limits(ax: Any, *arrays: np.ndarray) -> None:
    """y limits set by the steady state: just around the largest magnitude after settling."""
    values = np.concatenate([np.ravel(a) for a in arrays]) if arrays else np.zeros(0)
    values = values[np.isfinite(values)]
    top = float(np.max(np.abs(values))) if values.size else 0.0
    if top > 0.0:
        lo, hi = float(values.min()), float(values.max())
        pad = 0.08 * (hi - lo) if hi > lo else 0.1 * top
        ax.set_ylim(lo - pad, hi + pad)


def _two_panels(result: SimulationResult, case_id: str, spec: FigureSpec, ylabel: str, draw: Any,
                note: str = "") -> Figure:  # fmt: skip
    """The whole horizon (settle marked) above, t ≥ settle on its own scale below.

    ``draw(ax, mask, whole)`` draws the samples ``mask`` selects and returns the
    arrays that set the steady panel's scale.
    """
    fig, (whole, steady) = style.new_figure(rows=2, height=5.2)
    t = result.t
    after = t >= result.settle - 1e-9 * result.ts
    draw(whole, np.ones_like(after), True)
    style.mark_settle(whole, result.settle)
    drawn = draw(steady, after, False)
    _steady_limits(steady, *drawn)
    steady.set_label(STEADY)
    if after.any():
        steady.set_xlim(t[after][0], t[after][-1])
    whole.set_title(f"{case_id}: {spec.quantity}")
    steady.set_title(f"after settling (t ≥ {result.settle:g} s), own scale{note}", fontsize=9)
    for ax in (whole, steady):
        ax.set_xlabel(TIME)
        ax.set_ylabel(ylabel)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    if whole.get_legend_handles_labels()[0]:
        style.legend_outside(whole)
    return fig


def _layer_note(result: SimulationResult) -> str:
    """The layer's width after settling, for the title of the panel that shows s alone."""
    phi = np.abs(result.phi[result.t >= result.settle - 1e-9 * result.ts])
    if not phi.size:
        return ""
    spread = f" … {phi.max():.2g}" if phi.max() > 1.01 * phi.min() else ""
    return f"; the layer is ±φ = ±{phi.min():.2g}{spread}"


def draw(result: SimulationResult, spec: FigureSpec, case_id: str) -> Figure:
    """Draw one figure of the set."""
    t, e, name = result.t, result.error, spec.name
    if name.endswith("_error") or name == "control_effort" or name in ("sliding_condition", "boundary_layer"):
        if name == "control_effort":
            y, label = result.u, "$u$"
        elif name.endswith("_error"):
            j = QUANTITIES.index(name.removesuffix("_error"))
            y, label = e[:, j], ERRORS[j]
        if name == "sliding_condition":

            def panel(ax: Any, mask: np.ndarray, whole: bool) -> list[np.ndarray]:
                b = _series(ax, t[mask], -result.eta * np.abs(result.s[mask]), color=style.ORANGE,
                            linestyle="--", label=r"$-\eta|s|$")  # fmt: skip
                a = _series(ax, t[mask], result.s[mask] * result.sdot[mask], color=style.BLUE, label=r"$s\dot{s}$")
                return [a, b]

            return _two_panels(result, case_id, spec, r"$s\dot{s}$ and $-\eta|s|$", panel)
        if name == "boundary_layer":

            def panel(ax: Any, mask: np.ndarray, whole: bool) -> list[np.ndarray]:
                a = _series(ax, t[mask], result.s[mask], color=style.BLUE, label="$s$")
                if not whole:  # s alone on its own scale: inside the layer it is far smaller than φ
                    return [a]
                b = _series(ax, t[mask], np.abs(result.phi[mask]), color=style.VERMILION, linestyle="--",
                            label=r"$\pm\varphi$")  # fmt: skip
                _series(ax, t[mask], -np.abs(result.phi[mask]), color=style.VERMILION, linestyle="--")
                return [a, b, -b]

            return _two_panels(result, case_id, spec, r"$s$ and $\pm\varphi$", panel, _layer_note(result))

        def panel(ax: Any, mask: np.ndarray, whole: bool) -> list[np.ndarray]:
            return [_series(ax, t[mask], y[mask], color=style.BLUE)]

        return _two_panels(result, case_id, spec, label, panel)

    fig, (ax,) = style.new_figure(rows=1)
    if name.endswith("_comparison"):
        j = QUANTITIES.index(name.removesuffix("_comparison"))
        _series(ax, t, result.x_d[:, j], color=style.ORANGE, linestyle="--", linewidth=1.6, label=f"${SYMBOLS[j]}_d$")
        _series(ax, t, result.x[:, j], color=style.BLUE, linewidth=0.8, label=f"${SYMBOLS[j]}$")
        style.mark_settle(ax, result.settle)
        ax.set_xlabel(TIME)
        ax.set_ylabel(f"${SYMBOLS[j]}$ and ${SYMBOLS[j]}_d$")
        style.legend_outside(ax)
    elif name == "phase_plane_sliding":
        if result.switching in BAND_CONDITION:
            # One pixel per sample, rasterised: the chattering (s, ṡ) cloud renders fast and stays small.
            ax.plot(result.s, result.sdot, ",", color=style.BLUE, rasterized=True)
        else:
            ax.plot(result.s, result.sdot, linewidth=0.6, color=style.BLUE)
        ax.plot(result.s[:1], result.sdot[:1], "o", color=style.VERMILION, markersize=4, label="start")
        style.legend_outside(ax)
        ax.set_xlabel("$s$")
        ax.set_ylabel(r"$\dot{s}$")
    elif name == "phase_plane_system":
        ax.plot(result.x[:, 0], result.x[:, 1], linewidth=0.6, color=style.BLUE, label="$(x, \\dot{x})$")
        ax.plot(result.x_d[:, 0], result.x_d[:, 1], linewidth=1.2, linestyle="--", color=style.ORANGE,
                label=r"$(x_d, \dot{x}_d)$")  # fmt: skip
        style.legend_outside(ax)
        ax.set_xlabel("$x$")
        ax.set_ylabel(r"$\dot{x}$")
    else:  # pragma: no cover - figure_set names only the above
        raise ValueError(f"unknown figure {name!r}")
    ax.set_title(f"{case_id}: {spec.quantity}")
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    return fig


def write_figures(result: SimulationResult, case_id: str, directory: Path, fmt: str = "png") -> Iterator[Path]:
    """Write the figure set as ``<directory>/<name>.<fmt>`` (png, svg or pdf); yields each path."""
    if fmt not in style.FORMATS:
        raise ValueError(f"figure format must be one of {style.FORMATS}, got {fmt!r}")
    directory.mkdir(parents=True, exist_ok=True)
    for spec in figure_set(result):
        yield style.save(draw(result, spec, case_id), directory / f"{spec.name}.{fmt}", fmt)
