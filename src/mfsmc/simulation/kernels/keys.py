"""What names a compiled loop, and what a loop is.

A loop's key is a fingerprint of everything compiled into it: the numerics'
sources, mfsmc's and Numba's versions, the law's kernel key and sizes, the
pieces, the plant's order and functions and whether they run checked. Equal
keys mean equal machine code, so the key names the loop's copy on disk.
Owns :class:`Kernel`, :class:`Pieces` and the key functions; called by every
module of the package and by tests that check what a loop is keyed on.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba

from mfsmc._jit import (
    fingerprint,
    python_function,
)
from mfsmc._version import __version__
from mfsmc.actuators.steps import ideal_actuate
from mfsmc.controllers.base import SampledLaw
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.plants.plant import Plant
from mfsmc.sensors.steps import ideal_sense, no_estimate
from mfsmc.simulation.kernels.checks import checked_functions

LoopFunction = Callable[..., int]


@dataclass(frozen=True)
class Kernel:
    """A closed-loop function for one plant and law.

    Attributes
    ----------
    run : callable
        ``run(*args)`` with the arguments of ``closed_loop`` in ``_loop.py``
        → number of samples recorded.
    compiled : bool
        True for machine code, False for the pure-Python twin.
    key : str
        The fingerprint naming the kernel.
    reason : str or None
        Why the kernel is pure Python, when it had to be.
    specialised : bool
        False for the first-tier loop, which calls the drift by its address.
    """

    run: LoopFunction
    compiled: bool
    key: str
    reason: str | None = None
    specialised: bool = True


@functools.cache
def _numerics_source_hash() -> str:
    """A hash of the sources compiled into a loop: Numba does not notice when an inlined callee changes."""
    root = Path(__file__).resolve().parents[2]
    folders = ("controllers", "simulation", "sensors", "actuators")  # everything a loop copy inlines
    files = [root / "_jit.py", root / "_internals.py",
             *(p for folder in folders for p in sorted((root / folder).rglob("*.py")))]  # fmt: skip
    return fingerprint(*(p.read_bytes() for p in files))


@dataclass(frozen=True)
class Pieces:
    """The sensor, estimator and actuator steps a loop binds (the ideal ones cost nothing)."""

    sense: Callable[..., float] = ideal_sense
    estimate: Callable[..., float] = no_estimate
    actuate: Callable[..., tuple[float, float]] = ideal_actuate


IDEAL = Pieces()


def kernel_key(plant: Plant, controller: SampledLaw, pieces: Pieces = IDEAL) -> str:
    """The fingerprint of the loop specialised to this plant's drift, law and sensor/estimator/actuator steps."""
    return _loop_key(controller, pieces, plant.order, plant.takes_params, python_function(plant.drift),
                     checked_functions(plant)[0])  # fmt: skip


def first_tier_key(plant: Plant, controller: SampledLaw, pieces: Pieces = IDEAL) -> str:
    """The fingerprint of the loop that calls a drift of this order by its address: one for every drift."""
    return _loop_key(controller, pieces, plant.order, "drift by address")


def _loop_key(controller: SampledLaw, pieces: Pieces, *drift: object) -> str:
    return fingerprint(
        _numerics_source_hash(),
        __version__,
        numba.__version__,
        *drift,
        controller.kernel_key(),
        controller.kind.memory.size,
        controller.parameters.shape[0],
        controller.kind.term_slots,
        controller.kind.sliding,
        (pieces.sense.__name__, pieces.estimate.__name__, pieces.actuate.__name__),
    )


def channels_key(plant: MultiChannelPlant, controller: Any, pieces: Pieces = IDEAL) -> str:
    """The fingerprint of the many-channel loop specialised to this plant, law and pieces."""
    gain = "constant" if plant.gain_function is None else python_function(plant.gain_function)
    return _channels_loop_key(controller, pieces, plant.order, plant.takes_params, python_function(plant.drift),
                              plant.gain_takes_params, gain, checked_functions(plant))  # fmt: skip


def _channels_loop_key(controller: Any, pieces: Pieces, *plant: object) -> str:
    return fingerprint(_numerics_source_hash(), __version__, numba.__version__, "channels", *plant,
                       controller.kernel_key(), controller.kind.memory.size, controller.kind.sliding,
                       (pieces.sense.__name__, pieces.estimate.__name__, pieces.actuate.__name__))  # fmt: skip
