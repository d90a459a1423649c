"""Helpers around Numba: pure-Python twins and stable fingerprints of functions."""

from __future__ import annotations

import functools
import hashlib
import math
import sys
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc._internals import PYTHON_TWINS, CPUDispatcher, NumbaError, typing_context


class PerformanceWarning(UserWarning):
    """A computation runs far slower than it could (for example, in pure Python)."""


def python_function(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The plain Python function behind a Numba dispatcher (or ``fn`` itself)."""
    return fn.py_func if isinstance(fn, CPUDispatcher) else fn


def pure_python(fn: Callable[..., Any], _memo: dict[int, Any] | None = None) -> Callable[..., Any]:
    """A copy of ``fn`` that runs in plain Python all the way down.

    Numba dispatchers that ``fn`` reaches through its globals or closure are
    replaced, recursively, by their pure-Python functions, so the copy calls no
    compiled code. The copy is the reference twin of a compiled function: the
    tests check that both agree.

    Parameters
    ----------
    fn : callable
        A Python function or a Numba dispatcher.

    Returns
    -------
    callable
        A plain Python function computing the same thing.
    """
    memo = {} if _memo is None else _memo
    func = python_function(fn)
    if not isinstance(func, types.FunctionType):
        return func
    if id(func) in memo:
        return memo[id(func)]
    names = _referenced_names(func.__code__)
    new_globals = dict(func.__globals__)
    twin = types.FunctionType(func.__code__, new_globals, func.__name__, func.__defaults__, func.__closure__)
    memo[id(func)] = twin
    for name in names:
        value = func.__globals__.get(name)
        if isinstance(value, CPUDispatcher):
            new_globals[name] = pure_python(value, memo)
        elif id(value) in PYTHON_TWINS:
            new_globals[name] = PYTHON_TWINS[id(value)]
    if func.__closure__:
        cells = []
        for cell in func.__closure__:
            value = cell.cell_contents
            cells.append(types.CellType(pure_python(value, memo) if isinstance(value, CPUDispatcher) else value))
        twin = types.FunctionType(func.__code__, new_globals, func.__name__, func.__defaults__, tuple(cells))
        memo[id(func)] = twin
    return twin


def jit_copy(fn: Callable[..., Any], _memo: dict[int, Any] | None = None, **options: Any) -> Any:
    """``fn`` compiled by Numba, together with the plain functions of its own that it calls.

    Numba compiles a function but not the plain Python functions it calls:
    a drift that calls a helper of its module would not compile. Here every
    plain Python function that ``fn`` reaches through its globals or closure,
    and that Numba does not already know (as it knows ``math.sin``), is
    compiled too, recursively, in a copy of ``fn`` that calls the compiled
    helpers; ``fn`` itself and its module are left as they are. The mirror of
    :func:`pure_python`.

    Parameters
    ----------
    fn : callable
        A Python function (a Numba dispatcher is returned as it is).
    **options
        Passed to ``numba.njit`` for ``fn`` and each helper.

    Examples
    --------
    >>> def spring(x):
    ...     return 2.0 * x
    >>> def drift(t, x):
    ...     return -spring(x[0])
    >>> jit_copy(drift)(0.0, np.array([1.5]))
    -3.0
    """
    import numba

    if isinstance(fn, CPUDispatcher) or not isinstance(fn, types.FunctionType):
        return fn
    memo = {} if _memo is None else _memo
    if id(fn) in memo:
        return memo[id(fn)]

    def unknown_to_numba(value: object) -> bool:
        if not isinstance(value, types.FunctionType):
            return False
        try:
            typing_context().resolve_value_type(value)
        except (ValueError, TypeError, NumbaError):
            return True
        return False

    # The copy is made and registered before its helpers, so that recursive helpers find it.
    new_globals = dict(fn.__globals__)
    cells = tuple(types.CellType(c.cell_contents) for c in fn.__closure__) if fn.__closure__ else None
    copy = types.FunctionType(fn.__code__, new_globals, fn.__name__, fn.__defaults__, cells)
    copy.__qualname__ = fn.__qualname__
    compiled = numba.njit(copy, **options)
    memo[id(fn)] = compiled
    for name in _referenced_names(fn.__code__):
        if unknown_to_numba(fn.__globals__.get(name)):
            new_globals[name] = jit_copy(fn.__globals__[name], memo, **options)
    for cell in cells or ():
        if unknown_to_numba(cell.cell_contents):
            cell.cell_contents = jit_copy(cell.cell_contents, memo, **options)
    return compiled


_SUBSCRIPTS = {"BINARY_SUBSCR", "STORE_SUBSCR", "DELETE_SUBSCR", "BINARY_SLICE", "STORE_SLICE"}


def indices_in_bounds(fn: Callable[..., Any], sizes: dict[int, int]) -> bool:
    """Whether every index ``fn`` takes is proven in bounds from its byte code alone.

    Numba's compiled code does not check indices: a read past an array's end
    returns whatever lies in memory there. A function passes when each of its
    array arguments (positional index → size, in ``sizes``) is used only as
    ``a[c]`` with an integer literal ``-size ≤ c < size``, it indexes nothing
    else, the plain functions it reaches (its helpers) index nothing at all,
    and none of them raises an exception of its own. Anything this cannot
    read — an index computed at run time, an array passed on or aliased, a
    slice, a table of the module's, an opcode of another Python — fails the
    proof, and the caller compiles ``fn`` with Numba's bounds check instead.

    Examples
    --------
    >>> def drift(t, x):
    ...     return -x[0] - 0.5 * x[1]
    >>> def late(t, x):
    ...     return x[2] if t > 0.5 else -x[0]
    >>> indices_in_bounds(drift, {1: 2}), indices_in_bounds(late, {1: 2}), indices_in_bounds(late, {1: 3})
    (True, False, True)
    """
    func = python_function(fn)
    if not isinstance(func, types.FunctionType):
        return False
    code = func.__code__
    names = {code.co_varnames[i]: size for i, size in sizes.items() if i < code.co_argcount}
    return _code_in_bounds(code, names) and _helpers_index_nothing(func, {id(func)})


def _code_in_bounds(code: types.CodeType, arrays: dict[str, int]) -> bool:
    import dis

    ops = [i for i in dis.get_instructions(code) if i.opname not in ("CACHE", "EXTENDED_ARG", "NOP")]
    proven: set[int] = set()  # positions of the subscripts proven in bounds
    for at, ins in enumerate(ops):
        if ins.opname.startswith("LOAD_FAST") and ins.argval in arrays:
            size = arrays[ins.argval]
            pattern = ops[at + 1 : at + 3]
            const = pattern[0].argval if len(pattern) == 2 and pattern[0].opname == "LOAD_CONST" else None
            if not (isinstance(const, int) and not isinstance(const, bool) and -size <= const < size
                    and pattern[1].opname == "BINARY_SUBSCR"):  # fmt: skip
                return False
            proven.add(at + 2)
        elif ins.opname.startswith(("STORE_FAST", "DELETE_FAST", "LOAD_CLOSURE", "LOAD_DEREF")) and (
            ins.argval in arrays or (isinstance(ins.argval, tuple) and set(ins.argval) & set(arrays))
        ):
            return False
        elif ins.opname.startswith("LOAD_FAST") and isinstance(ins.argval, tuple) and set(ins.argval) & set(arrays):
            return False  # a superinstruction loading an array with another value
        elif (ins.opname in _SUBSCRIPTS or (ins.opname == "BINARY_OP" and "[" in (ins.argrepr or ""))) and at not in proven:
            return False
        elif ins.opname == "RAISE_VARARGS":  # an exception of its own: the guarded build stops the run there
            return False
    return all(_code_in_bounds(c, {}) for c in code.co_consts if isinstance(c, types.CodeType))


def _helpers_index_nothing(func: types.FunctionType, seen: set[int]) -> bool:
    """Whether the plain (or Numba-compiled) functions ``func`` reaches index nothing, recursively."""
    values = [func.__globals__.get(name) for name in _referenced_names(func.__code__)]
    values += [cell.cell_contents for cell in func.__closure__ or ()]
    for value in values:
        helper = python_function(value)
        if not isinstance(helper, types.FunctionType) or id(helper) in seen or _is_library(helper):
            continue
        seen.add(id(helper))
        if not (_code_in_bounds(helper.__code__, {}) and _helpers_index_nothing(helper, seen)):
            return False
    return True


def _is_library(fn: types.FunctionType) -> bool:
    """A function of NumPy's, Numba's or the standard library's: Numba compiles its own version of those."""
    module = fn.__module__ or ""
    return module.split(".")[0] in ("numpy", "numba", "math", "cmath", "builtins")


def _referenced_names(code: types.CodeType) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _referenced_names(const)
    return names


def fingerprint(*objects: object) -> str:
    """A hash of functions and values that is stable across processes.

    Functions are hashed by their byte code, constants, and the values they
    reach through closures and globals (recursively), so editing a function,
    or a constant it uses, changes its fingerprint.

    Examples
    --------
    >>> def f(t, x):
    ...     return -x[0]
    >>> def g(t, x):
    ...     return -2.0 * x[0]
    >>> fingerprint(f) == fingerprint(f), fingerprint(f) == fingerprint(g)
    (True, False)
    """
    digest = hashlib.sha256()
    seen: set[int] = set()
    for obj in objects:
        _feed(digest, obj, seen)
    return digest.hexdigest()[:20]


@functools.cache
def package_fingerprint() -> str:
    """A hash of mfsmc's own source files: anything computed by other code has another one."""
    root = Path(__file__).resolve().parent
    files = sorted(root.rglob("*.py"))
    return fingerprint(*((p.relative_to(root).as_posix(), p.read_bytes()) for p in files))


def _feed(digest: Any, obj: object, seen: set[int]) -> None:
    obj = python_function(obj) if isinstance(obj, CPUDispatcher) else obj
    while callable(obj) and hasattr(obj, "__wrapped__"):  # functools wrappers (lru_cache, wraps)
        obj = obj.__wrapped__
    if isinstance(obj, types.FunctionType):
        if id(obj) in seen:
            digest.update(b"<recursion>")
            return
        seen.add(id(obj))
        digest.update(obj.__qualname__.encode())
        own = _own_source(obj.__module__)
        if own is not None:  # mfsmc's own: its module's source stands for its code and the module's constants
            digest.update(own)
        else:
            _feed_code(digest, obj.__code__)
        for cell in obj.__closure__ or ():
            _feed(digest, cell.cell_contents, seen)
        for name in sorted(_referenced_names(obj.__code__)):
            if name in obj.__globals__:
                value = obj.__globals__[name]
                if own is not None and not _foreign_function(value, obj.__module__):
                    continue
                digest.update(name.encode())
                _feed(digest, value, seen)
    elif isinstance(obj, types.ModuleType):
        digest.update(b"module:" + obj.__name__.encode())
    elif isinstance(obj, np.ndarray):
        digest.update(str(obj.dtype).encode() + str(obj.shape).encode() + obj.tobytes())
    elif isinstance(obj, float) and math.isnan(obj):
        digest.update(b"nan")
    elif isinstance(obj, bool | int | float | complex | str | bytes | type(None)):
        digest.update(type(obj).__name__.encode() + repr(obj).encode())
    elif isinstance(obj, tuple | list):
        digest.update(b"(")
        for item in obj:
            _feed(digest, item, seen)
        digest.update(b")")
    elif isinstance(obj, dict):
        digest.update(b"{")
        for key in sorted(obj, key=repr):
            _feed(digest, key, seen)
            _feed(digest, obj[key], seen)
        digest.update(b"}")
    elif isinstance(obj, types.BuiltinFunctionType | type):
        digest.update(f"{getattr(obj, '__module__', '')}.{obj.__qualname__}".encode())
    else:
        # Unknown objects hash by identity: correct, but not reused across processes.
        digest.update(f"{type(obj).__qualname__}@{id(obj)}".encode())


@functools.cache
def _own_source(module: str | None) -> bytes | None:
    """The hash of the source file of one of mfsmc's modules (None for any other module).

    A function of mfsmc's is fingerprinted by its module's source rather than
    by walking its code and globals: the same answer as long as the file is
    unchanged (module constants are in it), computed once per process
    instead of at every run.
    """
    if module is None or (module != "mfsmc" and not module.startswith("mfsmc.")):  # None: code run by exec
        return None
    path = getattr(sys.modules.get(module), "__file__", None)
    return None if path is None else hashlib.sha256(Path(path).read_bytes()).digest()


def _foreign_function(value: object, module: str) -> bool:
    """Whether a global that a function of ``module`` reads is a function of another module.

    The other globals of mfsmc's own functions (layouts, codes, constants) are
    fixed by their module's source.
    """
    value = python_function(value) if isinstance(value, CPUDispatcher) else value
    return isinstance(value, types.FunctionType) and value.__module__ != module


def _feed_code(digest: Any, code: types.CodeType) -> None:
    digest.update(code.co_code)
    digest.update(repr(code.co_names).encode() + repr(code.co_varnames).encode())
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            _feed_code(digest, const)
        else:
            digest.update(repr(const).encode())


def inline_step(step: Callable[..., float]) -> Callable[..., float]:
    """The law's step compiled to be inlined into a loop, as the drift is.

    A loop that calls a step of a module Python cannot import again (a
    notebook, code run with exec) would otherwise keep a reference to that
    module in its cached machine code, and a later process could not load it.
    The copy is made once per fingerprint of the step: a step whose code or
    globals changed gets a copy of its own, as its loop gets a key of its own.
    """
    return _inline_copy(step, fingerprint(step))


@functools.cache
def _inline_copy(step: Callable[..., float], key: str) -> Callable[..., float]:
    return jit_copy(python_function(step), error_model="numpy", inline="always")  # type: ignore[no-any-return]
