"""The first tier: loops that call a plant's functions by their address, so a new drift runs at once.

One copy per law, pieces and order serves every drift: the drift is compiled
alone (a fraction of a second) and its address handed to the loop in the
parameter array (:mod:`mfsmc._internals`). A drift that has run
:func:`own_loop_after` seconds here, or whose own loop is on disk, moves to
the loop specialised to it. Owns the tiers' bookkeeping (time spent, the
compiled functions by address, :func:`tier` to force one); called by
:mod:`mfsmc.simulation.kernels`.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import math
import os
import time
from collections.abc import Callable, Iterator
from types import ModuleType
from typing import Any

import numba
import numpy as np

from mfsmc._internals import (
    BY_ADDRESS,
    INTO_BY_ADDRESS,
    NumbaError,
    address_of,
    call_by_address,
    call_into_by_address,
    may_raise,
    stack_empty,
)
from mfsmc._jit import (
    fingerprint,
    python_function,
)
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.plants.plant import Plant
from mfsmc.simulation.kernels.cache import _CHANNELS_TEMPLATE, _LOCK, _load_copy, _specialised_on_disk
from mfsmc.simulation.kernels.checks import _drift3, _gain4, checked_functions
from mfsmc.simulation.kernels.keys import Kernel, Pieces, _channels_loop_key, _numerics_source_hash
from mfsmc.simulation.kernels.templates import channels_constants

OWN_LOOP_AFTER = 10.0  # seconds on the first tier: its extra time by then (2-4 s) is about a specialised compile


def own_loop_after() -> float:
    """Seconds a drift runs on the first-tier loop in a process before the loop specialised to it is compiled.

    ``$MFSMC_OWN_LOOP_AFTER`` when set (0: every drift's own loop at once;
    ``inf``: never), else :data:`OWN_LOOP_AFTER`. The first tier takes 1.3×
    the specialised loop's time on a light drift and 1.6× on the two-link
    arm, so after 10 s it has cost 2–4 s more, about what the specialised
    compile costs (3–10 s): a drift used for a few runs never waits for that
    compile, and a long study pays at most about twice the better of the two.

    Raises
    ------
    ValueError
        When ``$MFSMC_OWN_LOOP_AFTER`` is not a number of seconds ≥ 0.
    """
    text = os.environ.get("MFSMC_OWN_LOOP_AFTER")
    if text is None:
        return OWN_LOOP_AFTER
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not value >= 0.0:
        raise ValueError(
            f"MFSMC_OWN_LOOP_AFTER={text!r}: give the seconds a drift runs on the first-tier loop, 0 or more "
            "(0: every drift on its own loop at once; inf: never)"
        )
    return value


@contextlib.contextmanager
def tier(name: str) -> Iterator[None]:
    """Run every drift on the ``"first"``-tier loop, or on the one ``"specialised"`` to it, in the block.

    For measuring and testing the two loops side by side; outside it the
    choice is :func:`compiled_kernel`'s. A drift that can raise runs on its
    own loop even in a ``"first"`` block.

    Raises
    ------
    ValueError
        When ``name`` is neither.

    Examples
    --------
    >>> import mfsmc
    >>> from mfsmc.simulation.kernels import tier
    >>> plant, law = mfsmc.mck_linear(), mfsmc.ModelFreeSMC(2, 20.0, 0.1)
    >>> with tier("first"):
    ...     first = mfsmc.simulate(plant, law, mfsmc.Sine(), 0.05, 1e-3)
    >>> with tier("specialised"):
    ...     own = mfsmc.simulate(plant, law, mfsmc.Sine(), 0.05, 1e-3)
    >>> first.info["specialised"], own.info["specialised"], bool((first.x == own.x).all())
    (False, True, True)
    """
    if name not in ("first", "specialised"):
        raise ValueError(f"tier must be 'first' or 'specialised', got {name!r}")
    saved = _TIER[0]
    _TIER[0] = name
    try:
        yield
    finally:
        _TIER[0] = saved


_TIER: list[str | None] = [None]  # the tier a `tier` block asks for


_SECONDS: collections.Counter[str] = collections.Counter()  # key -> seconds its drift ran on the first tier


_NATIVES: dict[str, tuple[Any, int | None]] = {}  # what a function compiled alone is -> (it, its address or None)


_FIRST_TIER: dict[str, tuple[tuple[int, ...], Any] | None] = {}  # key -> (addresses, first-tier loop), or None


def _on_first_tier(key: str, prefix: str) -> bool:
    """Whether the drift of the loop ``key`` (a copy named with ``prefix``) runs on the first tier now.

    Its own loop's machine code is looked for once, at the drift's first run in
    the process; after that only the time on the first tier moves it.
    """
    if _TIER[0] is not None:
        return _TIER[0] == "first"
    if _SECONDS[key] >= own_loop_after():
        return False
    return key in _FIRST_TIER or not _specialised_on_disk(key, prefix)


def _first_tier_kernel(key: str, first_tier: Callable[[], tuple[tuple[int, ...], Any] | None]) -> Kernel | None:
    """The first-tier loop for ``key``, run with the plant's parameters followed by its functions' addresses.

    ``first_tier()`` gives the addresses and the loop, or None when the drift
    cannot be called by address; asked once per key in a process (a run's
    fixed cost stays that of the specialised loop).
    """
    if key not in _FIRST_TIER:
        _FIRST_TIER[key] = first_tier()
    found = _FIRST_TIER[key]
    if found is None:
        return None
    addresses, loop = found
    extra = np.array(addresses, dtype=np.int64).view(np.float64)

    def run(plant: tuple[Any, ...], *rest: Any) -> int:
        running = bool(loop.signatures)  # a call that compiles (or loads) the shared loop is not time on it
        start = time.perf_counter()
        count = loop((np.concatenate((plant[0], extra)), *plant[1:]), *rest)
        if running:
            _SECONDS[key] += time.perf_counter() - start
        return count  # type: ignore[no-any-return]

    return Kernel(run, compiled=True, key=key, specialised=False)


@numba.njit(error_model="numpy", inline="always")
def drift_by_address(t, x, p):  # type: ignore[no-untyped-def]
    """The first-tier loop's drift: the compiled drift whose address ends p (:func:`_drift_addresses`)."""
    return call_by_address(t, x, p)


