"""Dryden turbulence as a RotorPy wind profile, on SciPy and seeded (RotorPy's own imports torch).

The gusts are white noise through the Dryden shaping filters (MIL-F-8785C),
with the turbulence frozen in the mean wind (airspeed V = |mean|, at least
``min_airspeed``), along the world axes:

    H_u(s) = σ_u·√(2L_u/(πV)) / (1 + (L_u/V)·s)
    H_v(s) = σ_v·√(L_v/(πV))·(1 + (√3·L_v/V)·s) / (1 + (L_v/V)·s)²        (and H_w alike)

each discretised exactly under a zero-order hold at the step ``dt``, so that
each gust component has the standard deviation σ and the correlation time
of its filter. ``update(t, position)`` returns mean + gust at t; the filters
advance in steps of ``dt`` up to t (a repeated t returns the same wind).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


class DrydenWind:
    """A mean wind with Dryden gusts: RotorPy's wind-profile interface, ``update(t, position) -> (3,)``.

    Parameters
    ----------
    mean : 3 floats
        The mean wind (m/s, world frame).
    sigma : 3 floats
        The gusts' standard deviations σ_u, σ_v, σ_w (m/s) along x, y, z.
    length : 3 floats
        The turbulence scale lengths L_u, L_v, L_w (m).
    seed : int
        The noise's seed: the same seed, the same gusts.
    dt : float
        The filters' step (s); RotorPy's step (1/sim_rate) or finer.
    min_airspeed : float
        The airspeed V the turbulence is frozen in when the mean wind is weaker (m/s).

    Examples
    --------
    >>> wind = DrydenWind(mean=(2.0, 0.0, 0.0), sigma=(1.0, 1.0, 0.5), seed=3)
    >>> gusts = np.array([wind.update(k * 0.01, np.zeros(3)) for k in range(20_000)])
    >>> bool(abs(gusts[:, 0].mean() - 2.0) < 0.3), bool(0.7 < gusts[:, 1].std() < 1.3)
    (True, True)
    """

    def __init__(self, mean: Sequence[float] = (0.0, 0.0, 0.0), sigma: Sequence[float] = (1.0, 1.0, 0.5),
                 length: Sequence[float] = (50.0, 50.0, 10.0), seed: int = 0, dt: float = 0.01,
                 min_airspeed: float = 2.0) -> None:  # fmt: skip
        from scipy.signal import cont2discrete, tf2ss

        self.mean = _triple("mean", mean, positive=False)
        self.sigma = _triple("sigma", sigma, positive=False)
        self.length = _triple("length", length, positive=True)
        if np.any(self.sigma < 0):
            raise ValueError(f"sigma must be >= 0, got {tuple(self.sigma)}")
        if not (isinstance(dt, int | float) and 0 < dt < math.inf):
            raise ValueError(f"dt must be a number > 0 (s), got {dt!r}")
        if not (isinstance(min_airspeed, int | float) and 0 < min_airspeed < math.inf):
            raise ValueError(f"min_airspeed must be a number > 0 (m/s), got {min_airspeed!r}")
        self.seed, self.dt = int(seed), float(dt)
        self.airspeed = max(float(np.linalg.norm(self.mean)), float(min_airspeed))
        V = self.airspeed
        self._filters = []
        for axis in range(3):
            L, s = self.length[axis], self.sigma[axis]
            tau = L / V
            if axis == 0:
                num, den = [s * math.sqrt(2.0 * L / (math.pi * V))], [tau, 1.0]
            else:
                num = [s * math.sqrt(L / (math.pi * V)) * math.sqrt(3.0) * tau, s * math.sqrt(L / (math.pi * V))]
                den = [tau * tau, 2.0 * tau, 1.0]
            A, B, C, D, _ = cont2discrete(tf2ss(num, den), self.dt, method="zoh")
            self._filters.append((A, B, C, D))
        self.reset()

    def reset(self) -> None:
        """Back to t = 0 with the same seed: the same gusts again."""
        self._rng = np.random.default_rng(self.seed)
        self._state = [np.zeros(f[0].shape[0]) for f in self._filters]
        self._t = 0.0
        self._gust = np.zeros(3)
        self._noise = self._draw()

    def _draw(self) -> np.ndarray:
        # white noise of unit two-sided PSD π (the Dryden spectra's convention), held over dt: variance π/dt
        return self._rng.standard_normal(3) * math.sqrt(math.pi / self.dt)

    def update(self, t: float, position: np.ndarray) -> np.ndarray:
        """The wind at time t (the position is not used: the turbulence is the same everywhere near the vehicle)."""
        if t < self._t - 1e-12:
            self.reset()
        while self._t + self.dt <= t + 1e-12:
            for axis, (A, B, C, D) in enumerate(self._filters):
                self._state[axis] = A @ self._state[axis] + B[:, 0] * self._noise[axis]
                self._gust[axis] = float(C[0] @ self._state[axis] + D[0, 0] * self._noise[axis])
            self._noise = self._draw()
            self._t += self.dt
        return self.mean + self._gust


def _triple(name: str, value: Sequence[float], positive: bool) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).ravel()
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or (positive and np.any(arr <= 0)):
        raise ValueError(f"{name} must be three finite numbers{' > 0' if positive else ''} (x, y, z), got {value!r}")
    return arr
