"""A constant input: the plant's open-loop response, for checks and identification."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mfsmc._validation import check_order, check_real
from mfsmc.controllers import law
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.switching import Sign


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

    lam = 1.0
    eta = 1.0
    u_limits = None

    def __init__(self, order: int, u: float) -> None:
        self.order = check_order(order)
        self.value = check_real("u", u)
        self.switching = Sign()
        super().__init__()

    def _parameters(self) -> np.ndarray:
        return np.array([self.value])

    @property
    def compiled_step(self) -> Callable[..., float]:
        return law.constant_step

    def kernel_key(self) -> tuple[object, ...]:
        return ("constant", law.constant_step)

    def quasi_sliding_gain(self, w: np.ndarray) -> float:
        return 0.0

    def __repr__(self) -> str:
        return f"ConstantInput(order={self.order}, u={self.value})"
