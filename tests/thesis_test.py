"""Regression against the thesis's published table (docs/method.md §3; thesis figures cited per case).

Each case runs its full 30 s at the thesis's settings (Ts = 1e-4 s, λ = 20, η = K = 0.1,
x_d = sin(πt/2)). The published values come from Simulink runs whose solver details are lost:
the bar is the same order of magnitude, 0.1 ≤ ours / published ≤ 10.
"""

from __future__ import annotations

import functools

import pytest

from mfsmc.reporting.compare import compare
from mfsmc.scenarios import THESIS_CASES, thesis_case
from mfsmc.simulation.result import SimulationResult

# Where a faithful run misses the bar, with what we measured. strict: once it lands, this fails.
KNOWN_DEPARTURES = {
    ("mf-lin2-bl", "position"): (
        "ours 9.3e-7 against the published −4e-6..13e-6 (ratio 0.072): with η = K the layer law is "
        "w = λ·s inside the layer whatever φ, so no choice of φ(0) moves it"
    ),
}


@functools.cache
def full_run(case_id: str) -> SimulationResult:
    return thesis_case(case_id).run()


CHECKS = [
    (case_id, signal)
    for case_id in THESIS_CASES
    for signal in ("position", "velocity", "acceleration")
    if getattr(thesis_case(case_id).published, signal) is not None
]


@pytest.mark.parametrize(
    ("case_id", "signal"),
    [
        pytest.param(c, s, marks=pytest.mark.xfail(strict=True, reason=KNOWN_DEPARTURES[(c, s)]))
        if (c, s) in KNOWN_DEPARTURES
        else (c, s)
        for c, s in CHECKS
    ],
)
def test_published_error_within_an_order_of_magnitude(case_id: str, signal: str) -> None:
    case = thesis_case(case_id)
    result = full_run(case_id)
    assert not result.diverged
    ratio = compare(result, case.published)["ratio"][signal]
    assert 0.1 <= ratio <= 10.0, f"{case_id} {signal}: ours/published = {ratio:.3g} (figures {case.published.figures})"


def test_every_case_has_the_thesis_settings() -> None:
    for case_id in THESIS_CASES:
        case = thesis_case(case_id)
        assert (case.t_final, case.ts, case.controller.lam, case.controller.eta) == (30.0, 1e-4, 20.0, 0.1)
        assert case.controller.switching.name == ("boundary_layer" if case_id.endswith("-bl") else "sign")
        # k_s as the printed law has it: λ for first order (eq. 58, 62, 70, 74), 0 for second order
        if case_id.startswith("mf"):
            assert case.controller.reaching_gain == (20.0 if case.plant.order == 1 else 0.0)


def test_sign_cases_chatter_and_layer_cases_do_not() -> None:
    # Thesis claims 1 and 2, on numbers: u's total variation drops by more than 100x with the layer.
    for sign_id in [c for c in THESIS_CASES if c.endswith("-sign")]:
        layer_id = sign_id.replace("-sign", "-bl")
        tv_sign = full_run(sign_id).metrics["u_total_variation"]
        tv_layer = full_run(layer_id).metrics["u_total_variation"]
        assert tv_sign > 100 * tv_layer, (sign_id, tv_sign, tv_layer)


def test_the_sliding_condition_holds_in_every_case() -> None:
    for case_id in THESIS_CASES:
        assert full_run(case_id).metrics["sliding_condition"] > 0.999, case_id
