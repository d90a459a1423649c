"""Reference trajectories: x_d and its derivatives, sampled at t_k = k·Ts."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numba
import numpy as np
from numpy.polynomial import Polynomial as _NpPoly

from mfsmc._validation import check_positive, check_real


class Reference(ABC):
    """A desired trajectory with derivatives of every order."""

    @abstractmethod
    def table(self, ts: float, samples: int, order: int, start: int = 0) -> np.ndarray:
        """x_d^(j)(k·Ts) for k = start … start + samples - 1 and j = 0 … order.

        A run split into pieces gets, piece by piece, the rows of the whole table.

        Returns
        -------
        numpy.ndarray
            Shape ``(samples, order + 1)``, C-contiguous float64.
        """

    def fill(self, ts: float, order: int, start: int, out: np.ndarray) -> None:
        """Write the rows of :meth:`table` for ``start`` … ``start + len(out) - 1`` into ``out`` (any strides).

        A subclass may write them in place, sparing a copy (a plant of many
        channels lays each channel's table in its own columns of one array).
        """
        out[...] = self.table(ts, out.shape[0], order, start)

    def derivatives(self, t: float, order: int) -> tuple[float, ...]:
        """``(x_d, ẋ_d, …, x_d^(order))`` at time t."""
        return tuple(float(v) for v in self._at(np.array([float(t)]), order)[0])

    def _at(self, t: np.ndarray, order: int) -> np.ndarray:
        """Derivative table at arbitrary times (default: through :meth:`table`)."""
        raise NotImplementedError


_BLOCK = 64


@numba.njit(cache=True, error_model="numpy")
def _sine_table(A: float, w: float, phase: float, offset: float, ts: float, k0: int, out: np.ndarray) -> None:
    # x_d^(j) = A·ω^j·sin(ωt + φ + jπ/2): sin, cos, −sin, −cos, … scaled by A·ω^j.
    # sin and cos of θ_a + i·δ (δ = ω·Ts) come from the angle-addition formulas
    # with exact sin/cos at the start θ_a of each block of _BLOCK samples and a
    # table of sin/cos(i·δ): a few ulps from libm, at a fraction of its cost. Row k is
    # sample k0 + k; with k0 a multiple of _BLOCK the rows are those of a table from 0.
    # A block's sines and cosines are computed first (a vector loop), then its rows
    # written, the column count compiled in for orders 1 to 3 (20-25 % faster than
    # one loop doing both).
    samples = out.shape[0]
    order = out.shape[1] - 1
    delta = w * ts
    cos_i = np.empty(_BLOCK)
    sin_i = np.empty(_BLOCK)
    for i in range(_BLOCK):
        cos_i[i] = math.cos(i * delta)
        sin_i[i] = math.sin(i * delta)
    c = np.zeros(max(order + 1, 4))  # ±A·ω^j
    scale = A
    for j in range(order + 1):
        c[j] = scale if j % 4 < 2 else -scale
        scale *= w
    c0, c1, c2, c3 = c[0], c[1], c[2], c[3]
    sn = np.empty(_BLOCK)  # sin and cos of the block's angles
    cs = np.empty(_BLOCK)
    for start in range(0, samples, _BLOCK):
        th = w * ((k0 + start) * ts) + phase
        sa = math.sin(th)
        ca = math.cos(th)
        for i in range(_BLOCK):
            sn[i] = sa * cos_i[i] + ca * sin_i[i]
            cs[i] = ca * cos_i[i] - sa * sin_i[i]
        rows = min(_BLOCK, samples - start)
        if order == 1:
            for i in range(rows):
                out[start + i, 0] = c0 * sn[i] + offset
                out[start + i, 1] = c1 * cs[i]
        elif order == 2:
            for i in range(rows):
                out[start + i, 0] = c0 * sn[i] + offset
                out[start + i, 1] = c1 * cs[i]
                out[start + i, 2] = c2 * sn[i]
        elif order == 3:
            for i in range(rows):
                out[start + i, 0] = c0 * sn[i] + offset
                out[start + i, 1] = c1 * cs[i]
                out[start + i, 2] = c2 * sn[i]
                out[start + i, 3] = c3 * cs[i]
        else:
            for i in range(rows):
                out[start + i, 0] = c0 * sn[i] + offset
                for j in range(1, order + 1):
                    out[start + i, j] = c[j] * (sn[i] if j % 2 == 0 else cs[i])


class Sine(Reference):
    """x_d(t) = amplitude·sin(ω·t + phase) + offset, the thesis's sin(πt/2) by default.

    Parameters
    ----------
    amplitude : float
        A (default 1).
    omega : float
        Angular frequency ω > 0 in rad/s (default π/2).
    phase : float
        Phase in rad (default 0).
    offset : float
        Constant added to x_d (default 0).

    Examples
    --------
    >>> ref = Sine()
    >>> [round(v, 6) for v in ref.derivatives(1.0, 2)]   # sin(π/2), (π/2)cos(π/2), −(π/2)²sin(π/2)
    [1.0, 0.0, -2.467401]
    """

    def __init__(self, amplitude: float = 1.0, omega: float = math.pi / 2, phase: float = 0.0, offset: float = 0.0):
        self.amplitude = check_real("amplitude", amplitude)
        self.omega = check_positive("omega", omega)
        self.phase = check_real("phase", phase)
        self.offset = check_real("offset", offset)

    def table(self, ts: float, samples: int, order: int, start: int = 0) -> np.ndarray:
        out = np.empty((samples, order + 1))
        _sine_table(self.amplitude, self.omega, self.phase, self.offset, float(ts), int(start), out)
        return out

    def fill(self, ts: float, order: int, start: int, out: np.ndarray) -> None:
        _sine_table(self.amplitude, self.omega, self.phase, self.offset, float(ts), int(start), out)

    def _at(self, t: np.ndarray, order: int) -> np.ndarray:
        th = self.omega * t[:, None] + self.phase + np.arange(order + 1) * (math.pi / 2)
        out = self.amplitude * self.omega ** np.arange(order + 1) * np.sin(th)
        out[:, 0] += self.offset
        return out

    def __repr__(self) -> str:
        return f"Sine(amplitude={self.amplitude}, omega={self.omega}, phase={self.phase}, offset={self.offset})"


class _PiecewiseTable(Reference):
    def table(self, ts: float, samples: int, order: int, start: int = 0) -> np.ndarray:
        return np.ascontiguousarray(self._at(np.arange(start, start + samples) * float(ts), order))


class Polynomial(_PiecewiseTable):
    """x_d(t) = c0 + c1·t + c2·t² + …, with exact derivatives.

    Examples
    --------
    >>> Polynomial([1.0, 0.0, 3.0]).derivatives(2.0, 3)   # 1 + 3t²
    (13.0, 12.0, 6.0, 0.0)
    """

    def __init__(self, coefficients: Sequence[float]):
        coef = [check_real(f"coefficients[{i}]", c) for i, c in enumerate(coefficients)]
        if not coef:
            raise ValueError("coefficients must hold at least one value")
        self.coefficients = tuple(coef)
        self._poly = _NpPoly(coef)

    def _at(self, t: np.ndarray, order: int) -> np.ndarray:
        return np.stack([self._poly.deriv(j)(t) if j else self._poly(t) for j in range(order + 1)], axis=1)

    def __repr__(self) -> str:
        return f"Polynomial({list(self.coefficients)})"


class SmoothStep(_PiecewiseTable):
    """A step from y0 to y1 between t0 and t1 along a polynomial of degree 2·smoothness+1.

    The first ``smoothness`` derivatives are zero at both ends, so a plant of
    order n ≤ smoothness can follow it exactly. Default smoothness 3 (degree 7).

    Examples
    --------
    >>> ref = SmoothStep(t0=1.0, t1=3.0, y0=0.0, y1=2.0)
    >>> ref.derivatives(0.0, 1), ref.derivatives(2.0, 1)[0], ref.derivatives(5.0, 1)
    ((0.0, 0.0), 1.0, (2.0, 0.0))
    """

    def __init__(self, t0: float = 0.0, t1: float = 1.0, y0: float = 0.0, y1: float = 1.0, smoothness: int = 3):
        self.t0 = check_real("t0", t0)
        self.t1 = check_real("t1", t1)
        if not self.t1 > self.t0:
            raise ValueError(f"t1 must be > t0 = {self.t0}, got {self.t1}")
        self.y0 = check_real("y0", y0)
        self.y1 = check_real("y1", y1)
        if isinstance(smoothness, bool) or not isinstance(smoothness, int) or smoothness < 1:
            raise ValueError(f"smoothness must be an integer >= 1, got {smoothness!r}")
        self.smoothness = smoothness
        # The unique polynomial on [0, 1] rising 0 → 1 with `smoothness` zero derivatives at both ends.
        m = smoothness
        coef = [0.0] * (m + 1) + [
            (-1) ** j * math.comb(m + j, j) * math.comb(2 * m + 1, m - j) for j in range(m + 1)
        ]
        self._unit = _NpPoly(coef)

    def _at(self, t: np.ndarray, order: int) -> np.ndarray:
        span = self.t1 - self.t0
        tau = np.clip((t - self.t0) / span, 0.0, 1.0)
        inside = (t > self.t0) & (t < self.t1)
        out = np.empty((t.shape[0], order + 1))
        height = self.y1 - self.y0
        out[:, 0] = self.y0 + height * self._unit(tau)
        for j in range(1, order + 1):
            out[:, j] = np.where(inside, height * self._unit.deriv(j)(tau) / span**j, 0.0)
        return out

    def __repr__(self) -> str:
        return f"SmoothStep(t0={self.t0}, t1={self.t1}, y0={self.y0}, y1={self.y1}, smoothness={self.smoothness})"


class FunctionReference(_PiecewiseTable):
    """A reference from a user function ``fn(t) -> (x_d, ẋ_d, …)``.

    ``fn`` must return at least order + 1 derivatives. It is first called with
    the whole time array (NumPy-vectorised functions are fast); when that
    fails it is called once per sample.

    Examples
    --------
    >>> ref = FunctionReference(lambda t: (t**2, 2 * t, 2.0 + 0 * t))
    >>> ref.derivatives(3.0, 2)
    (9.0, 6.0, 2.0)
    """

    def __init__(self, fn: Callable[[Any], Sequence[Any]]):
        if not callable(fn):
            raise TypeError(f"fn must be a function t -> (x_d, ẋ_d, …), got {fn!r}")
        self.fn = fn

    def _at(self, t: np.ndarray, order: int) -> np.ndarray:
        try:
            values = np.asarray(self.fn(t), dtype=np.float64)
            if values.ndim != 2 or values.shape[1] != t.shape[0]:
                raise ValueError
        except Exception:
            values = np.array([np.asarray(self.fn(float(tk)), dtype=np.float64) for tk in t]).T
        if values.ndim != 2 or values.shape[0] < order + 1:
            raise ValueError(
                f"the reference function must return at least order + 1 = {order + 1} derivatives, got shape {values.shape}"
            )
        out = np.ascontiguousarray(values[: order + 1].T)
        if not np.all(np.isfinite(out)):
            raise ValueError("the reference function returned a non-finite value")
        return out

    def __repr__(self) -> str:
        return f"FunctionReference({getattr(self.fn, '__name__', self.fn)})"

