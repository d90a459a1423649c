"""An actuator between the law and the plant: limits, rate limit, first-order lag, delay."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from mfsmc._validation import check_limits, check_nonnegative, check_positive
from mfsmc.actuators import steps


class Actuator:
    """What stands between the law's command and the plant's input.

    Parameters
    ----------
    limits : (float, float), optional
        Magnitude limits (lo, hi) on the input.
    rate_limit : float, optional
        Largest |du/dt| (per second), applied per sample as |Δu| ≤ rate·Ts.
    lag : float, optional
        Time constant τ ≥ 0 (s) of a first-order lag, τ·u̇ = c − u; 0 (default) for none.
    feedback : {"applied", "commanded"}
        Which input the law's u_{k-1} is. ``"applied"`` (default) feeds back what
        the plant actually got, so the time-delay estimate pairs the measured
        x^(n) with the input that produced it and does not wind up.
        ``"commanded"`` feeds back the law's own command — wrong under limits,
        and here only to show why.

    Notes
    -----
    The lag is integrated exactly over each interval for the held command c:
    u(t) = c + (u(t_k) − c)·e^{−(t−t_k)/τ}.

    Examples
    --------
    >>> Actuator(limits=(-2.0, 2.0), rate_limit=50.0)
    Actuator(limits=(-2.0, 2.0), rate_limit=50.0, lag=0.0, feedback='applied')
    """

    def __init__(
        self,
        limits: tuple[float, float] | None = None,
        rate_limit: float | None = None,
        lag: float = 0.0,
        feedback: str = "applied",
    ) -> None:
        self.limits = None if limits is None else check_limits("limits", limits)
        self.rate_limit = None if rate_limit is None else check_positive("rate_limit", rate_limit)
        self.lag = check_nonnegative("lag", lag)
        if feedback not in ("applied", "commanded"):
            raise ValueError(f"feedback must be 'applied' or 'commanded', got {feedback!r}")
        self.feedback = feedback

    def parameters(self, delay: int) -> np.ndarray:
        """The parameter array of the compiled step (layout ``PA_*``)."""
        lo, hi = (-math.inf, math.inf) if self.limits is None else self.limits
        rate = math.inf if self.rate_limit is None else self.rate_limit
        return np.array([lo, hi, rate, self.lag, float(delay), 1.0 if self.feedback == "applied" else 0.0])

    def memory(self, delay: int) -> np.ndarray:
        """The actuator's memory at t = 0: output 0, last command 0, an empty delay line."""
        return np.zeros(steps.SA_RING + max(delay, 1))

    @property
    def step(self) -> Callable[..., tuple[float, float]]:
        """The compiled step the loop binds."""
        return steps.actuator_actuate

    def __repr__(self) -> str:
        return f"Actuator(limits={self.limits}, rate_limit={self.rate_limit}, lag={self.lag}, feedback={self.feedback!r})"


def ideal_parameters(delay: int) -> tuple[Callable[..., tuple[float, float]], np.ndarray, np.ndarray]:
    """The step, parameters and memory when no actuator is modelled (a delay alone still needs one)."""
    if delay:
        a = Actuator()
        return a.step, a.parameters(delay), a.memory(delay)
    return steps.ideal_actuate, np.array([-math.inf, math.inf, math.inf, 0.0, 0.0, 1.0]), np.zeros(steps.SA_RING + 1)
