"""The gain search the league and ``mfsmc tune`` share: a seeded Latin hypercube, then Nelder–Mead.

The gains are searched on a log scale within their ranges. Half the budget is a seeded Latin
hypercube (``scipy.stats.qmc``), evaluated as one batch; the other half is Nelder–Mead
(``scipy.optimize``) from the best point. The cost of a run is the IAE of the position error
plus ``weight`` times the total variation of u (summed over channels); a run that diverges
costs 10⁶ plus the part of the horizon it missed, so an earlier divergence is worse.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

DIVERGED_COST = 1e6
REFUSED_COST = 3 * DIVERGED_COST  # a point the law refuses (K < η, say): worse than any run


def score(m: dict[str, Any], t_final: float, weight: float) -> float:
    """The tuning cost of one run's metrics: IAE of x̃ (summed over channels) + ``weight``·TV(u), or the divergence cost.

    Examples
    --------
    >>> score({"diverged": False, "iae": [0.5, 1.0], "u_total_variation": 100.0}, 4.0, 1e-4)
    0.51
    >>> score({"diverged": True, "t_diverged": 1.0}, 4.0, 1e-4)   # diverged at a quarter of the horizon
    1750000.0
    """
    if m["diverged"]:
        return DIVERGED_COST * (2.0 - (m["t_diverged"] or 0.0) / t_final)
    iae = per_channel_sum(m["iae"], 0)
    tv = m["u_total_variation"]
    tv = sum(tv) if isinstance(tv, list) else tv
    return float(iae + weight * tv)


def per_channel(per_order: Any, j: int) -> list[float] | None:
    """Entry j of a per-order metric, one per channel (None when a channel has none)."""
    values = [c[j] for c in per_order] if isinstance(per_order[0], list) else [per_order[j]]
    return None if any(v is None for v in values) else [float(v) for v in values]


def per_channel_sum(per_order: Any, j: int) -> float:
    """Entry j summed over channels (inf when missing)."""
    values = per_channel(per_order, j)
    return math.inf if values is None else sum(values)


@dataclass(frozen=True)
class SearchResult:
    """The best gains found, their cost, and every point tried (log-gains, cost) in order."""

    gains: dict[str, float]
    cost: float
    trail: list[tuple[np.ndarray, float]]

    @property
    def evaluations(self) -> int:
        return len(self.trail)


def search(costs: Callable[[list[dict[str, float]]], Sequence[float]], ranges: dict[str, tuple[float, float]],
           evaluations: int, seed: int = 0, start: dict[str, float] | None = None,
           latin: float = 0.5) -> SearchResult:  # fmt: skip
    """Minimise a cost over gains within ``ranges`` (log scale) with ``evaluations`` runs.

    Parameters
    ----------
    costs : callable
        Takes a list of gain mappings and returns their costs (a batch: the Latin hypercube's
        points come all at once).
    ranges : dict
        ``{name: (low, high)}``, 0 < low < high.
    evaluations : int
        The budget: a share ``latin`` (half by default) a seeded Latin hypercube, the rest
        Nelder–Mead from its best point.
    seed : int
        The Latin hypercube's seed.
    start : dict, optional
        Gains to try first, in the first batch (clipped into the ranges; one of the budget's
        runs): the search then never ends worse than that point.
    latin : float
        The Latin hypercube's share of the budget; 0 with ``start`` goes on from ``start`` by
        Nelder–Mead alone.

    Examples
    --------
    >>> r = search(lambda points: [(math.log(p["a"]) - 1.0) ** 2 for p in points], {"a": (0.1, 100.0)}, 40)
    >>> abs(r.gains["a"] - math.e) < 0.01, r.evaluations   # the minimum, at a = e
    (True, 40)
    """
    from scipy.optimize import minimize
    from scipy.stats import qmc

    names = list(ranges)
    lo = np.log([ranges[k][0] for k in names])
    hi = np.log([ranges[k][1] for k in names])

    def gains_of(z: np.ndarray) -> dict[str, float]:
        return {k: float(v) for k, v in zip(names, np.exp(np.clip(z, lo, hi)), strict=True)}

    first = max(int(evaluations * latin), int(start is not None))
    count = first - (start is not None)
    sample = qmc.LatinHypercube(d=len(names), seed=seed).random(count) if count > 0 else np.zeros((0, len(names)))
    points = [lo + u * (hi - lo) for u in sample]
    if start is not None:
        points.insert(0, np.clip(np.log(np.maximum([float(start[k]) for k in names], 1e-300)), lo, hi))  # 0: the low end
    trail = list(zip(points, [float(c) for c in costs([gains_of(z) for z in points])], strict=True))
    best_z, best_cost = min(trail, key=lambda pc: pc[1])
    budget = evaluations - first
    if budget > 0:
        simplex = np.array([best_z] + [best_z + 0.1 * (hi - lo) * np.eye(len(names))[i] for i in range(len(names))])

        def objective(z: np.ndarray) -> float:
            c = float(costs([gains_of(z)])[0])
            trail.append((np.clip(z, lo, hi), c))
            return c

        minimize(objective, best_z, method="Nelder-Mead",
                 options={"maxfev": budget, "initial_simplex": simplex, "xatol": 1e-4, "fatol": 1e-12})  # fmt: skip
        best_z, best_cost = min(trail, key=lambda pc: pc[1])
    return SearchResult(gains_of(best_z), best_cost, trail)
