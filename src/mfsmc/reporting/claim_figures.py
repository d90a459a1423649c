"""A figure for each claim the reproduction decides, drawn from the cases' decimated signals.

The cases run in worker processes; each hands back the min/max envelopes of
the few signals these figures need (:func:`envelopes`), so the figures cost
no second run and no trajectory crosses a process boundary.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc.reporting import style
from mfsmc.reporting.decimate import minmax_decimate
from mfsmc.simulation.result import SimulationResult

BUCKETS = 1200
Series = dict[str, tuple[np.ndarray, np.ndarray]]

# Sign/layer pairs for the chattering comparison, and model-free/model-based pairs, in order of preference.
CHATTER_PAIRS = (("mf-lin2-sign", "mf-lin2-bl"), ("mf-non2-sign", "mf-non2-bl"), ("mf-lin1-sign", "mf-lin1-bl"),
                 ("mf-non1-sign", "mf-non1-bl"))  # fmt: skip
MODEL_PAIRS = (("mf-non2-sign", "mb-slotine-sign"), ("mf-non2-bl", "mb-slotine-bl"))


WINDOW = 0.05  # s of raw samples after settling, where the sign law's chattering of u shows sample by sample


def envelopes(result: SimulationResult) -> Series:
    """The signals the claim figures draw: decimated x^(n) − x_d^(n) and |x̃|, and u raw over a short window."""
    t = result.t
    n = result.order
    window = (t >= result.settle) & (t < result.settle + WINDOW)
    return {
        "en": minmax_decimate(t, result.error[:, n], BUCKETS),
        "abs_e0": minmax_decimate(t, np.abs(result.error[:, 0]), BUCKETS),
        "u_window": (t[window].copy(), result.u[window].copy()),
    }


@dataclass(frozen=True)
class ClaimFigure:
    """A claim's figure: the claim it shows, its file (relative to the report) and its caption."""

    claim: str
    path: str
    caption: str


def chattering(series: Mapping[str, Series], settle: float, out: Path, fmt: str) -> ClaimFigure | None:
    """Sign against layer on the same axes: the highest derivative's error after settling, u sample by sample."""
    pair = next((p for p in CHATTER_PAIRS if all(c in series for c in p)), None)
    if pair is None:
        return None
    fig, (top, bottom) = style.new_figure(rows=2, height=5.4)
    for case, color in zip(pair, (style.VERMILION, style.BLUE), strict=True):
        t, y = series[case]["en"]
        keep = t >= settle
        top.plot(t[keep], y[keep], linewidth=0.7, color=color, label=case)
        tw, uw = series[case]["u_window"]
        bottom.step(tw, uw, where="post", linewidth=0.8, color=color, label=case)
    top.set_title(f"{pair[0]} and {pair[1]}: chattering", fontsize=10.5)
    top.set_ylabel(r"$x^{(n)} - x_d^{(n)}$")
    bottom.set_title(f"the input u, sample by sample, over {WINDOW * 1e3:g} ms after settling", fontsize=9)
    bottom.set_ylabel("$u$")
    for ax in (top, bottom):
        ax.set_xlabel("$t$ (s)")
        style.legend_outside(ax)
    path = style.save(fig, out / f"chattering.{fmt}", fmt)
    return ClaimFigure("boundary-layer-smooth", f"figures/claims/{path.name}",
                       f"Claims 1 and 2: the sign law ({pair[0]}) chatters in the highest derivative and in u, "
                       f"sample by sample; the boundary layer ({pair[1]}) is smooth. Same axes for both.")  # fmt: skip


def sliding(metrics: Mapping[str, Mapping[str, Any]], held: float, out: Path, fmt: str) -> ClaimFigure | None:
    """The share of samples off the sliding condition, per case, against the claim's threshold."""
    cases = [c for c, m in metrics.items() if m.get("sliding_condition") is not None]
    if not cases:
        return None
    fig, (ax,) = style.new_figure(rows=1, height=3.8)
    off = np.array([max(1.0 - metrics[c]["sliding_condition"], 1e-7) for c in cases])
    ax.barh(range(len(cases)), off, color=[style.BLUE if c.endswith("sign") else style.GREEN for c in cases])
    ax.axvline(1.0 - held, color=style.VERMILION, linestyle="--", linewidth=1.0, label=f"claim: at most {1 - held:.1%}")
    ax.set_xscale("log")
    ax.set_yticks(range(len(cases)), cases)
    ax.invert_yaxis()
    ax.set_xlabel("share of samples off the sliding condition (log; none at all is drawn at 1e-7)")
    ax.set_ylabel("case")
    ax.set_title("sliding condition: the samples where it fails")
    style.legend_outside(ax)
    path = style.save(fig, out / f"sliding_condition.{fmt}", fmt)
    return ClaimFigure("sliding-condition-holds", f"figures/claims/{path.name}",
                       "Claim 3: the share of samples where the sliding condition fails (sign laws: s·ṡ ≤ −η|s| but "
                       "for the quasi-sliding band; layers: |s| ≤ φ), against the claim's threshold.")  # fmt: skip


def model_free_vs_model_based(series: Mapping[str, Series], out: Path, fmt: str) -> ClaimFigure | None:
    """|x̃| of the model-free law and of the model-based law on the nonlinear second-order plant, log scale."""
    pairs = [p for p in MODEL_PAIRS if all(c in series for c in p)]
    if not pairs:
        return None
    fig, (ax,) = style.new_figure(rows=1, height=4.0)
    for (free, based), dash in zip(pairs, ("-", "--"), strict=False):
        for case, color in ((free, style.BLUE), (based, style.VERMILION)):
            t, y = series[case]["abs_e0"]
            ax.plot(t, np.maximum(y, 1e-14), linewidth=0.7, color=color, linestyle=dash, label=case)
    ax.set_yscale("log")
    ax.set_xlabel("$t$ (s)")
    ax.set_ylabel(r"$|\tilde{x}|$ (log)")
    ax.set_title("model-free against model-based: position error")
    style.legend_outside(ax)
    path = style.save(fig, out / f"model_free_vs_model_based.{fmt}", fmt)
    return ClaimFigure("model-free-beats-model-based", f"figures/claims/{path.name}",
                       "Claim 5: the model-free law tracks its nonlinear second-order plant more closely than the "
                       "model-based law of Slotine & Li tracks its example (position error, log scale).")  # fmt: skip


def claim_figures(series: Mapping[str, Series], metrics: Mapping[str, Mapping[str, Any]], settle: float, held: float,
                  out: Path, fmt: str = "png") -> list[ClaimFigure]:  # fmt: skip
    """Draw every claim figure the cases run allow into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    drawn = [chattering(series, settle, out, fmt), sliding(metrics, held, out, fmt),
             model_free_vs_model_based(series, out, fmt)]  # fmt: skip
    return [f for f in drawn if f is not None]
