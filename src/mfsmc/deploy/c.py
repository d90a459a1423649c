"""C99 for a flight computer or a microcontroller: a law, its gains and its sample time in two files.

:func:`export_c` writes ``NAME.h`` and ``NAME.c``: no dynamic memory, no
mutable globals, the law's memory in a struct the caller owns::

    NAME_t c;
    NAME_init(&c);
    every Ts:  NAME_step(&c, meas, ref, u);

``meas`` and ``ref`` hold each channel's (x_i, ẋ_i, …, x_i^(n_i)), the
highest derivative read under the input still held, one channel after the
other; ``u`` receives the m inputs. The step is the law's own step written
in C (its kind's ``c_source``), over the very parameter array and initial
memory the Python law packs, which the file holds as constants; the layouts'
slot names become the C enums ``P_<name>`` and ``M_<name>``. So the C law
computes what :meth:`~mfsmc.controllers.base.SampledLaw.step` computes, to
rounding (the tests hold it to 1e-12 in double).

A ``float`` build is for processors without a double-precision unit: every
constant and operation is single precision.

Fit for a flight stack (each point is held by a test): the law's state is the
struct's, the files keep only constant tables, so instances are independent;
no loop depends on the data (each runs over the channels or a channel's
order); the step calls no libm function but ``sqrt`` and ``fabs`` (``sqrtf``
and ``fabsf``), the boundary layer's e^{−λ·Ts} being a constant of the file,
worked out in double when it was written; a non-finite measurement or
reference makes the step hold its last input and say so.
"""

from __future__ import annotations

import math
import os
import re
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc._output import output_directory
from mfsmc._version import __version__
from mfsmc.controllers import law
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.channels import MultiChannelLaw, PerChannel
from mfsmc.controllers.model_free import MultiChannelModelFreeSMC
from mfsmc.controllers.registry import c_source

REALS = ("double", "float")


@dataclass(frozen=True)
class Target:
    """A processor the law is exported for: its compiler, its flags and the precision it runs the law in.

    ``-ffp-contract=off`` on every target: no multiply-add is fused, so each
    operation rounds as the C reads (the float build on a core then computes
    bit for bit what it computes on the host, the float32 twin of the law).
    ``-fno-math-errno`` lets sqrt and fabs be the FPU's own instructions.
    """

    name: str
    compiler: str
    flags: tuple[str, ...]
    reals: tuple[str, ...]  # the precisions it runs the law in, its default first
    about: str


COMMON_FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fno-math-errno")
TARGETS = {
    "host": Target("host", "cc", COMMON_FLAGS, ("double", "float"), "this computer, or any core with a double unit"),
    "cortex-m4f": Target("cortex-m4f", "arm-none-eabi-gcc", ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16",
                                                             "-mfloat-abi=hard", *COMMON_FLAGS), ("float",),  # fmt: skip
                         "a Cortex-M4F: its FPU is single precision only, a double would be a software routine"),
    "cortex-m7": Target("cortex-m7", "arm-none-eabi-gcc", ("-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16",
                                                           "-mfloat-abi=hard", *COMMON_FLAGS), ("double", "float"),  # fmt: skip
                        "a Cortex-M7 with the double-precision FPU (fpv5-d16), which runs float too"),
}


def host_compiler() -> str | None:
    """The path of this computer's C compiler (``cc``, else ``gcc``), or None."""
    return shutil.which(TARGETS["host"].compiler) or shutil.which("gcc")


def target_real(target: str, real: str | None) -> str:
    """The precision of a build for ``target``: ``real``, or the target's own when None; a ValueError when it cannot run it."""
    if target not in TARGETS:
        raise ValueError(f"target must be one of {tuple(TARGETS)}, got {target!r}")
    spec = TARGETS[target]
    if real is None:
        return spec.reals[0]
    if real not in REALS:
        raise ValueError(f"real must be one of {REALS}, got {real!r}")
    if real not in spec.reals:
        raise ValueError(f"real={real!r} does not suit target {target!r}, {spec.about}; export it in "
                         f"{' or '.join(spec.reals)}")  # fmt: skip
    return real


C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "_Bool _Complex _Imaginary".split()
)
MATH = {"double": ("sqrt", "fabs"), "float": ("sqrtf", "fabsf")}  # the only libm functions the step may call
HELD = 1  # what NAME_step returns when a non-finite input made it hold its last u (0: a step)


