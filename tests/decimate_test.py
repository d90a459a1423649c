"""Min/max envelope decimation keeps every bucket's extremes."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mfsmc.reporting.decimate import bucket_size, minmax_decimate


@given(
    y=arrays(np.float64, st.integers(1, 5000), elements=st.floats(-1e6, 1e6)),
    buckets=st.integers(1, 400),
)
def test_every_bucket_keeps_its_raw_min_and_max(y: np.ndarray, buckets: int) -> None:
    t = np.arange(y.shape[0]) * 0.5
    td, yd = minmax_decimate(t, y, buckets)
    assert np.all(np.diff(td) > 0)  # time order, no duplicates
    if y.shape[0] <= 2 * buckets:
        np.testing.assert_array_equal(yd, y)
        return
    assert yd.shape[0] <= 2 * buckets
    size = bucket_size(y.shape[0], buckets)
    kept_index = (td / 0.5).astype(int)
    for start in range(0, y.shape[0], size):
        raw = y[start : start + size]
        mine = yd[(kept_index >= start) & (kept_index < start + size)]
        assert mine.min() == raw.min() and mine.max() == raw.max()
        np.testing.assert_array_equal(np.sort(mine), np.sort(np.unique(mine)))


def test_a_chattering_signal_keeps_its_band() -> None:
    # ±1 alternating every sample: plain subsampling by an even step would draw a flat line.
    y = np.where(np.arange(300_001) % 2 == 0, 1.0, -1.0) + np.sin(np.arange(300_001) * 1e-4)
    _, yd = minmax_decimate(np.arange(300_001.0), y, 1000)
    assert yd.max() == y.max() and yd.min() == y.min()
    assert np.ptp(yd[:20]) > 1.9
