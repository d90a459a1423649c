"""Computed torque (feedback linearisation): the model-based ideal a model-free law is measured against.

With a model x^(n) = f̂(t, x) + ĝ(t, x)·u and e_j = x^(j) − x_d^(j),

    u = (1/ĝ)·[−f̂ + x_d^(n) − Σ_{j<n} c_j·e_j],     c_j = C(n, j)·λ^(n−j)

so that with an exact model the error obeys (d/dt + λ)^n e = 0. The law reads
x … x^(n-1) only, never the highest derivative.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from math import comb
from typing import Literal

import numba
import numpy as np

from mfsmc._jit import fingerprint, jit_copy
from mfsmc._validation import check_limits, check_order, check_positive
from mfsmc.controllers import law
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.registry import LawKind, Layout, register
from mfsmc.tables import Pair, Positive, Table

Model = Callable[[float, np.ndarray], float]
MEMORY = Layout(("u_prev", "f_hat", "g_hat", "u_cmd"))
P_ORDER, P_ULO, P_UHI, P_COEF = 0, 1, 2, 3  # then the n gains c_0 … c_{n-1}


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
        v = ref[n]
        for j in range(n):
            v -= p[P_COEF + j] * (meas[j] - ref[j])
        u_cmd = (v - f) / g
        u = limits(u_cmd, p[P_ULO], p[P_UHI])
        memory[1] = f
        memory[2] = g
        memory[3] = u_cmd
        memory[0] = u
        return u

    return computed_torque_step


class ComputedTorqueTable(Table):
    """``[controller]`` with ``law = "computed_torque"``: the model ``fhat``, ``ghat`` as ``module:name``."""

    law: Literal["computed_torque"]
    fhat: str
    ghat: str
    lam: Positive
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
        carried=(),
        terms=("f_hat", "g_hat"),
        table=ComputedTorqueTable,
        build=lambda t, order, resolve: ComputedTorque(order, resolve(t.fhat, "controller.fhat"),
                                                       resolve(t.ghat, "controller.ghat"), t.lam,
                                                       None if t.u_limits is None else tuple(t.u_limits)),
        description="computed torque (feedback linearisation) on a model f̂, ĝ: the model-based ideal",
    )  # fmt: skip

    def __init__(self, order: int, fhat: Model, ghat: Model, lam: float,
                 u_limits: tuple[float, float] | None = None) -> None:  # fmt: skip
        self.order = check_order(order)
        for name, fn in (("fhat", fhat), ("ghat", ghat)):
            if not callable(fn):
                raise TypeError(f"{name} must be a function (t, x) -> float, got {fn!r}")
        self.fhat, self.ghat = fhat, ghat
        self.lam = check_positive("lam", lam)
        self.u_limits = None if u_limits is None else check_limits("u_limits", u_limits)
        self._compiled = make_computed_torque_step(fhat, ghat)
        super().__init__()

    def _parameters(self) -> np.ndarray:
        n, lam = self.order, self.lam
        lo, hi = (-np.inf, np.inf) if self.u_limits is None else self.u_limits
        gains = [comb(n, j) * lam ** (n - j) for j in range(n)]  # (d/dt + λ)^n = Σ C(n, j) λ^(n−j) d^j/dt^j
        return np.array([n, lo, hi, *gains], dtype=np.float64)

    @property
    def compiled_step(self) -> Callable[..., float]:
        return self._compiled

    def kernel_key(self) -> tuple[object, ...]:
        return ("computed_torque", make_computed_torque_step, fingerprint(self.fhat, self.ghat))

    def __repr__(self) -> str:
        name = getattr(self.fhat, "__name__", self.fhat), getattr(self.ghat, "__name__", self.ghat)
        return f"ComputedTorque(order={self.order}, fhat={name[0]}, ghat={name[1]}, lam={self.lam}, u_limits={self.u_limits})"
