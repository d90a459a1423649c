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
"""

from __future__ import annotations

import collections
import contextlib
import functools
import importlib.util
import inspect
import math
import os
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from types import ModuleType
from typing import Any

import numba
import numpy as np

from mfsmc._internals import (
    BY_ADDRESS,
    INTO_BY_ADDRESS,
    PYTHON_TWINS,
    CPUDispatcher,
    NumbaError,
    address_of,
    call_by_address,
    call_into_by_address,
    has_machine_code,
    may_raise,
    stack_empty,
)
from mfsmc._jit import (
    PerformanceWarning,
    fingerprint,
    indices_in_bounds,
    inline_step,
    jit_copy,
    pure_python,
    python_function,
)
from mfsmc._version import __version__
from mfsmc.actuators.steps import ideal_actuate
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.switching import BAND_CONDITION
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.plants.plant import Plant
from mfsmc.sensors.steps import ideal_sense, no_estimate
from mfsmc.simulation.failure import function_name, watched

_TEMPLATE = Path(__file__).with_name("_loop.py")
_LOCK = threading.Lock()
_MODULES: dict[str, ModuleType] = {}
_PYTHON_FALLBACK: dict[str, str] = {}  # key -> why the compiled loop is unavailable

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


def cache_dir() -> Path:
    """The directory holding the generated loop copies and their machine code."""
    env = os.environ.get("MFSMC_CACHE_DIR")
    if env:
        base = Path(env)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        base = (Path(xdg) if xdg else Path.home() / ".cache") / "mfsmc"
    path = base / f"kernels-{__version__}-numba{numba.__version__}"
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}"
        probe.touch()
        probe.unlink()
    except OSError:
        path = Path(tempfile.gettempdir()) / f"mfsmc-{os.getuid() if hasattr(os, 'getuid') else 'user'}" / path.name
        path.mkdir(parents=True, exist_ok=True)
    return path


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


@functools.cache
def _numerics_source_hash() -> str:
    """A hash of the sources compiled into a loop: Numba does not notice when an inlined callee changes."""
    root = Path(__file__).resolve().parents[1]
    folders = ("controllers", "simulation", "sensors", "actuators")  # everything a loop copy inlines
    files = [root / "_jit.py", *(p for folder in folders for p in sorted((root / folder).glob("*.py")))]
    return fingerprint(*(p.read_bytes() for p in files))


@dataclass(frozen=True)
class Pieces:
    """The sensor, estimator and actuator steps a loop binds (the ideal ones cost nothing)."""

    sense: Callable[..., float] = ideal_sense
    estimate: Callable[..., float] = no_estimate
    actuate: Callable[..., tuple[float, float]] = ideal_actuate


IDEAL = Pieces()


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


def _copy_path(key: str, prefix: str = "mfsmc_loop") -> Path:
    return cache_dir() / f"{prefix}_{key}.py"


def _load_copy(key: str, template: Path = _TEMPLATE, prefix: str = "mfsmc_loop") -> ModuleType:
    with _LOCK:
        if key in _MODULES:
            return _MODULES[key]
        name = f"{prefix}_{key}"
        path = _copy_path(key, prefix)
        if not path.exists():
            # Written once, atomically: Numba's cache trusts the file's time stamp.
            source = template.read_text(encoding="utf-8") + f"\n# kernel {key}\n"
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(source)
            os.replace(tmp, path)
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        _MODULES[key] = module
        return module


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
    u_arg = list(inspect.signature(loop).parameters).index("U")

    def run(*args: Any) -> int:
        U = args[u_arg]
        U[:] = np.nan  # a recorded input is always finite: the first NaN marks the end
        with np.errstate(all="ignore"):
            try:
                return loop(*args)
            except (OverflowError, ZeroDivisionError, ValueError):
                # Python raises where compiled code yields inf or NaN: the run diverged there.
                finite = np.isfinite(U).reshape(len(U), -1).all(axis=1)
                return len(U) if finite.all() else int(np.argmin(finite))

    return Kernel(run, compiled=False, key="python", reason=reason)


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

    def run(p_plant: np.ndarray, *rest: Any) -> int:
        running = bool(loop.signatures)  # a call that compiles (or loads) the shared loop is not time on it
        start = time.perf_counter()
        count = loop(np.concatenate((p_plant, extra)), *rest)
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


def _specialised_on_disk(key: str, prefix: str) -> bool:
    """Whether the loop specialised to ``key`` has machine code: compiled in this process, or in Numba's cache."""
    module = _MODULES.get(key)
    if module is None:
        if not _copy_path(key, prefix).exists():
            return False
        module = _load_copy(key, _CHANNELS_TEMPLATE if prefix == "mfsmc_channels" else _TEMPLATE, prefix)
    return has_machine_code(module.closed_loop)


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


_CHANNELS_TEMPLATE = Path(__file__).with_name("_channels_loop.py")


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


def channels_constants(plant: MultiChannelPlant, controller: Any) -> dict[str, Any]:
    """What a copy of the many-channel loop compiles in: the sizes and whether the law slides."""
    kind = controller.kind
    return {"NX": plant.state_size, "M": plant.channels, "MEMORY": kind.memory.size,
            "LAW_MEMORY": plant.channels * kind.memory.size, "SLIDING": kind.sliding, "ORDERS": plant.order,
            "OFFSETS": plant.offsets, "NTERMS": len(kind.term_slots),
            "TERM_SLOTS": kind.term_slots or (0,)}  # never read without terms, but Numba cannot type an empty tuple's item


def channels_key(plant: MultiChannelPlant, controller: Any, pieces: Pieces = IDEAL) -> str:
    """The fingerprint of the many-channel loop specialised to this plant, law and pieces."""
    gain = "constant" if plant.gain_function is None else python_function(plant.gain_function)
    return _channels_loop_key(controller, pieces, plant.order, plant.takes_params, python_function(plant.drift),
                              plant.gain_takes_params, gain, checked_functions(plant))  # fmt: skip


def _channels_loop_key(controller: Any, pieces: Pieces, *plant: object) -> str:
    return fingerprint(_numerics_source_hash(), __version__, numba.__version__, "channels", *plant,
                       controller.kernel_key(), controller.kind.memory.size, controller.kind.sliding,
                       (pieces.sense.__name__, pieces.estimate.__name__, pieces.actuate.__name__))  # fmt: skip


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


_BATCH_TEMPLATE = Path(__file__).with_name("_batch.py")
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
