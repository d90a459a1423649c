"""``mfsmc reproduce``: run the thesis's cases, decide its claims, write the report.

The report is staged inside the target and moved into place only when
complete, so a failed or interrupted run leaves nothing half-written; only
files mfsmc wrote there before are ever replaced (:mod:`mfsmc._output`).
"""

from __future__ import annotations

import base64
import json
import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import jinja2

from mfsmc._version import __version__
from mfsmc._output import output_directory
from mfsmc._processes import default_jobs, worker_pool
from mfsmc._validation import check_count
from mfsmc.reporting.claim_figures import ClaimFigure, Series, claim_figures, envelopes
from mfsmc.reporting.claims import HELD, chatter_indices, evaluate_claims
from mfsmc.reporting.compare import SIGNALS, compare
from mfsmc.reporting.figures import figure_set, write_figures
from mfsmc.reporting.style import FORMATS
from mfsmc.scenarios.loader import THESIS_CASES, thesis_case
from mfsmc.simulation.kernels import first_tier_key

# Where this implementation departs from the printed thesis, and why (docs/method.md §3).
DEPARTURES = (
    "The reaching gain k_s is set per case as the printed law has it: k_s = λ in the first-order laws "
    "(eq. 58, 62, 70, 74), k_s = 0 in the second-order ones (eq. 60, 66, 72, 78).",
    "Eq. 78 is printed with first-order terms; the second-order law of eq. 66 is used for mf-non2-bl.",
    "The reference printed as sin(π/2) is read as x_d(t) = sin(πt/2).",
    "The model-based plant uses a(t) = |sin t| + 1 (Slotine & Li's choice within 1 ≤ a ≤ 2); eq. 37's "
    "1.5ẋ²|cos 3x| is read as −f̂ = 1.5ẋ²cos 3x (the bars are a typo).",
    "Every case starts on the reference: x^(i)(0) = x_d^(i)(0).",
    "The highest derivative is measured at each sample under the input still held from the last one, "
    "and the plant is integrated with RK4 under a zero-order hold (the Simulink solver is lost).",
    "The second-order plants have b = 1/m = 0.5 while the law assumes b̄ = 1; time-delay estimation "
    "is stable for 0 < b/b̄ < 2, so the law still works.",
    "The 'moving' boundary layer does not move: with η = K, φ(0) = η/λ is the equilibrium of "
    "φ̇ = −λφ + η and φ stays 0.005. More: with η = K the layer term is (K − φ̇)·s/φ = λ·s inside the "
    "layer whatever φ is, so the layer law is a linear reaching term of gain λ there.",
)


@dataclass(frozen=True)
class CaseRun:
    """One case's outcome, as summary.json holds it."""

    id: str
    title: str
    metrics: dict[str, Any]
    published: dict[str, list[float]]
    ratio: dict[str, float | None]
    ours: dict[str, float | None]
    ours_range: dict[str, list[float | None]]
    figures: list[str]
    wall_s: float
    figures_of_thesis: str
    law: str
    captions: list[str] = field(default_factory=list)
    series: Series = field(default_factory=dict, repr=False)  # decimated signals for the claim figures
    settle: float = 1.0  # where the run's steady-state metrics start


Progress = Callable[[str], None]


def run_case(case_id: str, t_final: float | None, figures_dir: Path | None, fmt: str = "png") -> CaseRun:
    """Simulate one thesis case and, with ``figures_dir``, draw its figure set (as ``fmt``)."""
    case = thesis_case(case_id)
    start = time.perf_counter()
    result = case.run(t_final)
    wall = time.perf_counter() - start
    metrics = {**result.metrics, "chatter_index": chatter_indices(result)}
    if case.published is None:
        raise ValueError(f"case {case_id!r} carries no [published] table")
    cmp = compare(result, case.published)
    figures, captions = [], []
    if figures_dir is not None:
        paths = write_figures(result, case_id, figures_dir / case_id, fmt)
        figures = [str(p.relative_to(figures_dir.parent)) for p in paths]
        captions = [f"{spec.caption} Thesis figures {case.published.figures} show this case."
                    for spec in figure_set(result)]  # fmt: skip
    return CaseRun(
        id=case_id,
        title=case.title,
        metrics=metrics,
        published=cmp["published"],
        ratio=cmp["ratio"],
        ours=cmp["ours"],
        ours_range=cmp["ours_range"],
        figures=figures,
        wall_s=wall,
        figures_of_thesis=case.published.figures,
        law=case.published.law,
        captions=captions,
        series=envelopes(result),
        settle=result.settle,
    )


