"""Plants that are simulators: a physics engine, an FMU, a python-control model — anything mfsmc can step.

A :class:`SimulatorPlant` is reset to an initial state, advanced by one
sample under a held input, and measured. :func:`mfsmc.simulate` runs it in
the same sampled loop as a compiled plant (docs/method.md §2), in Python,
with the same results, metrics and exports.

The loop reads, at every sample t_k, the state X(t_k) — each channel's
(x_i, ẋ_i, …, x_i^(n_i−1)), channel after channel — and each channel's
highest derivative x_i^(n_i) under the inputs still held from the last
sample, which time-delay estimation needs. A simulator that can give the
highest derivatives defines :meth:`~SimulatorPlant.highest`; for one that
cannot, mfsmc's estimators supply them from the measured derivatives (a
backward difference of x^(n−1) unless a :class:`~mfsmc.Sensor` says
otherwise).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from mfsmc._validation import check_orders


class SimulatorPlant(ABC):
    """Base of the plants that are simulators.

    A subclass sets ``order`` (an int, or a tuple (n_1, …, n_m) for m
    channels) and ``name``, and defines :meth:`reset`, :meth:`advance` and
    :meth:`measure`; and :meth:`highest` when the simulator gives the highest
    derivatives. Inputs are passed as an array of m values.

    Examples
    --------
    A double integrator ẍ = u, written as a simulator (stepped exactly):

    >>> import numpy as np
    >>> from mfsmc import ModelFreeSMC, Sine, simulate
    >>> class DoubleIntegrator(SimulatorPlant):
    ...     order, name = 2, "double integrator"
    ...     def reset(self, x0):
    ...         self.x = np.array(x0, dtype=float)   # simulate's x0, or X(0) matched to the reference
    ...     def advance(self, u, ts):
    ...         self.x = np.array([self.x[0] + ts * self.x[1] + 0.5 * ts * ts * u[0], self.x[1] + ts * u[0]])
    ...     def measure(self):
    ...         return self.x.copy()
    ...     def highest(self, u):
    ...         return np.array([u[0]])
    >>> r = simulate(DoubleIntegrator(), ModelFreeSMC(2, lam=20.0, eta=0.1), Sine(), t_final=2.0, ts=1e-3)
    >>> r.metrics["max_abs_error"][0] < 1e-5, r.info["highest_derivative"]
    (True, 'measured')
    """

    order: int | tuple[int, ...]
    name: str = "simulator"
    can_set_state: bool = True  # False: reset() starts the simulator at its own initial state, and x0 cannot be given

    @property
    def orders(self) -> tuple[int, ...]:
        """(n_1, …, n_m); (n,) for one channel."""
        return (self.order,) if isinstance(self.order, int) else check_orders(self.order)

    @property
    def channels(self) -> int:
        """The number of channels m."""
        return len(self.orders)

    @property
    def offsets(self) -> tuple[int, ...]:
        """Where each channel starts in X."""
        return tuple(int(v) for v in np.cumsum((0, *self.orders[:-1])))

    @property
    def state_size(self) -> int:
        """The length of X, Σ n_i."""
        return sum(self.orders)

    @abstractmethod
    def reset(self, x0: np.ndarray | None) -> Any:
        """Put the simulator at t = 0 in the state X = ``x0`` (each channel's x_i … x_i^(n_i−1)).

        ``x0`` is None for a simulator that cannot set its state (``can_set_state`` False):
        it starts at its own initial state, which :meth:`measure` then reports.
        """

    @abstractmethod
    def advance(self, u: np.ndarray, ts: float) -> Any:
        """Advance the simulator by ``ts`` seconds under the inputs ``u``, held."""

    @abstractmethod
    def measure(self) -> np.ndarray:
        """X at the current time: each channel's (x_i, …, x_i^(n_i−1)), one channel after the other."""

    def highest(self, u: np.ndarray) -> np.ndarray | None:
        """Each channel's x_i^(n_i) at the current state under the inputs ``u``; None when not available."""
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(order={self.order!r}, name={self.name!r})"
