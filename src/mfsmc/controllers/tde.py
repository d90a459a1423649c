"""The stability condition of time-delay estimation (Youcef-Toumi & Ito 1990).

One channel: 0 < b/b̄ < 2. Many channels: the spectral radius
ρ(I − B·B̄⁻¹) < 1 along the motion; the induced 2-norm ‖I − B·B̄⁻¹‖ < 1 is
the sufficient, norm form. With m = 1 and B̄ = b̄ the two agree.
"""

from __future__ import annotations

import numbers
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from mfsmc._validation import check_gain_matrix, check_positive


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


@dataclass(frozen=True)
class MatrixTDEMargin:
    """ρ(I − B·B̄⁻¹) and ‖I − B·B̄⁻¹‖₂ over samples of a plant's input matrix B.

    Attributes
    ----------
    spectral_radius : float
        The largest ρ(I − B·B̄⁻¹) over the samples: TDE is stable for < 1.
    norm : float
        The largest induced 2-norm (the sufficient condition is < 1).
    stable : bool
        spectral_radius < 1.
    worst : int
        The index of the sample with the largest spectral radius.
    input_gain : numpy.ndarray
        The B̄ these are for.
    """

    spectral_radius: float
    norm: float
    stable: bool
    worst: int
    input_gain: np.ndarray


def tde_margin(gain: Any, input_gain: Any = 1.0) -> Any:
    """The TDE stability margin of a plant gain (or gain range, or input matrices) for an estimate b̄ or B̄.

    A number or a pair (b_lo, b_hi) gives a :class:`TDEMargin` (one channel);
    an m×m matrix B, or an array of them (samples, m, m) — B at states along
    a motion, say — gives a :class:`MatrixTDEMargin`, with ``input_gain`` B̄ a
    scalar, a list (a diagonal) or an m×m matrix.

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
    >>> M = np.array([[5.0, 2.0], [2.0, 1.0]])   # a strongly coupled inertia; B = M⁻¹
    >>> round(tde_margin(np.linalg.inv(M), input_gain=[1 / 5.0, 1 / 1.0]).spectral_radius, 3)   # diag(1/M_ii)
    8.472
    >>> tde_margin(np.linalg.inv(M), input_gain=np.linalg.inv(M)).spectral_radius < 1e-12
    True
    """
    if not isinstance(gain, numbers.Real) and np.ndim(gain) >= 2:
        return _matrix_margin(gain, input_gain)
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


