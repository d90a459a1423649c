"""The exported law on an emulated core, or compiled for this computer: its inputs, sample by sample, and its cost.

:func:`replay` builds an exported law with a small program (``emulated/replay.c``)
that steps it through recorded measurements and references and prints each
input's bits, and runs it: on the host (``target="host"``, the C compiler), or
on a Cortex-M under QEMU's system emulator (``"cortex-m4f"`` on the
``mps2-an386`` board, ``"cortex-m7"`` on ``mps2-an500``), the program started
by ``emulated/start.c`` and writing through ARM semihosting.

What a step costs is counted, not timed: QEMU runs with ``-icount shift=0``,
which makes the board's clock advance by exactly one nanosecond per guest
instruction, so the SysTick timer (25 MHz on these boards) ticks once every 40
instructions whatever the host is doing. The program counts the ticks of all
the recorded steps, less those of the same loop calling an empty function of
the step's shape, and checks the tick's size with a loop of known length
(:attr:`Replayed.tick_instructions`, 40 when the count holds). These are
*instructions*, not cycles: on a Cortex-M4F most take one cycle, a
floating-point divide or square root 14, a load two; the cycles are at least
the instructions.

The build is the one :data:`~mfsmc.deploy.c.TARGETS` gives, ``-O2`` with no
fused multiply-add: a float build on the Cortex-M4F computes bit for bit what
the same build computes on the host, the law's float32 twin.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc.controllers.base import SampledLaw
from mfsmc.deploy.c import TARGETS, export_c, host_compiler, target_real

BOARDS = {"cortex-m4f": "mps2-an386", "cortex-m7": "mps2-an500"}
INSTALL = "gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
TIMEOUT_S = 600.0  # a replay that has not ended by then has hung (a fault loop): it is stopped


@dataclass(frozen=True)
class Replayed:
    """What the law did on the target.

    Attributes
    ----------
    u : ndarray, shape (samples, m)
        Each sample's inputs, exactly as the target computed them (in float64).
    status : ndarray of int, shape (samples,)
        What each step returned: 0, or 1 when it held (a non-finite value).
    instructions_per_step : float or None
        The mean instructions of one step, the call included (None on the host).
    tick_instructions : float or None
        Instructions per SysTick tick as the program measured it (40 when
        the count is exact; None on the host).
    flash, ram : int or None
        Bytes of the law's own object: code and constants (text + data), and
        its static data (data + bss: 0, the state being the caller's struct);
        None on the host.
    state_bytes : int
        ``sizeof(NAME_t)``, the caller's struct holding the law's memory.
    """

    u: np.ndarray
    status: np.ndarray
    instructions_per_step: float | None
    tick_instructions: float | None
    flash: int | None
    ram: int | None
    state_bytes: int


def missing(target: str) -> str | None:
    """None when ``target`` can be built and run here, else a line saying what to install."""
    if target not in TARGETS:
        raise ValueError(f"target must be one of {tuple(TARGETS)}, got {target!r}")
    if target == "host":
        return None if host_compiler() else "needs a C compiler (cc or gcc)"
    tools = [TARGETS[target].compiler, "arm-none-eabi-size", "qemu-system-arm"]
    absent = [tool for tool in tools if shutil.which(tool) is None]
    return f"needs {', '.join(absent)} (Debian: apt install {INSTALL})" if absent else None


def replay(controller: SampledLaw, ts: float, meas: np.ndarray, ref: np.ndarray, target: str = "host",
           real: str | None = None) -> Replayed:  # fmt: skip
    """Step the exported ``controller`` through the samples ``meas[k]``, ``ref[k]`` on ``target``.

    Parameters
    ----------
    controller : SampledLaw
        The law, exported as :func:`~mfsmc.deploy.export_c` writes it, from its
        initial memory (a fresh law: its memory at k = 0).
    ts : float
        The sample time the law was designed for.
    meas, ref : array_like, shape (samples, Σ (n_i + 1))
        What the law reads at each sample (x_i, …, x_i^(n_i) per channel),
        given to the target in its precision.
    target : {"host", "cortex-m4f", "cortex-m7"}
    real : {"double", "float"}, optional
        The build's precision; by default the target's.

    Returns
    -------
    Replayed

    Examples
    --------
    >>> import numpy as np
    >>> from mfsmc import ModelFreeSMC
    >>> law = ModelFreeSMC(2, lam=20.0, eta=0.1, input_gain=0.5)
    >>> out = replay(law, 1e-3, np.full((3, 3), 0.1), np.zeros((3, 3)))
    >>> out.u.shape, [round(float(v), 12) for v in out.u[:, 0]], out.status.tolist()
    ((3, 1), [-4.4, -8.8, -13.2], [0, 0, 0])
    """
    real = target_real(target, real)
    reason = missing(target)
    if reason is not None:
        raise RuntimeError(f"cannot replay on {target}: {reason}")
    meas, ref = (np.ascontiguousarray(a, dtype=np.float64) for a in (meas, ref))
    if meas.ndim != 2 or meas.shape != ref.shape or meas.shape[0] == 0:
        raise ValueError(f"meas and ref must be arrays of the same shape (samples, values), got {meas.shape} and {ref.shape}")
    with tempfile.TemporaryDirectory(prefix="mfsmc-replay-") as tmp:
        work = Path(tmp)
        export_c(controller.replace(), work, ts, name="law", real=real)
        (work / "replay_data.h").write_text(_data(meas, ref, real), encoding="utf-8")
        program = _build(work, target)
        output = _run(program, target)
        sizes = _sizes(work, target)
    return _parse(output, meas.shape[0], sizes, _state_bytes(controller.initial_state().size, target, real))


def _data(meas: np.ndarray, ref: np.ndarray, real: str) -> str:
    """The samples as C constants: hexadecimal floating-point literals, exact in the build's precision."""
    cast = np.float32 if real == "float" else np.float64
    suffix = "f" if real == "float" else ""

    def literal(v: float) -> str:
        if math.isnan(v):
            return "NAN"
        if math.isinf(v):
            return "INFINITY" if v > 0 else "-INFINITY"
        return float(cast(v)).hex() + suffix

    def rows(a: np.ndarray) -> str:
        return ",\n".join("    {" + ", ".join(literal(v) for v in row) + "}" for row in a)

    length = meas.shape[1]
    return (f"#define REPLAY_STEPS {meas.shape[0]}\n"
            f"static const LAW_REAL MEAS[REPLAY_STEPS][{length}] = {{\n{rows(meas)}\n}};\n"
            f"static const LAW_REAL REF[REPLAY_STEPS][{length}] = {{\n{rows(ref)}\n}};\n")  # fmt: skip


def _support(name: str) -> str:
    return (files("mfsmc.deploy") / "emulated" / name).read_text(encoding="utf-8")


def _build(work: Path, target: str) -> Path:
    spec = TARGETS[target]
    (work / "replay.c").write_text(_support("replay.c"), encoding="utf-8")
    common = [*spec.flags, "-Wall", "-Werror", f"-I{work}"]
    program = work / ("replay" if target == "host" else "replay.elf")
    if target == "host":
        command = [str(host_compiler()), *common, "-DREPLAY_HOST", "replay.c", "law.c", "-o", str(program)]
    else:
        (work / "start.c").write_text(_support("start.c"), encoding="utf-8")
        (work / "link.ld").write_text(_support("link.ld"), encoding="utf-8")
        command = [spec.compiler, *common, "-nostdlib", "-fno-tree-loop-distribute-patterns", "-T", "link.ld",
                   "start.c", "replay.c", "law.c", "-o", str(program), "-lgcc"]  # fmt: skip
        subprocess.run([spec.compiler, *spec.flags, "-c", "law.c", "-o", "law.o"], cwd=work, check=True,
                       capture_output=True, text=True)  # fmt: skip
    done = subprocess.run(command, cwd=work, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"building the replay for {target} failed:\n{done.stderr.strip()}")
    return program


def _run(program: Path, target: str) -> str:
    """What the program printed: its standard output on the host, its semihosted output on an emulated core."""
    if target == "host":
        done = subprocess.run([str(program)], capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
        printed = done.stdout
    else:
        out = program.with_suffix(".out")
        command = ["qemu-system-arm", "-M", BOARDS[target], "-nographic", "-monitor", "none", "-serial", "none",
                   "-chardev", f"file,id=out,path={out}", "-semihosting-config", "enable=on,target=native,chardev=out",
                   "-icount", "shift=0", "-kernel", str(program)]  # fmt: skip
        done = subprocess.run(command, capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
        printed = out.read_text(encoding="ascii") if out.exists() else ""
    if done.returncode != 0:
        raise RuntimeError(f"the replay on {target} ended with code {done.returncode}: {(done.stderr + printed)[-400:]}")
    return printed


def _sizes(work: Path, target: str) -> tuple[int, int] | None:
    if target == "host":
        return None
    out = subprocess.run(["arm-none-eabi-size", str(work / "law.o")], check=True, capture_output=True, text=True).stdout
    text, data, bss = (int(v) for v in out.splitlines()[1].split()[:3])
    return text + data, data + bss


def _state_bytes(slots: int, target: str, real: str) -> int:
    """sizeof(law_t) on the target: ``slots`` memory slots of ``real`` and the sample count (an unsigned long)."""
    size, count = (4 if real == "float" else 8), (8 if target == "host" else 4)
    return -(-(slots * size + count) // max(size, count)) * max(size, count)


def _parse(output: str, samples: int, sizes: tuple[int, int] | None, state: int) -> Replayed:
    lines = output.strip().splitlines()
    if len(lines) != samples + 1 or not lines[-1].startswith("ticks "):
        raise RuntimeError(f"the replay printed {len(lines)} lines for {samples} samples: {output[-300:]!r}")
    status, rows = [], []
    for line in lines[:-1]:
        first, *words = line.split()
        status.append(int(first))
        rows.append([_real(w) for w in words])
    law_ticks, idle_ticks, calibration = (int(w, 16) for w in lines[-1].split()[1:])
    per_tick = 40000.0 / calibration if calibration else None
    per_step = (law_ticks - idle_ticks) * per_tick / samples if per_tick else None
    flash, ram = sizes if sizes else (None, None)
    return Replayed(np.array(rows), np.array(status), per_step, per_tick, flash, ram, state)


def _real(word: str) -> float:
    raw = bytes.fromhex(word)[::-1]  # printed high digit first: the value's bits, most significant first
    return float(np.frombuffer(raw, dtype=np.float32 if len(word) == 8 else np.float64)[0])


M4F_HZ = 168e6  # the Cortex-M4F clock the loop fractions are given at (an STM32F4's)
COST_SAMPLES = 2000  # samples of the recorded run each law is replayed through


def _cost_laws() -> list[tuple[str, SampledLaw, str]]:
    """(label, law, plant) of the cost table: each law of one channel on mck-linear, of two on the two-link arm."""
    from mfsmc import PID, TDC, IntelligentPID, ModelFreeSMC, PerChannel, two_link_arm

    bbar = two_link_arm().B(0.0, np.array([0.0, 0.0, math.pi / 2, 0.0]))
    mf: dict[str, Any] = {"lam": 20.0, "eta": 0.1, "input_gain": 0.5, "u_limits": (-10.0, 10.0)}
    return [
        ("model-free, sign", ModelFreeSMC(2, K=0.5, **mf), "one"),
        ("model-free, boundary layer", ModelFreeSMC(2, K=0.5, switching="boundary_layer", **mf), "one"),
        ("model-free, super-twisting", ModelFreeSMC(2, switching="super_twisting", k1=0.5, k2=2.0, **mf), "one"),
        ("TDC", TDC(2, 20.0, reaching_gain=10.0, input_gain=0.5, u_limits=(-10.0, 10.0)), "one"),
        ("iPID", IntelligentPID(2, 0.5, 100.0, 10.0, 20.0, u_limits=(-10.0, 10.0)), "one"),
        ("PID", PID(40.0, 20.0, 8.0, output_limits=(-10.0, 10.0)), "one"),
        ("model-free, sign, 2 channels (full B̄)", ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, K=0.3,
                                                              input_gain=bbar, u_limits=(-40.0, 40.0)), "two"),  # fmt: skip
        ("model-free, boundary layer, 2 channels", ModelFreeSMC(order=(2, 2), lam=20.0, eta=0.1, K=0.3, input_gain=bbar,
                                                                switching="boundary_layer", u_limits=(-40.0, 40.0)), "two"),  # fmt: skip
        ("PID, 2 channels", PerChannel([PID(200.0, 50.0, 30.0), PID(100.0, 20.0, 15.0)]), "two"),
    ]


def cost_table(samples: int = COST_SAMPLES) -> list[dict[str, Any]]:
    """What each exported law costs on the emulated Cortex-M4F (float) and Cortex-M7 (double).

    Each law is replayed through the measurements and references of a
    recorded run of ``samples`` samples (Ts = 1 ms): of mck-linear for a law of
    one channel, of the two-link arm for two. A row per law: instructions per
    step on each core, the law's flash and static RAM, the caller's struct,
    and the share of a 1 kHz and a 10 kHz loop the M4F step takes at 168 MHz
    counting one cycle per instruction (a lower bound: a divide or a square
    root takes 14).
    """
    from mfsmc import Sine, mck_linear, simulate, two_link_arm

    ts, laws = 1e-3, _cost_laws()
    horizon = (samples - 0.5) * ts
    runs = {"one": simulate(mck_linear(), laws[0][1], Sine(), horizon, ts),  # the recorded runs: under model-free laws
            "two": simulate(two_link_arm(), laws[-3][1], [Sine(0.5), Sine(0.5, offset=math.pi / 2)], horizon, ts)}
    rows = []
    for label, law, plant in laws:
        run = runs[plant]
        meas, ref = run.x.reshape(len(run.t), -1), run.x_d.reshape(len(run.t), -1)
        m4f, m7 = (replay(law, ts, meas, ref, target=t) for t in ("cortex-m4f", "cortex-m7"))
        per = m4f.instructions_per_step or 0.0
        rows.append({"law": label, "channels": 1 if plant == "one" else 2,
                     "m4f_instructions": per, "m7_instructions": m7.instructions_per_step,
                     "m4f_flash": m4f.flash, "m7_flash": m7.flash, "ram": m4f.ram, "m4f_state": m4f.state_bytes,
                     "m7_state": m7.state_bytes, "m4f_1khz_percent": 100 * per * 1e3 / M4F_HZ,
                     "m4f_10khz_percent": 100 * per * 1e4 / M4F_HZ, "samples": len(meas)})  # fmt: skip
    return rows


def format_cost_table(rows: list[dict[str, Any]]) -> str:
    """The cost table as Markdown, as docs/deploy.md shows it."""
    head = ("| law | M4F instr./step | M7 instr./step | M4F flash (B) | M7 flash (B) | state M4F / M7 (B) "
            "| 1 kHz on a 168 MHz M4F | 10 kHz |\n|---|---:|---:|---:|---:|---:|---:|---:|")  # fmt: skip
    lines = [f"| {r['law']} | {r['m4f_instructions']:.0f} | {r['m7_instructions']:.0f} | {r['m4f_flash']} | {r['m7_flash']} "
             f"| {r['m4f_state']} / {r['m7_state']} | {r['m4f_1khz_percent']:.2f} % | {r['m4f_10khz_percent']:.1f} % |"
             for r in rows]  # fmt: skip
    return "\n".join([head, *lines])
