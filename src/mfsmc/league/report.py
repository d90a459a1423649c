"""``mfsmc compare``: run the league and write league.json, report.md, report.html and the figures."""

from __future__ import annotations

import base64
import html
import json
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, as_completed
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mfsmc import __version__
from mfsmc._output import output_directory, preflight
from mfsmc._processes import worker_pool
from mfsmc.league.run import CONDITIONS, compiles, rank, run_pair
from mfsmc.league.suite import Suite
from mfsmc.reporting import style

COLUMNS = (("failed", "failed", "{:.0%}"), ("diverged", "diverged", "{:.0%}"), ("max_error_median", "max |x̃| median", "{:.3g}"),
           ("max_error_p95", "max |x̃| p95", "{:.3g}"), ("rms_median", "RMS median", "{:.3g}"),
           ("tv_median", "TV(u) median", "{:.4g}"), ("u_max_median", "u_max median", "{:.3g}"))  # fmt: skip


def league(suite: Suite, jobs: int = 1, pool: Executor | None = None,
           progress: Callable[[str], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Tune and evaluate every law on every plant; the league as plain data (what league.json holds)."""
    data = suite.as_data()
    pairs = [(p.name, law.name) for p in suite.plants for law in suite.laws]
    start = time.perf_counter()
    results: list[dict[str, Any]] = []

    def done(r: dict[str, Any]) -> None:
        results.append(r)
        if progress is not None:
            progress(f"{r['plant']} · {r['law']}")

    with _executor(jobs, pool) as ex:
        if ex is None:
            for plant, law in pairs:
                done(run_pair(data, plant, law))
        else:
            # Law by law: pairs sharing a compiled loop (one plant, laws differing only in their switching)
            # are then never run side by side, so no two workers compile one loop.
            futures = [ex.submit(run_pair, data, plant, law) for plant, law in sorted(pairs, key=lambda pl: pl[::-1])]
            for fut in as_completed(futures):
                done(fut.result())
    order = {pair: i for i, pair in enumerate(pairs)}
    results.sort(key=lambda r: order[(r["plant"], r["law"])])
    plants, laws = [p.name for p in suite.plants], [a.name for a in suite.laws]
    return {"mfsmc": __version__, "suite": data, "wall_s": time.perf_counter() - start, "compiled": compiles(suite),
            "results": results, "ranking": rank(results, plants, laws)}  # fmt: skip


def _how(doc: dict[str, Any]) -> str:
    return "compiled" if doc["compiled"] else "in pure Python (runs this short cost less than compiling their loops)"


@contextmanager
def _executor(jobs: int, pool: Executor | None) -> Iterator[Executor | None]:
    if pool is not None:
        yield pool
    elif jobs > 1:
        with worker_pool(jobs) as p:
            yield p
    else:
        yield None


def write_league(doc: dict[str, Any], out: Path, force: bool = False) -> Path:
    """Write league.json, report.md, report.html and the figures into ``out`` (staged, then committed)."""
    with output_directory(out, force) as tmp:
        (tmp / "league.json").write_text(json.dumps(_plain(doc), indent=1, allow_nan=False) + "\n", encoding="utf-8")
        figures = tmp / "figures"
        figures.mkdir()
        names = []
        for plant in doc["suite"]["plant"]:
            name = plant["name"]
            runs = [r for r in doc["results"] if r["plant"] == name and "skipped" not in r]
            if runs:
                style.save(draw_spread(name, runs), figures / f"spread-{name}.png", "png")
                style.save(draw_input(name, runs), figures / f"input-{name}.png", "png")
                names.append(name)
        (tmp / "report.md").write_text(markdown(doc, names), encoding="utf-8")
        (tmp / "report.html").write_text(page(doc, names, figures), encoding="utf-8")
    return out


def _plain(obj: Any) -> Any:
    """JSON-ready: no NaN (None), no NumPy scalars."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, float | np.floating):
        return None if not np.isfinite(obj) else float(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def draw_spread(plant: str, runs: list[dict[str, Any]]) -> Figure:
    """Box plots of max |x̃| over the parameter-variation draws, one box per law (log scale)."""
    fig = Figure(figsize=(7.0, 4.0), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    data = [[v for v in r["spread"] if v is not None and v > 0] or [np.nan] for r in runs]
    ax.boxplot(data, tick_labels=[r["law"] for r in runs], showfliers=True)
    ax.set_yscale("log")
    ax.set_ylabel(r"max $|\tilde{x}|$ after settling")
    ax.set_title(f"{plant}: error over the parameter variation (draws that failed left out)", fontsize=10)
    ax.tick_params(axis="x", labelrotation=30)
    return fig


def draw_input(plant: str, runs: list[dict[str, Any]]) -> Figure:
    """u over the last half second of the nominal run, beside the chattering measure TV(u), per law."""
    fig = Figure(figsize=(10.0, 4.0), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2, width_ratios=(2, 1))
    for i, r in enumerate(runs):
        color = style.PALETTE[i % len(style.PALETTE)]
        left.plot(r["signal"]["t"], r["signal"]["u"], color=color, lw=0.8, label=r["law"])
    left.set_xlabel("t (s)")
    left.set_ylabel("u (channel 1)")
    left.set_title(f"{plant}: the input, nominal plant", fontsize=10)
    tv = [r["conditions"]["nominal"]["tv_median"] or 0.0 for r in runs]
    right.bar(range(len(runs)), tv, color=[style.PALETTE[i % len(style.PALETTE)] for i in range(len(runs))])
    right.set_xticks(range(len(runs)), [r["law"] for r in runs], rotation=40, ha="right")
    right.set_yscale("log")
    right.set_title("chattering: TV(u), nominal", fontsize=10)
    style.legend_outside(left)
    return fig


def _cell(value: Any, fmt: str) -> str:
    return "–" if value is None else fmt.format(value)


def tables(doc: dict[str, Any]) -> Iterator[tuple[str, str, list[str], list[list[str]]]]:
    """(plant, condition, header, rows) of every league table, laws in their places."""
    by = {(r["plant"], r["law"]): r for r in doc["results"]}
    for plant in [p["name"] for p in doc["suite"]["plant"]]:
        for cond in CONDITIONS:
            ordered = doc["ranking"]["places"][plant][cond]
            rows = []
            for place, law in enumerate(ordered, start=1):
                s = by[(plant, law)]["conditions"][cond]
                rows.append([str(place), law, *[_cell(s[key], fmt) for key, _, fmt in COLUMNS]])
            skipped = [f"{r['law']} ({r['skipped']})" for (p, _), r in by.items() if p == plant and "skipped" in r]
            if skipped and cond == CONDITIONS[0]:
                rows.append(["", "not run: " + ", ".join(skipped), *[""] * len(COLUMNS)])
            yield plant, cond, ["place", "law", *[title for _, title, _ in COLUMNS]], rows


def markdown(doc: dict[str, Any], figures: list[str]) -> str:
    """report.md: the overall ranking, the tuned gains, one table per plant and condition."""
    lines = [f"# The league: {len(doc['suite']['law'])} laws on {len(doc['suite']['plant'])} plants",
             "", f"mfsmc {doc['mfsmc']}, {doc['suite']['source']}, {doc['wall_s']:.0f} s, {_how(doc)}.", "",
             "## Overall ranking (mean place over every plant and condition)", "",
             "| place | law | mean place | tables |", "|---|---|---|---|"]  # fmt: skip
    for i, e in enumerate(doc["ranking"]["overall"], start=1):
        lines.append(f"| {i} | {e['law']} | {e['mean_place']:.2f} | {e['ran_in']} |")
    lines += ["", "## Tuned gains (on the nominal plant)", "", "| plant | law | gains | cost |", "|---|---|---|---|"]
    for r in doc["results"]:
        if "skipped" not in r:
            gains = ", ".join(f"{k} = {v:.4g}" for k, v in r["tuned"]["gains"].items())
            lines.append(f"| {r['plant']} | {r['law']} | {gains} | {r['tuned']['cost']:.4g} |")
    current = None
    for plant, cond, header, rows in tables(doc):
        if plant != current:
            lines += ["", f"## {plant}", ""]
            if plant in figures:
                lines += [f"![spread](figures/spread-{plant}.png)", "", f"![input](figures/input-{plant}.png)", ""]
            current = plant
        lines += [f"**{cond}**", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(row) + " |" for row in rows]
        lines.append("")
    return "\n".join(lines) + "\n"


PAGE_HEAD = ("<!doctype html><meta charset='utf-8'><title>mfsmc league</title><style>body{font-family:sans-serif;"
             "max-width:1100px;margin:auto}table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #ccc;"
             "padding:2px 6px;font-size:13px}img{max-width:100%}</style>")


def page(doc: dict[str, Any], figures: list[str], folder: Path) -> str:
    """report.html: the same as report.md, the figures embedded."""
    def img(path: Path) -> str:
        return f'<img alt="{html.escape(path.stem)}" src="data:image/png;base64,{base64.b64encode(path.read_bytes()).decode()}">'

    parts = [PAGE_HEAD,
             f"<h1>The league: {len(doc['suite']['law'])} laws on {len(doc['suite']['plant'])} plants</h1>",
             (f"<p>mfsmc {html.escape(doc['mfsmc'])}, {html.escape(doc['suite']['source'])}, {doc['wall_s']:.0f} s, "
              f"{_how(doc)}.</p>"),
             "<h2>Overall ranking</h2><table><tr><th>place</th><th>law</th><th>mean place</th><th>tables</th></tr>"]  # fmt: skip
    for i, e in enumerate(doc["ranking"]["overall"], start=1):
        parts.append(f"<tr><td>{i}</td><td>{html.escape(e['law'])}</td><td>{e['mean_place']:.2f}</td><td>{e['ran_in']}</td></tr>")
    parts.append("</table>")
    current = None
    for plant, cond, header, rows in tables(doc):
        if plant != current:
            parts.append(f"<h2>{html.escape(plant)}</h2>")
            if plant in figures:
                parts += [img(folder / f"spread-{plant}.png"), img(folder / f"input-{plant}.png")]
            current = plant
        parts.append(f"<h3>{html.escape(cond)}</h3><table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>")
        parts += ["<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows]
        parts.append("</table>")
    return "\n".join(parts) + "\n"


def compare(suite: Suite, out: Path | None, jobs: int = 1, pool: Executor | None = None, force: bool = False,
            progress: Callable[[str], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Run the league and, with ``out``, write it; a bad ``out`` is refused before any work."""
    if out is not None:
        preflight(out, force)
    doc = league(suite, jobs, pool, progress)
    if out is not None:
        write_league(doc, out, force)
    return doc
