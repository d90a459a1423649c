"""The thesis's five plants (docs/method.md §3), as named built-ins with settable parameters.

Each drift takes its parameters as ``p`` so that one compiled loop serves
every parameter value.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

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


def third_order_drift(t: float, x: np.ndarray, p: np.ndarray) -> float:
    """x⃛ + a2·ẍ + a1·ẋ + a0·x = b·u  →  f = −(a2·ẍ + a1·ẋ + a0·x); p = (a0, a1, a2, b)."""
    return -(p[2] * x[2] + p[1] * x[1] + p[0] * x[0])


def slotine_drift(t: float, x: np.ndarray, p: np.ndarray) -> float:
    """ẍ = −a(t)·ẋ²·cos 3x + u with a(t) = a0 + a1·|sin t| (Slotine & Li, ex. 7.2)."""
    a = p[0] + p[1] * abs(math.sin(t))
    return -a * x[1] * x[1] * math.cos(3.0 * x[0])


def _arm_inertia(c2: float, m1: float, m2: float, l1: float, l2: float) -> tuple[float, float, float]:
    """M(q) of the two-link arm, (M11, M12, M22), from c2 = cos q2 and the masses and lengths.

    The arm's functions pass the parameters one by one (``p[0]``, …), not the
    array: their indices are then proven in bounds, and they run unchecked.
    """
    m22 = m2 * l2 * l2
    m12 = m22 + m2 * l1 * l2 * c2
    m11 = (m1 + m2) * l1 * l1 + m22 + 2.0 * m2 * l1 * l2 * c2
    return m11, m12, m22


def two_link_arm_drift(t: float, x: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """q̈ = M(q)⁻¹·(−C(q, q̇)q̇ − G(q) − F·q̇) of a planar arm in the vertical plane; X = (q1, q̇1, q2, q̇2).

    Point masses m1, m2 at the ends of links l1, l2; q1 from the horizontal,
    q2 relative to link 1; viscous friction F = ``friction`` at each joint.
    cos(q1 + q2) is taken by the angle-addition formula: sin and cos of one
    angle compile to one ``sincos`` call, so a stage costs two.
    """
    m2, l1, l2, g, fr = p[1], p[2], p[3], p[4], p[5]
    s1, c1 = math.sin(x[0]), math.cos(x[0])
    s2, c2 = math.sin(x[2]), math.cos(x[2])
    c12 = c1 * c2 - s1 * s2
    m11, m12, m22 = _arm_inertia(c2, p[0], m2, l1, l2)
    h = m2 * l1 * l2 * s2
    r1 = h * (2.0 * x[1] * x[3] + x[3] * x[3]) - (p[0] + m2) * g * l1 * c1 - m2 * g * l2 * c12 - fr * x[1]
    r2 = -h * x[1] * x[1] - m2 * g * l2 * c12 - fr * x[3]
    inv = 1.0 / (m11 * m22 - m12 * m12)  # one division: a stage of RK4 runs this four times a sample
    return (m22 * r1 - m12 * r2) * inv, (m11 * r2 - m12 * r1) * inv


def two_link_arm_gain(t: float, x: np.ndarray, p: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    """B = M(q)⁻¹, the inverse inertia: joint torques to joint accelerations."""
    m11, m12, m22 = _arm_inertia(math.cos(x[2]), p[0], p[1], p[2], p[3])
    inv = 1.0 / (m11 * m22 - m12 * m12)
    return (m22 * inv, -m12 * inv), (-m12 * inv, m11 * inv)


@dataclass(frozen=True)
class BuiltinPlant:
    """A built-in plant: its id, equation, default parameters and how b follows from them."""

    id: str
    equation: str
    order: int | tuple[int, ...]
    drift: Callable[..., Any]
    defaults: dict[str, float]
    gain: Callable[[dict[str, float]], Any]  # b from the parameters; for many channels B, or its function of (t, X, p)

    def make(self, **params: float) -> Any:
        """The plant with the given parameters (the rest at their defaults)."""
        unknown = set(params) - set(self.defaults)
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)} for plant {self.id!r}; allowed: {sorted(self.defaults)}")
        values = {**self.defaults, **{k: float(v) for k, v in params.items()}}
        plant = Plant(self.order, self.drift, gain=self.gain(values), name=self.id, params=values)
        plant._rebuild = self.make
        return plant


def _arm(p: dict[str, float]) -> Callable[..., Any]:
    for name in ("m1", "m2", "l1", "l2"):
        if p[name] <= 0:
            raise ValueError(f"{name} must be > 0, got {p[name]}")
    for name in ("g", "friction"):
        if p[name] < 0:
            raise ValueError(f"{name} must be >= 0, got {p[name]}")
    return two_link_arm_gain


def _gain_b(p: dict[str, float]) -> float:
    if p["b"] <= 0:
        raise ValueError(f"b must be > 0, got {p['b']}")
    return p["b"]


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
        BuiltinPlant(
            "third-order", "x⃛ + a2·ẍ + a1·ẋ + a0·x = b·u", 3, third_order_drift,
            {"a0": 1.0, "a1": 3.0, "a2": 3.0, "b": 1.0}, _gain_b,
        ),
        BuiltinPlant(
            "two-link-arm", "M(q)·q̈ + C(q, q̇)·q̇ + G(q) + F·q̇ = τ", (2, 2), two_link_arm_drift,
            {"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0, "g": 9.81, "friction": 0.1}, _arm,
        ),
    )
}


def builtin_plant(plant_id: str, **params: float) -> Plant:
    """A built-in plant by id, with parameters overridden by keyword.

    Parameters
    ----------
    plant_id : str
        One of ``first-order-linear``, ``first-order-nonlinear``, ``mck-linear``,
        ``mck-nonlinear``, ``slotine``, ``third-order`` and, of two channels,
        ``two-link-arm``.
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
    """ẋ + a·x = u (thesis cases ``mf-lin1-*``)."""
    return builtin_plant("first-order-linear", a=a)


