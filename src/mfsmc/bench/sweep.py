"""The sweep benchmark: 1,024 cells × 300,000 steps of mf-lin2-sign in the batched loop.

Run as ``python -m mfsmc.bench.sweep [CELLS] [--no-c]`` (``mfsmc bench --sweep`` runs it in
a child process, so that the peak memory it reports is the sweep's own). Prints one JSON
object: cells, steps, threads, repeats, wall_s (the best), first_call_s, trajectory_steps_per_s,
peak_rss_mb, and for the same work in C (``mf_lin2_sign_sweep.c``, built here with gcc)
c_wall_s, c_trajectory_steps_per_s and c_compiler, with check values of the middle cell
from both (max |x̃| after settling and Σ|Δu|); and c_contracted_wall_s and
c_contracted_trajectory_steps_per_s, the C built with floating-point contraction (a·b + c as
one fused multiply-add).

The yardstick C is built with ``-ffp-contract=off``: every product and every sum rounded,
the arithmetic mfsmc's loops do (they round every operation, so that a batched cell, a
single run and the pure-Python loop give the same numbers). gcc's default for C,
contraction, does fewer operations and rounds differently; it is timed beside, for what
an FMA would buy. mfsmc and both builds take turns, repeat by repeat, so the ratios see
the same machine.
"""

from __future__ import annotations

import contextlib
import json
import resource
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc.bench import built_c, c_compiler, interleaved
from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.plants.builtin import mck_linear
from mfsmc.references.reference import Sine
from mfsmc.simulation.batch import available_cpus, simulate_batch

STEPS = 300_000
TS = 1e-4
REPEATS = 5  # turns per figure, the best kept (this machine's timings vary by 10-20 % run to run)
BUILD = ("-O3", "-march=native", "-fopenmp-simd", "-pthread")
C_FLAGS = (*BUILD, "-ffp-contract=off")  # mfsmc's arithmetic: every product and sum rounded
CONTRACTED = (*BUILD, "-ffp-contract=fast")  # gcc's default for C: a·b + c fused


def run(cells: int = 1024, c: bool = True, compiler: str | None = None) -> dict[str, Any]:
    """Time the batched loop on ``cells`` cells (and the C yardsticks when ``c``); the JSON figures."""
    laws = [ModelFreeSMC(2, float(lam), 0.1) for lam in np.geomspace(2.0, 200.0, cells)]
    plants = [mck_linear()] * cells
    threads = available_cpus()
    start = time.perf_counter()
    simulate_batch(plants[:8], laws[:8], Sine(), 0.01, TS, settle=0.0)  # compile, or load from the cache
    first = time.perf_counter() - start
    last: dict[str, Any] = {}

    def ours() -> float:
        start = time.perf_counter()
        last["metrics"] = simulate_batch(plants, laws, Sine(), STEPS * TS, TS, threads=threads)
        return time.perf_counter() - start

    timers: dict[str, Callable[[], float]] = {"ours": ours}
    cc = c_compiler(compiler) if c else None
    with c_yardsticks(cc) as builds:
        for name, yardstick in builds.items():
            timers[name] = lambda name=name, yardstick=yardstick: _turn(name, yardstick(cells, STEPS, threads), last)
        best = interleaved(timers, REPEATS)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    middle = last["metrics"][cells // 2]
    out: dict[str, Any] = {
        "cells": cells, "steps": STEPS, "threads": threads, "repeats": REPEATS, "wall_s": best["ours"],
        "first_call_s": first, "trajectory_steps_per_s": cells * STEPS / best["ours"], "peak_rss_mb": peak,
        "check": [middle["max_abs_error"][0], middle["u_total_variation"]],
    }  # fmt: skip
    if cc is not None:
        out |= {"c_wall_s": best["c"], "c_trajectory_steps_per_s": cells * STEPS / best["c"],
                "c_compiler": f"{Path(cc).name} {' '.join(C_FLAGS)}", "c_check": last["c"],
                "c_contracted_wall_s": best["c_contracted"],
                "c_contracted_trajectory_steps_per_s": cells * STEPS / best["c_contracted"],
                "c_contracted_check": last["c_contracted"]}  # fmt: skip
    return out


@contextlib.contextmanager
def c_yardsticks(cc: str | None) -> Iterator[dict[str, Callable[[int, int, int], tuple[float, list[float]]]]]:
    """The C yardstick built with ``cc`` twice: ``c`` (``C_FLAGS``) and ``c_contracted`` (``CONTRACTED``).

    Yields name → run(cells, steps, threads) → (wall time in s, check values of the
    middle cell); nothing when ``cc`` is None.
    """
    with contextlib.ExitStack() as stack:
        builds = {}
        for name, flags in (("c", C_FLAGS), ("c_contracted", CONTRACTED)) if cc is not None else ():
            exe = stack.enter_context(built_c("mf_lin2_sign_sweep.c", cc, flags))

            def yardstick(cells: int, steps: int, threads: int, exe: Callable[..., list[str]] = exe) -> tuple[float, list[float]]:
                wall, *check = exe(cells, steps, threads, 1)
                return float(wall), [float(v) for v in check]

            builds[name] = yardstick
        yield builds


def _turn(name: str, timed: tuple[float, list[float]], last: dict[str, Any]) -> float:
    """A yardstick's wall time; its check values kept in ``last[name]``."""
    last[name] = timed[1]
    return timed[0]


if __name__ == "__main__":  # python -m mfsmc.bench.sweep CELLS [--no-c] [--cc COMPILER]
    argv = sys.argv[1:]
    cc = argv[argv.index("--cc") + 1] if "--cc" in argv else None
    words = [a for i, a in enumerate(argv) if a != "--no-c" and a != "--cc" and (i == 0 or argv[i - 1] != "--cc")]
    print(json.dumps(run(int(words[0]) if words else 1024, c="--no-c" not in argv, compiler=cc)))
