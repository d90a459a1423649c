"""A constant input: the plant's open-loop response, for checks and identification."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from typing import Literal

from mfsmc._validation import check_order, check_real
from mfsmc.controllers import law
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.registry import LawKind, c_source, register
from mfsmc.tables import Table


class ConstantTable(Table):
    """``[controller]`` with ``law = "constant"``: hold ``u``."""

    law: Literal["constant"]
    u: float


@register
class ConstantInput(SampledLaw):
    """Hold u at a constant value: the plant's response to a fixed input.

    Parameters
    ----------
    order : int
        Plant order n ≥ 1.
    u : float
        The input.

    Examples
    --------
    >>> ConstantInput(2, u=1.5).step((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    1.5
    """

    kind = LawKind(
        name="constant",
        memory=law.CONSTANT_MEMORY,
        carried=(),
        terms=(),
        table=ConstantTable,
        build=lambda t, order, resolve: ConstantInput(order, t.u),
        description="a constant input: the plant's open-loop response",
        parameters=law.CONSTANT_PARAMETERS,
        c_source=c_source("constant.c"),
    )

    def __init__(self, order: int, u: float) -> None:
        self.order = check_order(order)
        self.value = check_real("u", u)
        super().__init__()

    def _parameters(self) -> np.ndarray:
        return np.array([self.value])

    @property
    def compiled_step(self) -> Callable[..., float]:
        return law.constant_step

    def kernel_key(self) -> tuple[object, ...]:
        return ("constant", law.constant_step)

    def __repr__(self) -> str:
        return f"ConstantInput(order={self.order}, u={self.value})"