def export_c(controller: SampledLaw, directory: str | os.PathLike[str], ts: float, *, name: str = "mfsmc_controller",
             real: str | None = None, target: str | None = None, source: str | None = None,
             force: bool = False) -> list[Path]:  # fmt: skip
    """Write the law as C99: ``directory/NAME.h`` and ``directory/NAME.c`` (and ``NAME.mk`` for a ``target``).

    Parameters
    ----------
    controller : SampledLaw
        The law, of one channel or many (a law whose step calls Python
        functions, as a model-based law's model, cannot be written in C).
    directory : path
        Where to write; mfsmc's own files there are replaced, nothing else is
        touched, and a directory holding other files is refused unless
        ``force`` (the files then go beside them, never over them).
    ts : float
        The sample time Ts > 0 the step is called at (the dt of every sample).
    name : str
        A C identifier: the files, the struct type ``NAME_t``, the functions
        ``NAME_init`` and ``NAME_step`` and the macros ``NAME_*``.
    real : {"double", "float"}, optional
        The floating-point type of the interface and of every operation; by
        default the target's (double without a target).
    target : {"host", "cortex-m4f", "cortex-m7"}, optional
        The processor: it sets the default precision (float on a Cortex-M4F,
        whose FPU is single precision only: ``real="double"`` is refused
        there), and a Makefile fragment ``NAME.mk`` is written beside the
        files with its compiler and flags (``NAME_CC``, ``NAME_CFLAGS``,
        ``NAME_SRC``, ``NAME_INCLUDE``).
    source : str, optional
        Where the law came from (a scenario file), named in the files' comment.
    force : bool
        Write into a directory that holds files mfsmc did not write.

    Returns
    -------
    list of pathlib.Path
        The header and the source (and the Makefile fragment).

    Examples
    --------
    >>> import tempfile
    >>> from mfsmc import ModelFreeSMC
    >>> out = tempfile.mkdtemp()
    >>> [p.name for p in export_c(ModelFreeSMC(2, lam=20.0, eta=0.1), out, ts=1e-3)]
    ['mfsmc_controller.h', 'mfsmc_controller.c']
    """
    real = target_real(target or "host", real)
    files = dict(zip((f"{name}.h", f"{name}.c"), c_code(controller, ts, name=name, real=real, source=source), strict=True))
    if target is not None:
        files[f"{name}.mk"] = makefile_fragment(name, target, real)
    with output_directory(directory, force) as stage:
        for file, text in files.items():
            (stage / file).write_text(text, encoding="utf-8")
    return [Path(directory) / file for file in files]


def makefile_fragment(name: str, target: str, real: str) -> str:
    """The text of ``NAME.mk``: what a Makefile includes to build the law for ``target``.

    Examples
    --------
    >>> print(makefile_fragment("pitch", "cortex-m4f", "float").splitlines()[4])
    PITCH_CC ?= arm-none-eabi-gcc
    """
    spec, upper = TARGETS[target], name.upper()
    return f"""# {name}.mk: generated by mfsmc {__version__}, the {real} build of {name} for {target}
# ({spec.about}). In a Makefile: include path/to/{name}.mk, then compile $({upper}_SRC) with
# $({upper}_CC) $({upper}_CFLAGS) and add $({upper}_INCLUDE) where {name}.h is included.
{upper}_DIR := $(dir $(lastword $(MAKEFILE_LIST)))
{upper}_CC ?= {spec.compiler}
{upper}_CFLAGS := {" ".join(spec.flags)}
{upper}_SRC := $({upper}_DIR){name}.c
{upper}_INCLUDE := -I$({upper}_DIR)
"""