def first_order_nonlinear(a: float = 5.0) -> Plant:
    """ẋ − a·x² = u (thesis cases ``mf-non1-*``)."""
    return builtin_plant("first-order-nonlinear", a=a)


def mck_linear(m: float = 2.0, c: float = 0.8, k: float = 2.0) -> Plant:
    """m·ẍ + c·ẋ + k·x = u, b = 1/m (thesis cases ``mf-lin2-*``)."""
    return builtin_plant("mck-linear", m=m, c=c, k=k)


def mck_nonlinear(m: float = 2.0, c: float = 0.8, k: float = 2.0) -> Plant:
    """m·ẍ + c·ẋ² + k·x = u, b = 1/m (thesis cases ``mf-non2-*``)."""
    return builtin_plant("mck-nonlinear", m=m, c=c, k=k)


def two_link_arm(**params: float) -> Any:
    """The planar two-link arm in the vertical plane, two joints of order 2 (X = (q1, q̇1, q2, q̇2)).

    Parameters m1, m2, l1, l2, g, friction (defaults 1, 1, 1, 1, 9.81, 0.1).
    Its inertia couples the joints strongly: B = M(q)⁻¹ is far from
    diagonal, and the diagonal estimate B̄ = diag(1/M_ii) is outside the TDE
    condition ρ(I − B·B̄⁻¹) < 1 (docs/method.md §5 says how to pick B̄).

    Examples
    --------
    >>> import numpy as np
    >>> from mfsmc import tde_margin
    >>> arm = two_link_arm()
    >>> X = np.array([0.0, 0.0, np.pi / 2, 0.0])   # elbow at a right angle: M = [[3, 1], [1, 1]]
    >>> B = arm.B(0.0, X)
    >>> round(tde_margin(B, input_gain=[1 / 3, 1.0]).spectral_radius, 3)   # diag(1/M_ii): unstable
    1.366
    >>> tde_margin(B, input_gain=B).spectral_radius   # the inverse inertia at the pose: exact there
    0.0
    """
    return builtin_plant("two-link-arm", **params)


def slotine(a0: float = 1.0, a1: float = 1.0) -> Plant:
    """ẍ = −a(t)·ẋ²·cos 3x + u, a(t) = a0 + a1·|sin t| (thesis cases ``mb-slotine-*``)."""
    return builtin_plant("slotine", a0=a0, a1=a1)
