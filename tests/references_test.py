"""References: exact derivatives, checked against finite differences and closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mfsmc import FunctionReference, Polynomial, Sine, SmoothStep


@given(
    amplitude=st.floats(-3, 3),
    omega=st.floats(0.1, 10),
    phase=st.floats(-3, 3),
    offset=st.floats(-2, 2),
    order=st.integers(0, 5),  # each way the table writes its rows: orders 1, 2 and 3 have their own
)
def test_sine_table_matches_libm(amplitude: float, omega: float, phase: float, offset: float, order: int) -> None:
    ref = Sine(amplitude, omega, phase, offset)
    table = ref.table(1e-3, 3000, order)
    assert table.shape == (3000, order + 1)
    t = np.arange(3000) * 1e-3
    for j in range(order + 1):
        exact = amplitude * omega**j * np.sin(omega * t + phase + j * math.pi / 2) + (offset if j == 0 else 0.0)
        scale = max(1.0, abs(amplitude) * omega**j)
        np.testing.assert_allclose(table[:, j], exact, atol=1e-13 * scale * (1 + omega * 3))


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_a_sine_table_in_pieces_is_the_whole_table(order: int) -> None:
    ref = Sine(1.3, 2.0, 0.4, 0.2)
    whole = ref.table(1e-4, 5000, order)
    pieces = [ref.table(1e-4, m, order, start) for start, m in ((0, 1280), (1280, 3008), (4288, 712))]  # starts: multiples of 64
    assert np.array_equal(np.concatenate(pieces), whole)  # to the bit: a run split into pieces sees one reference
    out = np.full((777, order + 1), np.nan)
    ref.fill(1e-4, order, 1280, out)
    assert np.array_equal(out, whole[1280:2057])


@pytest.mark.parametrize(
    "ref",
    [Sine(1.3, 2.0, 0.4), Polynomial([1.0, -2.0, 0.5, 0.25]), SmoothStep(0.2, 1.1, -1.0, 2.0, smoothness=3)],
    ids=["sine", "polynomial", "smooth_step"],
)
def test_each_derivative_is_the_rate_of_the_one_below(ref) -> None:
    ts, samples = 1e-4, 12000
    table = ref.table(ts, samples, 3)
    t = np.arange(samples) * ts
    # central differences are O(h²) away from the smooth step's two ends, where x_d^(4) jumps
    keep = (np.abs(t - 0.2) > 5 * ts) & (np.abs(t - 1.1) > 5 * ts)
    keep[:2] = keep[-2:] = False
    for j in range(3):
        rate = np.gradient(table[:, j], ts)[keep]
        np.testing.assert_allclose(rate, table[keep, j + 1], atol=2e-5 * max(1.0, np.abs(table[:, j + 1]).max()))


def test_smooth_step_ends_flat() -> None:
    ref = SmoothStep(1.0, 2.0, 0.0, 3.0, smoothness=2)
    for t in (0.0, 1.0, 2.0, 5.0):
        d = ref.derivatives(t, 2)
        assert d[1] == pytest.approx(0.0, abs=1e-12) and d[2] == pytest.approx(0.0, abs=1e-12)
    assert ref.derivatives(1.5, 0)[0] == pytest.approx(1.5)


def test_function_reference_vectorised_and_scalar() -> None:
    vec = FunctionReference(lambda t: (np.cos(t), -np.sin(t)))
    scalar = FunctionReference(lambda t: (math.cos(t), -math.sin(t)))  # math fails on arrays: per-sample calls
    np.testing.assert_allclose(vec.table(0.01, 100, 1), scalar.table(0.01, 100, 1), rtol=0, atol=1e-15)
    assert scalar.derivatives(0.0, 1) == (1.0, -0.0)