def c_code(controller: SampledLaw, ts: float, *, name: str = "mfsmc_controller", real: str = "double",
           source: str | None = None) -> tuple[str, str]:  # fmt: skip
    """The text of ``NAME.h`` and ``NAME.c`` that :func:`export_c` writes (nothing is written)."""
    _check_name(name)
    if real not in REALS:
        raise ValueError(f"real must be one of {REALS}, got {real!r}")
    if not (isinstance(ts, int | float) and not isinstance(ts, bool) and math.isfinite(ts) and ts > 0):
        raise ValueError(f"ts must be a finite number > 0 (the sample time in seconds), got {ts!r}")
    kind = _exportable(controller)
    channels = controller.channels if isinstance(controller, MultiChannelLaw) else 1
    orders = tuple(controller.order) if isinstance(controller, MultiChannelLaw) else (controller.order,)
    memory = controller.initial_state()
    lit = _literal_maker(real)
    upper = name.upper()
    meas_length = sum(n + 1 for n in orders)
    math_used = " and ".join(MATH[real][::-1])
    origin = f"from {source}" if source else "from a law built in Python"
    about = _comment(f"{name}: generated by mfsmc {__version__} {origin}; regenerate it rather than edit it.\n\n"
                     f"{controller!r}\nsampled every Ts = {ts!r} s.")  # fmt: skip
    header = f"""{about}
#ifndef {upper}_H
#define {upper}_H

/* For a flight stack:
 * - state: all of it is in the {name}_t the caller owns; the files hold no mutable global, only constant tables. Laws
 *   in separate structs may run in separate threads or interrupts; one struct must not be stepped from two at once.
 * - timing: no loop depends on the data; each runs over the channels or a channel's order, constants of the files.
 *   Branches choose between straight-line paths, so the longest of them bounds the step.
 * - libm: the step calls no function but {math_used}; the boundary layer's e^(-lambda Ts) is a constant of the file.
 * - a NaN or an infinite value in meas or ref: the step holds its last inputs and returns {upper}_HELD (below).
 */

typedef {real} {name}_real_t;

#define {upper}_TS {lit(ts)} /* the sample time, s: call {name}_step once per Ts */
#define {upper}_CHANNELS {channels} /* m, the inputs u written by a step */
#define {upper}_MEAS_LENGTH {meas_length} /* meas and ref: (x_i, ..., x_i^(n_i)) of each channel, n = {orders} */

/* The law's memory (u_{{k-1}} and the terms of the last sample, {kind.memory.size} slots per channel) and the sample count. */
typedef struct {{
    {name}_real_t memory[{memory.size}];
    unsigned long k;
}} {name}_t;

/* The state at k = 0. */
void {name}_init({name}_t *c);

#define {upper}_OK 0 /* what {name}_step returns after a step */
#define {upper}_HELD {HELD} /* ... after a sample it held: a value of meas or ref was NaN or infinite */

/* One sample: meas is measured under the input still held, u receives the {channels} input(s) to apply until the next.
   If a value of meas or ref is NaN or infinite, u receives the inputs of the last step, the law's memory is left as it
   was (the sample counts, the law does not see it), and the step returns {upper}_HELD; otherwise {upper}_OK. */
int {name}_step({name}_t *c, const {name}_real_t *meas, const {name}_real_t *ref, {name}_real_t *u);

/* The input(s) actually applied since the last step, when the actuator did not apply what the law asked (a lag,
   a saturation, a rotor speed measured): the u_{{k-1}} of the next step's time-delay estimate. */
void {name}_set_applied({name}_t *c, const {name}_real_t *u);

#endif
"""
    sqrt, fabs = MATH[real]
    parts = [
        about,
        f'#include "{name}.h"',
        "#include <math.h>",
        "",
        f"#define mfsmc_real_t {name}_real_t",
        "#define MFSMC_R(x) " + ("x" if real == "double" else "x##f") + " /* a constant of the law's precision */",
        f"#define MFSMC_SQRT {sqrt}",
        f"#define MFSMC_FABS {fabs}",
        f"#define MFSMC_PI MFSMC_R({math.pi!r})",
        f"#define MFSMC_TS {lit(ts)}",
        "",
        _enum("the switching functions' codes", {f"MFSMC_{k}": getattr(law, k) for k in
              ("SIGN", "SAT", "BOUNDARY_LAYER", "NO_SWITCHING", "SUPER_TWISTING")}),  # fmt: skip
        _enum("the parameter array's slots", {f"P_{n}": i for i, n in enumerate(kind.parameters.names)}  # type: ignore[union-attr]
              | {"P_SIZE": kind.parameters.size}),  # type: ignore[union-attr]
        _enum("one channel's memory slots", {f"M_{n}": i for i, n in enumerate(kind.memory.names)}
              | {"M_SIZE": kind.memory.size}),  # fmt: skip
    ]
    p = controller.parameters
    if isinstance(controller, MultiChannelLaw):
        parts += [_enum("the many-channel law's parameter layout", {"V_CHANNELS": law.V_CHANNELS, "V_STRIDE": law.V_STRIDE,
                                                                     "V_BLOCKS": law.V_BLOCKS}),  # fmt: skip
                  f"#define MFSMC_M {channels}",
                  f"#define MFSMC_STRIDE {_stride(controller)}",
                  f"static const int MFSMC_ORDERS[{channels}] = {{{', '.join(map(str, orders))}}};", ""]  # fmt: skip
    parts += [_array("P", p, _parameter_names(controller, kind.parameters.names), lit,  # type: ignore[union-attr]
                     "the law's parameters"),
              _array("MEMORY0", memory, _memory_names(kind.memory.names, channels), lit, "the memory at k = 0"),
              _layer_decay(controller, kind, ts, lit), c_source("common.c"), kind.c_source]  # fmt: skip
    if isinstance(controller, MultiChannelModelFreeSMC):
        parts.append(c_source("model_free_vector.c"))
        call = "    mfsmc_vector_step(P, c->memory, meas, ref, t, MFSMC_TS, u);"
    elif isinstance(controller, PerChannel):
        call = """    int ch, o = 0;
    for (ch = 0; ch < MFSMC_M; ch++) {
        u[ch] = mfsmc_law_step(P + ch * MFSMC_STRIDE, c->memory + ch * M_SIZE, meas + o, ref + o, t, MFSMC_TS);
        o += MFSMC_ORDERS[ch] + 1;
    }"""
    else:
        call = "    u[0] = mfsmc_law_step(P, c->memory, meas, ref, t, MFSMC_TS);"
    parts.append(f"""void {name}_init({name}_t *c)
{{
    int i;
    for (i = 0; i < {memory.size}; i++) {{
        c->memory[i] = MEMORY0[i];
    }}
    c->k = 0;
}}

int {name}_step({name}_t *c, const mfsmc_real_t *meas, const mfsmc_real_t *ref, mfsmc_real_t *u)
{{
    mfsmc_real_t t = (mfsmc_real_t)c->k * MFSMC_TS;
    int i, finite = 1;
    for (i = 0; i < {meas_length}; i++) {{ /* v - v is 0 for a finite v, NaN for NaN and +-inf: no libm, no early exit */
        finite &= (meas[i] - meas[i] == MFSMC_R(0.0)) & (ref[i] - ref[i] == MFSMC_R(0.0));
    }}
    c->k++;
    if (!finite) {{
        for (i = 0; i < {channels}; i++) {{
            u[i] = c->memory[i * M_SIZE + M_u_prev];
        }}
        return {upper}_HELD;
    }}
{call}
    return {upper}_OK;
}}

void {name}_set_applied({name}_t *c, const mfsmc_real_t *u)
{{
    int i;
    for (i = 0; i < {channels}; i++) {{
        c->memory[i * M_SIZE + M_u_prev] = u[i];
    }}
}}
""")
    return header, "\n".join(parts)


