"""The bounds check of a plant's functions: which run proven, which run checked and guarded.

A drift or input matrix whose every index is proven in bounds
(:func:`mfsmc._jit.indices_in_bounds`) compiles as it is; any other is compiled
with Numba's bounds check inside a wrapper that turns an exception into NaN,
so the loop stops at that sample and ``simulate`` names the function. Owns the
wrappers the loops bind as ``drift`` and ``gain``; called by the loop builders
(:mod:`.templates`, :mod:`.first_tier`) and by the keys (:mod:`.keys`), which
name a loop by what it checks.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from mfsmc._jit import (
    indices_in_bounds,
    jit_copy,
    pure_python,
    python_function,
)
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.plants.plant import Plant
from mfsmc.simulation.failure import function_name, watched


def checked(plant: Plant) -> bool:
    """Whether the plant's functions run with Numba's bounds check: their indices are not proven in bounds.

    :func:`~mfsmc._jit.indices_in_bounds` proves most drifts in bounds from
    their byte code (``x[0]``, ``p[1]``, …), and those run as they are. The
    others are compiled with the check and wrapped so that an index out of
    bounds, or any exception, makes the value NaN: the loop stops there, and
    :func:`mfsmc.simulate` finds the function, the exception and the time.
    """
    return any(checked_functions(plant))


def checked_functions(plant: Plant) -> tuple[bool, bool]:
    """Whether the drift, and the input matrix's function (False where there is none), run bounds-checked."""
    n_x = plant.state_size if isinstance(plant, MultiChannelPlant) else plant.order
    n_p = plant.param_array.shape[0]
    drift = not _proven(plant.drift, n_x, n_p if plant.takes_params else -1)
    gain_function = getattr(plant, "gain_function", None)
    gain = gain_function is not None and not _proven(gain_function, n_x, n_p if plant.gain_takes_params else -1)
    return drift, gain


@functools.lru_cache(maxsize=256)
def _proven(fn: Callable[..., Any], n_x: int, n_p: int) -> bool:
    return indices_in_bounds(fn, {1: n_x} if n_p < 0 else {1: n_x, 2: n_p})


def _drift3(plant: Plant, inline: bool = True, alone: bool = False) -> Callable[..., float]:
    """The plant's drift as a compiled drift(t, x, p).

    Inlined by Numba into the loop (``inline``), or compiled as a function of
    its own that LLVM may inline: the loop calls the drift at five places,
    and a long drift (the arm's trigonometry) copied into each costs seconds
    of compile for no speed. A drift not proven in bounds (:func:`checked`)
    is compiled with the bounds check and returns NaN (m NaNs) where it raises;
    ``alone``: for a function compiled alone that calls it at one place (the
    first tier's, by address).
    """
    if checked_functions(plant)[0]:
        m = plant.channels if isinstance(plant, MultiChannelPlant) else 0
        return _guarded(plant.drift, plant.takes_params, m, inline_one=alone)
    jitted = jit_copy(plant.drift, error_model="numpy", inline="always" if inline else "never")  # with its helpers
    if plant.takes_params:
        return jitted

    @numba.njit(error_model="numpy", inline="always")
    def drift(t, x, p):  # type: ignore[no-untyped-def]
        return jitted(t, x)

    return drift


