"""Numba's internals, behind one door: the only module of mfsmc that touches ``numba.core``,
``numba.extending`` or LLVM code generation.

**Contract.** What the rest of mfsmc may use, and what each promises:

- :func:`stack_empty` (``size``, ``extra`` compile-time integers): an uninitialised float64 array of
  ``size + extra`` items in the caller's stack frame; its twin is ``np.empty(size + extra)``.
- :func:`call_by_address` / :func:`call_into_by_address`: call a compiled plant function whose
  machine-code address sits in the last items of its parameter array, with Numba's calling
  convention and the function's status not read (so the function must be unable to raise:
  :func:`may_raise`); their twins look the address up among the functions :func:`address_of`
  handed out and call the Python function.
- :func:`address_of`, :func:`may_raise`: a compiled overload's address and whether its code can
  return an exception (read from its LLVM listing).
- :func:`has_machine_code`: whether a cached dispatcher has machine code, in memory or on disk.
- :func:`loop_helper`: a small function the compiled loops call, compiled once per argument types with
  integer constants taken as plain integers, cached on disk and linked into each caller (LLVM inlines it);
  from Python it is the Python function itself, its own twin.
- ``NumbaError``, ``CPUDispatcher``, :func:`typing_context`: Numba's error base, its dispatcher
  type and the CPU typing context, re-exported so that no other module imports ``numba.core``.

:data:`PYTHON_TWINS` maps each intrinsic to its pure-Python twin; ``mfsmc._jit.pure_python`` swaps
them in, so that every loop runs in Python too, and the tests run both and compare
(``tests/internals_test.py``). A Numba release that changes one of these promises fails those
tests, not a user's run.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
from numba import types as nbtypes
from numba.core import cgutils
from numba.core.errors import NumbaError
from numba.core.registry import CPUDispatcher, cpu_target
from numba.extending import intrinsic, register_jitable

__all__ = ["BY_ADDRESS", "INTO_BY_ADDRESS", "PYTHON_TWINS", "CPUDispatcher", "NumbaError", "address_of",
           "call_by_address", "call_into_by_address", "has_machine_code", "loop_helper", "may_raise", "stack_empty",
           "typing_context"]  # fmt: skip


_F = TypeVar("_F", bound=Callable[..., Any])


def has_machine_code(dispatcher: Any) -> bool:
    """Whether a ``cache=True`` dispatcher has machine code: compiled in this process, or in its on-disk cache's
    index (read without compiling; any failure to read it counts as none)."""
    if dispatcher.signatures:
        return True
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except (AttributeError, OSError, EOFError, pickle.UnpicklingError):
        return False


def loop_helper(fn: _F) -> _F:
    """Make ``fn`` callable from the compiled loops, compiled apart; return ``fn`` itself.

    Numba compiles it once per argument types and caches the machine code on
    disk; a caller links it and LLVM inlines it, so a call costs nothing at
    run time, while a new loop does not retype and re-lower its body at each
    call site (as ``inline="always"`` does). Integer constants arrive as
    plain integers (``int64``, not one literal type per value): a size passed
    as a loop's compile-time constant compiles the helper once, not once per
    value. It has no Python entry of its own (none compiled): from Python,
    ``fn`` runs as written.
    """
    register_jitable(cache=True, error_model="numpy", no_cpython_wrapper=True, no_cfunc_wrapper=True)(fn)
    return fn


def typing_context() -> Any:
    """Numba's CPU typing context (to ask whether Numba already knows a value's type)."""
    return cpu_target.typing_context


@intrinsic
def stack_empty(typingctx: Any, size: Any, extra: Any) -> Any:
    """An uninitialised float64 array of ``size + extra`` items on the stack.

    Both arguments must be compile-time integer constants. Unlike
    ``np.empty``, the array lives in the caller's frame, so LLVM keeps its
    items in registers: the closed loop's state vectors cost no memory
    traffic. The array must not outlive the function that made it.
    """
    if not isinstance(size, nbtypes.IntegerLiteral) or not isinstance(extra, nbtypes.IntegerLiteral):
        return None
    count = size.literal_value + extra.literal_value
    array_type = nbtypes.Array(nbtypes.float64, 1, "C")

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        data = cgutils.alloca_once(builder, context.get_value_type(nbtypes.float64), size=count)
        array = context.make_array(array_type)(context, builder)
        itemsize = context.get_constant(nbtypes.intp, 8)
        context.populate_array(
            array,
            data=data,
            shape=cgutils.pack_array(builder, [context.get_constant(nbtypes.intp, count)]),
            strides=cgutils.pack_array(builder, [itemsize]),
            itemsize=itemsize,
            meminfo=None,
        )
        return array._getvalue()

    return array_type(size, extra), codegen


# A plant's function compiled alone, called through its address: f(t, x, p) on the data of x and p, or, for
# many channels, f(t, x, p, out) writing its values into out (the value returned is not used).
_F64P = nbtypes.CPointer(nbtypes.float64)
BY_ADDRESS = nbtypes.float64(nbtypes.float64, _F64P, _F64P)
INTO_BY_ADDRESS = nbtypes.float64(nbtypes.float64, _F64P, _F64P, _F64P)


@intrinsic
def call_by_address(typingctx: Any, t: Any, x: Any, p: Any) -> Any:
    """f(t, x, p) for the compiled function f whose address is the bits of p's last item.

    f has the signature :data:`BY_ADDRESS` and Numba's calling convention, and
    must be unable to raise (:func:`may_raise`): its status is not read, so
    that the call leaves the caller's loop without an exit. It is given the
    data of ``x`` and ``p``, the address slot included (f's view of p ends
    before it). One loop compiled with this call serves every such f.
    """
    if not isinstance(x, nbtypes.Array) or not isinstance(p, nbtypes.Array):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return _call_at(context, builder, signature, args, 1, BY_ADDRESS)

    return nbtypes.float64(t, x, p), codegen


@intrinsic
def call_into_by_address(typingctx: Any, t: Any, x: Any, p: Any, out: Any, back: Any) -> Any:
    """f(t, x, p, out), as :func:`call_by_address`, for f of signature :data:`INTO_BY_ADDRESS`.

    f's address is the bits of p's item ``len(p) - back`` (``back`` a
    compile-time constant ≥ 1: a loop carries one address per function at
    the end of p); f writes its values into ``out``.
    """
    arrays = (x, p, out)
    if not all(isinstance(a, nbtypes.Array) for a in arrays) or not isinstance(back, nbtypes.IntegerLiteral):
        return None

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return _call_at(context, builder, signature, args[:4], back.literal_value, INTO_BY_ADDRESS)

    return nbtypes.float64(t, x, p, out, back), codegen


def _call_at(context: Any, builder: Any, signature: Any, args: Any, back: int, callee: Any) -> Any:
    """Call the function of signature ``callee`` whose address is p[len(p) - back]: t, then the arrays' data."""
    t_value, *array_values = args
    arrays = [context.make_array(ty)(context, builder, v) for ty, v in zip(signature.args[1:], array_values, strict=False)]
    p_array = arrays[1]
    at = builder.sub(builder.extract_value(p_array.shape, 0), context.get_constant(nbtypes.intp, back))
    slot = builder.bitcast(builder.gep(p_array.data, [at]), context.get_value_type(nbtypes.int64).as_pointer())
    function_type = context.call_conv.get_function_type(callee.return_type, callee.args)
    function = builder.inttoptr(builder.load(slot), function_type.as_pointer())
    _, value = context.call_conv.call_function(
        builder, function, callee.return_type, callee.args, [t_value, *(a.data for a in arrays)]
    )
    return value


