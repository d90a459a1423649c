"""Disturbance signals, tabulated for the loop at every RK4 stage time.

The loop integrates each sample interval in ``substeps`` RK4 steps of h, whose
stages sit at multiples of h/2; a disturbance is tabulated on that grid
(t_i = i·h/2) and read there, so it enters the integration exactly.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from mfsmc._validation import check_nonnegative, check_positive, check_real


class Disturbance(ABC):
    """An additive input d(t) on the highest derivative."""

    #: Whether d at a time depends on that time alone, so that a run split in pieces
    #: can tabulate it piece by piece (band-limited noise is shaped over the whole run).
    pointwise: bool = True

    @abstractmethod
    def values(self, t: np.ndarray) -> np.ndarray:
        """d at the times t (a float array of the same shape)."""

    def table(self, ts: float, samples: int, substeps: int, start: int = 0) -> np.ndarray:
        """d on the half-step grid t_i = i·h/2, h = Ts/substeps, from sample ``start`` to sample start + samples - 1."""
        half = ts / substeps / 2.0
        count = 2 * substeps * (samples - 1) + 1
        first = 2 * substeps * start
        values = np.ascontiguousarray(self.values(np.arange(first, first + count) * half), dtype=np.float64)
        if values.shape != (count,) or not np.all(np.isfinite(values)):
            raise ValueError(f"{self!r} must give one finite value per time")
        return values


class SineDisturbance(Disturbance):
    """d(t) = amplitude·sin(2π·frequency·t + phase).

    Examples
    --------
    >>> SineDisturbance(2.0, 1.0).values(np.array([0.25]))
    array([2.])
    """

    def __init__(self, amplitude: float, frequency: float, phase: float = 0.0) -> None:
        self.amplitude = check_real("amplitude", amplitude)
        self.frequency = check_positive("frequency", frequency)
        self.phase = check_real("phase", phase)

    def values(self, t: np.ndarray) -> np.ndarray:
        return self.amplitude * np.sin(2.0 * math.pi * self.frequency * t + self.phase)

    def __repr__(self) -> str:
        return f"SineDisturbance(amplitude={self.amplitude}, frequency={self.frequency}, phase={self.phase})"


class StepDisturbance(Disturbance):
    """d(t) = amplitude for t ≥ time, 0 before.

    Examples
    --------
    >>> StepDisturbance(0.5, time=1.0).values(np.array([0.5, 1.0, 2.0]))
    array([0. , 0.5, 0.5])
    """

    def __init__(self, amplitude: float, time: float = 0.0) -> None:
        self.amplitude = check_real("amplitude", amplitude)
        self.time = check_nonnegative("time", time)

    def values(self, t: np.ndarray) -> np.ndarray:
        return np.where(t >= self.time, self.amplitude, 0.0)

    def __repr__(self) -> str:
        return f"StepDisturbance(amplitude={self.amplitude}, time={self.time})"


class BandLimitedNoise(Disturbance):
    """Gaussian noise of standard deviation ``std`` with no power above ``cutoff`` Hz.

    White Gaussian noise on the grid, cut to the band [0, cutoff] in the
    frequency domain and scaled back to ``std``: smooth, so the RK4 stages see
    a continuous signal. Seeded: the same seed gives the same noise bit for bit.
    """

    pointwise = False

    def __init__(self, std: float, cutoff: float, seed: int = 0) -> None:
        self.std = check_nonnegative("std", std)
        self.cutoff = check_positive("cutoff", cutoff)
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise TypeError(f"seed must be an int, got {seed!r}")
        self.seed = seed

    def values(self, t: np.ndarray) -> np.ndarray:
        if t.shape[0] < 2 or self.std == 0.0:
            return np.zeros_like(t)
        dt = float(t[1] - t[0])
        white = np.random.default_rng(self.seed).standard_normal(t.shape[0])
        spectrum = np.fft.rfft(white)
        spectrum[np.fft.rfftfreq(t.shape[0], dt) > self.cutoff] = 0.0
        band = np.fft.irfft(spectrum, n=t.shape[0])
        spread = band.std()
        return band * (self.std / spread) if spread > 0 else band

    def __repr__(self) -> str:
        return f"BandLimitedNoise(std={self.std}, cutoff={self.cutoff}, seed={self.seed})"


class FunctionDisturbance(Disturbance):
    """A user function d(t): called on the whole time array, or per time when that fails."""

    def __init__(self, fn: Callable[[float], float]) -> None:
        if not callable(fn):
            raise TypeError(f"fn must be a function t -> d, got {fn!r}")
        self.fn = fn

    def values(self, t: np.ndarray) -> np.ndarray:
        try:
            out = np.asarray(self.fn(t), dtype=np.float64)  # type: ignore[arg-type]
            if out.shape == t.shape:
                return out
        except Exception:
            pass
        return np.array([float(self.fn(float(v))) for v in t])

    def __repr__(self) -> str:
        return f"FunctionDisturbance({getattr(self.fn, '__name__', self.fn)})"
