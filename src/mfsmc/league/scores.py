"""The league's scores: what one run is worth, what a table says of a law, and the overall ranking.

**One run** (:func:`record`), over the samples after ``settle``, per channel c:

- the error share e_c = mean |x̃_c| / R_c, R_c the peak-to-peak range of x_d,c over the run;
- the high-frequency chatter χ_c = TV(u_c − MA_w(u_c)) per second, MA_w the centred moving
  average over ``chatter_window`` (the slow input a reference needs is taken out; what is left
  is what wears an actuator);
- the saturated share: the samples with |u_c| at its limit;
- the peak slow input max |MA_w(u_c)| (what the reference needs, without the chatter: the
  ``tight`` condition's limits are a share of the nominal run's);
- the cost J = mean_c e_c + weight · mean_c χ_c / u_limit,c — the tuning cost, and each
  table's measure;
- *failed*: it diverged or did not track (max |x̃| after settling above 10 % of x_d's range on
  some channel). A run that fails is never ranked by its error.

**A table** (one plant, one condition) orders the laws by the share of their runs that failed,
then by the median cost of the others (the p95 — the worst plants — for ``variation``), and
shows magnitudes: the median and p95 of max |x̃| as log10 of their ratio to the table's best,
the chatter, u_max and the saturated share.

**Overall**: each table gives a law log10(S/S_best), S its table statistic with a failed run
counted at :data:`FAILED_COST` (an error as large as the reference's whole range); the ranking
is by the mean of these over every table the law ran in, shown with their spread (standard
deviation), the mean place, and the number of tables where the law's median error is the smallest
(the error alone, its chatter aside).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.ndimage import uniform_filter1d

from mfsmc.tuning.search import DIVERGED_COST

DIVERGED = DIVERGED_COST
FAILED_COST = 1.0
AT_LIMIT = 1.0 - 1e-9


def chatter(u: np.ndarray, ts: float, window: float) -> float:
    """TV(u − MA_w(u)) per second: the total variation of u with its centred moving average over ``window`` removed.

    Examples
    --------
    >>> t = np.arange(0.0, 1.0, 1e-3)
    >>> round(chatter(np.sin(2 * np.pi * t), 1e-3, 0.05), 3)        # a slow input: 2 % of its TV (4 per s) is left
    0.097
    >>> chatter(0.5 * (-1.0) ** np.arange(1000), 1e-3, 0.05) > 900   # ±0.5 every sample: ~1000 per second
    True
    """
    if u.size < 2:
        return 0.0
    high = u - moving_average(u, ts, window)
    return float(np.abs(np.diff(high)).sum() / (ts * (u.size - 1)))


def moving_average(u: np.ndarray, ts: float, window: float) -> np.ndarray:
    """The centred moving average of u over ``window`` seconds (an odd number of samples; the ends held)."""
    w = max(1, round(window / ts) | 1)
    return np.asarray(uniform_filter1d(u, size=w, mode="nearest"))


def record(result: Any, limits: list[float], weight: float, window: float) -> dict[str, Any]:
    """One run's scores (see the module docstring); ``limits`` are each channel's ±limit in that run."""
    m = result.metrics
    chans = getattr(result, "channels", (result,))
    if m["diverged"]:
        t_div = m["t_diverged"] or 0.0
        return {"failed": True, "diverged": True, "cost": DIVERGED * (2.0 - t_div / max(result.t[-1], result.ts)),
                "max_error": None, "error_share": None, "chatter": None, "u_max": None, "saturated": None,
                "u_peak": None, "signal": None}  # fmt: skip
    k = int(np.searchsorted(result.t, result.settle - 1e-12))
    u = result.u.reshape(len(result.t), -1)[k:]
    shares, errors, chat, sat, slow = [], [], [], [], []
    for c, ch in enumerate(chans):
        xd, err = ch.x_d[:, 0], np.abs(ch.error[k:, 0])
        span = float(np.ptp(xd)) or float(np.abs(xd).max()) or 1.0
        shares.append(float(err.mean()) / span)
        errors.append(float(err.max()))
        chat.append(chatter(u[:, c], result.ts, window))
        slow.append(float(np.abs(moving_average(u[:, c], result.ts, window)).max()))
        sat.append(float(np.mean(np.abs(u[:, c]) >= AT_LIMIT * limits[c])))
    cost = float(np.mean(shares) + weight * np.mean([x / lim for x, lim in zip(chat, limits, strict=True)]))
    tail = max(0, len(result.t) - round(0.5 / result.ts))  # the last half second, channel 1
    return {"failed": bool(m["failed"]), "diverged": False, "cost": cost if math.isfinite(cost) else DIVERGED,
            "max_error": max(errors), "error_share": float(np.mean(shares)), "chatter": float(sum(chat)),
            "u_max": float(np.abs(u).max()), "saturated": float(np.mean(sat)),
            "u_peak": slow,
            "signal": {"t": result.t[tail:].tolist(), "u": result.u.reshape(len(result.t), -1)[tail:, 0].tolist()}}  # fmt: skip


def _stat(values: list[float], q: float) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.percentile(v, q)) if v else None


def summarise(runs: list[dict[str, Any]], statistic: str = "median") -> dict[str, Any]:
    """A table's line for one law: the failed share, its cost statistic (``"median"`` or ``"p95"``) over the runs
    that did not fail and the same with failed runs at :data:`FAILED_COST` (the overall score), and the medians and
    p95 of the other scores over the runs that did not fail."""
    q = 95.0 if statistic == "p95" else 50.0
    ok = [r for r in runs if not r["failed"]]
    return {
        "runs": len(runs),
        "statistic": statistic,
        "failed": (len(runs) - len(ok)) / len(runs) if runs else 1.0,
        "diverged": sum(1 for r in runs if r["diverged"]) / len(runs) if runs else 0.0,
        "cost": _stat([r["cost"] for r in ok], q),
        "score": _stat([FAILED_COST if r["failed"] else r["cost"] for r in runs], q),
        "max_error_median": _stat([r["max_error"] for r in ok], 50),
        "max_error_p95": _stat([r["max_error"] for r in ok], 95),
        "chatter_median": _stat([r["chatter"] for r in ok], 50),
        "u_max_median": _stat([r["u_max"] for r in ok], 50),
        "saturated_median": _stat([r["saturated"] for r in ok], 50),
    }


def order_key(line: dict[str, Any]) -> tuple[float, float]:
    """A table's order: the failed share, then the cost statistic of the runs that did not fail."""
    return (line["failed"], math.inf if line["cost"] is None else line["cost"])