def _check_name(name: object) -> None:
    if not (isinstance(name, str) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name)) or name in C_KEYWORDS:
        raise ValueError(f"name must be a C identifier (letters, digits and _, not starting with a digit, "
                         f"not a C keyword), got {name!r}")  # fmt: skip


def _exportable(controller: object) -> object:
    """The law's kind, when the law can be written in C; else a ValueError naming why not."""
    if not isinstance(controller, SampledLaw):
        raise TypeError(f"controller must be an mfsmc law (ModelFreeSMC, TDC, PID, …), got {type(controller).__name__}")
    kind = controller.kind
    callbacks = sorted(k for k, v in getattr(controller, "_arguments", {}).items() if callable(v))
    if callbacks:
        raise ValueError(f"law {kind.name!r} calls Python function(s) {', '.join(callbacks)} at every sample, which "
                         "cannot be expressed in C; export a model-free law (model_free, tdc, ipid, pid) instead")  # fmt: skip
    if not kind.c_source or kind.parameters is None:
        raise ValueError(f"law {kind.name!r} has no C form (its kind gives no c_source and parameters)")
    if isinstance(controller, MultiChannelLaw) and not isinstance(controller, MultiChannelModelFreeSMC | PerChannel):
        raise ValueError(f"{type(controller).__name__} has no C form: the many-channel model-free law and PerChannel do")
    return kind


