"""The intelligent PID of Fliess & Join (2013) on the ultra-local model y^(n) = F + α·u, n ∈ {1, 2}.

    F̂_k = y^(n)_meas − α·u_{k−1}
    u_k = (−F̂_k + y_d^(n) − k_p·e_k − k_i·I_k − k_d·ė_k) / α,     I_{k+1} = I_k + Ts·e_k

with e = y − y_d (no k_d term for n = 1). The estimate F̂ is the model-free
law's time-delay estimate; with k_i = 0, k_p = λ·k_s, k_d = λ + k_s and α = b̄
the law is time-delay control (:class:`~mfsmc.TDC`) for n = 2.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numba
import numpy as np

from mfsmc._validation import check_limits, check_nonnegative, check_order, check_real
from mfsmc.controllers import law
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.registry import LawKind, Layout, c_source, register
from mfsmc.tables import Pair, Positive, Table

MEMORY = Layout(("u_prev", "integral", "F_hat", "u_cmd"))
PARAMETERS = Layout(("order", "alpha", "kp", "ki", "kd", "u_lo", "u_hi"))
P_ORDER, P_ALPHA, P_KP, P_KI, P_KD, P_ULO, P_UHI = range(PARAMETERS.size)


@numba.njit(cache=True, error_model="numpy")
def ipid_step(p: np.ndarray, memory: np.ndarray, meas: np.ndarray, ref: np.ndarray, t: float, dt: float) -> float:
    """One sample of the intelligent PID; memory: u_{k-1}, the integral I_k, F̂_k, the command."""
    n = int(p[P_ORDER])
    alpha = p[P_ALPHA]
    f_hat = meas[n] - alpha * memory[0]  # F̂_k = y^(n)_meas − α·u_{k−1}
    e = meas[0] - ref[0]
    feedback = p[P_KP] * e + p[P_KI] * memory[1]
    if n == 2:
        feedback += p[P_KD] * (meas[1] - ref[1])
    u_cmd = (-f_hat + ref[n] - feedback) / alpha
    u = law.apply_limits(u_cmd, p[P_ULO], p[P_UHI])
    memory[1] += dt * e  # I_{k+1} = I_k + Ts·e_k, after the sample
    memory[2] = f_hat
    memory[3] = u_cmd
    memory[0] = u
    return u


class IPIDTable(Table):
    """``[controller]`` with ``law = "ipid"``."""

    law: Literal["ipid"]
    alpha: Positive
    kp: float
    ki: float = 0.0
    kd: float = 0.0
    u_limits: Pair | None = None


@register
class IntelligentPID(SampledLaw):
    """Fliess & Join's intelligent PID on the ultra-local model y^(n) = F + α·u (n = 1 or 2).

    Parameters
    ----------
    order : {1, 2}
        n, the order of the ultra-local model.
    alpha : float
        α ≠ 0, the input's gain in the ultra-local model (the model-free law's b̄).
    kp, ki, kd : float
        The gains on e = y − y_d, its integral and ė (kd unused for n = 1).
    u_limits : (float, float), optional
        Actuator limits; the u_{k-1} fed back is the input applied.

    Examples
    --------
    >>> ctrl = IntelligentPID(order=1, alpha=2.0, kp=10.0)
    >>> ctrl.step(meas=(0.1, 0.4), ref=(0.0, 0.0), dt=1e-3)   # F̂ = 0.4 − 2·0: u = (−0.4 − 10·0.1)/2
    -0.7
    """

    kind = LawKind(
        name="ipid",
        memory=MEMORY,
        carried=("u_prev", "integral"),
        terms=("integral", "F_hat"),
        table=IPIDTable,
        build=lambda t, order, resolve: IntelligentPID(order, t.alpha, t.kp, t.ki, t.kd,
                                                       None if t.u_limits is None else tuple(t.u_limits)),
        description="the intelligent PID of Fliess & Join on the ultra-local model y^(n) = F + α·u",
        parameters=PARAMETERS,
        c_source=c_source("ipid.c"),
    )  # fmt: skip

    def __init__(self, order: int, alpha: float, kp: float, ki: float = 0.0, kd: float = 0.0,
                 u_limits: tuple[float, float] | None = None) -> None:  # fmt: skip
        self.order = check_order(order)
        if self.order not in (1, 2):
            raise ValueError(f"order must be 1 or 2 for the intelligent PID's ultra-local model, got {self.order}")
        self.alpha = check_real("alpha", alpha)
        if self.alpha == 0.0:
            raise ValueError("alpha must be non-zero (the input's gain in y^(n) = F + α·u)")
        self.kp, self.ki, self.kd = (check_nonnegative(n, v) for n, v in (("kp", kp), ("ki", ki), ("kd", kd)))
        self.u_limits = None if u_limits is None else check_limits("u_limits", u_limits)
        super().__init__()

    def _parameters(self) -> np.ndarray:
        lo, hi = (-np.inf, np.inf) if self.u_limits is None else self.u_limits
        return np.array([self.order, self.alpha, self.kp, self.ki, self.kd, lo, hi], dtype=np.float64)

    def _needs_dt(self) -> str:
        return "the intelligent PID's integral" if self.ki else ""

    @property
    def compiled_step(self) -> Callable[..., float]:
        return ipid_step

    def kernel_key(self) -> tuple[object, ...]:
        return ("ipid", ipid_step)

    def __repr__(self) -> str:
        return (f"IntelligentPID(order={self.order}, alpha={self.alpha}, kp={self.kp}, ki={self.ki}, kd={self.kd}, "
                f"u_limits={self.u_limits})")  # fmt: skip


