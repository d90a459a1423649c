"""Computed torque (feedback linearisation): the model-based ideal a model-free law is measured against.

With a model x^(n) = f̂(t, x) + ĝ(t, x)·u and e_j = x^(j) − x_d^(j),

    u = (1/ĝ)·[−f̂ + x_d^(n) − Σ_{j<n} c_j·e_j],     c_j = C(n, j)·λ^(n−j)

so that with an exact model the error obeys (d/dt + λ)^n e = 0. With
``integral=True`` the bracket also holds −c_I·∫e and the gains place n + 1
poles at −λ, (d/dt + λ)^(n+1) ∫e = 0 (for n = 2: k_i = λ³, k_p = 3λ²,
k_d = 3λ), which removes a steady offset a wrong model leaves. The law reads
x … x^(n-1) only, never the highest derivative.

Over m channels (``order`` a tuple, f̂ the m drifts, Ĝ the m×m input
matrix) the law is u = Ĝ⁻¹·(−f̂ + v), v_i channel i's bracket: for a robot
arm, Ĝ = M̂(q)⁻¹ and this is the textbook computed-torque law.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from math import comb
from typing import Any, Literal

import numba
import numpy as np

from mfsmc._jit import fingerprint, jit_copy
from mfsmc._validation import check_limits, check_order, check_orders, check_positive, is_channels, per_channel
from mfsmc.controllers import law
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.channels import MultiChannelLaw, _pairs
from mfsmc.controllers.registry import LawKind, Layout, register
from mfsmc.tables import Pair, Positive, Table

Model = Callable[[float, np.ndarray], float]
MEMORY = Layout(("u_prev", "f_hat", "g_hat", "u_cmd", "integral"))
M_INTEGRAL = MEMORY.index("integral")
P_ORDER, P_ULO, P_UHI, P_KI, P_COEF = 0, 1, 2, 3, 4  # then the n gains c_0 … c_{n-1}


@functools.lru_cache(maxsize=64)
def make_computed_torque_step(fhat: Model, ghat: Model) -> Callable[..., float]:
    """Compile the computed-torque step for a model f̂, ĝ (memoised per pair)."""
    fhat_c, ghat_c = jit_copy(fhat), jit_copy(ghat)
    limits = law.apply_limits

    @numba.njit(error_model="numpy")
    def computed_torque_step(p, memory, meas, ref, t, dt):  # type: ignore[no-untyped-def]
        n = int(p[P_ORDER])
        x = meas[:n]
        f, g = fhat_c(t, x), ghat_c(t, x)
        e0 = meas[0] - ref[0]
        v = ref[n] - p[P_KI] * memory[M_INTEGRAL]
        for j in range(n):
            v -= p[P_COEF + j] * (meas[j] - ref[j])
        u_cmd = (v - f) / g
        u = limits(u_cmd, p[P_ULO], p[P_UHI])
        memory[1] = f
        memory[2] = g
        memory[3] = u_cmd
        memory[M_INTEGRAL] += dt * e0  # ∫e up to t_k, read at the next sample
        memory[0] = u
        return u

    return computed_torque_step


class ComputedTorqueTable(Table):
    """``[controller]`` with ``law = "computed_torque"``: the model ``fhat``, ``ghat`` as ``module:name``."""

    law: Literal["computed_torque"]
    fhat: str
    ghat: str
    lam: Positive
    integral: bool = False
    u_limits: Pair | None = None


@register
class ComputedTorque(SampledLaw):
    """Computed torque on a model f̂, ĝ: exact linearisation, error poles all at −λ.

    Parameters
    ----------
    order : int
        Plant order n ≥ 1.
    fhat, ghat : callable
        ``fhat(t, x)`` and ``ghat(t, x)`` (ĝ ≠ 0), the model x^(n) = f̂ + ĝ·u,
        with ``x = (x, …, x^(n-1))``.
    lam : float
        λ > 0: the error obeys (d/dt + λ)^n e = 0 when the model is exact.
    integral : bool, optional
        Add integral action: n + 1 poles at −λ (default False).
    u_limits : (float, float), optional
        Actuator limits.

    Examples
    --------
    >>> ct = ComputedTorque(2, lambda t, x: -x[0], lambda t, x: 0.5, lam=10.0)
    >>> ct.step((0.1, 0.0, 0.0), (0.0, 0.0, 0.0))   # (0 − 100·0.1 − 20·0 + 0.1)/0.5
    -19.8
    """

    kind = LawKind(
        name="computed_torque",
        memory=MEMORY,
        carried=("integral",),
        terms=("f_hat", "g_hat"),
        table=ComputedTorqueTable,
        build=lambda t, order, resolve: ComputedTorque(order, resolve(t.fhat, "controller.fhat"),
                                                       resolve(t.ghat, "controller.ghat"), t.lam,
                                                       None if t.u_limits is None else tuple(t.u_limits), t.integral),
        description="computed torque (feedback linearisation) on a model f̂, ĝ: the model-based ideal",
    )  # fmt: skip

    def __new__(cls, order: Any = 1, *args: Any, **kwargs: Any) -> Any:
        """A tuple ``order`` (one order per channel) makes the many-channel law."""
        if cls is ComputedTorque and is_channels(order):
            return MultiChannelComputedTorque(order, *args, **kwargs)
        return super().__new__(cls)

    def __init__(self, order: int, fhat: Model, ghat: Model, lam: float,
                 u_limits: tuple[float, float] | None = None, integral: bool = False) -> None:  # fmt: skip
        self.order = check_order(order)
        for name, fn in (("fhat", fhat), ("ghat", ghat)):
            if not callable(fn):
                raise TypeError(f"{name} must be a function (t, x) -> float, got {fn!r}")
        self.fhat, self.ghat = fhat, ghat
        self.lam = check_positive("lam", lam)
        self.u_limits = None if u_limits is None else check_limits("u_limits", u_limits)
        self.integral = bool(integral)
        self._compiled = make_computed_torque_step(fhat, ghat)
        super().__init__()

    def _parameters(self) -> np.ndarray:
        lo, hi = (-np.inf, np.inf) if self.u_limits is None else self.u_limits
        return np.array([self.order, lo, hi, *error_gains(self.order, self.lam, self.integral)], dtype=np.float64)

    def _needs_dt(self) -> str:
        return "computed torque's integral" if self.integral else ""

    @property
    def compiled_step(self) -> Callable[..., float]:
        return self._compiled

    def kernel_key(self) -> tuple[object, ...]:
        return ("computed_torque", make_computed_torque_step, fingerprint(self.fhat, self.ghat))

    def __repr__(self) -> str:
        name = getattr(self.fhat, "__name__", self.fhat), getattr(self.ghat, "__name__", self.ghat)
        return (f"ComputedTorque(order={self.order}, fhat={name[0]}, ghat={name[1]}, lam={self.lam}, "
                f"u_limits={self.u_limits}, integral={self.integral})")


def error_gains(n: int, lam: float, integral: bool) -> list[float]:
    """(c_I, c_0, …, c_{n−1}): the error dynamics' poles all at −λ, n of them, or n + 1 with the integral.

    Examples
    --------
    >>> error_gains(2, 10.0, False), error_gains(2, 10.0, True)   # (s + 10)²; (s + 10)³ = s³ + 30s² + 300s + 1000
    ([0.0, 100.0, 20.0], [1000.0, 300.0, 30.0])
    """
    if not integral:  # (d/dt + λ)^n = Σ C(n, j) λ^(n−j) d^j/dt^j
        return [0.0, *(float(comb(n, j) * lam ** (n - j)) for j in range(n))]
    return [float(comb(n + 1, j) * lam ** (n + 1 - j)) for j in range(n + 1)]


@functools.lru_cache(maxsize=64)
def make_channels_step(fhat: Callable[..., Any], ghat: Callable[..., Any], orders: tuple[int, ...]) -> Callable[..., None]:
    """Compile the many-channel computed-torque step for f̂(t, X) (m values) and Ĝ(t, X) (m×m), memoised."""
    fhat_c, ghat_c = jit_copy(fhat), jit_copy(ghat)
    m, size, nx = len(orders), MEMORY.size, sum(orders)
    width = max(orders) + 1
    offsets = tuple(int(v) for v in np.cumsum((0, *(n + 1 for n in orders[:-1]))))
    limits = law.apply_limits

    @numba.njit(error_model="numpy")
    def computed_torque_channels_step(p, memory, meas, ref, t, dt, u):  # type: ignore[no-untyped-def]
        x = np.empty(nx)
        i = 0
        for c in range(m):
            for j in range(orders[c]):
                x[i] = meas[offsets[c] + j]
                i += 1
        f, g = fhat_c(t, x), ghat_c(t, x)
        v = np.empty(m)
        gm = np.empty((m, m))
        for c in range(m):
            o, n, at = offsets[c], orders[c], c * (3 + width)
            v[c] = ref[o + n] - p[at + 2] * memory[c * size + M_INTEGRAL] - f[c]
            for j in range(n):
                v[c] -= p[at + 3 + j] * (meas[o + j] - ref[o + j])
            for k in range(m):
                gm[c, k] = g[c][k]
        cmd = np.linalg.solve(gm, v)
        for c in range(m):
            at, o = c * (3 + width), offsets[c]
            u[c] = limits(cmd[c], p[at], p[at + 1])
            memory[c * size + 1] = f[c]
            memory[c * size + 2] = gm[c, c]
            memory[c * size + 3] = cmd[c]
            memory[c * size + M_INTEGRAL] += dt * (meas[o] - ref[o])
            memory[c * size] = u[c]

    return computed_torque_channels_step



class MultiChannelComputedTorque(MultiChannelLaw):
    """Computed torque over m channels; made by ``ComputedTorque(order=(n_1, …, n_m), fhat, ghat, lam, …)``.

    ``fhat(t, X)`` returns the m drifts f̂_i and ``ghat(t, X)`` the m rows of
    Ĝ (tuples or arrays), with X = (x_1, …, x_1^(n_1−1), x_2, …) as the
    plant's state; ``lam`` and ``u_limits`` are one value (pair) for all
    channels or one per channel.

    Examples
    --------
    >>> def fhat(t, X):
    ...     return (-X[0], 0.0)
    >>> def ghat(t, X):
    ...     return ((2.0, 0.0), (0.0, 0.5))
    >>> ct = ComputedTorque((2, 1), fhat, ghat, lam=10.0)
    >>> ct.step((0.1, 0.0, 0.0, 0.0, 0.0), (0.0,) * 5).tolist()   # ((0.1 − 10) / 2, 0 / 0.5)
    [-4.95, 0.0]
    """

    kind = ComputedTorque.kind

    def __init__(self, order: Any, fhat: Callable[..., Any], ghat: Callable[..., Any], lam: Any,
                 u_limits: Any = None, integral: bool = False) -> None:  # fmt: skip
        self.order = check_orders(order)
        m = len(self.order)
        for name, fn in (("fhat", fhat), ("ghat", ghat)):
            if not callable(fn):
                raise TypeError(f"{name} must be a function (t, X) -> {'m values' if name == 'fhat' else 'm rows'}, got {fn!r}")
        self.fhat, self.ghat = fhat, ghat
        self.lam = tuple(check_positive(f"lam[{i}]", v) for i, v in enumerate(per_channel("lam", lam, m)))
        pairs = _pairs("u_limits", u_limits, m)
        self.u_limits = tuple(None if q is None else check_limits(f"u_limits[{i}]", q) for i, q in enumerate(pairs))  # type: ignore[assignment]
        self.integral = bool(integral)
        self._compiled = make_channels_step(fhat, ghat, self.order)
        super().__init__()

    def _parameters(self) -> np.ndarray:
        width = max(self.order) + 1
        blocks = []
        for n, lam, lim in zip(self.order, self.lam, self.u_limits, strict=True):
            lo, hi = (-np.inf, np.inf) if lim is None else lim
            gains = error_gains(n, lam, self.integral)
            blocks.append(np.pad(np.array([lo, hi, *gains]), (0, 3 + width - 2 - len(gains))))
        return np.concatenate(blocks)

    @property
    def compiled_step(self) -> Callable[..., None]:
        return self._compiled

    def kernel_key(self) -> tuple[object, ...]:
        return ("computed_torque_channels", make_channels_step, fingerprint(self.fhat, self.ghat), self.order)

    def _needs_dt(self) -> str:
        return "computed torque's integral" if self.integral else ""

    def __repr__(self) -> str:
        name = getattr(self.fhat, "__name__", self.fhat), getattr(self.ghat, "__name__", self.ghat)
        return (f"ComputedTorque(order={self.order}, fhat={name[0]}, ghat={name[1]}, lam={self.lam}, "
                f"u_limits={self.u_limits}, integral={self.integral})")
