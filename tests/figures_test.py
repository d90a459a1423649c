"""Every figure carries what a reader needs: a title naming the case, labelled axes, the settling
time marked, a steady-state panel scaled by the steady state; the report's links resolve."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from mfsmc.reporting import style
from mfsmc.reporting.figures import STEADY, draw, figure_set, write_figures
from mfsmc.reporting.report import reproduce
from mfsmc.scenarios import THESIS_CASES, thesis_case
from mfsmc.studies import STUDIES, run_study
from mfsmc.sweeps import run_sweep
from mfsmc.sweeps.boundary import draw_boundary_map

HORIZON = 3.0
FACTOR = 1.5  # a steady-state panel's limits lie within this factor of the steady state's largest magnitude


def _labelled(fig: Figure) -> None:
    for ax in fig.axes:
        if ax.get_label() == "<colorbar>":
            continue
        twins = [o for o in fig.axes if o is not ax and ax.get_shared_x_axes().joined(ax, o)]  # a twinx shares x
        xlabel = ax.get_xlabel().strip() or any(o.get_xlabel().strip() for o in twins)
        assert xlabel and ax.get_ylabel().strip(), f"unlabelled axes in {fig.axes[0].get_title()!r}"


def _steady_magnitude(result, name: str) -> float:  # type: ignore[no-untyped-def]
    after = result.t >= result.settle - 1e-9 * result.ts
    if name == "control_effort":
        y = result.u
    elif name == "sliding_condition":
        y = np.concatenate([result.s * result.sdot, result.eta * np.abs(result.s)])
        after = np.concatenate([after, after])
    elif name == "boundary_layer":
        y = result.s
    else:
        j = ("position", "velocity", "acceleration").index(name.removesuffix("_error"))
        y = result.error[:, j]
    return float(np.max(np.abs(y[after])))


@pytest.mark.parametrize("case_id", THESIS_CASES)
def test_every_figure_of_a_case_has_what_a_reader_needs(case_id: str) -> None:
    result = thesis_case(case_id).run(HORIZON)
    for spec in figure_set(result):
        fig = draw(result, spec, case_id)
        titles = [ax.get_title() for ax in fig.axes] + [fig.get_suptitle()]
        assert any(case_id in t for t in titles), spec.name
        _labelled(fig)
        time_plot = not spec.name.startswith("phase_plane")
        if time_plot:
            settles = [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_label() == style.SETTLE_LABEL]
            assert settles and all(np.allclose(ln.get_xdata(), result.settle) for ln in settles), spec.name
        steady = [ax for ax in fig.axes if ax.get_label() == STEADY]
        if spec.name.endswith("_error") or spec.name in ("control_effort", "sliding_condition", "boundary_layer"):
            assert len(steady) == 1, spec.name
            top = _steady_magnitude(result, spec.name)
            lo, hi = steady[0].get_ylim()
            assert max(abs(lo), abs(hi)) >= top and max(abs(lo), abs(hi)) <= FACTOR * top, (spec.name, lo, hi, top)


def test_the_layers_steady_panel_shows_the_smooth_error_not_the_transient() -> None:
    # mf-lin2-bl's acceleration error: a −0.31 transient at t = 0, then ~1e-4. The steady panel is on 1e-4.
    result = thesis_case("mf-lin2-bl").run(HORIZON)
    spec = next(s for s in figure_set(result) if s.name == "acceleration_error")
    steady = next(ax for ax in draw(result, spec, "mf-lin2-bl").axes if ax.get_label() == STEADY)
    assert max(map(abs, steady.get_ylim())) < 1e-3


@pytest.mark.parametrize("name", list(STUDIES))
def test_study_figures_name_the_case_and_label_their_axes(name: str) -> None:
    for fig in run_study(name, quick=True).figures.values():
        assert any("mf-lin2" in ax.get_title() for ax in fig.axes)
        _labelled(fig)


def test_the_boundary_map_names_its_scenario(tmp_path: Path) -> None:
    (tmp_path / "s.toml").write_text('scenario = "mf-lin2-sign"\n[axes]\n"plant.gain" = [0.5, 2.5]\n'
                                     '"controller.lam" = [10.0, 20.0]\n[run]\nchunk = 4\n')  # fmt: skip
    (tmp_path / "base.toml").write_text("")
    outcome = run_sweep(tmp_path / "s.toml", tmp_path / "o")
    from mfsmc.sweeps import open_sweep

    fig = draw_boundary_map(open_sweep(outcome.dataset_path))
    assert "mf-lin2-sign" in fig.get_suptitle()
    _labelled(fig)


def test_figure_files_are_small_and_vector_formats_work(tmp_path: Path) -> None:
    result = thesis_case("mf-non2-sign").run(HORIZON)
    for fmt in ("png", "svg", "pdf"):
        paths = list(write_figures(result, "mf-non2-sign", tmp_path / fmt, fmt))
        assert len(paths) == 10 and all(p.suffix == f".{fmt}" for p in paths)
        assert all(p.stat().st_size < 300_000 for p in paths), [(p.name, p.stat().st_size) for p in paths]
    assert (tmp_path / "svg" / "position_error.svg").read_text().lstrip().startswith("<?xml")


def test_the_reports_figures_and_links_resolve(tmp_path: Path) -> None:
    out = tmp_path / "r"
    reproduce(out, ["mf-lin2-sign", "mf-lin2-bl", "mb-slotine-sign", "mf-non2-sign"], 2.0)
    md = (out / "report.md").read_text()
    links = re.findall(r"\]\(([^)]+)\)", md)
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert len(images) == 4 * 10 + 3  # every case's figures and the three claim figures
    assert all((out / link).exists() for link in links), [link for link in links if not (out / link).exists()]
    html = (out / "report.html").read_text()
    assert html.count("<figcaption>") == len(images) and "Thesis figures 31–44" in html
    assert (out / "method.md").read_text().startswith("# The method mfsmc implements")
    assert "±" not in md.split("## Claims")[0].split("## Cases")[1]  # one range format: lo … hi
