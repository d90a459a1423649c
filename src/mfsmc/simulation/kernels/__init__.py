"""Compiled closed loops, cached on disk: one per law, and one per plant drift and law.

Numba inlines a function only when it is a compile-time constant of the
caller, and caches machine code only for functions that live in a source
file. So the loop template :mod:`mfsmc.simulation._loop` is copied into the
kernel cache directory under a name made from a fingerprint of what it
compiles in, and the copy's ``drift``, ``control`` and ``ORDER`` are bound
before its first call. A second process finds the copy and Numba's cached
machine code next to it, and compiles nothing.

Two copies serve a single-channel drift (:func:`compiled_kernel`). The
first-tier loop calls the drift by its address (:func:`drift_by_address`):
one copy per law, pieces and plant order serves every drift, so a new or
edited drift compiles alone, in a fraction of a second, and runs at once.
Once a drift has run :func:`own_loop_after` seconds there in a process, or when
its own copy is on disk from an earlier run, it runs on the loop specialised
to it, the drift inlined: seconds to compile, a quarter less time a sample
for a light drift. Both compute the same numbers to the bit. Editing the
drift changes its fingerprint, hence the copy and the compiled drift used.

The cache lives in ``$MFSMC_CACHE_DIR``, else ``$XDG_CACHE_HOME/mfsmc`` or
``~/.cache/mfsmc``; where none is writable, in the temporary directory.

The package, by concern: :mod:`.checks` (bounds-checked plant functions),
:mod:`.keys` (what names a loop), :mod:`.cache` (the copies on disk),
:mod:`.templates` (binding a template to a plant and law),
:mod:`.first_tier` (loops calling by address); this module chooses the loop
for a run (:func:`compiled_kernel`, :func:`channels_kernel`) and runs it
(:func:`run_kernel`). Each imports only the ones before it.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Any

import numba

from mfsmc._internals import NumbaError
from mfsmc._jit import PerformanceWarning, jit_copy, pure_python
from mfsmc.controllers.base import SampledLaw
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.plants.plant import Plant
from mfsmc.simulation.failure import function_name, watched
from mfsmc.simulation.kernels.cache import _CHANNELS_TEMPLATE, _MODULES, _load_copy, _specialised_on_disk, cache_dir
from mfsmc.simulation.kernels.checks import _drift3, _gain4, _python_drift3, checked, checked_functions
from mfsmc.simulation.kernels.first_tier import (
    _SECONDS,
    _channel_addresses,
    _channels_first_tier,
    _drift_addresses,
    _first_tier_kernel,
    _on_first_tier,
    drift_by_address,
    own_loop_after,
    tier,
)
from mfsmc.simulation.kernels.keys import IDEAL, Kernel, Pieces, channels_key, first_tier_key, kernel_key
from mfsmc.simulation.kernels.templates import (
    _batch_step,
    _bound_copy,
    _python_twin,
    batch_kernel,
    batched_step,
    carried_movers,
    channels_constants,
    channels_module,
    law_constants,
    loop_step,
    python_kernel,
    term_recorder,
)

_PYTHON_FALLBACK: dict[str, str] = {}  # key -> why the compiled loop is unavailable


def compiled_kernel(plant: Plant, controller: SampledLaw, pieces: Pieces = IDEAL) -> Kernel:
    """The compiled loop for this plant and law, falling back to Python with a warning.

    A drift starts on the first-tier loop, which calls it by its address: one
    loop for every drift of the plant's order, compiled once per law and
    kept on disk, so that a new drift compiles alone (a fraction of a
    second). Once the drift has run there for :func:`own_loop_after` seconds
    in this process, or when its own loop is on disk from an earlier run, it runs on
    the loop specialised to it, the drift inlined (seconds to compile,
    faster a sample). A drift that can raise an exception goes to its own
    loop at once, where the exception reaches the caller. Both loops compute
    the same numbers to the bit.

    A drift (or a law's model) that Numba cannot compile still runs, in pure
    Python, with a :class:`~mfsmc.PerformanceWarning` that says why.
    """
    key = kernel_key(plant, controller, pieces)
    if key in _PYTHON_FALLBACK:
        _warn_slow(_PYTHON_FALLBACK[key])
        return python_kernel(plant, controller, pieces, _PYTHON_FALLBACK[key])
    if _on_first_tier(key, "mfsmc_loop"):

        def first_tier() -> tuple[tuple[int, ...], Any] | None:
            addresses = _drift_addresses(plant)
            if addresses is None:
                return None
            first = _bound_copy(first_tier_key(plant, controller, pieces), lambda: drift_by_address, plant.order,
                                controller, pieces)  # fmt: skip
            return addresses, first.closed_loop

        kernel = _first_tier_kernel(key, first_tier)
        if kernel is not None:
            return kernel
    loop = _bound_copy(key, lambda: _drift3(plant), plant.order, controller, pieces).closed_loop

    def run(*args: Any) -> int:
        return loop(*args)

    return Kernel(run, compiled=True, key=key)


def channels_kernel(plant: MultiChannelPlant, controller: Any, pieces: Pieces = IDEAL, compiled: bool = True) -> Kernel:
    """The closed loop of a plant of m channels (``_channels_loop.py``), compiled or its Python twin.

    Compiled, the tiers are :func:`compiled_kernel`'s: the drift (and the input
    matrix, when it is a function) called by address from one loop per law,
    pieces and channel orders, then, once used enough, the loop specialised to them.
    """
    if not compiled:
        drift = watched(_python_drift3(plant), function_name(plant.drift), False)
        bindings = {"drift": drift, "gain": _gain4(plant, python=True),
                    "control": pure_python(controller.compiled_step), **channels_constants(plant, controller)}  # fmt: skip
        return _python_twin(_CHANNELS_TEMPLATE, bindings, pieces, None)
    key = channels_key(plant, controller, pieces)
    if key in _PYTHON_FALLBACK:
        _warn_slow(_PYTHON_FALLBACK[key])
        return channels_kernel(plant, controller, pieces, compiled=False)
    if _on_first_tier(key, "mfsmc_channels"):

        def first_tier() -> tuple[tuple[int, ...], Any] | None:
            addresses = _channel_addresses(plant)
            return None if addresses is None else (addresses, _channels_first_tier(plant, controller, pieces).closed_loop)

        kernel = _first_tier_kernel(key, first_tier)
        if kernel is not None:
            return kernel
    loop = channels_module(plant, controller, pieces).closed_loop

    def run(*args: Any) -> int:
        return loop(*args)

    return Kernel(run, compiled=True, key=key)


def run_kernel(
    kernel: Kernel, plant: Plant, controller: SampledLaw, args: tuple[Any, ...], pieces: Pieces = IDEAL
) -> tuple[int, Kernel]:
    """Run a kernel; on a Numba compile error, warn and rerun in pure Python."""
    try:
        return kernel.run(*args), kernel
    except NumbaError as err:
        if not kernel.compiled:
            raise
        reason = f"Numba cannot compile {_culprit(plant, controller, err)}"
        _PYTHON_FALLBACK[kernel.key] = reason
        _MODULES.pop(kernel.key, None)
        _warn_slow(reason)
        if isinstance(plant, MultiChannelPlant):
            slow = replace(channels_kernel(plant, controller, pieces, compiled=False), reason=reason)
        else:
            slow = python_kernel(plant, controller, pieces, reason)
        return slow.run(*args), slow  # a compile error comes before the loop: the arguments are untouched


def _culprit(plant: Plant, controller: SampledLaw, err: Exception) -> str:
    """What in the loop does not compile, and Numba's own words for why, from compiling it alone."""
    vec = numba.float64[::1]
    drift = jit_copy(plant.drift, error_model="numpy")  # alone, not inlined: Numba then names the real cause
    signature = (numba.float64, vec, vec) if plant.takes_params else (numba.float64, vec)
    why = _compile_error(drift, signature)
    if why is not None:
        return f"the drift of plant {plant.name!r} ({why})"
    if isinstance(plant, MultiChannelPlant):
        if plant.gain_function is not None:
            gain = jit_copy(plant.gain_function, error_model="numpy")
            why = _compile_error(gain, (numba.float64, vec, vec)[: 3 if plant.gain_takes_params else 2])
            if why is not None:
                return f"the gain function of plant {plant.name!r} ({why})"
        return f"the closed loop ({_first_line(err)})"
    why = _compile_error(controller.compiled_step, (vec, vec, vec, vec, numba.float64, numba.float64))
    if why is not None:
        return f"the model of {type(controller).__name__} ({why})"
    return f"the closed loop ({_first_line(err)})"


