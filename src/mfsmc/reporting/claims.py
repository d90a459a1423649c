"""The thesis's five claims (docs/method.md §3), each decided from the runs' numbers.

A claim holds or not by a rule on the metrics, stated in its ``rule``; the
evidence is the numbers the rule read. A claim whose cases were not run is
not decided (``holds`` is None).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from mfsmc.simulation.result import SimulationResult

Metrics = Mapping[str, Any]

# A chattering signal swings back and forth many times per unit of its range: the chattering
# index TV(u) / (max u − min u) is about 2 per period for a smooth periodic u (15 over the thesis's
# 30 s of x_d = sin(πt/2)), and thousands under the sampled sign law.
CHATTER_INDEX = 200.0
NEAR_PERFECT = 1e-4  # max |x − x_d| after settling, with x_d of amplitude 1
SMALL = 1e-2
HELD = 0.999  # share of samples where the sliding condition holds


@dataclass(frozen=True)
class Claim:
    """One claim of the thesis and the rule that decides it."""

    id: str
    text: str
    rule: str
    decide: Callable[[Mapping[str, Metrics]], tuple[bool | None, dict[str, Any]]]


def chatter_index(metrics: Metrics, signal: str = "u") -> float:
    """The chattering index of ``"u"`` or of the ``"highest"`` derivative, from a run's metrics."""
    return float(metrics["chatter_index"][signal])


def chatter_indices(result: SimulationResult) -> dict[str, float]:
    """TV(y) / (max y − min y) for u and for x^(n): how many full swings each makes.

    Examples
    --------
    >>> import numpy as np
    >>> y = np.array([0.0, 1.0, 0.0, 1.0, 0.0])
    >>> _index(y)   # four unit steps over a range of 1
    4.0
    """
    return {"u": _index(result.u), "highest": _index(result.x[:, -1])}


def _index(y: np.ndarray) -> float:
    if y.size < 2:
        return 0.0
    span = float(y.max() - y.min())
    return float(np.abs(np.diff(y)).sum() / span) if span > 0 else 0.0


def _cases(runs: Mapping[str, Metrics], prefix: str = "", suffix: str = "") -> dict[str, Metrics]:
    return {k: v for k, v in runs.items() if k.startswith(prefix) and k.endswith(suffix)}


def _sign_chatters(runs: Mapping[str, Metrics]) -> tuple[bool | None, dict[str, Any]]:
    cases = _cases(runs, suffix="-sign")
    if not cases:
        return None, {"missing": "no sign case was run"}
    evidence = {
        k: {
            "max_position_error": m["max_abs_error"][0],
            "chatter_index_u": chatter_index(m, "u"),
            "chatter_index_highest_derivative": chatter_index(m, "highest"),
        }
        for k, m in cases.items()
    }
    holds = all(
        not cases[k]["diverged"]
        and e["max_position_error"] is not None
        and e["max_position_error"] <= NEAR_PERFECT
        and e["chatter_index_u"] >= CHATTER_INDEX
        and e["chatter_index_highest_derivative"] >= CHATTER_INDEX
        for k, e in evidence.items()
    )
    return holds, evidence


def _layer_smooth(runs: Mapping[str, Metrics]) -> tuple[bool | None, dict[str, Any]]:
    cases = _cases(runs, suffix="-bl")
    if not cases:
        return None, {"missing": "no boundary-layer case was run"}
    evidence = {
        k: {"max_position_error": m["max_abs_error"][0], "chatter_index_u": chatter_index(m, "u")} for k, m in cases.items()
    }
    holds = all(
        not cases[k]["diverged"]
        and e["max_position_error"] is not None
        and e["max_position_error"] <= SMALL
        and e["chatter_index_u"] < CHATTER_INDEX
        for k, e in evidence.items()
    )
    return holds, evidence


def _sliding_condition(runs: Mapping[str, Metrics]) -> tuple[bool | None, dict[str, Any]]:
    if not runs:
        return None, {"missing": "no case was run"}
    evidence = {k: {"sliding_condition": m["sliding_condition"], "violations": m["sliding_violations"]} for k, m in runs.items()}
    holds = all(e["sliding_condition"] is not None and e["sliding_condition"] >= HELD for e in evidence.values())
    return holds, evidence