def build_summary(runs: Sequence[CaseRun], t_final: float | None, claim_figures: Sequence[ClaimFigure] = ()
                  ) -> dict[str, Any]:  # fmt: skip
    """summary.json: cases (metrics, published, ratio), claims (decided from the numbers), settings."""
    claims = evaluate_claims({r.id: r.metrics for r in runs})
    for figure in claim_figures:
        claims[figure.claim]["figure"] = {"path": figure.path, "caption": figure.caption}
    outside = [
        f"{r.id} {signal}: ours/published = {ratio:.3g}"
        for r in runs
        for signal, ratio in r.ratio.items()
        if ratio is not None and not 0.1 <= ratio <= 10.0
    ]
    return {
        "mfsmc_version": __version__,
        "settings": {"t_final": t_final if t_final is not None else 30.0, "ts": 1e-4, "lam": 20.0, "eta": 0.1, "K": 0.1},
        "cases": {
            r.id: {
                "title": r.title,
                "law": r.law,
                "thesis_figures": r.figures_of_thesis,
                "metrics": r.metrics,
                "published": r.published,
                "ratio": r.ratio,
                "ours_range": r.ours_range,
                "figures": [{"path": f, "caption": c} for f, c in zip(r.figures, r.captions, strict=True)],
                "wall_s": r.wall_s,
            }
            for r in runs
        },
        "claims": claims,
        "outside_an_order_of_magnitude": outside,
        "departures": list(DEPARTURES),
    }


def _fmt(value: object) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.3g}" if math.isfinite(value) else str(value)
    return str(value)


def _range(pair: Sequence[float | None] | None) -> str:
    if not pair:
        return "–"
    lo, hi = pair
    return f"{_fmt(lo)} … {_fmt(hi)}"  # one form for every range: lo … hi


def _environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("mfsmc.reporting", "templates"),
        autoescape=jinja2.select_autoescape(["html"]),
        trim_blocks=True,
        lstrip_blocks=True,
        undefined=jinja2.StrictUndefined,
    )
    env.filters["fmt"] = _fmt
    env.filters["range"] = _range
    return env


def render(summary: dict[str, Any], root: Path) -> tuple[str, str]:
    """report.md and report.html (figures embedded) from the summary."""
    env = _environment()

    def embed(rel: str) -> str | None:
        """The figure as a data URL (PNG or SVG); None for a PDF, which the page links instead."""
        mime = {".png": "image/png", ".svg": "image/svg+xml"}.get(Path(rel).suffix)
        if mime is None:
            return None
        return f"data:{mime};base64," + base64.b64encode((root / rel).read_bytes()).decode("ascii")

    context = {"s": summary, "signals": SIGNALS, "embed": embed}
    return env.get_template("report.md.j2").render(**context), env.get_template("report.html.j2").render(**context)


def compile_order(ids: Sequence[str]) -> list[str]:
    """The cases in the order workers should take them: each compiled loop's first case before any second.

    Cases that share a law and a plant order share a loop (the first tier's,
    which calls each drift by its address). Taken in this order, no
    two workers compile one loop at the same time: by the time a case's loop
    is needed again, the first worker has compiled it and left it in the
    disk cache.

    Examples
    --------
    >>> compile_order(["mb-slotine-sign", "mb-slotine-bl", "mf-lin1-sign", "mf-lin1-bl"])
    ['mb-slotine-sign', 'mf-lin1-sign', 'mb-slotine-bl', 'mf-lin1-bl']
    """
    seen: Counter[str] = Counter()
    ranked = []
    for i, case_id in enumerate(ids):
        case = thesis_case(case_id)
        key = first_tier_key(case.plant, case.controller)
        ranked.append((seen[key], i, case_id))
        seen[key] += 1
    return [case_id for _, _, case_id in sorted(ranked)]


