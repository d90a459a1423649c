"""The boundary map: where the loop tracks, where it diverges, where it runs on but misses, and its error where it tracks."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from mfsmc.reporting import style
from mfsmc.sweeps.spec import axis_dimension


def boundary_map(ds: Any, path: Path, fmt: str = "png") -> Path:
    """Write :func:`draw_boundary_map` of the dataset to ``path`` as ``fmt`` (png, svg or pdf)."""
    return style.save(draw_boundary_map(ds), path, fmt)


def draw_boundary_map(ds: Any) -> Figure:
    """log10 max |x − x_d| over the first two axes where the loop tracks; cells that diverged in vermilion,
    cells that ran on but did not track (max |x̃| after settling above the tolerance) in purple; faceted over a third.

    A sampled sweep is drawn as a scatter over its first two axes.
    """
    axes = json.loads(ds.attrs["axes"])
    dims = [axis_dimension(a) for a in axes]
    err = ds["max_abs_error"].isel(derivative=0)
    if "channel" in err.dims:  # a plant of many channels: the worst channel
        err = err.max("channel")
    # 0: tracked, 1: ran on but did not track, 2: diverged (the worst over channels and hidden axes, by max)
    state = ds["failed"].astype(np.int8) + ds["diverged"].astype(np.int8)
    fig = Figure(figsize=(7.0, 5.0), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    if ds.attrs["method"] != "grid":
        ax = fig.add_subplot()
        x = ds[dims[0]].values
        y = ds[dims[1]].values if len(dims) > 1 else np.zeros_like(x)
        ok, missed, div = (state.values == i for i in range(3))
        sc = ax.scatter(x[ok], y[ok], c=np.log10(err.values[ok]), s=14, cmap="viridis")
        ax.scatter(x[missed], y[missed], c=style.PURPLE, marker="s", s=14, label=MISSED)
        ax.scatter(x[div], y[div], c=style.VERMILION, marker="x", s=18, label="diverged")
        fig.colorbar(sc, ax=ax, label=r"$\log_{10}\max|\tilde{x}|$")
        ax.set_xlabel(axes[0])
        ax.set_ylabel(axes[1] if len(axes) > 1 else "")
        ax.set_title(f"{ds.attrs['base_scenario']}: where the loop breaks (×: diverged, ■: did not track)")
        style.legend_outside(ax)
    else:
        facets = [None] if len(dims) < 3 else list(range(ds.sizes[dims[2]]))
        cols = min(3, len(facets))
        rows = math.ceil(len(facets) / cols)
        fig.set_size_inches(5.0 * cols + 1.0, 4.0 * rows)
        for f, facet in enumerate(facets):
            ax = fig.add_subplot(rows, cols, f + 1)
            e, d = err, state
            if facet is not None:
                e, d = e.isel({dims[2]: facet}), d.isel({dims[2]: facet})
            extra = [dim for dim in e.dims if dim not in dims[:2]]
            if extra:  # a fourth axis and more: the worst case over them
                e, d = e.max(extra), d.max(extra)
            x = ds[dims[0]].values
            if len(dims) == 1:
                e, d = e.expand_dims("_y"), d.expand_dims("_y")
                y = np.array([0.0])
                grid_e, grid_d = e.values, d.values
            else:
                y = ds[dims[1]].values
                grid_e, grid_d = e.transpose(dims[1], dims[0]).values, d.transpose(dims[1], dims[0]).values
            with np.errstate(divide="ignore"):
                log_e = np.where(grid_d == 0, np.log10(grid_e), np.nan)
            mesh = ax.pcolormesh(cell_edges(x), cell_edges(y), log_e, cmap="viridis", shading="flat")
            ax.pcolormesh(cell_edges(x), cell_edges(y), np.where(grid_d > 0, grid_d, np.nan), vmin=1, vmax=2,
                          cmap=ListedColormap([style.PURPLE, style.VERMILION]), shading="flat")  # fmt: skip
            fig.colorbar(mesh, ax=ax, label=r"$\log_{10}\max|\tilde{x}|$")
            ax.set_xlabel(axes[0])
            ax.set_ylabel(axes[1] if len(axes) > 1 else "")
            if is_log_spaced(x):
                ax.set_xscale("log")
            if len(y) > 1 and is_log_spaced(y):
                ax.set_yscale("log")
            if facet is not None:
                ax.set_title(f"{axes[2]} = {ds[dims[2]].values[facet]:g}", fontsize=9)
        fig.suptitle(f"{ds.attrs['base_scenario']}: boundary map", fontsize=11)
        fig.legend(handles=[Patch(color=style.VERMILION, label="diverged"), Patch(color=style.PURPLE, label=MISSED)],
                   loc="outside lower center", ncols=2, fontsize=9, frameon=False)  # fmt: skip
    return fig


MISSED = "did not track (max |x̃| after settling > tolerance)"


def cell_edges(v: np.ndarray) -> np.ndarray:
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    if is_log_spaced(v):
        lv = np.log(v)
        mid = (lv[1:] + lv[:-1]) / 2
        return np.exp(np.concatenate([[lv[0] - (mid[0] - lv[0])], mid, [lv[-1] + (lv[-1] - mid[-1])]]))
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def is_log_spaced(v: np.ndarray) -> bool:
    if len(v) < 3 or np.any(v <= 0):
        return False
    ratios = v[1:] / v[:-1]
    return bool(np.allclose(ratios, ratios[0]) and not np.allclose(np.diff(v), np.diff(v)[0]))