def log_ratio(value: float | None, best: float | None) -> float | None:
    """log10(value/best), None where either is missing or not positive."""
    if value is None or best is None or value <= 0 or best <= 0:
        return None
    return math.log10(value / best)


def rank_table(lines: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One table's rows in their places, each with its magnitudes relative to the table's best."""
    order = sorted(lines, key=lambda name: order_key(lines[name]))

    def best(key: str) -> float | None:
        values = [lines[n][key] for n in lines if lines[n][key] is not None and lines[n][key] > 0]
        return min(values) if values else None

    bests = {key: best(key) for key in ("max_error_median", "max_error_p95", "score")}
    return [{"place": i, "law": name, **lines[name],
             "log_error_median": log_ratio(lines[name]["max_error_median"], bests["max_error_median"]),
             "log_error_p95": log_ratio(lines[name]["max_error_p95"], bests["max_error_p95"]),
             "log_score": log_ratio(lines[name]["score"], bests["score"])}
            for i, name in enumerate(order, start=1)]  # fmt: skip


def overall(tables: dict[str, dict[str, list[dict[str, Any]]]], entrants: list[str]) -> list[dict[str, Any]]:
    """The overall ranking: by the mean log10 ratio of the table score to the best, with its spread and mean place."""
    ratios: dict[str, list[float]] = {e: [] for e in entrants}
    places: dict[str, list[int]] = {e: [] for e in entrants}
    smallest = dict.fromkeys(entrants, 0)
    for conditions in tables.values():
        for rows in conditions.values():
            for row in rows:
                places[row["law"]].append(row["place"])
                if row["log_score"] is not None:
                    ratios[row["law"]].append(row["log_score"])
                smallest[row["law"]] += row["log_error_median"] == 0.0
    ran = [e for e in entrants if places[e]]
    out = [{"law": e, "mean_log_ratio": float(np.mean(ratios[e])) if ratios[e] else None,
            "spread": float(np.std(ratios[e])) if ratios[e] else None, "mean_place": float(np.mean(places[e])),
            "ran_in": len(places[e]), "smallest_error_in": smallest[e]} for e in ran]  # fmt: skip
    return sorted(out, key=lambda e: (math.inf if e["mean_log_ratio"] is None else e["mean_log_ratio"], e["mean_place"]))


def choices(results: list[dict[str, Any]], families: dict[str, list[str]]) -> dict[tuple[str, str], str]:
    """(plant, family) → the family's entry of lowest tuned cost on that plant (chosen on the tuning plant)."""
    out: dict[tuple[str, str], str] = {}
    for r in results:
        if "skipped" in r:
            continue
        key = (r["plant"], r["family"])
        if key not in out or r["tuned"]["cost"] < by_name(results, r["plant"], out[key])["tuned"]["cost"]:
            out[key] = r["law"]
    return {k: out[k] for k in out if k[1] in families}


def by_name(results: list[dict[str, Any]], plant: str, law: str) -> dict[str, Any]:
    return next(r for r in results if r["plant"] == plant and r["law"] == law)


def rank(results: list[dict[str, Any]], plants: list[str], families: dict[str, list[str]],
         conditions: tuple[str, ...]) -> dict[str, Any]:  # fmt: skip
    """Every table (plant × condition) with the families in their places, the overall ranking and each
    family's choice of entry per plant. ``families`` maps a family to its entries' names."""
    chosen = choices(results, families)
    tables: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for plant in plants:
        here = {f: by_name(results, plant, law) for (p, f), law in chosen.items() if p == plant}
        tables[plant] = {}
        for cond in conditions:
            rows = rank_table({f: r["conditions"][cond] for f, r in here.items() if r["conditions"].get(cond)})
            for row in rows:
                row["entry"] = here[row["law"]]["law"]
            tables[plant][cond] = rows
    return {"tables": tables, "overall": overall(tables, list(families)),
            "chosen": [{"plant": p, "family": f, "law": law} for (p, f), law in chosen.items()]}
