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

from mfsmc._version import __version__
from mfsmc._output import output_directory, preflight
from mfsmc._processes import worker_pool
from mfsmc.league.run import CONDITIONS, compiles, run_pair
from mfsmc.league.scores import rank
from mfsmc.league.suite import Suite
from mfsmc.reporting import style

COLUMNS = (("failed", "failed", "{:.0%}"), ("cost", "cost", "{:.3g}"), ("log_error_median", "log₁₀ err/best (median)", "{:+.2f}"),
           ("log_error_p95", "log₁₀ err/best (p95)", "{:+.2f}"), ("max_error_median", "max |x̃| median", "{:.3g}"),
           ("chatter_median", "chatter /s", "{:.3g}"), ("u_max_median", "u_max", "{:.3g}"),
           ("saturated_median", "at limit", "{:.1%}"))  # fmt: skip


def tasks(suite: Suite) -> list[tuple[str, str, int | None]]:
    """(plant, law, budget) of every run of the league: each pair at the suite's budget, then the budget table's."""
    pairs: list[tuple[str, str, int | None]] = [(p.name, law.name, None) for p in suite.plants for law in suite.laws]
    if suite.budget.plant:
        pairs += [(suite.budget.plant, law.name, b) for b in suite.budget.evaluations if b != suite.tuning.evaluations
                  for law in suite.laws]  # fmt: skip
    return pairs


def league(suite: Suite, jobs: int = 1, pool: Executor | None = None,
           progress: Callable[[str], None] | None = None) -> dict[str, Any]:  # fmt: skip
    """Tune and evaluate every law on every plant; the league as plain data (what league.json holds)."""
    data = suite.as_data()
    pairs = tasks(suite)
    start = time.perf_counter()
    results: list[dict[str, Any]] = []

    def done(r: dict[str, Any]) -> None:
        results.append(r)
        if progress is not None:
            progress(f"{r['plant']} · {r['law']}" + (f" · {r['budget']}" if "budget" in r else ""))

    with _executor(jobs, pool) as ex:
        if ex is None:
            for plant, law, budget in pairs:
                done(run_pair(data, plant, law, budget))
        else:
            # Law by law: pairs sharing a compiled loop (one plant, laws differing only in their switching)
            # are then never run side by side, so no two workers compile one loop.
            futures = [ex.submit(run_pair, data, *task) for task in sorted(pairs, key=lambda t: (t[1], t[0], t[2] or 0))]
            for fut in as_completed(futures):
                done(fut.result())
    order = {pair: i for i, pair in enumerate(pairs)}
    results.sort(key=lambda r: order[(r["plant"], r["law"], r.get("budget"))])
    main = [r for r in results if "budget" not in r]
    families = {f: [e.name for e in suite.laws if e.family_name == f] for f in suite.families}
    plants = [p.name for p in suite.plants]
    return {"mfsmc": __version__, "suite": data, "wall_s": time.perf_counter() - start, "compiled": compiles(suite),
            "results": main, "ranking": rank(main, plants, families, CONDITIONS),
            "budgets": budget_table(suite, results, families)}  # fmt: skip


def budget_table(suite: Suite, results: list[dict[str, Any]], families: dict[str, list[str]]) -> list[dict[str, Any]]:
    """Per budget, the families' overall order on the budget plant (their mean log10 ratio over its tables)."""
    plant = suite.budget.plant
    if not plant:
        return []
    out = []
    for b in suite.budget.evaluations:
        runs = [r for r in results if r["plant"] == plant and r.get("budget", suite.tuning.evaluations) == b]
        ranked = rank(runs, [plant], families, CONDITIONS)
        out.append({"evaluations": b, "overall": ranked["overall"],
                    "chosen": {c["family"]: c["law"] for c in ranked["chosen"]}})  # fmt: skip
    return out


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
            runs = _chosen_runs(doc, name)
            if runs:
                style.save(draw_spread(name, runs), figures / f"spread-{name}.png", "png")
                style.save(draw_input(name, runs), figures / f"input-{name}.png", "png")
                style.save(draw_pareto(name, doc["ranking"]["tables"][name]), figures / f"pareto-{name}.png", "png")
                names.append(name)
        (tmp / "report.md").write_text(markdown(doc, names), encoding="utf-8")
        (tmp / "report.html").write_text(page(doc, names, figures), encoding="utf-8")
    return out


