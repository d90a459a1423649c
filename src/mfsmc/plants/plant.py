"""A plant x^(n) = f(t, x, ẋ, …, x^(n-1)) + b·u, written as a Python function."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from mfsmc._frozen import ReadOnlyDict
from mfsmc._validation import check_order, check_positive, check_real, is_channels, positional_arity

Drift = Callable[..., float]


class Plant:
    """An nth-order single-input plant in controllable canonical form.

    .. math:: x^{(n)} = f(t, x, \\dot x, …, x^{(n-1)}) + b\\,u

    Parameters
    ----------
    order : int or sequence of int
        n ≥ 1. A sequence (n_1, …, n_m) makes a plant of m channels,
        x_i^(n_i) = f_i(t, X) + Σ_j B_ij·u_j, with ``drift`` returning m values
        and ``gain`` an m×m matrix or a function of (t, X): see
        :class:`~mfsmc.plants.channels.MultiChannelPlant`.
    drift : callable
        ``drift(t, x)`` returning f, the highest derivative without input, with
        ``x = (x, ẋ, …, x^(n-1))`` a float array. A drift may also take the
        plant's parameters as a third argument, ``drift(t, x, p)``, with ``p``
        the values of ``params`` in order: then changing a parameter needs no
        new compilation. Written with arithmetic, ``abs``, the ``math`` module
        or NumPy scalar functions, it runs compiled by Numba with nothing for
        you to do; anything else still runs, in Python, with a warning.
    gain : float, optional
        The input gain b > 0 (default 1).
    name : str, optional
        A label for reports (default: the function's name).
    params : mapping of str to float, optional
        Named parameters passed to a three-argument drift as ``p``.

    Examples
    --------
    >>> import math
    >>> def pendulum(t, x):
    ...     return -9.81 * math.sin(x[0])
    >>> plant = Plant(2, pendulum, gain=2.0)
    >>> plant
    Plant(order=2, drift=pendulum, gain=2.0, name='pendulum', params={})
    >>> round(plant.derivative(0.0, [math.pi / 2, 0.0], u=1.0), 12)
    -7.81
    """

    def __new__(cls, order: Any = 1, *args: Any, **kwargs: Any) -> Any:
        """A sequence ``order`` (one order per channel) makes a :class:`~mfsmc.plants.channels.MultiChannelPlant`."""
        if cls is Plant and is_channels(order):
            from mfsmc.plants.channels import MultiChannelPlant

            return MultiChannelPlant(order, *args, **kwargs)
        return super().__new__(cls)

    def __init__(
        self,
        order: int,
        drift: Drift,
        gain: float = 1.0,
        name: str | None = None,
        params: Mapping[str, float] | None = None,
    ) -> None:
        self.order = check_order(order)
        if not callable(drift):
            raise TypeError(f"drift must be a function drift(t, x) -> float, got {drift!r}")
        self.gain = check_positive("gain", gain)
        self.params = ReadOnlyDict({str(k): check_real(f"params[{k!r}]", v) for k, v in (params or {}).items()})
        arity = positional_arity(drift)
        if arity not in (2, 3):
            raise TypeError(f"drift must take (t, x) or (t, x, p), got a function of {arity} arguments")
        if arity == 2 and self.params:
            raise TypeError("params given, but drift takes no third argument p: write drift(t, x, p)")
        third = _third_name(drift) if arity == 3 else None
        if third in _INPUT_NAMES:
            raise TypeError(f"drift takes a third argument {third!r}, but the drift is the dynamics without the input: "
                            "write drift(t, x) and give b as gain (x^(n) = f(t, x) + b·u); a third argument is the "
                            "plant's parameters p")  # fmt: skip
        if arity == 3 and not self.params:
            raise TypeError(f"drift takes a third argument {third!r}, the plant's parameters p, but no params were "
                            "given: give params={name: value, …}, or write drift(t, x)")  # fmt: skip
        self.drift = drift
        self.takes_params = arity == 3
        self.name = name if name is not None else getattr(drift, "__name__", "plant")
        self._p = np.array(list(self.params.values()), dtype=np.float64)
        self._rebuild: Callable[..., Plant] | None = None  # set by built-ins whose gain follows a parameter

    @property
    def param_array(self) -> np.ndarray:
        """The parameter values as the float array passed to a drift(t, x, p)."""
        return self._p.copy()

    def f(self, t: float, x: Any) -> float:
        """The drift f(t, x), evaluated in Python."""
        xs = np.asarray(x, dtype=np.float64)
        return float(self.drift(t, xs, self._p) if self.takes_params else self.drift(t, xs))

    def derivative(self, t: float, x: Any, u: float) -> float:
        """The highest derivative x^(n) = f(t, x) + b·u."""
        return self.f(t, x) + self.gain * u

    @staticmethod
    def from_iosys(sys: Any, order: Any = None, **options: Any) -> Any:
        """A continuous python-control ``StateSpace`` or ``NonlinearIOSystem`` as a plant (an
        :class:`~mfsmc.plants.iosys.IOSystemPlant`; ``options`` are its).

        Examples
        --------
        >>> import control
        >>> Plant.from_iosys(control.ss(control.tf([2.0], [1.0, 3.0, 0.0]))).order   # 2/(s² + 3s)
        2
        """
        from mfsmc.plants.iosys import IOSystemPlant

        return IOSystemPlant(sys, order, **options)

    def with_params(self, **changes: float) -> Plant:
        """A copy with some parameters changed (names must exist); a built-in's b follows (b = 1/m)."""
        unknown = set(changes) - set(self.params)
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)} for plant {self.name!r}; it has {sorted(self.params)}")
        if self._rebuild is not None:  # a built-in: b follows its parameters (b = 1/m)
            return self._rebuild(**{**self.params, **changes})
        return Plant(self.order, self.drift, self.gain, self.name, {**self.params, **changes})

    def with_gain(self, gain: float) -> Plant:
        """A copy with another input gain b."""
        return Plant(self.order, self.drift, gain, self.name, self.params)

    def __repr__(self) -> str:
        fn = getattr(self.drift, "__name__", repr(self.drift))
        return f"Plant(order={self.order}, drift={fn}, gain={self.gain}, name={self.name!r}, params={self.params})"


_INPUT_NAMES = {"u", "inp", "input", "inputs", "control", "action", "tau", "torque", "force"}


def _third_name(fn: Callable[..., Any]) -> str | None:
    try:
        names = list(inspect.signature(getattr(fn, "py_func", fn)).parameters)
    except (TypeError, ValueError):
        return None
    return names[2] if len(names) > 2 else None
