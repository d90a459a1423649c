"""A plant of m channels: x_i^(n_i) = f_i(t, X) + Σ_j B_ij(t, X)·u_j (docs/method.md §5).

The state X is flat, channel by channel: (x_1, ẋ_1, …, x_1^(n_1−1), x_2, …).
Made by ``mfsmc.Plant(order=(n_1, …, n_m), drift=f, gain=B)``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from mfsmc._frozen import ReadOnlyDict, readonly
from mfsmc._validation import check_gain_matrix, check_orders, check_real, positional_arity


class MultiChannelPlant:
    """m inputs, m outputs, channel i of relative degree n_i.

    .. math:: x_i^{(n_i)} = f_i(t, X) + \\sum_j B_{ij}(t, X)\\,u_j

    Parameters
    ----------
    order : sequence of int
        (n_1, …, n_m), each ≥ 1.
    drift : callable
        ``drift(t, X)`` (or ``drift(t, X, p)`` with ``params``) returning the m
        values f_i. Return a tuple, ``(f1, f2)``: it compiles to registers,
        where a new array would be allocated four times a step.
    gain : float, list, m×m matrix or callable
        B: a constant (a scalar is b·I, a list a diagonal) or a function
        ``gain(t, X)`` (or ``gain(t, X, p)``) returning m rows of m values,
        e.g. ``((b11, b12), (b21, b22))``.
    name : str, optional
        A label (default: the drift's name).
    params : mapping of str to float, optional
        Named parameters, passed as ``p`` to a three-argument drift and gain.

    Examples
    --------
    >>> import mfsmc
    >>> def f(t, X):
    ...     return (-X[1], -2.0 * X[2])
    >>> plant = mfsmc.Plant(order=(2, 1), drift=f, gain=[[1.0, 0.5], [0.0, 2.0]])
    >>> plant.channels, plant.offsets, plant.state_size
    (2, (0, 2), 3)
    >>> plant.derivative(0.0, [0.0, 1.0, 3.0], u=[1.0, 1.0]).tolist()
    [0.5, -4.0]
    """

    def __init__(
        self,
        order: Any,
        drift: Callable[..., Any],
        gain: Any = 1.0,
        name: str | None = None,
        params: Mapping[str, float] | None = None,
    ) -> None:
        self.order = check_orders(order)
        m = len(self.order)
        if not callable(drift):
            raise TypeError(f"drift must be a function drift(t, X) -> {m} values, got {drift!r}")
        self.params = ReadOnlyDict({str(k): check_real(f"params[{k!r}]", v) for k, v in (params or {}).items()})
        self.takes_params = _arity(drift, "drift", bool(self.params)) == 3
        self.drift = drift
        if callable(gain):
            self.gain_function: Callable[..., Any] | None = gain
            self.gain_takes_params = _arity(gain, "gain", bool(self.params)) == 3
            self.gain: np.ndarray | None = None
        else:
            self.gain_function, self.gain_takes_params = None, False
            self.gain = readonly(check_gain_matrix("gain", gain, m))
        self.name = name if name is not None else getattr(drift, "__name__", "plant")
        self._p = np.array(list(self.params.values()), dtype=np.float64)
        self._rebuild: Callable[..., MultiChannelPlant] | None = None  # set by built-ins

    @property
    def channels(self) -> int:
        """The number of channels m."""
        return len(self.order)

    @property
    def offsets(self) -> tuple[int, ...]:
        """Where each channel's x_i starts in X."""
        return tuple(int(v) for v in np.cumsum((0, *self.order[:-1])))

    @property
    def state_size(self) -> int:
        """The length of X, Σ n_i."""
        return sum(self.order)

    @property
    def param_array(self) -> np.ndarray:
        """The parameter values as the float array passed as ``p``."""
        return self._p.copy()

    def f(self, t: float, x: Any) -> np.ndarray:
        """The drifts f_i(t, X), evaluated in Python."""
        xs = np.asarray(x, dtype=np.float64)
        return np.asarray(self.drift(t, xs, self._p) if self.takes_params else self.drift(t, xs), dtype=np.float64)

    def B(self, t: float, x: Any) -> np.ndarray:
        """The input matrix B(t, X), evaluated in Python."""
        if self.gain is not None:
            return self.gain.copy()
        assert self.gain_function is not None
        xs = np.asarray(x, dtype=np.float64)
        fn = self.gain_function
        return np.asarray(fn(t, xs, self._p) if self.gain_takes_params else fn(t, xs), dtype=np.float64)

    def derivative(self, t: float, x: Any, u: Any) -> np.ndarray:
        """The highest derivatives x_i^(n_i) = f_i + Σ_j B_ij·u_j."""
        return self.f(t, x) + self.B(t, x) @ np.asarray(u, dtype=np.float64)

    def with_params(self, **changes: float) -> MultiChannelPlant:
        """A copy with some parameters changed (names must exist)."""
        unknown = set(changes) - set(self.params)
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)} for plant {self.name!r}; it has {sorted(self.params)}")
        if self._rebuild is not None:  # a built-in: checks its parameters
            return self._rebuild(**{**self.params, **changes})  # type: ignore[no-any-return]
        gain = self.gain_function if self.gain is None else self.gain
        return MultiChannelPlant(self.order, self.drift, gain, self.name, {**self.params, **changes})

    def __repr__(self) -> str:
        fn = getattr(self.drift, "__name__", repr(self.drift))
        gain = getattr(self.gain_function, "__name__", None) if self.gain is None else self.gain.tolist()
        return f"Plant(order={self.order}, drift={fn}, gain={gain}, name={self.name!r}, params={self.params})"


def _arity(fn: Callable[..., Any], what: str, has_params: bool) -> int:
    arity = positional_arity(fn)
    if arity not in (2, 3):
        raise TypeError(f"{what} must take (t, X) or (t, X, p), got a function of {arity} arguments")
    if arity == 3 and not has_params:
        raise TypeError(f"{what} takes a third argument p, the plant's parameters, but no params were given")
    return arity
