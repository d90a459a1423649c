"""Time-delay control (Youcef-Toumi & Ito 1990): the model-free law without its switching term.

    u_k = u_{k-1} − (1/b̄)·[ṡ + k_s·s]

The same compiled law as :class:`~mfsmc.ModelFreeSMC` (one implementation),
with w = 0: the time-delay estimate and a linear feedback on s, no robustness
term. Its stability rests on the estimate alone (0 < b/b̄ < 2).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from mfsmc._validation import check_limits, check_nonnegative, check_order, check_positive
from mfsmc.controllers import law
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.registry import LawKind, c_source, register
from mfsmc.tables import Pair, Positive, Table


class TDCTable(Table):
    """``[controller]`` with ``law = "tdc"``."""

    law: Literal["tdc"]
    lam: Positive
    reaching_gain: Annotated[float, Field(ge=0)] = 0.0
    input_gain: Positive = 1.0
    u_limits: Pair | None = None


@register
class TDC(SampledLaw):
    """Time-delay control: the model-free law's estimate and surface, with no switching term.

    Parameters
    ----------
    order : int
        Plant order n ≥ 1.
    lam : float
        Slope λ > 0 of the surface s = (d/dt + λ)^(n-1) x̃.
    reaching_gain : float, optional
        k_s ≥ 0, the gain on s (with k_s = 0 and n = 1 the law only holds ṡ at 0).
    input_gain : float, optional
        b̄ > 0, the estimate of b; stable for 0 < b/b̄ < 2.
    u_limits : (float, float), optional
        Actuator limits; the u_{k-1} fed back is the input applied.

    Notes
    -----
    .. math:: u_k = u_{k-1} - \\frac{1}{\\bar b}\\,[\\dot s + k_s s]

    which is :class:`~mfsmc.ModelFreeSMC`'s law with w(s) = 0.

    Examples
    --------
    >>> ctrl = TDC(order=2, lam=20.0, reaching_gain=5.0)
    >>> ctrl.step(meas=(0.01, 0.0, 0.2), ref=(0.0, 0.0, 0.0))   # s = λ·x̃ = 0.2, ṡ = ẍ + λ·ẋ = 0.2
    -1.2
    """

    kind = LawKind(
        name="tdc",
        memory=law.SMC_MEMORY,
        carried=law.SMC_CARRIED,
        terms=("s", "sdot"),
        table=TDCTable,
        build=lambda t, order, resolve: TDC(order, t.lam, t.reaching_gain, t.input_gain,
                                            None if t.u_limits is None else (t.u_limits[0], t.u_limits[1])),
        batch_step=law.model_free_batch_step,
        loop_step=law.model_free_loop_step,
        description="time-delay control: the model-free law without its switching term",
        parameters=law.SMC_PARAMETERS,
        c_source=c_source("model_free.c"),  # the model-free law's step, with w = 0
    )  # fmt: skip

    def __init__(self, order: int, lam: float, reaching_gain: float = 0.0, input_gain: float = 1.0,
                 u_limits: tuple[float, float] | None = None) -> None:  # fmt: skip
        self.order = check_order(order)
        self.lam = check_positive("lam", lam)
        self.reaching_gain = check_nonnegative("reaching_gain", reaching_gain)
        self.input_gain = check_positive("input_gain", input_gain)
        self.u_limits = None if u_limits is None else check_limits("u_limits", u_limits)
        super().__init__()

    def _parameters(self) -> np.ndarray:
        return law.SlidingParameters(self.order, self.lam, self.input_gain, law.NO_SWITCHING,
                                     reaching_gain=self.reaching_gain, u_limits=self.u_limits).packed()  # fmt: skip

    @property
    def variant(self) -> int:
        return law.NO_SWITCHING

    @property
    def compiled_step(self) -> Callable[..., float]:
        return law.model_free_step

    def kernel_key(self) -> tuple[object, ...]:
        return ("tdc", law.model_free_step)

    def __repr__(self) -> str:
        return (f"TDC(order={self.order}, lam={self.lam}, reaching_gain={self.reaching_gain}, "
                f"input_gain={self.input_gain}, u_limits={self.u_limits})")  # fmt: skip
