"""The ``mfsmc uas`` report: the table of every run, and per setting both controllers' flights side by side."""

from __future__ import annotations

import html
import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mfsmc.uas.bench import CONTROLLERS, Flight

LABEL = {"model_free": "model-free cascade", "se3": "SE3Control"}


def summary(flights: Sequence[Flight]) -> dict[str, Any]:
    """The JSON document: ``{"runs": [...]}``, one row per flight."""
    return {"runs": [f.row() for f in flights]}


def _setting(f: Flight) -> tuple[str, str, str, str]:
    c = f.case
    return c.vehicle, c.trajectory, c.wind, c.payload


def _fmt(v: float | None) -> str:
    return "—" if v is None else f"{v * 1000:.1f}"


def figure(pair: Sequence[Flight], path: Path) -> None:
    """The 3-D path against the reference, the position error over time and each controller's rotor speeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig = plt.figure(figsize=(13, 3.6))
    ax3 = fig.add_subplot(1, 4, 1, projection="3d")
    err = fig.add_subplot(1, 4, 2)
    ref_drawn = False
    for f in pair:
        if len(f.t) == 0:
            continue
        if not ref_drawn:
            ax3.plot(*f.x_ref.T, "k--", lw=0.8, label="reference")
            ref_drawn = True
        ax3.plot(*f.x.T, lw=1.0, label=LABEL[f.case.controller])
        err.plot(f.t, np.linalg.norm(f.x - f.x_ref, axis=1) * 1000, lw=1.0, label=LABEL[f.case.controller])
    ax3.set_title("path (m)", fontsize=9)
    ax3.legend(fontsize=7)
    err.set_yscale("log")
    err.set_xlabel("t (s)")
    err.set_title("position error (mm)", fontsize=9)
    err.legend(fontsize=7)
    for i, f in enumerate(pair):
        ax = fig.add_subplot(1, 4, 3 + i)
        if len(f.t):
            ax.plot(f.t, f.rotor_speeds, lw=0.7)
        ax.set_title(f"rotor speeds (rad/s), {LABEL[f.case.controller]}" + (" — crashed" if f.crashed else ""), fontsize=9)
        ax.set_xlabel("t (s)")
    fig.suptitle(" · ".join(_setting(pair[0])), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_report(flights: Sequence[Flight], stage: Path, figure_format: str = "png") -> None:
    """``report.md`` and ``report.html`` (the table; per setting a figure of both controllers) into ``stage``."""
    (stage / "figures").mkdir(exist_ok=True)
    groups = [list(g) for _, g in itertools.groupby(flights, key=_setting)]
    lines = ["# mfsmc uas: the model-free cascade against SE3Control in RotorPy", "",
             "Errors over t ≥ 2 s, in millimetres; `heavy` is 30 % more mass than the controller is told; the rotors'"
             " chatter is their total variation a second (rad/s per s).", "",
             "| vehicle | trajectory | wind | payload | " + " | ".join(f"{LABEL[c]} RMS | max | chatter" for c in CONTROLLERS)
             + " |", "|---|---|---|---|" + "---|---|---|" * len(CONTROLLERS)]  # fmt: skip
    rows_html = []
    for g in groups:
        by = {f.case.controller: f for f in g}
        cells = []
        for c in CONTROLLERS:
            f = by.get(c)
            if f is not None and f.crashed:
                cells += ["crashed", "—", "—"]
            else:
                chatter = None if f is None else f.rotor_variation()
                cells += [_fmt(f and f.rms_position_error), _fmt(f and f.max_position_error),
                          "—" if chatter is None else f"{chatter:.0f}"]  # fmt: skip
        lines.append("| " + " | ".join(_setting(g[0])) + " | " + " | ".join(cells) + " |")
        rows_html.append("<tr>" + "".join(f"<td>{html.escape(v)}</td>" for v in (*_setting(g[0]), *cells)) + "</tr>")
    lines.append("")
    figures_html = []
    for g in groups:
        name = "-".join(_setting(g[0])) + f".{figure_format}"
        figure(sorted(g, key=lambda f: CONTROLLERS.index(f.case.controller)), stage / "figures" / name)
        lines += [f"![{' · '.join(_setting(g[0]))}](figures/{name})", ""]
        figures_html.append(f'<figure><img src="figures/{html.escape(name)}" alt="{html.escape(name)}"></figure>')
    (stage / "report.md").write_text("\n".join(lines), encoding="utf-8")
    head = "".join(f"<th>{html.escape(h)}</th>" for h in ("vehicle", "trajectory", "wind", "payload",
                   *itertools.chain.from_iterable((f"{LABEL[c]} RMS (mm)", "max (mm)", "chatter (rad/s per s)")
                                                  for c in CONTROLLERS)))  # fmt: skip
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>mfsmc uas</title><style>body{{font-family:sans-serif;"
            f"margin:2em}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:3px 8px}}img{{max-width:100%}}"
            f"</style></head><body><h1>The model-free cascade against SE3Control in RotorPy</h1><p>Errors over t ≥ 2 s; "
            f"<code>heavy</code> is 30 % more mass than the controller is told.</p><table><tr>{head}</tr>{''.join(rows_html)}"
            f"</table>{''.join(figures_html)}</body></html>")  # fmt: skip
    (stage / "report.html").write_text(page, encoding="utf-8")
