"""b̄ from an experiment: the input gain read off the jumps of the highest derivative.

Time-delay estimation needs one number about the plant, its input gain b
(for m channels the m×m matrix B), and only within a factor: the law is
stable for 0 < b/b̄ < 2 (ρ(I − B·B̄⁻¹) < 1). Under a zero-order hold the
input is constant between samples, so when it steps by Δu the highest
derivative x^(n) = f(t, x) + b·u jumps by b·Δu while the state, and f with
it, moves only by O(Ts). Each step of a recorded input therefore gives an
estimate b̂ = Δx^(n)/Δu; a short excitation (a few steps) is enough.

The recording is the applied input u_k and the measured (or estimated)
highest derivative y_k at the samples t_k. ``delay`` says which input y_k was
measured under: u_{k−1} in a control loop that measures and then commands
(the default), u_k in :func:`mfsmc.simulate`'s records (``result.x[:, n]`` is
x^(n) at t_k⁺). Where the input held still on both sides of a step, the
drift's own change over the sample is taken out with the neighbouring
differences; what remains is the step's effect on the drift's rate over the
sample, a relative error of about (∂f/∂x^(n−1))·Ts/2 (2·10⁻⁴ for ẋ's
coefficient 0.4 at Ts = 1 ms).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mfsmc._validation import check_nonnegative_int
from mfsmc.controllers.tde import MatrixTDEMargin, propose_input_gain


@dataclass(frozen=True)
class InputGainEstimate:
    """The input gain read off a recorded experiment (:func:`estimate_input_gain`).

    Attributes
    ----------
    gain : float or numpy.ndarray
        b̂, the median of the per-step estimates; for m channels the m×m B̂,
        column j from the steps of input j alone.
    spread : (float, float) or (numpy.ndarray, numpy.ndarray)
        The smallest and largest per-step estimate (entry by entry for B̂).
    steps : int or numpy.ndarray
        How many input steps gave estimates (per input for m channels).
    input_gain_range : (float, float) or None
        One channel: the b̄ for which every per-step estimate keeps
        b/b̄ within [margin, 2 − margin] (so |1 − b/b̄| ≤ 1 − margin); None
        when the spread is too wide for any, or changes sign.
    margin : float
        The margin asked for.
    """

    gain: Any
    spread: tuple[Any, Any]
    steps: Any
    input_gain_range: tuple[float, float] | None
    margin: float

    def propose(self, structure: str = "diagonal") -> MatrixTDEMargin:
        """For m channels: a B̄ for B̂ and its margin (:func:`mfsmc.propose_input_gain` on the spread's corners too)."""
        if np.ndim(self.gain) != 2:
            raise ValueError("propose is for an estimate of many channels; one channel's b̄ range is input_gain_range")
        lo, hi = self.spread
        return propose_input_gain(np.stack([self.gain, lo, hi]), structure)


def estimate_input_gain(u: Any, y_n: Any, *, delay: int = 1, min_step: float | None = None,
                        margin: float = 0.25) -> InputGainEstimate:  # fmt: skip
    """Estimate b (or B) from the applied input and the highest derivative, sampled together.

    Parameters
    ----------
    u : array_like, shape (N,) or (N, m)
        The applied input at each sample (held until the next).
    y_n : array_like, shape (N,) or (N, m)
        The measured or estimated highest derivative x^(n) of each channel at each sample.
    delay : {1, 0}
        1 when y_n[k] was measured under u[k − 1] (measure, then command: a
        control loop); 0 when under u[k] (``mfsmc.simulate``'s records).
    min_step : float, optional
        The smallest |Δu| used (default: a tenth of the largest step of each
        input): smaller steps drown in the drift's change and the noise.
    margin : float
        In (0, 1): the distance from the edges of 0 < b/b̄ < 2 the b̄ range keeps.

    Returns
    -------
    InputGainEstimate

    Raises
    ------
    ValueError
        For arrays of different lengths or shapes, non-finite values, a bad
        ``delay``, ``min_step`` or ``margin``, or an input that never steps
        (for m channels: an input that never steps alone).

    Examples
    --------
    A plant ẍ = −2x − 0.4ẋ + 0.5·u recorded by a loop that measures and then
    commands: the jump of ẍ one sample after each input step is 0.5·Δu.

    >>> import numpy as np
    >>> u = np.repeat([0.0, 1.0, -1.0, 2.0], 50)
    >>> y = np.concatenate([[0.0], 0.5 * u[:-1]])   # f ≈ 0 over so short a run
    >>> est = estimate_input_gain(u, y)
    >>> float(est.gain), est.steps, est.input_gain_range
    (0.5, 3, (0.2857142857142857, 2.0))
    """
    U = np.asarray(u, dtype=float)
    Y = np.asarray(y_n, dtype=float)
    if U.shape != Y.shape or U.ndim not in (1, 2) or U.shape[0] < 3:
        raise ValueError(f"u and y_n must be arrays of one shape, (N,) or (N, m) with N >= 3; got {U.shape} and {Y.shape}")
    if not (np.isfinite(U).all() and np.isfinite(Y).all()):
        raise ValueError("u and y_n must be finite (drop the samples of a run that diverged)")
    delay = check_nonnegative_int("delay", delay)
    if delay > 1:
        raise ValueError(f"delay must be 0 (y_n[k] under u[k]) or 1 (under u[k-1]), got {delay}")
    if not 0.0 < margin < 1.0:
        raise ValueError(f"margin must be in (0, 1), got {margin}")
    if min_step is not None and not min_step > 0.0:
        raise ValueError(f"min_step must be > 0, got {min_step}")
    single = U.ndim == 1
    U2, Y2 = (U[:, None], Y[:, None]) if single else (U, Y)
    m = U2.shape[1]
    du = np.diff(U2, axis=0)  # du[k] = u[k+1] − u[k]: the step at sample k+1
    # The jump that step makes in y: from y[k+delay] to y[k+1+delay].
    last = du.shape[0] - delay
    dy = np.diff(Y2, axis=0)[delay:]  # dy[k] = y[k+1+delay] − y[k+delay]
    du = du[:last]
    big = np.abs(du).max(axis=0)
    threshold = np.where(big > 0, 0.1 * big, np.inf) if min_step is None else np.full(m, min_step)
    stepping = np.abs(du) >= threshold
    still = np.abs(du) < 0.01 * threshold  # inputs that held still
    gain, lo, hi = np.full((m, m), np.nan), np.full((m, m), np.nan), np.full((m, m), np.nan)
    count = np.zeros(m, dtype=int)
    for j in range(m):
        alone = stepping[:, j] & (still | (np.arange(m) == j)).all(axis=1)
        ks = np.flatnonzero(alone)
        if ks.size == 0:
            what = "u" if single else f"input {j}"
            raise ValueError(f"{what} never steps by at least {threshold[j]:.3g}{'' if single else ' with the others held'}: "
                             "excite it with a few steps (a square wave will do)")  # fmt: skip
        jumps = dy[ks].copy()
        # Where the inputs held on both sides, the drift's change is the mean of the neighbouring differences.
        calm = (ks > 0) & (ks + 1 < len(du))
        calm[calm] &= still[ks[calm] - 1].all(axis=1) & still[ks[calm] + 1].all(axis=1)
        jumps[calm] -= 0.5 * (dy[ks[calm] - 1] + dy[ks[calm] + 1])
        estimates = jumps / du[ks, j][:, None]  # column j of B, one row per step
        gain[:, j] = np.median(estimates, axis=0)
        lo[:, j], hi[:, j] = estimates.min(axis=0), estimates.max(axis=0)
        count[j] = ks.size
    rng = None
    if single:
        b, b_lo, b_hi = float(gain[0, 0]), float(lo[0, 0]), float(hi[0, 0])
        if b_lo * b_hi > 0:  # one sign: b̄ of that sign with b/b̄ in [margin, 2 − margin] for the whole spread
            small, large = sorted((abs(b_lo), abs(b_hi)))
            lower, upper = large / (2.0 - margin), small / margin
            if lower <= upper:
                rng = (lower, upper) if b > 0 else (-upper, -lower)
        return InputGainEstimate(b, (b_lo, b_hi), int(count[0]), rng, margin)
    return InputGainEstimate(gain, (lo, hi), count, None, margin)
