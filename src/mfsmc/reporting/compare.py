"""Our figures against the thesis's published values (docs/method.md §3)."""

from __future__ import annotations

from typing import Any

from mfsmc.scenarios.schema import PublishedTable
from mfsmc.simulation.result import SimulationResult

SIGNALS = ("position", "velocity", "acceleration")


def published_values(published: PublishedTable) -> dict[str, list[float]]:
    """The published error ranges by signal: {"position": [lo, hi], …}."""
    return {name: list(getattr(published, name)) for name in SIGNALS if getattr(published, name) is not None}


def compare(result: SimulationResult, published: PublishedTable) -> dict[str, Any]:
    """Ours against published, per signal.

    Returns
    -------
    dict
        ``{"ours": {signal: max |x̃^(j)|}, "ours_range": {signal: [min, max]},
        "published": {signal: [lo, hi]}, "ratio": {signal: ours / max(|lo|, |hi|)}}``,
        all over t ≥ settle. A ratio is None when the run holds no sample there.

    Notes
    -----
    "velocity" is x̃^(1) and "acceleration" x̃^(2): for a first-order plant the
    thesis's "velocity" is its highest derivative, the same x̃^(1).
    """
    m = result.metrics
    ours: dict[str, float | None] = {}
    ours_range: dict[str, list[float | None]] = {}
    ratio: dict[str, float | None] = {}
    pub = published_values(published)
    for j, name in enumerate(SIGNALS):
        if name not in pub or j > result.order:
            continue
        value = m["max_abs_error"][j]
        ours[name] = value
        ours_range[name] = [m["error_min"][j], m["error_max"][j]]
        reference = max(abs(pub[name][0]), abs(pub[name][1]))
        ratio[name] = None if value is None else value / reference
    return {"ours": ours, "ours_range": ours_range, "published": pub, "ratio": ratio}
