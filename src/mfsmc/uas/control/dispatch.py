"""One compiled entry to every controller's step, chosen by the controller's ``kind``.

The flight loop calls this rather than taking the step as an argument: Numba caches a loop compiled
for a function argument only while every function it was ever compiled for is alive in the process,
which worker processes cannot promise.
"""

from __future__ import annotations

import numba
import numpy as np

from mfsmc.uas.control import cascade, indi, px4, se3
from mfsmc.uas.control.spec import KINDS

__all__ = ["KINDS", "controller_step"]


@numba.njit(cache=True, error_model="numpy")
def controller_step(kind: int, p: np.ndarray, mem: np.ndarray, k: int, meas: np.ndarray, ref: np.ndarray,
                    telemetry: np.ndarray, command: np.ndarray) -> None:  # fmt: skip
    """The step of the controller of this ``kind`` (``KINDS``)."""
    if kind == 0:
        cascade.step(p, mem, k, meas, ref, telemetry, command)
    elif kind == 1:
        se3.step(p, mem, k, meas, ref, telemetry, command)
    elif kind == 2:
        px4.step(p, mem, k, meas, ref, telemetry, command)
    else:
        indi.step(p, mem, k, meas, ref, telemetry, command)
