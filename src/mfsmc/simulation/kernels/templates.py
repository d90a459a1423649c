"""The loop templates bound to a plant, law and pieces: the single, many-channel and batched loops,
and their pure-Python twins.

Owns what a copy compiles in (the law's sizes, how its terms are recorded and
its carried memory moved, the law's step as the loop inlines it) and the
binding of a copy's ``drift``, ``control``, ``sense``, ``estimate`` and
``actuate``. Called by :mod:`mfsmc.simulation.kernels` (the choice of loop)
and by :mod:`.first_tier` (the many-channel constants).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numba
import numpy as np

from mfsmc._internals import (
    PYTHON_TWINS,
    CPUDispatcher,
    stack_empty,
)
from mfsmc._jit import (
    fingerprint,
    inline_step,
    pure_python,
)
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.switching import BAND_CONDITION
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.plants.plant import Plant
from mfsmc.simulation.failure import function_name, watched
from mfsmc.simulation.kernels.cache import _BATCH_TEMPLATE, _CHANNELS_TEMPLATE, _TEMPLATE, _load_copy
from mfsmc.simulation.kernels.checks import _drift3, _gain4, _python_drift3
from mfsmc.simulation.kernels.keys import IDEAL, Kernel, Pieces, channels_key, kernel_key

STACK_PARAMETERS = 64  # a law's parameter arrays up to this size are copied onto the single loop's stack


def law_constants(controller: SampledLaw) -> dict[str, Any]:
    """What a loop copy compiles in of the law: its memory and parameter sizes, how to record its terms, whether it slides."""
    kind, size = controller.kind, controller.parameters.shape[0]
    return {"MEMORY": kind.memory.size, "PARAMETERS": size if size <= STACK_PARAMETERS else 0,
            "record_terms": term_recorder(kind.term_slots), "SLIDING": kind.sliding}  # fmt: skip


@functools.cache
def term_recorder(slots: tuple[int, ...]) -> Callable[..., None]:
    """A compiled ``record(memory, TERMS, k)`` setting ``TERMS[k, j] = memory[slots[j]]``.

    Built as a chain of closures, each with its j and slot as compile-time
    constants, so the memory stays in registers (an index read from an array
    would force it to the stack).
    """

    @numba.njit(error_model="numpy", inline="always")
    def record_none(memory, terms, k):  # type: ignore[no-untyped-def]
        return

    record = record_none
    for j, slot in enumerate(slots):
        record = _record_one_more(record, j, slot)
    return record  # type: ignore[no-any-return]


@functools.cache
def carried_movers(slots: tuple[int, ...], block: int) -> tuple[Callable[..., None], Callable[..., None]]:
    """Compiled ``load(memory, CM, j)`` and ``store(memory, CM, j)`` of the memory slots a step reads.

    ``CM[i·block + j]`` holds slot ``slots[i]`` of cell j (structure of arrays).
    Chains of closures with the slots as constants, as :func:`term_recorder`:
    the memory stays in registers.
    """

    @numba.njit(error_model="numpy", inline="always")
    def move_none(memory, store, j):  # type: ignore[no-untyped-def]
        return

    load, save = move_none, move_none
    for i, slot in enumerate(slots):
        load, save = _move_one_more(load, i * block, slot, True), _move_one_more(save, i * block, slot, False)
    return load, save


def _move_one_more(previous: Callable[..., None], at: int, slot: int, loading: bool) -> Callable[..., None]:
    if loading:

        @numba.njit(error_model="numpy", inline="always")
        def move(memory, store, j):  # type: ignore[no-untyped-def]
            previous(memory, store, j)
            memory[slot] = store[at + j]

    else:

        @numba.njit(error_model="numpy", inline="always")
        def move(memory, store, j):  # type: ignore[no-untyped-def]
            previous(memory, store, j)
            store[at + j] = memory[slot]

    return move  # type: ignore[no-any-return]


def _record_one_more(previous: Callable[..., None], j: int, slot: int) -> Callable[..., None]:
    @numba.njit(error_model="numpy", inline="always")
    def record(memory, terms, k):  # type: ignore[no-untyped-def]
        previous(memory, terms, k)
        terms[k, j] = memory[slot]

    return record  # type: ignore[no-any-return]


def python_kernel(plant: Plant, controller: SampledLaw, pieces: Pieces = IDEAL, reason: str | None = None,
                  replay: bool = False) -> Kernel:  # fmt: skip
    """The pure-Python twin of the loop: the same source, no compiled code.

    Its drift is watched (:func:`~mfsmc.simulation.failure.watched`): an
    exception of the drift's is a :class:`~mfsmc.UserFunctionError` naming it;
    with ``replay``, a non-finite value it returns stops the loop too.
    """
    drift = watched(_python_drift3(plant), function_name(plant.drift), replay)
    bindings = {"drift": drift, "control": loop_step(controller, python=True), "ORDER": plant.order}
    return _python_twin(_TEMPLATE, {**bindings, **law_constants(controller)}, pieces, reason)


def loop_step(controller: SampledLaw, python: bool = False) -> Callable[..., float]:
    """The law's step as the single loop calls it, ``step(p, memory, meas, ref, t, dt, n, variant)``.

    The kind's ``loop_step`` or else its ``batch_step`` where it has one (the
    model-free law's, whose surface the loop unrolls with the order compiled
    in; the variant is passed as a value), else the ordinary step, which
    ignores the two. ``python``: its pure-Python twin.
    """
    step = controller.kind.loop_step or batched_step(controller)
    return pure_python(step) if python else step


def batched_step(controller: SampledLaw) -> Callable[..., float]:
    """The law's step as the batched loop calls it: the kind's ``batch_step``, else the ordinary step."""
    return controller.kind.batch_step or _batch_step(controller.compiled_step)


def _python_twin(template: Path, bindings: dict[str, Any], pieces: Pieces, reason: str | None) -> Kernel:
    """A loop template run as Python, with Python functions bound."""
    namespace: dict[str, Any] = {"__name__": "mfsmc_loop_python"}
    exec(compile(template.read_text(encoding="utf-8"), str(template), "exec"), namespace)  # noqa: S102
    namespace.update(bindings)
    namespace["sense"] = pure_python(pieces.sense)
    namespace["estimate"] = pure_python(pieces.estimate)
    namespace["actuate"] = pure_python(pieces.actuate)
    namespace["stack_empty"] = PYTHON_TWINS[id(stack_empty)]
    for name, value in list(namespace.items()):  # the template's compiled helpers (surface, RK4) in Python too
        if isinstance(value, CPUDispatcher) and name != "closed_loop":
            namespace[name] = pure_python(value)
    loop = namespace["closed_loop"].py_func

    def run(*args: Any) -> int:
        U = args[-1][2]  # the records (T, X, U, …), the loop's last argument
        U[:] = np.nan  # a recorded input is always finite: the first NaN marks the end
        with np.errstate(all="ignore"):
            try:
                return loop(*args)
            except (OverflowError, ZeroDivisionError, ValueError):
                # Python raises where compiled code yields inf or NaN: the run diverged there.
                finite = np.isfinite(U).reshape(len(U), -1).all(axis=1)
                return len(U) if finite.all() else int(np.argmin(finite))

    return Kernel(run, compiled=False, key="python", reason=reason)


def _bound_copy(key: str, drift: Callable[[], Callable[..., float]], order: int, controller: SampledLaw,
                pieces: Pieces) -> ModuleType:  # fmt: skip
    """The copy of ``_loop.py`` under ``key``, its drift (made by ``drift()``), law, pieces and sizes bound."""
    module = _load_copy(key)
    if module.drift is None:
        module.drift = drift()
        module.control = loop_step(controller)
        module.sense = pieces.sense
        module.estimate = pieces.estimate
        module.actuate = pieces.actuate
        module.ORDER = order
        for name, value in law_constants(controller).items():
            setattr(module, name, value)
    return module


def channels_constants(plant: MultiChannelPlant, controller: Any) -> dict[str, Any]:
    """What a copy of the many-channel loop compiles in: the sizes and whether the law slides."""
    kind = controller.kind
    return {"NX": plant.state_size, "M": plant.channels, "MEMORY": kind.memory.size,
            "LAW_MEMORY": plant.channels * kind.memory.size, "SLIDING": kind.sliding, "ORDERS": plant.order,
            "OFFSETS": plant.offsets, "NTERMS": len(kind.term_slots),
            "TERM_SLOTS": kind.term_slots or (0,)}  # never read without terms, but Numba cannot type an empty tuple's item


def channels_module(plant: MultiChannelPlant, controller: Any, pieces: Pieces = IDEAL) -> ModuleType:
    """The copy of ``_channels_loop.py`` for this plant, law and pieces, bound (its ``closed_loop`` and ``batch_cells``)."""
    module = _load_copy(channels_key(plant, controller, pieces), _CHANNELS_TEMPLATE, "mfsmc_channels")
    if module.drift is None:
        module.drift = _drift3(plant, inline=False)
        module.gain = _gain4(plant)
        module.control = controller.loop_step
        module.sense, module.estimate, module.actuate = pieces.sense, pieces.estimate, pieces.actuate
        for name, value in channels_constants(plant, controller).items():
            setattr(module, name, value)
    return module


BLOCK = 64  # cells per block of the batched loop: many vector instructions' worth, and the block fits in L1


def batch_kernel(plant: Plant, controller: SampledLaw, actuated: bool = False) -> Callable[..., None]:
    """The compiled batched loop for cells sharing this plant's drift and this law's step and variant.

    The law's variant (a sliding law's switching function) and whether the
    cells have an actuator are compiled in: other variants, or cells with and
    without an actuator, need other kernels.
    """
    kind = controller.kind
    pc = controller.parameters.shape[0]
    pp = max(1, plant.param_array.shape[0])
    variant = controller.variant
    key = fingerprint(kernel_key(plant, controller), "batch", BLOCK, pc, pp, variant, actuated, controller.carried_slots)
    module = _load_copy(key, _BATCH_TEMPLATE, "mfsmc_batch")
    if module.drift is None:
        ncol = module.metric_columns(plant.order)
        carried = tuple(i for i in controller.carried_slots if i != 0)  # slot 0 the loop sets
        sign_band = kind.sliding and controller.switching.name in BAND_CONDITION  # type: ignore[attr-defined]
        sizes = {"ORDER": plant.order, "VARIANT": variant, "ACTUATED": actuated, "BLOCK": BLOCK, "PC": pc, "PP": pp,
                 "NCOL": ncol, "MEMORY": kind.memory.size, "NCARRY": max(1, len(carried)),
                 "SLIDING": kind.sliding, "SURFACE_AT": kind.surface_at or 0, "SIGN_BAND": sign_band,
                 "PHI_SLOT": kind.memory.index("phi") if kind.sliding else 0,
                 "BLOCK_X": BLOCK * plant.order, "BLOCK_P": BLOCK * pc, "BLOCK_PP": BLOCK * pp,
                 "BLOCK_M": BLOCK * ncol, "BLOCK_A": BLOCK * module.PA_SIZE,
                 "BLOCK_C": BLOCK * max(1, len(carried))}  # fmt: skip
        for name, value in sizes.items():
            setattr(module, name, value)
        module.load_carried, module.store_carried = carried_movers(carried, BLOCK)
        module.law_step = batched_step(controller)
        module.drift = _drift3(plant)
    return module.batch_loop  # type: ignore[no-any-return]


def _batch_step(step: Callable[..., float]) -> Callable[..., float]:
    """A law's step in the batched loop's signature, for a law that has no ``batch_step`` of its own."""
    return _batch_wrapper(inline_step(step))


@functools.cache
def _batch_wrapper(step: Callable[..., float]) -> Callable[..., float]:
    @numba.njit(error_model="numpy", inline="always")
    def batch_step(p, memory, meas, ref, t, dt, n, variant):  # type: ignore[no-untyped-def]
        return step(p, memory, meas, ref, t, dt)

    return batch_step  # type: ignore[no-any-return]