def check_request(cases: Sequence[str] | None, t_final: float | None) -> list[str]:
    """The case ids to run (all ten by default); a ValueError for an unknown id or a bad horizon."""
    ids = list(cases) if cases else list(THESIS_CASES)
    unknown = [c for c in ids if c not in THESIS_CASES]
    if unknown:
        raise ValueError(f"unknown case(s) {unknown}; the thesis cases are {list(THESIS_CASES)}")
    if len(set(ids)) != len(ids):
        raise ValueError(f"a case is named twice in {ids}")
    if t_final is not None and not (math.isfinite(t_final) and t_final > 1e-3):
        raise ValueError(f"--t-final must be a finite number of seconds > 0.001, got {t_final}")
    return ids


def reproduce(
    out: Path,
    cases: Sequence[str] | None = None,
    t_final: float | None = None,
    figures: bool = True,
    progress: Progress | None = None,
    jobs: int | None = 1,
    force: bool = False,
    figure_format: str = "png",
) -> dict[str, Any]:
    """Run the thesis's cases and write ``out``: summary.json, report.md, report.html, figures/.

    Parameters
    ----------
    out : Path
        The report directory. mfsmc's files of an earlier report there are
        replaced when the run succeeds; a directory holding anything else is
        refused (see ``force``), and no file mfsmc did not write is touched.
    cases : sequence of str, optional
        Case ids (default: all ten).
    t_final : float, optional
        A shorter horizon than the thesis's 30 s.
    figures : bool
        Draw the figure set.
    progress : callable, optional
        Called with the case id as each case finishes.
    jobs : int, optional
        Worker processes for the cases (each case is independent; None: one per
        core, at most two); 1 runs them one after the other in this process.
        The workers die with this process.
    force : bool
        Write into ``out`` even when it holds other files (beside them, never over them).
    figure_format : {"png", "svg", "pdf"}
        The figures' format; report.html embeds PNG and SVG, and links PDF.
    """
    ids = check_request(cases, t_final)
    jobs = default_jobs() if jobs is None else check_count("jobs", jobs)
    if figure_format not in FORMATS:
        raise ValueError(f"figure format must be one of {FORMATS}, got {figure_format!r}")
    with output_directory(Path(out), force) as tmp:
        figures_dir = tmp / "figures" if figures else None
        if jobs == 1:
            runs = []
            for case_id in ids:
                runs.append(run_case(case_id, t_final, figures_dir, figure_format))
                if progress is not None:
                    progress(case_id)
        else:
            with worker_pool(jobs) as pool:  # torn down before the staging directory, on any exit
                futures = {case_id: pool.submit(run_case, case_id, t_final, figures_dir, figure_format)
                           for case_id in compile_order(ids)}  # fmt: skip
                for done in as_completed(futures.values()):
                    run = done.result()
                    if progress is not None:
                        progress(run.id)
                runs = [futures[case_id].result() for case_id in ids]
        drawn: list[ClaimFigure] = []
        if figures_dir is not None:
            drawn = claim_figures({r.id: r.series for r in runs}, {r.id: r.metrics for r in runs}, runs[0].settle, HELD,
                                  figures_dir / "claims", figure_format)  # fmt: skip
        summary = build_summary(runs, t_final, drawn)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        md, html = render(summary, tmp)
        (tmp / "report.md").write_text(md, encoding="utf-8")
        (tmp / "method.md").write_bytes(resources.files("mfsmc.reporting").joinpath("method.md").read_bytes())
        (tmp / "report.html").write_text(html, encoding="utf-8")
    return summary

