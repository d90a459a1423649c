"""The law's float32 twin: its exported float C, compiled for this computer, stepped where the law would be.

:func:`float32_twin` returns a copy of a law whose step is the ``real="float"``
C that :func:`~mfsmc.deploy.export_c` writes, built with the flags of every
target (``-O2 -ffp-contract=off -fno-math-errno``: no fused multiply-add, so
every operation rounds where the C says) and called through ``ctypes``. Its
arithmetic is then the microcontroller's, operation for operation: IEEE single
precision, no contraction, no libm but the exactly rounded ``sqrtf`` and
``fabsf``; the tests replay one run through the twin and through the same C on
an emulated Cortex-M4F and find the same bits (``tests/emulated_test.py``).

The loop around it stays in float64 (the plant, the sensor, the actuator):
``simulate(..., law_precision="float32")`` shows what the law does in single
precision in a loop that does not. The twin runs on the loops' pure-Python
twins (a compiled loop cannot call code built at run time and be cached
honestly), some tens of microseconds a sample.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import subprocess
import tempfile
from collections.abc import Callable
from dataclasses import replace as dataclass_replace
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.channels import MultiChannelLaw
from mfsmc.deploy.c import TARGETS, c_code, host_compiler

PRECISIONS = ("float64", "float32")
ERROR_LAWS = ("model_free", "tdc")  # the laws whose step reads the measurement only as its error from the reference


def float32_twin(law: SampledLaw, ts: float, errors: bool = False) -> SampledLaw:
    """A copy of ``law`` whose step is its exported float C, compiled for this computer.

    Parameters
    ----------
    law : SampledLaw
        Any law :func:`~mfsmc.deploy.export_c` can write (one channel or many).
    ts : float
        The sample time the C is written for (its ``MFSMC_TS``): the twin
        must be stepped every ``ts``, as the C would be.
    errors : bool
        Hand the C the errors instead: ``meas − ref``, worked out in float64
        before the rounding to float, and a zero reference. The model-free law
        and TDC read the measurement only through those differences, so in
        exact arithmetic nothing changes; in float32 the law no longer loses
        the error below the resolution of x itself (ulp(|x|): 7.6e-6 at
        |x| = 100). What a flight stack does by subtracting in its own
        precision before it calls ``NAME_step``.

    Returns
    -------
    SampledLaw
        Of a subclass of the law's class, with its parameters, memory layout,
        terms and ``repr`` inside ``Float32(...)``; ``replace`` makes a twin.

    Raises
    ------
    ValueError
        When the law cannot be written in C (as ``export_c`` says why).
    RuntimeError
        When there is no C compiler (``cc``) to build it.

    Examples
    --------
    >>> from mfsmc import ModelFreeSMC
    >>> law = ModelFreeSMC(2, lam=20.0, eta=0.1, input_gain=0.5)
    >>> twin = float32_twin(law, 1e-3)
    >>> repr(twin).startswith("Float32(ModelFreeSMC(order=2, lam=20.0")
    True
    >>> u64, u32 = law.step((0.1, 0.0, 0.0), (0.0, 0.0, 0.0), dt=1e-3), twin.step((0.1, 0.0, 0.0), (0.0, 0.0, 0.0), dt=1e-3)
    >>> u64, u32, u32 == float(np.float32(u32)), abs(u32 - u64) < 1e-6
    (-0.2, -0.20000000298023224, True, True)
    """
    if errors and law.kind.name not in ERROR_LAWS:
        raise ValueError(f"errors=True needs a law whose step reads only meas - ref ({', '.join(ERROR_LAWS)}); "
                         f"{law.kind.name!r} reads the measurement itself")  # fmt: skip
    header, source = c_code(law, ts, name="twin", real="float")
    library, digest = _library(header, source)
    step = _Step(library, law.kind.memory.size * (law.channels if isinstance(law, MultiChannelLaw) else 1), digest, errors)
    cls = _twin_class(type(law))
    twin: Any = object.__new__(cls)
    twin.__dict__.update({"_twin_of": law, "_twin_ts": ts, "_twin_step": step, "_twin_errors": errors})
    twin.__setstate__(law.__getstate__())  # a copy's own buffers, as copy.copy(law) has; no machine code's entry
    return twin


@functools.cache
def _twin_class(cls: type) -> type:
    """The subclass of a law's class whose instances step through the C (one per law class)."""
    many = issubclass(cls, MultiChannelLaw)

    def compiled_step(self: Any) -> Callable[..., Any]:
        return self._twin_step.many if many else self._twin_step.single

    def kernel_key(self: Any) -> tuple[object, ...]:
        return ("float32-twin", self._twin_step.digest, self._twin_errors, *self._twin_of.kernel_key())

    def replace(self: Any, **changes: Any) -> SampledLaw:
        return float32_twin(self._twin_of.replace(**changes), self._twin_ts, self._twin_errors)

    def __repr__(self: Any) -> str:
        return f"Float32({self._twin_of!r}{', errors=True' if self._twin_errors else ''})"

    def kind(self: Any) -> Any:  # the law's, but with no step of its own: the loops call compiled_step
        return dataclass_replace(self._twin_of.kind, batch_step=None, loop_step=None)

    body = {"compiled_step": property(compiled_step), "kernel_key": kernel_key, "replace": replace, "__repr__": __repr__,
            "kind": property(kind), "__doc__": f"{cls.__name__} stepped by its exported float C (mfsmc.deploy.float32_twin)."}  # fmt: skip
    if many:
        body["loop_step"] = property(compiled_step)
    return type(f"Float32{cls.__name__}", (cls,), body)


