"""Levant's differentiator on a sampled signal, outside the loop (the same compiled update)."""

from __future__ import annotations

import numpy as np

from mfsmc._validation import check_count, check_positive
from mfsmc.sensors.sensor import Levant
from mfsmc.sensors.steps import levant_run


def levant_differentiate(signal: np.ndarray, ts: float, order: int, L: float, z0: np.ndarray | None = None) -> np.ndarray:
    """Estimate the first ``order`` derivatives of a sampled signal with Levant's differentiator.

    Parameters
    ----------
    signal : ndarray, shape (N,)
        f(k·Ts).
    ts : float
        Sample period.
    order : int
        r, the number of derivatives.
    L : float
        A bound on |f^(r+1)|.
    z0 : ndarray, optional
        Initial estimates of f … f^(r) (default: f(0) and zeros).

    Returns
    -------
    ndarray, shape (N, r+1)
        Column i estimates f^(i).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(20000) * 1e-4
    >>> est = levant_differentiate(np.sin(t), 1e-4, order=1, L=2.0)
    >>> bool(abs(est[-1, 1] - np.cos(t[-1])) < 1e-2)
    True
    """
    signal = np.ascontiguousarray(signal, dtype=np.float64)
    r = check_count("order", order)
    ts = check_positive("ts", ts)
    pl = Levant(L).parameters(0, r, ts)
    z = np.zeros(r + 1) if z0 is None else np.array(z0, dtype=np.float64)
    if z0 is None:
        z[0] = signal[0]
    if z.shape != (r + 1,):
        raise ValueError(f"z0 must hold order + 1 = {r + 1} values, got {z.shape}")
    out = np.empty((signal.shape[0], r + 1))
    levant_run(pl, z, signal, ts, out)
    return out
