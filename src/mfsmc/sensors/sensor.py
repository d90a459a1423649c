"""Sensor models: which derivatives are measured, how badly, and how the rest are estimated."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mfsmc._validation import check_nonnegative, check_positive, check_real
from mfsmc.sensors import steps

Step = Callable[..., float]

# Levant's recommended gains λ_0 … λ_5 for the recursive differentiator (Levant 2003).
LEVANT_LAMBDAS = (1.1, 1.5, 2.0, 3.0, 5.0, 8.0)


@dataclass(frozen=True)
class BackwardDifference:
    """Estimate each unmeasured derivative by a backward difference of the one below: (v_k − v_{k−1})/Ts."""

    name = "difference"

    def parameters(self, measured_up_to: int, order: int, ts: float) -> np.ndarray:
        return np.array([float(measured_up_to), 0.0])

    def memory(self, meas0: np.ndarray, measured_up_to: int, order: int, ts: float) -> np.ndarray:
        return _difference_memory(meas0, measured_up_to, order, ts, filtered=False)

    @property
    def step(self) -> Step:
        return steps.difference_estimate


@dataclass(frozen=True)
class FilteredDifference:
    """Backward differences through a first-order low-pass filter of the given cutoff.

    The highest derivative is filtered even when it is measured, and the input
    the law feeds back goes through the same filter, so the time-delay estimate
    f̂ = x^(n)_filt − b̄·u_filt pairs like with like.

    Parameters
    ----------
    cutoff : float
        Cutoff frequency f_c > 0 in Hz; the filter is y_k = y_{k−1} + α(v_k − y_{k−1})
        with α = 1 − e^{−2π·f_c·Ts}.
    """

    cutoff: float
    name = "filtered"

    def __post_init__(self) -> None:
        check_positive("cutoff", self.cutoff)

    def parameters(self, measured_up_to: int, order: int, ts: float) -> np.ndarray:
        return np.array([float(measured_up_to), 1.0 - math.exp(-2.0 * math.pi * self.cutoff * ts)])

    def memory(self, meas0: np.ndarray, measured_up_to: int, order: int, ts: float) -> np.ndarray:
        return _difference_memory(meas0, measured_up_to, order, ts, filtered=True)

    @property
    def step(self) -> Step:
        return steps.difference_estimate


@dataclass(frozen=True)
class Levant:
    """Levant's robust exact differentiator (recursive form, Euler-discretised at the sample rate).

    Parameters
    ----------
    L : float
        A bound on |f^(r+1)| of the differentiated signal f, where r is the
        number of derivatives estimated.
    lambdas : sequence of float, optional
        λ_0 … λ_r (default Levant's 1.1, 1.5, 2, 3, 5, 8).
    """

    L: float
    lambdas: tuple[float, ...] = LEVANT_LAMBDAS
    name = "levant"

    def __post_init__(self) -> None:
        check_positive("L", self.L)
        for i, lam in enumerate(self.lambdas):
            check_positive(f"lambdas[{i}]", lam)

    def parameters(self, measured_up_to: int, order: int, ts: float) -> np.ndarray:
        r = order - measured_up_to
        if r + 1 > len(self.lambdas):
            raise ValueError(f"Levant needs {r + 1} gains lambdas for {r} derivatives, got {len(self.lambdas)}")
        return np.array([float(measured_up_to), self.L, *self.lambdas[: r + 1]])

    def memory(self, meas0: np.ndarray, measured_up_to: int, order: int, ts: float) -> np.ndarray:
        return meas0[measured_up_to:].copy()  # z_i starts at the true f^(i)(0)

    @property
    def step(self) -> Step:
        return steps.levant_estimate


Estimator = BackwardDifference | FilteredDifference | Levant


def _difference_memory(meas0: np.ndarray, m: int, n: int, ts: float, filtered: bool) -> np.ndarray:
    # Warm start: the raw memory is x^(j)(0) − Ts·x^(j+1)(0), as if the sensor had run before t = 0,
    # and each filter starts at its channel's true value (the input filter at u_{-1} = 0).
    raw = [meas0[j] - ts * meas0[j + 1] for j in range(m, n)]
    if not filtered:
        return np.array(raw + [0.0])
    lo = m + 1 if m < n else n
    return np.array(raw + [meas0[j] for j in range(lo, n + 1)] + [0.0])


def make_estimator(estimator: str | Estimator, cutoff: float | None = None, L: float | None = None) -> Estimator:
    """An estimator from its name ("difference", "filtered", "levant") and parameters, or as given."""
    if isinstance(estimator, BackwardDifference | FilteredDifference | Levant):
        return estimator
    if estimator == "difference":
        return BackwardDifference()
    if estimator == "filtered":
        if cutoff is None:
            raise ValueError("estimator 'filtered' needs cutoff (Hz, > 0)")
        return FilteredDifference(cutoff)
    if estimator == "levant":
        if L is None:
            raise ValueError("estimator 'levant' needs L (a bound on the next derivative, > 0)")
        return Levant(L)
    raise ValueError(f"estimator must be 'difference', 'filtered' or 'levant', got {estimator!r}")


def _per_channel(name: str, value: float | Sequence[float], channels: int, nonnegative: bool) -> np.ndarray:
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        values = [value] * channels
    else:
        values = list(value)  # type: ignore[arg-type]
        if len(values) != channels:
            raise ValueError(f"{name} must be one number or {channels} (one per channel x … x^(n)), got {len(values)}")
    check = check_nonnegative if nonnegative else check_real
    return np.array([check(f"{name}[{i}]", v) for i, v in enumerate(values)])


@dataclass(frozen=True)
class Sensor:
    """How the controller reads x, ẋ, …, x^(n).

    Parameters
    ----------
    noise_std : float or sequence of float
        Standard deviation of additive Gaussian noise, one number for every
        channel or one per channel x … x^(n).
    seed : int or numpy.random.Generator
        The noise's source. An int (default 0) gives the same noise on every
        run, bit for bit; a Generator is drawn from, run after run.
    bias : float or sequence of float
        A constant added to each channel.
    quantization : float or sequence of float
        Quantisation step of each channel (0: none).
    delay_samples : int
        The controller at t_k reads the sample taken at t_{k−D}.
    measured_up_to : int, optional
        The highest derivative measured; the ones above it are estimated.
        Default: all of them (up to n).
    estimator : {"difference", "filtered", "levant"} or estimator object
        How the unmeasured derivatives are estimated (see :class:`BackwardDifference`,
        :class:`FilteredDifference`, :class:`Levant`). "filtered" also filters
        the highest derivative when it is measured.
    cutoff : float, optional
        The cutoff (Hz) of ``"filtered"``.
    L : float, optional
        Levant's bound on the next derivative.

    Examples
    --------
    >>> Sensor(noise_std=1e-4, measured_up_to=1, estimator="filtered", cutoff=200.0).estimator_used
    FilteredDifference(cutoff=200.0)
    """

    noise_std: float | Sequence[float] = 0.0
    seed: int | np.random.Generator = 0
    bias: float | Sequence[float] = 0.0
    quantization: float | Sequence[float] = 0.0
    delay_samples: int = 0
    measured_up_to: int | None = None
    estimator: str | Estimator | None = None
    cutoff: float | None = None
    L: float | None = None
    _est: Estimator | None = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        if isinstance(self.delay_samples, bool) or not isinstance(self.delay_samples, numbers.Integral) or self.delay_samples < 0:
            raise ValueError(f"delay_samples must be an integer >= 0, got {self.delay_samples!r}")
        if self.measured_up_to is not None and (
            isinstance(self.measured_up_to, bool) or not isinstance(self.measured_up_to, numbers.Integral) or self.measured_up_to < 0
        ):
            raise ValueError(f"measured_up_to must be an integer >= 0, got {self.measured_up_to!r}")
        if not isinstance(self.seed, numbers.Integral | np.random.Generator) or isinstance(self.seed, bool):
            raise TypeError(f"seed must be an int or a numpy.random.Generator, got {self.seed!r}")
        est = None
        if self.estimator is not None:
            est = make_estimator(self.estimator, self.cutoff, self.L)
        object.__setattr__(self, "_est", est)

    @property
    def estimator_used(self) -> Estimator | None:
        """The estimator object (None when not given: backward differences where needed)."""
        return self._est

    def resolve(self, order: int, ts: float, meas0: np.ndarray) -> SensorSetup:
        """Everything the loop needs for a plant of this order and a sample period."""
        n1 = order + 1
        m = order if self.measured_up_to is None else int(self.measured_up_to)
        if m > order:
            raise ValueError(f"measured_up_to must be <= the plant order {order}, got {m}")
        est = self._est
        if m < order and est is None:
            est = BackwardDifference()
        sigma = _per_channel("noise_std", self.noise_std, n1, nonnegative=True)
        bias = _per_channel("bias", self.bias, n1, nonnegative=False)
        quant = _per_channel("quantization", self.quantization, n1, nonnegative=True)
        d = int(self.delay_samples)
        ps = np.concatenate([[float(d), float(m)], bias, quant])
        ss = np.tile(np.append(meas0, 0.0), d + 1)
        if est is None:
            return SensorSetup(steps.sensor_sense, ps, ss, steps.no_estimate, np.zeros(1), np.zeros(1), sigma, m)
        return SensorSetup(
            steps.sensor_sense, ps, ss, est.step, est.parameters(m, order, ts), est.memory(meas0, m, order, ts), sigma, m
        )

    def noise(self, samples: int, sigma: np.ndarray) -> np.ndarray:
        """The noise table (samples, n+1): σ_j·z with z standard normal from ``seed``, drawn for the noisy channels."""
        return self.noise_source(sigma)(samples)

    def noise_source(self, sigma: np.ndarray) -> Callable[[int], np.ndarray]:
        """``draw(rows)``: the next ``rows`` rows of the noise table of one run.

        One run's draws, however they are split, give the rows of :meth:`noise`
        in order (one generator, seeded once).
        """
        noisy = sigma > 0
        rng = None
        if noisy.any():
            rng = self.seed if isinstance(self.seed, np.random.Generator) else np.random.default_rng(int(self.seed))

        def draw(rows: int) -> np.ndarray:
            table = np.zeros((rows, sigma.shape[0]))
            if rng is not None:
                table[:, noisy] = rng.standard_normal((rows, int(noisy.sum()))) * sigma[noisy]
            return table

        return draw


@dataclass(frozen=True)
class SensorSetup:
    """A sensor resolved for one run: its compiled steps, their parameters and memories."""

    sense: Step
    ps: np.ndarray
    ss: np.ndarray
    estimate: Step
    pe: np.ndarray
    se: np.ndarray
    sigma: np.ndarray
    measured_up_to: int


def ideal_setup(order: int) -> SensorSetup:
    """An exact sensor of every derivative."""
    return SensorSetup(steps.ideal_sense, np.zeros(1), np.zeros(1), steps.no_estimate, np.zeros(1), np.zeros(1),
                       np.zeros(order + 1), order)  # fmt: skip