def _warn_slow(reason: str) -> None:
    warnings.warn(
        f"{reason}; the simulation runs in pure Python, hundreds of times slower. Write it with "
        "arithmetic, abs, the math module or NumPy scalar functions on x[i] to run it compiled.",
        PerformanceWarning,
        stacklevel=4,
    )


def _compile_error(fn: Any, signature: tuple[Any, ...]) -> str | None:
    """None when ``fn`` compiles for ``signature``, else the first telling line of Numba's error."""
    try:
        fn.compile(signature)
    except NumbaError as err:
        return _first_line(err)
    return None


def _first_line(err: Exception) -> str:
    for line in str(err).splitlines():
        line = line.strip()
        if line and not line.startswith(("Failed in", "During:", "File", "\x1b")):
            return line[:200]
    return type(err).__name__


# The tests reach these private names through the package: _MODULES, _SECONDS, _batch_step, _load_copy,
# _specialised_on_disk (patch the last in the module that calls it, mfsmc.simulation.kernels.first_tier).
__all__ = ["IDEAL", "Kernel", "Pieces", "_MODULES", "_SECONDS", "_batch_step", "_load_copy", "_specialised_on_disk", "batch_kernel", "batched_step", "cache_dir", "carried_movers",
           "channels_kernel", "channels_key", "channels_module", "checked", "checked_functions", "compiled_kernel",
           "first_tier_key", "kernel_key", "law_constants", "loop_step", "own_loop_after", "python_kernel",
           "run_kernel", "term_recorder", "tier"]  # fmt: skip