def _same_law(runs: Mapping[str, Metrics]) -> tuple[bool | None, dict[str, Any]]:
    cases = _cases(runs, prefix="mf-")
    kinds = {k.split("-")[1] for k in cases}
    if not cases:
        return None, {"missing": "no model-free case was run"}
    evidence: dict[str, Any] = {
        k: {"diverged": m["diverged"], "max_position_error": m["max_abs_error"][0]} for k, m in cases.items()
    }
    evidence["plants"] = sorted(kinds)
    holds = all(
        not m["diverged"] and m["max_abs_error"][0] is not None and m["max_abs_error"][0] <= SMALL for m in cases.values()
    )
    if not {"lin1", "lin2", "non1", "non2"} <= kinds:
        return (False if not holds else None), evidence | {"missing": "not every plant kind was run"}
    return holds, evidence


def _model_free_beats_model_based(runs: Mapping[str, Metrics]) -> tuple[bool | None, dict[str, Any]]:
    pairs = [("mf-non2-sign", "mb-slotine-sign"), ("mf-non2-bl", "mb-slotine-bl")]
    present = [(a, b) for a, b in pairs if a in runs and b in runs]
    if not present:
        return None, {"missing": "needs mf-non2-* and mb-slotine-* runs"}
    evidence = {
        f"{a} vs {b}": {"model_free": runs[a]["max_abs_error"][0], "model_based": runs[b]["max_abs_error"][0]}
        for a, b in present
    }
    holds = all(
        e["model_free"] is not None and e["model_based"] is not None and e["model_free"] < e["model_based"]
        for e in evidence.values()
    )
    return holds, evidence


CLAIMS = (
    Claim(
        "sign-law-tracks-and-chatters",
        "Sign law: near-perfect tracking, heavy chattering of u and of the highest derivative.",
        f"every sign case: max |x − x_d| ≤ {NEAR_PERFECT:g} after settling, and a chattering index "
        f"TV/range ≥ {CHATTER_INDEX:g} for u and for x^(n)",
        _sign_chatters,
    ),
    Claim(
        "boundary-layer-smooth",
        "Boundary layer: chattering gone (u smooth), tracking error still small.",
        f"every boundary-layer case: chattering index of u < {CHATTER_INDEX:g} and max |x − x_d| ≤ {SMALL:g}",
        _layer_smooth,
    ),
    Claim(
        "sliding-condition-holds",
        "The sliding condition holds (sign: s·ṡ ≤ −η|s| apart from quasi-sliding; layer: s within ±φ).",
        f"every case: the sliding condition holds at ≥ {HELD:.1%} of the samples",
        _sliding_condition,
    ),
    Claim(
        "same-law-every-plant",
        "The same law, unchanged, controls linear and nonlinear, first- and second-order plants.",
        f"every model-free case (λ, η, K, b̄ the same throughout) runs without diverging with max |x − x_d| ≤ {SMALL:g}",
        _same_law,
    ),
    Claim(
        "model-free-beats-model-based",
        "On the nonlinear second-order example the model-free law tracks more accurately than the model-based one.",
        "max |x − x_d| of mf-non2-sign < mb-slotine-sign and of mf-non2-bl < mb-slotine-bl",
        _model_free_beats_model_based,
    ),
)


def evaluate_claims(runs: Mapping[str, Metrics]) -> dict[str, dict[str, Any]]:
    """Decide every claim from the runs' metrics: ``{claim_id: {"holds", "text", "rule", "evidence"}}``.

    ``runs`` maps case ids to metrics dicts that carry, besides
    :attr:`~mfsmc.SimulationResult.metrics`, a ``chatter_index`` entry
    (see :func:`chatter_indices`).
    """
    out = {}
    for claim in CLAIMS:
        holds, evidence = claim.decide(runs)
        out[claim.id] = {"holds": holds, "text": claim.text, "rule": claim.rule, "evidence": evidence}
    return out