class _Step:
    """The C law's step over the loops' float64 arrays: each call copies the memory in and out, in float32."""

    def __init__(self, library: ctypes.CDLL, memory: int, digest: str, errors: bool = False) -> None:
        class State(ctypes.Structure):
            _fields_ = [("memory", ctypes.c_float * memory), ("k", ctypes.c_ulong)]

        self._library, self.digest, self._errors = library, digest, errors  # loaded while a step can be called
        self._state = State()  # the C's struct: scratch, the memory copied in and out at each call
        self._memory = np.ctypeslib.as_array(self._state.memory)
        self._call = library.twin_step  # one function object per library, shared: its types name no struct of ours
        self._call.restype = ctypes.c_int
        pointer = ctypes.POINTER(ctypes.c_float)
        self._call.argtypes = [ctypes.c_void_p, pointer, pointer, pointer]
        self._state_ref = ctypes.c_void_p(ctypes.addressof(self._state))
        self._pointer = pointer

    def many(self, p: np.ndarray, memory: np.ndarray, meas: np.ndarray, ref: np.ndarray, t: float, dt: float,
             u: np.ndarray) -> None:  # fmt: skip
        """``step(p, memory, meas, ref, t, dt, u)``: writes the m inputs into u (p, t and dt are the C's own)."""
        u[:] = self._run(memory, meas, ref, u.shape[0])

    def single(self, p: np.ndarray, memory: np.ndarray, meas: np.ndarray, ref: np.ndarray, t: float, dt: float) -> float:
        """``step(p, memory, meas, ref, t, dt) -> u`` of a law of one channel."""
        return float(self._run(memory, meas, ref, 1)[0])

    def _run(self, memory: np.ndarray, meas: np.ndarray, ref: np.ndarray, m: int) -> np.ndarray:
        self._memory[:] = memory  # float64 -> float32: the values the C holds (its own, rounded once when fed back)
        if self._errors:  # the difference in float64, then rounded: what the law reads, to the error's own precision
            m32, r32 = np.asarray(meas - ref, dtype=np.float32), np.zeros(ref.shape[0], dtype=np.float32)
        else:
            m32, r32 = np.ascontiguousarray(meas, dtype=np.float32), np.ascontiguousarray(ref, dtype=np.float32)
        u32 = np.zeros(m, dtype=np.float32)
        pointer = self._pointer
        self._call(self._state_ref, m32.ctypes.data_as(pointer), r32.ctypes.data_as(pointer), u32.ctypes.data_as(pointer))
        memory[:] = self._memory
        return u32.astype(np.float64)


@functools.lru_cache(maxsize=64)
def _library(header: str, source: str) -> tuple[ctypes.CDLL, str]:
    """The C ``source`` built as a shared library for this computer and loaded (once per source in a process),
    and the digest of its source."""
    compiler = host_compiler()
    if compiler is None:
        raise RuntimeError("the float32 twin needs a C compiler (cc or gcc) to build the law's exported float C")
    digest = hashlib.sha256(source.encode()).hexdigest()[:16]
    with tempfile.TemporaryDirectory(prefix="mfsmc-twin-", ignore_cleanup_errors=True) as tmp:
        folder = Path(tmp)
        (folder / "twin.h").write_text(header, encoding="utf-8")
        (folder / "twin.c").write_text(source, encoding="utf-8")
        library = folder / f"twin-{digest}.so"
        done = subprocess.run([compiler, *TARGETS["host"].flags, "-shared", "-fPIC", str(folder / "twin.c"), "-o",
                               str(library)], capture_output=True, text=True, check=False)  # fmt: skip
        if done.returncode != 0:
            raise RuntimeError(f"building the float32 twin failed: {done.stderr.strip()[-400:]}")
        loaded = ctypes.CDLL(str(library))  # mapped: the file may go with the folder
    return loaded, digest

