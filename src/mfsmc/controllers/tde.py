"""The stability condition of time-delay estimation: 0 < b/b̄ < 2 (Youcef-Toumi & Ito 1990)."""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

from mfsmc._validation import check_positive


class TDEStabilityWarning(UserWarning):
    """The plant's input gain is outside the range where time-delay estimation is stable."""


@dataclass(frozen=True)
class TDEMargin:
    """Whether 0 < b/b̄ < 2 holds over a range of plant gains, and by how much.

    Attributes
    ----------
    ratio : (float, float)
        The range of b/b̄.
    stable : bool
        True when the whole range lies inside (0, 2).
    margin : float
        The distance of the range from the edges, min(b_lo/b̄, 2 − b_hi/b̄): negative when unstable.
    best_input_gain : float
        The b̄ that centres the range in (0, 2), (b_lo + b_hi)/2; it is stable
        whenever b_hi < 3·b_lo.
    """

    ratio: tuple[float, float]
    stable: bool
    margin: float
    best_input_gain: float


def tde_margin(gain: float | Sequence[float], input_gain: float = 1.0) -> TDEMargin:
    """The TDE stability margin of a plant gain (or gain range) for an input-gain estimate b̄.

    The discrete recursion x^(n)_{k+1} ≈ (1 − b/b̄)·x^(n)_k + … contracts only for
    |1 − b/b̄| < 1, i.e. 0 < b/b̄ < 2: beyond, the loop diverges whatever K is.

    Parameters
    ----------
    gain : float or (float, float)
        The plant's input gain b, or the range (b_lo, b_hi) it may take.
    input_gain : float
        The law's estimate b̄ > 0.

    Examples
    --------
    >>> m = tde_margin((0.5, 1.8), input_gain=1.0)
    >>> m.stable, round(m.margin, 6), m.best_input_gain
    (True, 0.2, 1.15)
    >>> tde_margin(2.2).stable
    False
    """
    bbar = check_positive("input_gain", input_gain)
    if isinstance(gain, numbers.Real):
        lo = hi = check_positive("gain", gain)
    else:
        lo, hi = (check_positive("gain", g) for g in gain)
        if lo > hi:
            raise ValueError(f"gain range must have lo <= hi, got ({lo}, {hi})")
    r_lo, r_hi = lo / bbar, hi / bbar
    margin = min(r_lo, 2.0 - r_hi)
    return TDEMargin((r_lo, r_hi), margin > 0.0, margin, (lo + hi) / 2.0)


def warn_if_unstable(gain: float, input_gain: float) -> None:
    """Warn once per call when b/b̄ is outside (0, 2)."""
    m = tde_margin(gain, input_gain)
    if not m.stable:
        warnings.warn(
            f"plant gain b = {gain:g} with input_gain b̄ = {input_gain:g} gives b/b̄ = {m.ratio[1]:.3g}, outside "
            "(0, 2) where time-delay estimation is stable: expect divergence whatever K is",
            TDEStabilityWarning,
            stacklevel=3,
        )
