"""The claims are decided from the numbers, and each can fail."""

from __future__ import annotations

import copy

import pytest

from mfsmc.reporting.claims import CLAIMS, evaluate_claims


def _metrics(pos: float, chatter: float, sliding: float = 1.0, diverged: bool = False) -> dict:
    return {
        "max_abs_error": [pos, 1e-4, 1e-2],
        "chatter_index": {"u": chatter, "highest": chatter},
        "sliding_condition": sliding,
        "sliding_violations": 0,
        "diverged": diverged,
    }


GOOD = {
    "mb-slotine-sign": _metrics(5e-6, 2e4),
    "mb-slotine-bl": _metrics(3e-3, 20),
    **{f"mf-{p}-sign": _metrics(1e-6, 5e3) for p in ("lin1", "lin2", "non1", "non2")},
    **{f"mf-{p}-bl": _metrics(1e-5, 15) for p in ("lin1", "lin2", "non1", "non2")},
}


def test_every_claim_holds_on_thesis_like_numbers() -> None:
    claims = evaluate_claims(GOOD)
    assert set(claims) == {c.id for c in CLAIMS}
    assert all(c["holds"] is True for c in claims.values())


@pytest.mark.parametrize(
    ("claim", "case", "change"),
    [
        ("sign-law-tracks-and-chatters", "mf-lin2-sign", {"chatter_index": {"u": 15.0, "highest": 15.0}}),
        ("sign-law-tracks-and-chatters", "mf-non1-sign", {"max_abs_error": [1e-2, 0, 0]}),
        ("boundary-layer-smooth", "mf-lin1-bl", {"chatter_index": {"u": 5e3, "highest": 5e3}}),
        ("sliding-condition-holds", "mb-slotine-bl", {"sliding_condition": 0.9}),
        ("same-law-every-plant", "mf-non2-bl", {"diverged": True}),
        ("model-free-beats-model-based", "mf-non2-sign", {"max_abs_error": [1e-5, 0, 0]}),
    ],
)
def test_a_claim_fails_when_its_numbers_do(claim: str, case: str, change: dict) -> None:
    runs = copy.deepcopy(GOOD)
    runs[case].update(change)
    result = evaluate_claims(runs)
    assert result[claim]["holds"] is False
    assert result[claim]["evidence"]


def test_a_claim_without_its_cases_is_not_decided() -> None:
    result = evaluate_claims({"mf-lin1-sign": GOOD["mf-lin1-sign"]})
    assert result["model-free-beats-model-based"]["holds"] is None
    assert result["boundary-layer-smooth"]["holds"] is None
    assert result["sign-law-tracks-and-chatters"]["holds"] is True
