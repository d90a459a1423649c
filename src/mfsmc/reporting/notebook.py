"""A run in a notebook: its figure (x against x_d, the error after settling, u), an HTML summary, an xarray Dataset.

:class:`~mfsmc.SimulationResult` and :class:`~mfsmc.MultiChannelResult` call
these as ``result.plot()``, ``result._repr_html_()`` and ``result.to_xarray()``.
"""

from __future__ import annotations

import html
import json
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mfsmc.reporting import style
from mfsmc.reporting.decimate import minmax_decimate

POINTS = 2000  # points a curve keeps on screen (min–max decimated): a long run draws as fast as a short one


def plot(result: Any) -> Figure:
    """x and x_d, the error x − x_d after settling, and the input u; a plant of many channels one row per channel."""
    channels = list(getattr(result, "channels", None) or [result])
    if len(result.t) == 0:
        raise ValueError("the run recorded no sample (record_every=0): nothing to plot; run it with record_every=1 "
                         "or k > 1")  # fmt: skip
    fig, axes = style.new_figure(height=2.4 * len(channels) + 0.6, width=10.0, nrows=len(channels), ncols=3,
                                 squeeze=False)  # fmt: skip
    for i, run in enumerate(channels):
        ax_x, ax_e, ax_u = axes[3 * i : 3 * i + 3]
        suffix = f" (channel {i + 1})" if len(channels) > 1 else ""
        _curve(ax_x, run.t, run.x_d[:, 0], "x_d", color=style.BLACK, linestyle="--", linewidth=0.8)
        _curve(ax_x, run.t, run.x[:, 0], "x", linewidth=1.0)
        ax_x.set_ylabel("x" + suffix)
        after = run.t >= run.settle - 1e-9 * run.ts
        _curve(ax_e, run.t[after], run.error[after, 0], r"$x - x_d$", linewidth=0.8)
        tol = run.metrics["tolerance"]
        if tol is not None:
            for sign in (-1.0, 1.0):
                ax_e.axhline(sign * tol, color=style.GREY, linestyle=":", linewidth=0.9)
        verdict = "failed" if run.metrics["failed"] else "tracked"
        ax_e.set_ylabel(r"$x - x_d$ after settle")
        ax_e.set_title(f"{verdict}: max |x − x_d| = {_num(run.metrics['max_abs_error'][0])}", fontsize=9)
        _curve(ax_u, run.t, run.u, "u", linewidth=0.8)
        ax_u.set_ylabel("u" + suffix)
    for ax in axes[-3:]:
        ax.set_xlabel("t (s)")
    axes[0].legend(frameon=False, fontsize=8)
    return fig


def _curve(ax: Any, t: np.ndarray, y: np.ndarray, label: str, **kw: Any) -> None:
    if len(t) == 0:
        return
    td, yd = minmax_decimate(t, y, POINTS)
    ax.plot(td, yd, label=label, **kw)


def _num(value: Any) -> str:
    return "–" if value is None else f"{value:.3g}"


def html_summary(result: Any) -> str:
    """A compact HTML table: the plant, the law, the samples, the verdict and the headline metrics."""
    m, info = result.metrics, result.info
    rows = [("plant", info.get("plant")), ("law", info.get("controller")), ("samples", m["samples"]),
            ("Ts", f"{result.ts:g} s"), ("settle", f"{result.settle:g} s")]  # fmt: skip
    failure = getattr(result, "failure", None)
    if failure is not None:
        rows.append(("stopped", failure.summary()))
    verdict = "diverged" if m["diverged"] else ("failed: did not track" if m["failed"] else "tracked")
    rows.append(("verdict", f"{verdict} (tolerance {_tolerances(m['tolerance'])})"))
    errors = m["max_abs_error"]
    if errors and isinstance(errors[0], list):  # many channels: each one's position error
        rows.append(("max |x − x_d| after settle", " | ".join(f"{i}: {_num(e[0])}" for i, e in enumerate(errors, 1))))
    else:
        rows.append(("max |x − x^(j)_d| after settle, j = 0 … n", _per(errors)))
    rows.append(("u_max", _per(m["u_max"])))
    rows.append(("TV(u)", _per(m["u_total_variation"])))
    body = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>"
                   for k, v in rows)  # fmt: skip
    return f"<table><caption>{html.escape(type(result).__name__)}</caption>{body}</table>"


def _per(value: Any) -> str:
    if isinstance(value, list):
        return ", ".join(_per(v) for v in value)
    return _num(value) if isinstance(value, float | int) or value is None else str(value)


def _tolerances(value: Any) -> str:
    return ", ".join(_num(v) for v in value) if isinstance(value, list) else _num(value)


def to_xarray(result: Any) -> Any:
    """The signals as one ``xarray.Dataset``, time ``t`` (s) as the coordinate, the run's settings as attributes."""
    import xarray as xr

    cols = result.columns()
    t = cols.pop("t")
    data = {name: ("t", values, {"long_name": _long_name(name)}) for name, values in cols.items()}
    attrs = {"ts": result.ts, "settle": result.settle, "diverged": int(result.diverged),
             "record_every": result.record_every,
             "metrics": json.dumps(result.metrics, allow_nan=False),
             **{k: v if isinstance(v, int | float | str) and not isinstance(v, bool) else str(v)
                for k, v in result.info.items()}}  # fmt: skip
    return xr.Dataset(data, coords={"t": ("t", t, {"units": "s", "long_name": "time"})}, attrs=attrs)


def _long_name(column: str) -> str:
    """``x1_2`` → "x^(1), channel 2"; ``xd0`` → "x_d^(0)"; ``u_cmd`` → "u_cmd" …"""
    head, _, tail = column.rpartition("_")
    base, channel = (head, tail) if head and tail.isdigit() else (column, "")
    for stem, name in (("xd", "x_d"), ("x", "x")):
        if base.startswith(stem) and base[len(stem) :].isdigit():
            base = f"{name}^({base[len(stem):]})"
            break
    return base + (f", channel {channel}" if channel else "")
