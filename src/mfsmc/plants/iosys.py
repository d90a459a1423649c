"""python-control systems as plants: a continuous ``StateSpace`` or ``NonlinearIOSystem`` stepped by mfsmc.

python-control refuses a loop of a discrete controller and a continuous
plant; mfsmc is where that loop runs. :meth:`mfsmc.Plant.from_iosys` makes an
:class:`IOSystemPlant`, a :class:`~mfsmc.plants.simulator.SimulatorPlant`:

- a ``StateSpace`` (m inputs, m outputs, no feedthrough) has channel i of
  the relative degree r_i of output i, X = (y_i, ẏ_i, …, y_i^(r_i−1)) per
  channel, and is stepped exactly (the zero-order-hold discretisation,
  ``expm``); its highest derivatives y_i^(r_i) = C_i A^{r_i} x + C_i A^{r_i−1} B u
  are exact too. Internal (zero) dynamics, when Σ r_i is less than the
  number of states, are simulated with the rest.
- a ``NonlinearIOSystem`` has the channel orders you give, its outputs must
  be X, channel by channel, and it is integrated by RK4 under the held input;
  its highest derivatives are estimated by mfsmc (a backward difference
  unless a :class:`~mfsmc.Sensor` says otherwise).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mfsmc._optional import require
from mfsmc._validation import check_count, check_orders
from mfsmc.plants.simulator import SimulatorPlant


class IOSystemPlant(SimulatorPlant):
    """A continuous python-control system as a plant of m channels (see the module docstring).

    Parameters
    ----------
    sys : control.StateSpace or control.NonlinearIOSystem
        Continuous time (dt = 0), as many inputs as channels.
    order : int or sequence of int, optional
        The channels' orders: for a ``StateSpace`` the outputs' relative
        degrees (found when not given, checked when given); required for a
        ``NonlinearIOSystem``, whose outputs are then X.
    initial_state : sequence of float, optional
        A ``NonlinearIOSystem``'s state at t = 0, when its outputs are not its
        states (then X(0) is its output there, and ``simulate``'s ``x0`` cannot
        be given). Default zeros.
    substeps : int
        RK4 steps per sample for a ``NonlinearIOSystem``.
    params : dict, optional
        The system's parameters, passed to its update and output functions.

    Examples
    --------
    >>> import control
    >>> from mfsmc import ModelFreeSMC, Plant, Sine, simulate
    >>> mck = control.ss([[0.0, 1.0], [-1.0, -0.4]], [[0.0], [0.5]], [[1.0, 0.0]], [[0.0]])  # 2ẍ + 0.8ẋ + 2x = u
    >>> plant = Plant.from_iosys(mck)
    >>> plant.order, plant.gain.tolist()
    (2, [[0.5]])
    >>> r = simulate(plant, ModelFreeSMC(2, lam=20.0, eta=0.1), Sine(), t_final=2.0, ts=1e-3)
    >>> r.metrics["max_abs_error"][0] < 1e-5
    True
    """

    def __init__(self, sys: Any, order: Any = None, initial_state: Any = None, substeps: int = 4,
                 params: dict[str, Any] | None = None) -> None:  # fmt: skip
        ct = require("control", "control", "a python-control plant")
        if not isinstance(sys, ct.InputOutputSystem):
            raise TypeError(f"sys must be a python-control StateSpace or NonlinearIOSystem, got {type(sys).__name__}")
        if not sys.isctime(strict=True):
            raise ValueError(f"sys must be a continuous-time system (dt = 0), got dt = {sys.dt!r}")
        self.sys = sys
        self.name = sys.name or "iosys"
        self.params = dict(params or {})
        self.substeps = check_count("substeps", substeps)
        self.linear = isinstance(sys, ct.StateSpace)
        if self.linear:
            self._linear(order)
            if initial_state is not None:
                raise ValueError("initial_state is for a NonlinearIOSystem; a StateSpace starts at simulate's x0")
        else:
            self._nonlinear(order, initial_state)
        self._t = 0.0

    # -- a StateSpace -------------------------------------------------------------
    def _linear(self, order: Any) -> None:
        A, B, C, D = (np.asarray(a, dtype=np.float64) for a in (self.sys.A, self.sys.B, self.sys.C, self.sys.D))
        n, m = B.shape
        if C.shape[0] != m:
            raise ValueError(f"sys must have as many outputs as inputs (one channel each), got {C.shape[0]} outputs "
                             f"and {m} inputs")  # fmt: skip
        if np.any(D != 0.0):
            raise ValueError("sys must have no feedthrough (D = 0): an output the input moves at once has no order ≥ 1")
        scale = max(1.0, float(np.abs(A).max(initial=0.0))) ** n * max(1.0, float(np.abs(B).max(initial=0.0)))
        degrees, rows, high, gain = [], [], [], []
        for i in range(m):
            ci = C[i]
            chain = []
            for r in range(1, n + 1):
                chain.append(ci)
                hit = ci @ B
                if np.abs(hit).max() > 1e-12 * scale * max(1.0, float(np.abs(C[i]).max())):
                    break
                ci = ci @ A
            else:
                raise ValueError(f"output {i + 1} of sys is not moved by any input (its relative degree is undefined)")
            degrees.append(r)
            rows += chain
            high.append(ci @ A)
            gain.append(ci @ B)
        found = tuple(degrees)
        if order is not None:
            given = (order,) if isinstance(order, int) else check_orders(order)
            if given != found:
                raise ValueError(f"order {order!r} differs from the relative degrees of sys's outputs, {found}")
        self.order = found[0] if m == 1 else found
        self._O = np.array(rows)  # X = O·x
        self._O_pinv = np.linalg.pinv(self._O)
        self._H, self.gain = np.array(high), np.array(gain)  # x^(n) = H·x + G·u
        self._A, self._B = A, B
        self._steps: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.can_set_state = True
        self._x = np.zeros(n)

    def _zoh(self, ts: float) -> tuple[np.ndarray, np.ndarray]:
        if ts not in self._steps:
            from scipy.linalg import expm

            n, m = self._B.shape
            big = np.zeros((n + m, n + m))
            big[:n, :n], big[:n, n:] = self._A * ts, self._B * ts
            e = expm(big)
            self._steps[ts] = (e[:n, :n], e[:n, n:])
        return self._steps[ts]

    # -- a NonlinearIOSystem ------------------------------------------------------------
    def _nonlinear(self, order: Any, initial_state: Any) -> None:
        if order is None:
            raise ValueError("order is required for a NonlinearIOSystem: its outputs are X, (y_i, …, y_i^(n_i−1)) per channel")
        orders = (order,) if isinstance(order, int) else check_orders(order)
        self.order = order if isinstance(order, int) else orders
        if self.sys.ninputs != len(orders):
            raise ValueError(f"sys has {self.sys.ninputs} inputs; order {order!r} makes {len(orders)} channels")
        if self.sys.noutputs != sum(orders):
            raise ValueError(f"sys's outputs must be X, Σ n_i = {sum(orders)} values (y_i, …, y_i^(n_i−1) per channel); "
                             f"it has {self.sys.noutputs}")  # fmt: skip
        self.gain = None
        states_are_outputs = self.sys.outfcn is None and self.sys.nstates == sum(orders)
        self.can_set_state = states_are_outputs and initial_state is None
        x0 = np.zeros(self.sys.nstates) if initial_state is None else np.asarray(initial_state, dtype=np.float64)
        if x0.shape != (self.sys.nstates,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"initial_state must be {self.sys.nstates} finite values, got {initial_state!r}")
        self._initial = x0
        self._x = x0.copy()

    def _rates(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(self.sys.dynamics(t, x, u, self.params), dtype=np.float64).ravel()

    # -- the simulator protocol -----------------------------------------------------------
    def reset(self, x0: np.ndarray | None) -> None:
        self._t = 0.0
        if self.linear:
            self._x = np.zeros(self._B.shape[0]) if x0 is None else self._O_pinv @ x0
        elif x0 is None or not self.can_set_state:
            if x0 is not None:
                raise ValueError(f"plant {self.name!r}: its outputs are not its states, so x0 cannot set them; "
                                 "give IOSystemPlant(..., initial_state=...) instead")  # fmt: skip
            self._x = self._initial.copy()
        else:
            self._x = np.asarray(x0, dtype=np.float64).copy()

    def advance(self, u: np.ndarray, ts: float) -> None:
        if self.linear:
            Ad, Bd = self._zoh(ts)
            self._x = Ad @ self._x + Bd @ u
        else:
            h = ts / self.substeps
            x, t = self._x, self._t
            for j in range(self.substeps):
                tj = t + j * h
                k1 = self._rates(tj, x, u)
                k2 = self._rates(tj + 0.5 * h, x + 0.5 * h * k1, u)
                k3 = self._rates(tj + 0.5 * h, x + 0.5 * h * k2, u)
                k4 = self._rates(tj + h, x + h * k3, u)
                x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            self._x = x
        self._t += ts

    def measure(self) -> np.ndarray:
        if self.linear:
            return self._O @ self._x
        return np.asarray(self.sys.output(self._t, self._x, np.zeros(self.sys.ninputs), self.params), dtype=np.float64).ravel()

    def highest(self, u: np.ndarray) -> np.ndarray | None:
        return self._H @ self._x + self.gain @ u if self.linear else None

    def __repr__(self) -> str:
        kind = "StateSpace" if self.linear else "NonlinearIOSystem"
        return f"IOSystemPlant({kind} {self.name!r}, order={self.order!r})"
