"""Numba's internals behind one door (mfsmc._internals): each promise, compiled and through its Python twin."""

from __future__ import annotations

import ast
from pathlib import Path

import numba
import numpy as np
import pytest
from numba.core import event

from mfsmc._internals import (
    BY_ADDRESS,
    INTO_BY_ADDRESS,
    address_of,
    call_by_address,
    call_into_by_address,
    has_machine_code,
    loop_helper,
    may_raise,
    stack_empty,
)
from mfsmc._jit import pure_python

SRC = Path(__file__).resolve().parents[1] / "src" / "mfsmc"


def spring(t, x, p):  # type: ignore[no-untyped-def]
    return -p[0] * x[0] - p[1] * x[1] + t


def spring_into(t, x, p, out):  # type: ignore[no-untyped-def]
    out[0] = -p[0] * x[0]
    out[1] = p[1] * x[1] + t
    return 0.0


def with_address(p: list[float], address: int, slots: int = 1) -> np.ndarray:
    """p with ``slots`` trailing items, the last one holding the address's bits."""
    out = np.array([*p, *[0.0] * slots])
    out[-1:] = np.array([address], dtype=np.int64).view(np.float64)
    return out


def test_stack_empty_gives_an_array_of_its_size_and_its_twin_computes_the_same() -> None:
    @numba.njit
    def squares(x):  # type: ignore[no-untyped-def]
        buf = stack_empty(3, 1)
        for i in range(4):
            buf[i] = x * i * i
        return buf[0] + buf[1] + buf[2] + buf[3], buf.size

    assert squares(2.0) == pure_python(squares)(2.0) == (28.0, 4)


def test_a_call_by_address_computes_the_function_and_so_does_its_twin() -> None:
    native = numba.njit(BY_ADDRESS, error_model="numpy")(spring)
    assert not may_raise(native, BY_ADDRESS)
    x, p = np.array([0.5, -2.0]), with_address([3.0, 0.25], address_of(native, BY_ADDRESS))

    @numba.njit
    def caller(t, x, p):  # type: ignore[no-untyped-def]
        return call_by_address(t, x, p)

    want = spring(0.1, x, p)  # -1.5 + 0.5 + 0.1
    assert caller(0.1, x, p) == want == pure_python(caller)(0.1, x, p) == pytest.approx(-0.9)


def test_a_call_into_by_address_writes_the_values_and_so_does_its_twin() -> None:
    native = numba.njit(INTO_BY_ADDRESS, error_model="numpy")(spring_into)
    x = np.array([0.5, -2.0])
    p = with_address([3.0, 0.25, 0.0], address_of(native, INTO_BY_ADDRESS))
    p[-2] = 123.0  # the slot before: a second function's, left alone (back = 1 reads the last)

    @numba.njit
    def caller(t, x, p):  # type: ignore[no-untyped-def]
        out = np.zeros(2)
        call_into_by_address(t, x, p, out, 1)
        return out[0], out[1]

    assert caller(1.0, x, p) == pure_python(caller)(1.0, x, p) == (-1.5, 0.5)


def test_may_raise_reads_whether_the_code_can_return_an_exception() -> None:
    def picky(t, x, p):  # type: ignore[no-untyped-def]
        if x[0] < 0.0:
            raise ValueError("negative")
        return x[0]

    assert may_raise(numba.njit(BY_ADDRESS)(picky), BY_ADDRESS)
    assert not may_raise(numba.njit(BY_ADDRESS, error_model="numpy")(spring), BY_ADDRESS)


def test_has_machine_code_in_memory() -> None:
    @numba.njit
    def twice(x):  # type: ignore[no-untyped-def]
        return 2.0 * x

    assert not has_machine_code(twice)  # not compiled, no cache: none
    twice(1.0)
    assert has_machine_code(twice)


def test_a_loop_helper_compiles_once_for_every_constant_size_is_cached_and_is_its_own_twin(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))

    def scale_into(source, target, size, factor):  # type: ignore[no-untyped-def]
        for i in range(size):
            target[i] = factor * source[i]

    assert loop_helper(scale_into) is scale_into  # from Python, the function as written

    @numba.njit
    def sizes(x):  # type: ignore[no-untyped-def]
        out = np.zeros(4)
        scale_into(x, out, 2, 3.0)  # three integer constants, and a size known at run time only
        scale_into(x[2:], out[2:], 1, -1.0)
        scale_into(x, out, 0, 7.0)
        scale_into(x[3:], out[3:], x.size - 3, 0.5)
        return out

    x = np.array([1.0, 2.0, 4.0, 8.0])
    with event.install_recorder("numba:compile") as rec:
        compiled = sizes(x)
    np.testing.assert_array_equal(compiled, [3.0, 6.0, -4.0, 4.0])
    np.testing.assert_array_equal(sizes.py_func(x), compiled)  # the same body in Python
    helper_compiles = [str(e.data["args"]) for _, e in rec.buffer
                       if e.is_start and e.data["dispatcher"].py_func is scale_into]  # fmt: skip
    assert len(helper_compiles) == 1, helper_compiles  # the sizes 2, 1, 0 and x.size - 3: one int64 signature
    assert "Literal" not in helper_compiles[0] and "int64" in helper_compiles[0]
    assert any("scale_into" in f.name for f in tmp_path.rglob("*.nbi"))  # its machine code cached on disk


def test_no_other_module_touches_numbas_internals() -> None:
    """Only mfsmc/_internals.py imports numba.core or numba.extending."""
    offenders = []
    for path in sorted(SRC.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) else [])  # fmt: skip
            if any(n.startswith(("numba.core", "numba.extending")) for n in names) and path.name != "_internals.py":
                offenders.append(str(path.relative_to(SRC)))
    assert offenders == []