def _layer_decay(controller: SampledLaw, kind: Any, ts: float, lit) -> str:  # type: ignore[no-untyped-def]
    """``mfsmc_layer_decay(lam, dt)``: e^{−λ·Ts} for each λ of the law, as constants worked out in double now.

    The boundary layer advances its width by the exact solution over a sample
    (eq. 55), φ_{k+1} = φ_∞ + (φ_k − φ_∞)·e^{−λ·Ts}. With Ts and every channel's λ
    constants of the file, so is the decay: the step calls no ``exp`` (a libm
    routine that differs between C libraries; the float build would not be the
    same on the host and on the target). The Python law's ``math.exp(-lam * dt)``
    in double is this very constant; the float build takes it rounded once.
    """
    names = list(kind.parameters.names)
    header = ("/* e^(-lambda Ts) of each lambda of the law, worked out in double when the file was written: the boundary\n"
              "   layer's step calls no exp. The step is only ever called with dt = MFSMC_TS. */\n"
              "static inline mfsmc_real_t mfsmc_layer_decay(mfsmc_real_t lam, mfsmc_real_t dt)\n{\n    (void)dt;\n")  # fmt: skip
    if "lam" not in names:
        return header + "    (void)lam;\n    return MFSMC_R(0.0); /* the law has no boundary layer */\n}\n"
    p, at = controller.parameters, names.index("lam")
    if isinstance(controller, MultiChannelModelFreeSMC):
        starts = [law.V_BLOCKS + c * _stride(controller) for c in range(controller.channels)]
    elif isinstance(controller, PerChannel):
        starts = [c * _stride(controller) for c in range(controller.channels)]
    else:
        starts = [0]
    *others, last = sorted({float(p[o + at]) for o in starts})
    tests = "".join(f"    if (lam == {lit(v)}) {{\n        return {lit(math.exp(-v * ts))};\n    }}\n" for v in others)
    unused = "" if others else "    (void)lam;\n"  # one λ: no test reads it
    return header + tests + unused + f"    return {lit(math.exp(-last * ts))}; /* lambda = {lit(last)} */\n}}\n"


def _stride(controller: MultiChannelLaw) -> int:
    if isinstance(controller, MultiChannelModelFreeSMC):
        return int(controller.parameters[law.V_STRIDE])
    return controller.parameters.size // controller.channels


def _parameter_names(controller: SampledLaw, names: Sequence[str]) -> list[str]:
    """What each entry of the parameter array is, for the comment beside it."""

    def block(prefix: str, size: int) -> list[str]:
        return [prefix + (names[i] if i < len(names) else f"coef[{i - len(names)}]") for i in range(size)]

    if isinstance(controller, MultiChannelModelFreeSMC):
        m, stride = controller.channels, _stride(controller)
        out = ["m", "stride"]
        for c in range(m):
            out += block(f"channel {c + 1}: ", stride)
        return out + [f"inv(Bbar)[{i}][{j}]" for i in range(m) for j in range(m)]
    if isinstance(controller, PerChannel):
        stride = _stride(controller)
        return [n for c in range(controller.channels) for n in block(f"channel {c + 1}: ", stride)]
    return block("", controller.parameters.size)


def _memory_names(names: Sequence[str], channels: int) -> list[str]:
    if channels == 1:
        return list(names)
    return [f"channel {c + 1}: {n}" for c in range(channels) for n in names]


def _literal_maker(real: str):  # type: ignore[no-untyped-def]
    """A function writing a number as a C constant of type ``real`` that reads back to the same value."""

    def literal(x: float) -> str:
        x = float(x)
        if math.isinf(x):
            return "INFINITY" if x > 0 else "-INFINITY"
        if math.isnan(x):
            raise ValueError("a law's constant is NaN; it cannot be written in C")
        text = repr(x) if real == "double" else str(np.float32(x))
        if not any(ch in text for ch in ".e"):
            text += ".0"
        return text if real == "double" else text + "f"

    return literal


def _enum(what: str, values: dict[str, int]) -> str:
    items = ",\n".join(f"    {k} = {v}" for k, v in values.items())
    return f"/* {what} */\nenum {{\n{items}\n}};\n"


def _array(name: str, values: np.ndarray, names: Sequence[str], lit, what: str) -> str:  # type: ignore[no-untyped-def]
    rows = ",\n".join(f"    {lit(v)} /* [{i}] {n} */" for i, (v, n) in enumerate(zip(values, names, strict=True)))
    return f"/* {what} */\nstatic const mfsmc_real_t {name}[{len(values)}] = {{\n{rows}\n}};\n"


def _comment(text: str) -> str:
    lines = text.replace("*/", "* /").splitlines()
    return "/*\n" + "\n".join(f" * {line}".rstrip() for line in lines) + "\n */"