def _chosen_runs(doc: dict[str, Any], plant: str) -> list[dict[str, Any]]:
    """The results of each family's chosen entry on a plant, in the families' order."""
    chosen = {c["family"]: c["law"] for c in doc["ranking"]["chosen"] if c["plant"] == plant}
    by = {r["law"]: r for r in doc["results"] if r["plant"] == plant and "skipped" not in r}
    return [{**by[law], "family": f} for f, law in chosen.items()]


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


def _label(r: dict[str, Any]) -> str:
    return r["family"] if r["family"] == r["law"] else f"{r['family']} ({r['law']})"


def draw_spread(plant: str, runs: list[dict[str, Any]]) -> Figure:
    """Box plots of max |x̃| over the parameter-variation draws, one box per law family (log scale)."""
    fig = Figure(figsize=(7.0, 4.0), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    data = [[v for v in r["spread"] if v is not None and v > 0] or [np.nan] for r in runs]
    ax.boxplot(data, tick_labels=[_label(r) for r in runs], showfliers=True)
    ax.set_yscale("log")
    ax.set_ylabel(r"max $|\tilde{x}|$ after settling")
    ax.set_title(f"{plant}: error over the parameter variation (draws that failed left out)", fontsize=10)
    ax.tick_params(axis="x", labelrotation=30)
    return fig


def draw_input(plant: str, runs: list[dict[str, Any]]) -> Figure:
    """u over the last half second of a nominal run (realistic sensing), beside the chatter, per law family."""
    fig = Figure(figsize=(10.0, 4.0), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2, width_ratios=(2, 1))
    for i, r in enumerate(runs):
        color = style.PALETTE[i % len(style.PALETTE)]
        if r.get("signal"):
            left.plot(r["signal"]["t"], r["signal"]["u"], color=color, lw=0.8, label=_label(r))
    left.set_xlabel("t (s)")
    left.set_ylabel("u (channel 1)")
    left.set_title(f"{plant}: the input, nominal plant, realistic sensing", fontsize=10)
    chat = [r["conditions"]["nominal"]["chatter_median"] or 0.0 for r in runs]
    right.bar(range(len(runs)), chat, color=[style.PALETTE[i % len(style.PALETTE)] for i in range(len(runs))])
    right.set_xticks(range(len(runs)), [_label(r) for r in runs], rotation=40, ha="right")
    right.set_yscale("log")
    right.set_title("chatter: TV(u − moving average) per s", fontsize=10)
    style.legend_outside(left)
    return fig


def draw_pareto(plant: str, tables: dict[str, list[dict[str, Any]]]) -> Figure:
    """Error against chatter: one point per law family and condition (runs that did not fail; log scales)."""
    fig = Figure(figsize=(7.5, 4.5), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    families = list(dict.fromkeys(row["law"] for rows in tables.values() for row in rows))
    markers = "osD^v<>pP*X"
    for i, family in enumerate(families):
        for j, (cond, rows) in enumerate(tables.items()):
            row = next((r for r in rows if r["law"] == family), None)
            if row is None or row["max_error_median"] is None or not row["chatter_median"]:
                continue
            ax.scatter(row["chatter_median"], row["max_error_median"], color=style.PALETTE[i % len(style.PALETTE)],
                       marker=markers[j % len(markers)], s=28, label=family if j == 0 else None)  # fmt: skip
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("chatter: TV(u − moving average) per s (median)")
    ax.set_ylabel(r"max $|\tilde{x}|$ after settling (median)")
    ax.set_title(f"{plant}: error against chatter, one point per law and condition "
                 f"(markers: {', '.join(tables)})", fontsize=9)  # fmt: skip
    style.legend_outside(ax)
    return fig


def _cell(value: Any, fmt: str) -> str:
    return "–" if value is None else fmt.format(value)


def tables(doc: dict[str, Any]) -> Iterator[tuple[str, str, list[str], list[list[str]]]]:
    """(plant, condition, header, rows) of every league table, law families in their places."""
    for plant in [p["name"] for p in doc["suite"]["plant"]]:
        skipped = [f"{r['law']} ({r['skipped']})" for r in doc["results"] if r["plant"] == plant and "skipped" in r]
        for cond in CONDITIONS:
            rows = [[str(row["place"]), _label({"family": row["law"], "law": row["entry"]}),
                     *[_cell(row[key], fmt) for key, _, fmt in COLUMNS]]
                    for row in doc["ranking"]["tables"][plant][cond]]  # fmt: skip
            if skipped and cond == CONDITIONS[0]:
                rows.append(["", "not run: " + ", ".join(skipped), *[""] * len(COLUMNS)])
            yield plant, cond, ["place", "law", *[title for _, title, _ in COLUMNS]], rows


CONDITION_TITLES = {
    "ideal": "ideal sensing (exact x … x^(n), no delay)",
    "nominal": "nominal plant",
    "variation": "parameter and input-gain variation (ranked on the p95 cost: the worst plants)",
    "step": "step input disturbance",
    "sine": "sine input disturbance",
    "tight": "tight limits (a share of the nominal run's peak slow |u|)",
    "lag": "actuator lag",
    "reference": "another reference, from an offset",
}


KNOWS = {"model_free": "its order, a guess b̄ of the input gain", "tdc": "its order, b̄",
         "ipid": "its order (1 or 2), α = b̄", "pid": "its order (1 or 2), b̄ (for its poles)",
         "computed_torque": "the nominal model, exactly"}  # fmt: skip


def knows(doc: dict[str, Any], family: str) -> str:
    """What a law family knows of the plant, by its law (a user's law: its fixed keys)."""
    law = next(e for e in doc["suite"]["law"] if (e.get("family") or e["name"]) == family)
    return KNOWS.get(law["law"], "what its entry's fixed keys give it")


def overall_rows(doc: dict[str, Any]) -> list[list[str]]:
    """The overall ranking's rows: place, family, mean log10 ratio ± spread, mean place, tables, what it knows."""
    return [[str(i), e["law"], _cell(e["mean_log_ratio"], "{:.2f}") + " ± " + _cell(e["spread"], "{:.2f}"),
             f"{e['mean_place']:.2f}", str(e["smallest_error_in"]), str(e["ran_in"]), knows(doc, e["law"])]
            for i, e in enumerate(doc["ranking"]["overall"], start=1)]  # fmt: skip


def variant_rows(doc: dict[str, Any]) -> list[list[str]]:
    """Every entry of a family of many, per plant: its tuned cost, whether it was chosen, its nominal cost and
    variation p95 (each variant tuned with its share of the family's budget)."""
    sizes: dict[str, int] = {}
    for law in doc["suite"]["law"]:
        sizes[law.get("family") or law["name"]] = sizes.get(law.get("family") or law["name"], 0) + 1
    chosen = {(c["plant"], c["law"]) for c in doc["ranking"]["chosen"]}
    rows = []
    for r in doc["results"]:
        if "skipped" in r or sizes.get(r["family"], 1) < 2:
            continue
        cond = r["conditions"]
        rows.append([r["plant"], r["law"], f"{r['tuned']['cost']:.4g}", "yes" if (r["plant"], r["law"]) in chosen else "",
                     _cell(cond["nominal"]["cost"], "{:.3g}"), _cell(cond["variation"]["cost"], "{:.3g}"),
                     f"{cond['variation']['failed']:.0%}"])  # fmt: skip
    return rows


def gain_rows(doc: dict[str, Any]) -> list[list[str]]:
    """The tuned relative values, the laws they make, the cost, and what was widened or is still on an edge."""
    rows = []
    for r in doc["results"]:
        if "skipped" not in r:
            t = r["tuned"]
            values = ", ".join(f"{k} = {v:.3g}" for k, v in t["gains"].items())
            rows.append([r["plant"], r["law"], values, f"{t['cost']:.4g}", str(t["evaluations"]),
                         ", ".join(t["widened"]) or "–", ", ".join(t["at_edge"]) or "–"])  # fmt: skip
    return rows


def budget_rows(doc: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """The budget table: one column per budget, the families in their order at each."""
    budgets = doc.get("budgets") or []
    if not budgets:
        return [], []
    header = ["place", *[f"{b['evaluations']} evaluations" for b in budgets]]
    depth = max(len(b["overall"]) for b in budgets)
    rows = []
    for i in range(depth):
        cells = [str(i + 1)]
        for b in budgets:
            e = b["overall"][i] if i < len(b["overall"]) else None
            cells.append("" if e is None else f"{e['law']} ({_cell(e['mean_log_ratio'], '{:.2f}')})")
        rows.append(cells)
    return header, rows


def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *["| " + " | ".join(r) + " |" for r in rows]]


OVERALL_HEADER = ["place", "law family", "mean log₁₀ ratio to best ± spread", "mean place", "smallest error in",
                  "tables", "knows of the plant"]  # fmt: skip
VARIANT_HEADER = ["plant", "entry", "tuned cost", "chosen", "nominal cost", "variation p95 cost", "variation failed"]
GAIN_HEADER = ["plant", "law", "tuned values (relative)", "cost", "evaluations", "widened", "still on an edge"]


def markdown(doc: dict[str, Any], figures: list[str]) -> str:
    """report.md: the overall ranking, the budget table, the variants, the tuned values, one table per plant and
    condition."""
    s = doc["suite"]
    lines = [f"# The league: {len(doc['ranking']['overall'])} law families on {len(s['plant'])} plants", "",
             f"mfsmc {doc['mfsmc']}, {s['source']}, {doc['wall_s']:.0f} s, {_how(doc)}.", "",
             "## Overall ranking (mean log₁₀ ratio of each table's score to its best)", "",
             *_md_table(OVERALL_HEADER, overall_rows(doc))]  # fmt: skip
    header, rows = budget_rows(doc)
    if rows:
        lines += ["", f"## The order as every law is tuned harder ({s['budget']['plant']})", "", *_md_table(header, rows)]
    lines += ["", "## The model-free law's switching functions (each with its share of the family's budget)", "",
              *_md_table(VARIANT_HEADER, variant_rows(doc)),
              "", "## Tuned values (relative to the plant's scales; on the nominal plant)", "",
              *_md_table(GAIN_HEADER, gain_rows(doc))]  # fmt: skip
    current = None
    for plant, cond, head, rows in tables(doc):
        if plant != current:
            lines += ["", f"## {plant}", ""]
            if plant in figures:
                lines += [f"![pareto](figures/pareto-{plant}.png)", "", f"![spread](figures/spread-{plant}.png)", "",
                          f"![input](figures/input-{plant}.png)", ""]  # fmt: skip
            current = plant
        lines += [f"**{CONDITION_TITLES[cond]}**", "", *_md_table(head, rows), ""]
    return "\n".join(lines) + "\n"


PAGE_HEAD = ("<!doctype html><meta charset='utf-8'><title>mfsmc league</title><style>body{font-family:sans-serif;"
             "max-width:1100px;margin:auto}table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #ccc;"
             "padding:2px 6px;font-size:13px}img{max-width:100%}</style>")


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    return ("<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"
            + "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows) + "</table>")  # fmt: skip


def page(doc: dict[str, Any], figures: list[str], folder: Path) -> str:
    """report.html: the same as report.md, the figures embedded."""
    def img(path: Path) -> str:
        return f'<img alt="{html.escape(path.stem)}" src="data:image/png;base64,{base64.b64encode(path.read_bytes()).decode()}">'

    s = doc["suite"]
    parts = [PAGE_HEAD,
             f"<h1>The league: {len(doc['ranking']['overall'])} law families on {len(s['plant'])} plants</h1>",
             f"<p>mfsmc {html.escape(doc['mfsmc'])}, {html.escape(s['source'])}, {doc['wall_s']:.0f} s, {_how(doc)}.</p>",
             "<h2>Overall ranking</h2>", _html_table(OVERALL_HEADER, overall_rows(doc))]  # fmt: skip
    header, rows = budget_rows(doc)
    if rows:
        parts += [f"<h2>The order as every law is tuned harder ({html.escape(s['budget']['plant'])})</h2>",
                  _html_table(header, rows)]  # fmt: skip
    parts += ["<h2>The model-free law's switching functions</h2>", _html_table(VARIANT_HEADER, variant_rows(doc)),
              "<h2>Tuned values</h2>", _html_table(GAIN_HEADER, gain_rows(doc))]  # fmt: skip
    current = None
    for plant, cond, head, rows in tables(doc):
        if plant != current:
            parts.append(f"<h2>{html.escape(plant)}</h2>")
            if plant in figures:
                parts += [img(folder / f"{kind}-{plant}.png") for kind in ("pareto", "spread", "input")]
            current = plant
        parts += [f"<h3>{html.escape(CONDITION_TITLES[cond])}</h3>", _html_table(head, rows)]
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
