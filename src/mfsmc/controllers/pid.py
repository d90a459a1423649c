"""A PID on the tracking error, the law most users would otherwise pick.

With e = x_d − x (the setpoint minus the measurement, as PID libraries have it):

    P_k = k_p·e_k
    I_k = clamp(I_{k−1} + k_i·e_k·Ts, limits)            (the integral clamped: anti-windup)
    D_k = −k_d·(x_k − x_{k−1})/Ts      derivative="difference" (on the measurement; 0 at the first sample)
        = k_d·(ẋ_d − ẋ)                derivative="measured"   (the measured rate)
    F_k = k_ff·x_d^(n)_k                   (feed-forward of the reference's highest derivative)
    u_k = clamp(P_k + I_k + D_k + F_k, limits)

optionally with D through a first-order low-pass of cutoff ``derivative_filter``
Hz. With ``derivative="difference"`` and no filter this is simple-pid 2.x's
PID (proportional on error, derivative on measurement) fed x as its input and
x_d as its setpoint, sample by sample. With ``feedforward = 1/b̄`` it is the
two-degree-of-freedom PID a practitioner fields against a tracking task: the
feed-forward supplies the input the nominal plant x^(n) ≈ b̄·u needs to follow
x_d, and the PID corrects the rest.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated, Literal

import numba
import numpy as np
from pydantic import Field

from mfsmc._validation import check_limits, check_nonnegative, check_positive
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.registry import LawKind, Layout, c_source, register
from mfsmc.tables import Pair, Positive, Table

MEMORY = Layout(("u_prev", "integral", "x_last", "started", "d_filtered", "p", "i", "d"))
PARAMETERS = Layout(("kp", "ki", "kd", "measured", "cutoff", "u_lo", "u_hi", "feedforward", "order"))
P_KP, P_KI, P_KD, P_MEASURED, P_CUTOFF, P_ULO, P_UHI, P_FF, P_ORDER = range(PARAMETERS.size)


@numba.njit(cache=True, error_model="numpy")
def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (min(v, hi))


@numba.njit(cache=True, error_model="numpy")
def pid_step(p: np.ndarray, memory: np.ndarray, meas: np.ndarray, ref: np.ndarray, t: float, dt: float) -> float:
    """One sample of the PID (memory layout: ``pid.MEMORY``)."""
    lo, hi = p[P_ULO], p[P_UHI]
    e = ref[0] - meas[0]
    prop = p[P_KP] * e
    integral = _clamp(memory[1] + p[P_KI] * e * dt, lo, hi)  # the integral clamped to the limits: anti-windup
    if p[P_MEASURED] > 0.0:
        d = p[P_KD] * (ref[1] - meas[1])
    else:
        d_input = meas[0] - memory[2] if memory[3] > 0.0 else 0.0
        d = -p[P_KD] * d_input / dt if dt > 0.0 else 0.0
    cutoff = p[P_CUTOFF]
    if cutoff > 0.0 and dt > 0.0:  # first-order low-pass on D; its first value passes as it is
        a = dt / (dt + 1.0 / (2.0 * math.pi * cutoff))
        d = memory[4] + a * (d - memory[4]) if memory[3] > 0.0 else d
    u = _clamp(prop + integral + d + p[P_FF] * ref[int(p[P_ORDER])], lo, hi)
    memory[1] = integral
    memory[2] = meas[0]
    memory[3] = 1.0
    memory[4] = d
    memory[5] = prop
    memory[6] = integral
    memory[7] = d
    memory[0] = u
    return u


class PIDTable(Table):
    """``[controller]`` with ``law = "pid"``."""

    law: Literal["pid"]
    kp: float
    ki: float = 0.0
    kd: float = 0.0
    output_limits: Pair | None = None
    derivative: Literal["measured", "difference"] = "measured"
    derivative_filter: Positive | None = None
    feedforward: Annotated[float, Field(ge=0)] = 0.0


@register
class PID(SampledLaw):
    """PID on the tracking error, with the integral clamped to the output limits (anti-windup).

    Parameters
    ----------
    kp, ki, kd : float
        Gains ≥ 0 on e = x_d − x, its integral and its rate.
    output_limits : (float, float), optional
        Limits of u and of the integral term.
    derivative : {"measured", "difference"}
        D from the measured rate, k_d·(ẋ_d − ẋ), or from the difference of the
        measurement, −k_d·Δx/Ts (derivative on measurement, simple-pid's).
    derivative_filter : float, optional
        Cutoff (Hz) of a first-order low-pass on D.
    feedforward : float, optional
        k_ff ≥ 0 on the reference's highest derivative x_d^(n) (default 0: none);
        1/b̄ for an input-gain guess b̄ of x^(n) ≈ b̄·u.
    order : int, optional
        The plant order n the loop gives the law (default 2); the law reads x
        (and ẋ), and x_d^(n) for the feed-forward.

    Examples
    --------
    >>> pid = PID(kp=2.0, ki=1.0, kd=0.5, derivative="difference")
    >>> round(pid.step((0.1, 0.0, 0.0), (0.0, 0.0, 0.0), dt=0.1), 12)   # P = −0.2, I = −0.01, D = 0 at the start
    -0.21
    >>> round(pid.step((0.2, 0.0, 0.0), (0.0, 0.0, 0.0), dt=0.1), 12)   # P = −0.4, I = −0.03, D = −0.5·0.1/0.1
    -0.93
    """

    kind = LawKind(
        name="pid",
        memory=MEMORY,
        carried=("integral", "x_last", "started", "d_filtered"),
        terms=("p", "i", "d"),
        table=PIDTable,
        build=lambda t, order, resolve: PID(t.kp, t.ki, t.kd, None if t.output_limits is None else tuple(t.output_limits),
                                            t.derivative, t.derivative_filter, t.feedforward, order=order),
        description="a PID on the tracking error, the integral clamped to the output limits",
        parameters=PARAMETERS,
        c_source=c_source("pid.c"),
    )  # fmt: skip

    def __init__(self, kp: float, ki: float = 0.0, kd: float = 0.0, output_limits: tuple[float, float] | None = None,
                 derivative: str = "measured", derivative_filter: float | None = None, feedforward: float = 0.0,
                 order: int = 2) -> None:  # fmt: skip
        self.order = int(order)
        if self.order < 1:
            raise ValueError(f"order must be an integer >= 1, got {order!r}")
        self.kp, self.ki, self.kd = (check_nonnegative(n, v) for n, v in (("kp", kp), ("ki", ki), ("kd", kd)))
        self.output_limits = None if output_limits is None else check_limits("output_limits", output_limits)
        self.u_limits = self.output_limits
        if derivative not in ("measured", "difference"):
            raise ValueError(f"derivative must be 'measured' or 'difference', got {derivative!r}")
        self.derivative = derivative
        self.derivative_filter = None if derivative_filter is None else check_positive("derivative_filter",
                                                                                      derivative_filter)
        self.feedforward = check_nonnegative("feedforward", feedforward)
        super().__init__()

    def _parameters(self) -> np.ndarray:
        lo, hi = (-np.inf, np.inf) if self.output_limits is None else self.output_limits
        return np.array([self.kp, self.ki, self.kd, float(self.derivative == "measured"),
                         self.derivative_filter or 0.0, lo, hi, self.feedforward, float(self.order)])  # fmt: skip

    def _needs_dt(self) -> str:
        needs = self.ki or self.derivative == "difference" or self.derivative_filter
        return "the PID's integral, difference or filter" if needs else ""

    @property
    def compiled_step(self) -> Callable[..., float]:
        return pid_step

    def kernel_key(self) -> tuple[object, ...]:
        return ("pid", pid_step)

    def __repr__(self) -> str:
        return (f"PID(kp={self.kp}, ki={self.ki}, kd={self.kd}, output_limits={self.output_limits}, "
                f"derivative={self.derivative!r}, derivative_filter={self.derivative_filter}, feedforward={self.feedforward}, "
                f"order={self.order})")  # fmt: skip
