"""Dryden turbulence as RotorPy wind profiles, on SciPy and seeded: mfsmc's own (:class:`DrydenWind`), and
RotorPy's ``DrydenGust`` with its σ made the one realised (:class:`RotorPyDryden`; RotorPy's imports torch).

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

        self.mean, self.sigma = _mean_and_sigma(mean, sigma)
        self.length = _triple("length", length, positive=True)
        self.dt = _positive("dt", dt, "s")
        self.seed = int(seed)
        min_airspeed = _positive("min_airspeed", min_airspeed, "m/s")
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

    def series(self, n: int) -> np.ndarray:
        """(n, 3): the wind at t_k = k·dt, k = 0 … n−1, from the start and the seed — what ``update`` returns at
        those times, all at once (the filters run by ``scipy.signal.lfilter``)."""
        from scipy.signal import lfilter, ss2tf

        noise = np.random.default_rng(self.seed).standard_normal((max(n - 1, 0), 3)) * math.sqrt(math.pi / self.dt)
        out = np.zeros((n, 3))
        for axis, (A, B, C, D) in enumerate(self._filters):
            # the gust after step m: C·x_m + D·w_{m−1}, x_m = A·x_{m−1} + B·w_{m−1}; in the standard form on x_{m−1}
            num, den = ss2tf(A, B, C @ A, C @ B + D)
            out[1:, axis] = lfilter(num[0], den, noise[:, axis])
        return self.mean + out


class RotorPyDryden:
    """RotorPy's ``DrydenGust`` (``rotorpy.wind.dryden_winds``), its σ made the one realised.

    RotorPy's gust filter (from the wind-dynamics package: turbulence scale lengths from the
    altitude as MIL-F-8785C's low-altitude rule gives them, an airspeed of 1 m/s, a Tustin
    discretisation at the step ``dt``) is driven by uniform noise on [−1, 1] that is not scaled by
    the step, so what it realises is far below the σ it is given: 1/30.7 of it at
    dt = 0.01 s. Here the same filter and the same draws (a legacy ``RandomState`` seeded with
    ``seed``: RotorPy's own global draws after ``numpy.random.seed(seed)``) run with σ multiplied by
    :attr:`scale`, per axis, so that the stationary standard deviation of the gusts is ``sigma``
    (``realised=False`` keeps RotorPy's σ as it is).

    Examples
    --------
    >>> gust = RotorPyDryden(sigma=(1.0, 1.0, 0.5), dt=0.01)
    >>> [round(float(s), 1) for s in gust.scale]
    [30.7, 30.7, 30.7]
    """

    def __init__(self, mean: Sequence[float] = (0.0, 0.0, 0.0), sigma: Sequence[float] = (1.0, 1.0, 0.5),
                 altitude: float = 2.0, dt: float = 0.01, seed: int = 0, realised: bool = True) -> None:  # fmt: skip
        self.mean, self.sigma = _mean_and_sigma(mean, sigma)
        altitude = _positive("altitude", altitude, "m")
        self.dt, self.seed = _positive("dt", dt, "s"), int(seed)
        lz_ft = 3.281 * altitude
        lx_ft = lz_ft / ((0.177 + 0.000823 * lz_ft) ** 1.2)
        self.length = np.array([lx_ft, lx_ft, lz_ft]) / 3.281
        unit = [self._coefficients(L, 1.0) for L in self.length]
        realised_unit = np.array([math.sqrt(_stationary_variance(b, a) / 3.0) for b, a in unit])  # U(−1, 1): variance 1/3
        self.scale = 1.0 / realised_unit if realised else np.ones(3)
        self._filters = [self._coefficients(L, s * c) for L, s, c in zip(self.length, self.sigma, self.scale, strict=True)]

    def _coefficients(self, L: float, sigma: float) -> tuple[np.ndarray, np.ndarray]:
        """RotorPy's ``GustModelBase.run`` as a filter: y_k = (C4·u_k + C5·u_{k−1} + C6·u_{k−2} − C2·y_{k−1} − C3·y_{k−2})/C1."""
        V, dt = 1.0, self.dt
        b, c = 2.0 * math.sqrt(3.0) * L / V, 2.0 * L / V
        alpha = sigma * math.sqrt(2.0 * L / math.pi / V)
        beta, delta, gamma = alpha * b, 2.0 * c, c * c
        c1, c2, c3 = 1.0 + 2 * delta / dt + 4 * gamma / dt / dt, 2.0 - 8 * gamma / dt / dt, 1.0 - 2 * delta / dt + 4 * gamma / dt / dt
        c4, c5, c6 = alpha + 2 * beta / dt, 2 * alpha, alpha - 2 * beta / dt
        return np.array([c4, c5, c6]) / c1, np.array([1.0, c2 / c1, c3 / c1])

    def series(self, n: int) -> np.ndarray:
        """(n, 3): the wind of RotorPy's first n ``update`` calls (one filter step each)."""
        from scipy.signal import lfilter

        draws = np.random.RandomState(self.seed).uniform(-1.0, 1.0, size=(n, 3))
        return self.mean + np.column_stack([lfilter(b, a, draws[:, i]) for i, (b, a) in enumerate(self._filters)])


def _stationary_variance(b: np.ndarray, a: np.ndarray) -> float:
    """The output variance of the filter b/a driven by unit-variance white noise (a discrete Lyapunov equation)."""
    from scipy.linalg import solve_discrete_lyapunov
    from scipy.signal import tf2ss

    A, B, C, D = tf2ss(b, a)
    P = solve_discrete_lyapunov(A, B @ B.T)
    return float((C @ P @ C.T + D @ D.T)[0, 0])


def _mean_and_sigma(mean: Sequence[float], sigma: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    m, s = _triple("mean", mean, positive=False), _triple("sigma", sigma, positive=False)
    if np.any(s < 0):
        raise ValueError(f"sigma must be >= 0, got {tuple(s)}")
    return m, s


def _positive(name: str, value: float, unit: str) -> float:
    if not (isinstance(value, int | float) and 0 < value < math.inf):
        raise ValueError(f"{name} must be a number > 0 ({unit}), got {value!r}")
    return float(value)


def _triple(name: str, value: Sequence[float], positive: bool) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).ravel()
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or (positive and np.any(arr <= 0)):
        raise ValueError(f"{name} must be three finite numbers{' > 0' if positive else ''} (x, y, z), got {value!r}")
    return arr