def _guarded(fn: Callable[..., Any], takes_params: bool, values: int, shape: tuple[int, ...] = (),
             inline_one: bool = False) -> Callable[..., Any]:  # fmt: skip
    """``fn`` compiled with the bounds check, as f(t, x, p), giving NaN where it raises.

    ``values`` 0: f returns one number; m > 0: f returns m values (or, with
    ``shape`` (m, m), m rows of m), given back as a tuple (of tuples). The
    call of ``fn`` is not inlined by Numba: an exception raised in a function
    inlined into a ``try`` block would not be caught. The wrapper of one
    value is not inlined either, unless ``inline_one`` (its ``try`` is then
    compiled once, not at each of the loop's five calls: half the compile,
    the same speed; called at one place, inlined, it spares a call); the
    wrapper of many is (a tuple returned from a call costs a third of the
    arm's step).
    """
    inner = jit_copy(python_function(fn), error_model="numpy", boundscheck=True, inline="never")
    if not takes_params:
        two = inner

        @numba.njit(error_model="numpy", boundscheck=True)
        def inner(t, x, p):  # type: ignore[no-untyped-def]
            return two(t, x)

    if values == 0:

        @numba.njit(error_model="numpy", inline="always" if inline_one else "never")
        def one(t, x, p):  # type: ignore[no-untyped-def]
            try:
                return float(inner(t, x, p))
            except Exception:  # noqa: BLE001 - any exception of the user's function stops the run there
                return np.nan

        return one  # type: ignore[no-any-return]
    as_values = _tuple_of(values, _tuple_of(values) if shape else None)
    nans = tuple(tuple(math.nan for _ in range(values)) for _ in range(values)) if shape else (math.nan,) * values

    @numba.njit(error_model="numpy", inline="always")
    def many(t, x, p):  # type: ignore[no-untyped-def]
        try:
            return as_values(inner(t, x, p))
        except Exception:  # noqa: BLE001
            return nans

    return many  # type: ignore[no-any-return]


@functools.cache
def _tuple_of(m: int, row: Callable[..., Any] | None = None) -> Callable[..., Any]:
    """A compiled ``f → (float(f[0]), …, float(f[m−1]))`` (with ``row``: ``(row(f[0]), …)``, a matrix's rows).

    A chain of closures, each adding one item to the tuple: the values of a
    guarded function come back as a tuple, which costs no allocation, whatever
    the user's function returns (a tuple, a list, an array).
    """

    @numba.njit(error_model="numpy", inline="always")
    def none(f):  # type: ignore[no-untyped-def]
        return ()

    build = none
    for j in range(m):
        build = _one_item_more(build, j, row)
    return build  # type: ignore[no-any-return]


def _one_item_more(previous: Callable[..., Any], j: int, row: Callable[..., Any] | None) -> Callable[..., Any]:
    if row is None:

        @numba.njit(error_model="numpy", inline="always")
        def more(f):  # type: ignore[no-untyped-def]
            return previous(f) + (float(f[j]),)

    else:

        @numba.njit(error_model="numpy", inline="always")
        def more(f):  # type: ignore[no-untyped-def]
            return previous(f) + (row(f[j]),)

    return more  # type: ignore[no-any-return]


def _python_drift3(plant: Plant) -> Callable[..., float]:
    fn = pure_python(plant.drift)
    if plant.takes_params:
        return fn
    return lambda t, x, p: fn(t, x)


def _gain4(plant: MultiChannelPlant, python: bool = False) -> Callable[..., Any]:
    """The plant's input matrix as ``gain(t, X, p, bmat)``: the constant ``bmat``, or its function's value."""
    if python:  # watched as the drift is: an exception of the user's function names it
        compile_: Callable[..., Any] = lambda fn: watched(pure_python(fn), function_name(fn), False)  # noqa: E731
    else:
        compile_ = lambda fn: jit_copy(fn, error_model="numpy")  # noqa: E731 - its own function, as the drift
    wrap = (lambda fn: fn) if python else numba.njit(error_model="numpy", inline="always")
    if plant.gain_function is None:

        def constant(t, x, p, bmat):  # type: ignore[no-untyped-def]
            return bmat

        return wrap(constant)  # type: ignore[no-any-return]
    if not python and checked_functions(plant)[1]:
        guarded = _guarded(plant.gain_function, plant.gain_takes_params, plant.channels, (plant.channels,) * 2)

        def of_guarded(t, x, p, bmat):  # type: ignore[no-untyped-def]
            return guarded(t, x, p)

        return wrap(of_guarded)  # type: ignore[no-any-return]
    fn = compile_(plant.gain_function)
    if plant.gain_takes_params:

        def of_parameters(t, x, p, bmat):  # type: ignore[no-untyped-def]
            return fn(t, x, p)

        return wrap(of_parameters)  # type: ignore[no-any-return]

    def of_state(t, x, p, bmat):  # type: ignore[no-untyped-def]
        return fn(t, x)

    return wrap(of_state)  # type: ignore[no-any-return]
