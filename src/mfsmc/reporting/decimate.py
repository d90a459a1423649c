"""Min/max envelope decimation: long, chattering signals drawn without aliasing."""

from __future__ import annotations

import math

import numpy as np


def bucket_size(n: int, buckets: int) -> int:
    """Samples per run when ``n`` samples are cut into at most ``buckets`` runs."""
    return max(1, math.ceil(n / buckets))


def minmax_decimate(t: np.ndarray, y: np.ndarray, buckets: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """Keep, in each run of ``bucket_size(N, buckets)`` samples, the sample of its minimum and of its maximum.

    The kept samples stay in time order, so a line through them traces the
    signal's envelope: a chattering signal shows as the band it fills, never
    as the aliased pattern that plain subsampling draws. A signal no longer
    than ``2·buckets`` is returned whole.

    Parameters
    ----------
    t, y : ndarray, shape (N,)
        Times and values.
    buckets : int
        Number of runs (about the plot's width in pixels).

    Returns
    -------
    (ndarray, ndarray)
        The kept times and values, at most ``2·buckets`` of each.

    Examples
    --------
    >>> t = np.arange(10.0)
    >>> y = np.array([0, 5, 1, 1, -3, 2, 0, 0, 9, 1.0])
    >>> minmax_decimate(t, y, buckets=2)[1].tolist()   # runs [0..4], [5..9]
    [5.0, -3.0, 0.0, 9.0]
    """
    n = y.shape[0]
    if n <= 2 * buckets:
        return t, y
    size = bucket_size(n, buckets)
    runs = math.ceil(n / size)
    padded = np.empty(runs * size)
    padded[:n] = y
    padded[n:] = y[-1]  # the last run is padded with its own last sample
    blocks = padded.reshape(runs, size)
    base = np.arange(runs) * size
    i_lo = np.minimum(base + blocks.argmin(axis=1), n - 1)
    i_hi = np.minimum(base + blocks.argmax(axis=1), n - 1)
    keep = np.unique(np.concatenate([i_lo, i_hi]))
    return t[keep], y[keep]
