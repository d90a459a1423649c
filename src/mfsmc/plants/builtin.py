"""The thesis's five plants (docs/method.md §3), as named built-ins with settable parameters.

Each drift takes its parameters as ``p`` so that one compiled loop serves
every parameter value.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mfsmc.plants.plant import Plant


def first_order_linear_drift(t: float, x: np.ndarray, p: np.ndarray) -> float:
    """ẋ + a·x = u  →  f = −a·x (thesis eq. 57)."""
    return -p[0] * x[0]


def first_order_nonlinear_drift(t: float, x: np.ndarray, p: np.ndarray) -> float:
    """ẋ − a·x² = u  →  f = a·x² (thesis eq. 69)."""
    return p[0] * x[0] * x[0]


def mck_linear_drift(t: float, x: np.ndarray, p: np.ndarray) -> float:
    """m·ẍ + c·ẋ + k·x = u  →  f = −(c·ẋ + k·x)/m (thesis eq. 59); p = (m, c, k)."""
    return -(p[1] * x[1] + p[2] * x[0]) / p[0]


def mck_nonlinear_drift(t: float, x: np.ndarray, p: np.ndarray) -> float:
    """m·ẍ + c·ẋ² + k·x = u  →  f = −(c·ẋ² + k·x)/m (thesis eq. 71); p = (m, c, k)."""
    return -(p[1] * x[1] * x[1] + p[2] * x[0]) / p[0]


def slotine_drift(t: float, x: np.ndarray, p: np.ndarray) -> float:
    """ẍ = −a(t)·ẋ²·cos 3x + u with a(t) = a0 + a1·|sin t| (Slotine & Li, ex. 7.2)."""
    a = p[0] + p[1] * abs(math.sin(t))
    return -a * x[1] * x[1] * math.cos(3.0 * x[0])


@dataclass(frozen=True)
class BuiltinPlant:
    """A built-in plant: its id, equation, default parameters and how b follows from them."""

    id: str
    equation: str
    order: int
    drift: Callable[..., float]
    defaults: dict[str, float]
    gain: Callable[[dict[str, float]], float]

    def make(self, **params: float) -> Plant:
        """The plant with the given parameters (the rest at their defaults)."""
        unknown = set(params) - set(self.defaults)
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)} for plant {self.id!r}; allowed: {sorted(self.defaults)}")
        values = {**self.defaults, **{k: float(v) for k, v in params.items()}}
        plant = Plant(self.order, self.drift, gain=self.gain(values), name=self.id, params=values)
        plant._rebuild = self.make
        return plant


def _unit(_: dict[str, float]) -> float:
    return 1.0


def _inverse_mass(p: dict[str, float]) -> float:
    if p["m"] <= 0:
        raise ValueError(f"m must be > 0, got {p['m']}")
    return 1.0 / p["m"]


BUILTIN_PLANTS: dict[str, BuiltinPlant] = {
    b.id: b
    for b in (
        BuiltinPlant("first-order-linear", "ẋ + a·x = u", 1, first_order_linear_drift, {"a": 5.0}, _unit),
        BuiltinPlant("first-order-nonlinear", "ẋ − a·x² = u", 1, first_order_nonlinear_drift, {"a": 5.0}, _unit),
        BuiltinPlant("mck-linear", "m·ẍ + c·ẋ + k·x = u", 2, mck_linear_drift, {"m": 2.0, "c": 0.8, "k": 2.0}, _inverse_mass),
        BuiltinPlant(
            "mck-nonlinear", "m·ẍ + c·ẋ² + k·x = u", 2, mck_nonlinear_drift, {"m": 2.0, "c": 0.8, "k": 2.0}, _inverse_mass
        ),
        BuiltinPlant(
            "slotine", "ẍ = −(a0 + a1·|sin t|)·ẋ²·cos 3x + u", 2, slotine_drift, {"a0": 1.0, "a1": 1.0}, _unit
        ),
    )
}


def builtin_plant(plant_id: str, **params: float) -> Plant:
    """A built-in plant by id, with parameters overridden by keyword.

    Parameters
    ----------
    plant_id : str
        One of ``first-order-linear``, ``first-order-nonlinear``, ``mck-linear``,
        ``mck-nonlinear``, ``slotine``.
    **params : float
        Parameter values (see :data:`BUILTIN_PLANTS` for names and defaults).

    Examples
    --------
    >>> p = builtin_plant("mck-linear", m=4.0)
    >>> p.gain, p.params
    (0.25, {'m': 4.0, 'c': 0.8, 'k': 2.0})
    """
    try:
        spec = BUILTIN_PLANTS[plant_id]
    except KeyError:
        raise ValueError(f"unknown plant {plant_id!r}; built-in plants are {sorted(BUILTIN_PLANTS)}") from None
    return spec.make(**params)


def first_order_linear(a: float = 5.0) -> Plant:
    """ẋ + a·x = u (thesis cases mf-lin1-*)."""
    return builtin_plant("first-order-linear", a=a)


def first_order_nonlinear(a: float = 5.0) -> Plant:
    """ẋ − a·x² = u (thesis cases mf-non1-*)."""
    return builtin_plant("first-order-nonlinear", a=a)


def mck_linear(m: float = 2.0, c: float = 0.8, k: float = 2.0) -> Plant:
    """m·ẍ + c·ẋ + k·x = u, b = 1/m (thesis cases mf-lin2-*)."""
    return builtin_plant("mck-linear", m=m, c=c, k=k)


def mck_nonlinear(m: float = 2.0, c: float = 0.8, k: float = 2.0) -> Plant:
    """m·ẍ + c·ẋ² + k·x = u, b = 1/m (thesis cases mf-non2-*)."""
    return builtin_plant("mck-nonlinear", m=m, c=c, k=k)


def slotine(a0: float = 1.0, a1: float = 1.0) -> Plant:
    """ẍ = −a(t)·ẋ²·cos 3x + u, a(t) = a0 + a1·|sin t| (thesis cases mb-slotine-*)."""
    return builtin_plant("slotine", a0=a0, a1=a1)