def _samples(gain: Any) -> np.ndarray:
    try:
        arr = np.array(gain, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"gain must be an m×m matrix or an array of them, got {gain!r}") from None
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1] != arr.shape[2] or arr.shape[0] == 0:
        raise ValueError(f"gain must be an m×m matrix or an array of them (samples, m, m), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("gain must be finite")
    return arr


def _matrix_margin(gain: Any, input_gain: Any, norms: bool = True) -> MatrixTDEMargin:
    samples = _samples(gain)
    m = samples.shape[1]
    bbar = check_gain_matrix("input_gain", input_gain, m, invertible=True)
    rho, norm = _radii(samples, np.linalg.inv(bbar), norms)
    worst = int(np.argmax(rho))
    return MatrixTDEMargin(float(rho[worst]), float(norm.max()), bool(rho[worst] < 1.0), worst, bbar)


def _radii(samples: np.ndarray, inv_bbar: np.ndarray, norms: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """ρ and ‖·‖₂ of I − B·B̄⁻¹ for each sample B (the norms NaN when not asked for).

    The product is an einsum, not a matrix product: on many tiny matrices a BLAS
    call wakes BLAS's threads, which then spin and take the cores from a simulation.
    """
    E = np.eye(samples.shape[1]) - np.einsum("kij,jl->kil", samples, inv_bbar)
    rho = np.abs(np.linalg.eigvals(E)).max(axis=1)
    return rho, np.linalg.norm(E, ord=2, axis=(1, 2)) if norms else np.full(len(E), np.nan)


def propose_input_gain(gain: Any, structure: str = "diagonal") -> MatrixTDEMargin:
    """A B̄ of the given structure that makes ρ(I − B·B̄⁻¹) < 1 over samples of B, as small as found.

    Parameters
    ----------
    gain : array (m, m) or (samples, m, m)
        The plant's input matrix B, or B at many states (and parameter values)
        the loop will meet.
    structure : {"scalar", "diagonal", "full"}
        B̄ = β·I; B̄ diagonal; or B̄ the mean of the samples refined over all
        m² entries. The search minimises the worst spectral radius over the
        samples (a bounded scalar search, then Nelder–Mead from it).

    Returns
    -------
    MatrixTDEMargin
        The margin of the proposed B̄ (its ``input_gain``).

    Raises
    ------
    ValueError
        When no B̄ of that structure makes ρ < 1 over every sample: it says
        the best radius found. A richer structure may still succeed.

    Examples
    --------
    >>> M = np.array([[5.0, 2.0], [2.0, 1.0]])
    >>> B = np.linalg.inv(M)
    >>> [round(propose_input_gain(B, s).spectral_radius, 2) for s in ("scalar", "diagonal", "full")]
    [0.94, 0.89, 0.0]
    """
    from scipy.optimize import minimize, minimize_scalar

    samples = _samples(gain)
    m = samples.shape[1]
    if structure not in ("scalar", "diagonal", "full"):
        raise ValueError(f"structure must be 'scalar', 'diagonal' or 'full', got {structure!r}")

    def worst(bbar: np.ndarray) -> float:
        if not np.all(np.isfinite(bbar)) or np.linalg.cond(bbar) > 1e12:
            return np.inf
        return float(_radii(samples, np.linalg.inv(bbar), norms=False)[0].max())

    scale = np.abs(np.linalg.eigvals(samples))
    lo, hi = np.log(max(scale.min(), 1e-300)) - 3.0, np.log(max(scale.max(), 1e-300)) + 3.0
    grid = np.linspace(lo, hi, 121)
    start = grid[int(np.argmin([worst(np.exp(g) * np.eye(m)) for g in grid]))]
    step = grid[1] - grid[0]
    res = minimize_scalar(lambda g: worst(np.exp(g) * np.eye(m)), bounds=(start - step, start + step), method="bounded")
    best = np.exp(res.x) * np.eye(m)
    if structure == "diagonal" and m > 1:
        fit = minimize(lambda g: worst(np.diag(np.exp(g))), np.full(m, res.x), method="Nelder-Mead",
                       options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 400 * m})  # fmt: skip
        if fit.fun < worst(best):
            best = np.diag(np.exp(fit.x))
    elif structure == "full":
        mean = samples.mean(axis=0)
        x0 = mean if worst(mean) < worst(best) else best
        fit = minimize(lambda v: worst(v.reshape(m, m)), x0.ravel(), method="Nelder-Mead",
                       options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 400 * m * m})  # fmt: skip
        best = fit.x.reshape(m, m) if fit.fun < worst(x0) else x0
    margin = _matrix_margin(samples, best) if np.isfinite(worst(best)) else None
    if margin is None or not margin.stable:
        radius = "no invertible B̄" if margin is None else f"{margin.spectral_radius:.3g}"
        raise ValueError(f"no {structure} input_gain B̄ makes ρ(I − B·B̄⁻¹) < 1 over these {len(samples)} samples "
                         f"of B: the best found gives {radius}; try a richer structure")  # fmt: skip
    return margin


def warn_if_unstable_matrix(samples: np.ndarray, input_gain: np.ndarray, where: str) -> MatrixTDEMargin:
    """Warn when ρ(I − B·B̄⁻¹) ≥ 1 at some of the sampled B; return the margin (its norm not computed: NaN)."""
    margin = _matrix_margin(samples, input_gain, norms=False)
    if not margin.stable:
        warnings.warn(
            f"input_gain B̄ gives ρ(I − B·B̄⁻¹) = {margin.spectral_radius:.3g} >= 1 {where}: time-delay estimation "
            "is unstable there, expect divergence whatever K is (mfsmc.propose_input_gain finds a B̄ that is not)",
            TDEStabilityWarning,
            stacklevel=4,
        )
    return margin