def address_of(dispatcher: Any, signature: Any = BY_ADDRESS) -> int:
    """The address of ``dispatcher``'s machine code for ``signature`` (Numba's calling convention)."""
    overload = dispatcher.overloads[signature.args]
    address = int(overload.library.get_pointer_to_function(overload.fndesc.llvm_func_name))
    _BEHIND[address] = dispatcher.py_func
    return address


def may_raise(dispatcher: Any, signature: Any = BY_ADDRESS) -> bool:
    """Whether ``dispatcher``'s machine code for ``signature`` can return an exception.

    Numba's calling convention hands a function a slot for the exception it
    raises; a function whose code never touches the slot cannot raise. Any use
    of it, or a code listing this cannot read, counts as "can raise".
    """
    overload = dispatcher.overloads[signature.args]
    code = str(overload.library.get_function(overload.fndesc.llvm_func_name))
    return code.count("%excinfo") != 1


def _stack_empty_python(size: int, extra: int) -> np.ndarray:
    return np.empty(size + extra)


# The Python functions behind the addresses address_of handed out, for the twins of the calls by address.
_BEHIND: dict[int, Callable[..., Any]] = {}


def _python_at(p: np.ndarray, back: int) -> Callable[..., Any]:
    bits = int(np.asarray(p[len(p) - back : len(p) - back + 1]).view(np.int64)[0])
    try:
        return _BEHIND[bits]
    except KeyError:
        raise ValueError(f"no function of address {bits:#x} was handed out by address_of") from None


def _call_by_address_python(t: float, x: np.ndarray, p: np.ndarray) -> float:
    return float(_python_at(p, 1)(t, x, p))


def _call_into_by_address_python(t: float, x: np.ndarray, p: np.ndarray, out: np.ndarray, back: int) -> float:
    return float(_python_at(p, back)(t, x, p, out))


# Pure-Python stand-ins for compiled intrinsics, used by pure_python().
PYTHON_TWINS: dict[int, Callable[..., Any]] = {
    id(stack_empty): _stack_empty_python,
    id(call_by_address): _call_by_address_python,
    id(call_into_by_address): _call_into_by_address_python,
}