def _drift_addresses(plant: Plant) -> tuple[int] | None:
    """The address of the plant's drift compiled alone for the first-tier loop; None when it can raise."""
    n, n_p = plant.order, plant.param_array.shape[0]

    def build() -> Callable[..., float]:
        drift = _drift3(plant, alone=True)

        def by_address(t, x, p):  # type: ignore[no-untyped-def]
            return drift(t, numba.carray(x, n), numba.carray(p, n_p))

        return by_address

    address = _native(build, BY_ADDRESS, n, n_p, plant.takes_params, python_function(plant.drift),
                      guarded=checked_functions(plant)[0])  # fmt: skip
    return None if address is None else (address,)


def _native(build: Callable[[], Callable[..., float]], signature: Any, *identity: object, guarded: bool = False) -> int | None:
    """The address of ``build()`` compiled alone for ``signature``, once per ``identity`` in a process.

    None when it can raise (:func:`~mfsmc._jit.may_raise`) or Numba cannot
    compile it: its loop is then the one specialised to the plant, which
    lets the exception through, or fails to compile and falls back to Python
    with the reason. A ``guarded`` function (:func:`_guarded`) catches every
    exception of the user's function, so it cannot raise whatever its code shows.
    """
    key = fingerprint(_numerics_source_hash(), str(signature), *identity, guarded)
    with _LOCK:
        if key not in _NATIVES:
            try:
                native = numba.njit(signature, error_model="numpy")(build())
            except NumbaError:
                _NATIVES[key] = (None, None)
            else:
                raises = not guarded and may_raise(native, signature)
                _NATIVES[key] = (native, None if raises else address_of(native, signature))
        return _NATIVES[key][1]


def _channels_first_tier(plant: MultiChannelPlant, controller: Any, pieces: Pieces) -> ModuleType:
    """The many-channel loop that calls the drift (and a gain function) by address: one for every such plant."""
    by_function = plant.gain_function is not None
    key = _channels_loop_key(controller, pieces, plant.order, "by address", by_function)
    module = _load_copy(key, _CHANNELS_TEMPLATE, "mfsmc_channels")
    if module.drift is None:
        m = plant.channels
        module.drift = _channel_values_by_address(m, 2 if by_function else 1)
        module.gain = _channel_matrix_by_address(m) if by_function else _gain4(plant)
        module.control = controller.loop_step
        module.sense, module.estimate, module.actuate = pieces.sense, pieces.estimate, pieces.actuate
        for name, value in channels_constants(plant, controller).items():
            setattr(module, name, value)
    return module


@functools.cache
def _channel_values_by_address(m: int, back: int) -> Callable[..., Any]:
    """drift(t, X, p) → the m values f_i, from the compiled drift whose address is p[len(p) − back]."""

    @numba.njit(error_model="numpy", inline="always")
    def drift(t, x, p):  # type: ignore[no-untyped-def]
        out = stack_empty(m, 0)
        call_into_by_address(t, x, p, out, back)
        return out

    return drift  # type: ignore[no-any-return]


@functools.cache
def _channel_matrix_by_address(m: int) -> Callable[..., Any]:
    """gain(t, X, p, bmat) → the m × m input matrix, from the compiled gain function whose address ends p."""

    size = m * m  # a constant of the closure, as stack_empty needs

    @numba.njit(error_model="numpy", inline="always")
    def gain(t, x, p, bmat):  # type: ignore[no-untyped-def]
        out = stack_empty(size, 0)
        call_into_by_address(t, x, p, out, 1)
        return out.reshape((m, m))

    return gain  # type: ignore[no-any-return]


def _channel_addresses(plant: MultiChannelPlant) -> tuple[int, ...] | None:
    """The addresses of the drift and of the gain function (if any) compiled alone; None when one can raise."""
    nx, n_p, m = plant.state_size, plant.param_array.shape[0], plant.channels

    def values() -> Callable[..., float]:
        drift = _drift3(plant)

        def by_address(t, x, p, out):  # type: ignore[no-untyped-def]
            f = drift(t, numba.carray(x, nx), numba.carray(p, n_p))
            o = numba.carray(out, m)
            for i in range(m):
                o[i] = f[i]
            return 0.0

        return by_address

    drift_checked, gain_checked = checked_functions(plant)
    addresses = [_native(values, INTO_BY_ADDRESS, "values", nx, n_p, m, plant.takes_params,
                         python_function(plant.drift), guarded=drift_checked)]  # fmt: skip
    if plant.gain_function is not None:

        def matrix() -> Callable[..., float]:
            gain = _gain4(plant)

            def by_address(t, x, p, out):  # type: ignore[no-untyped-def]
                ps = numba.carray(p, n_p)
                B = gain(t, numba.carray(x, nx), ps, ps)  # a gain function never reads the constant matrix
                o = numba.carray(out, m * m)
                for i in range(m):
                    for j in range(m):
                        o[i * m + j] = B[i][j]
                return 0.0

            return by_address

        addresses.append(_native(matrix, INTO_BY_ADDRESS, "matrix", nx, n_p, m, plant.gain_takes_params,
                                 python_function(plant.gain_function), guarded=gain_checked))  # fmt: skip
    return None if None in addresses else tuple(addresses)  # type: ignore[arg-type]
