"""The sweep benchmark: 1,024 cells × 300,000 steps of mf-lin2-sign in the batched loop.

Run as ``python -m mfsmc.bench.sweep [CELLS] [--no-c]`` (``mfsmc bench --sweep`` runs it in
a child process, so that the peak memory it reports is the sweep's own). Prints one JSON
object: cells, steps, threads, repeats, wall_s (the best), first_call_s, trajectory_steps_per_s,
peak_rss_mb, and for the same work in C (``mf_lin2_sign_sweep.c``, built here with gcc)
c_wall_s, c_trajectory_steps_per_s and c_compiler, with check values of the middle cell
from both (max |x̃| after settling and Σ|Δu|).
"""

from __future__ import annotations

import json
import resource
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc.bench import built_c, c_compiler
from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.plants.builtin import mck_linear
from mfsmc.references.reference import Sine
from mfsmc.simulation.batch import available_cpus, simulate_batch

STEPS = 300_000
TS = 1e-4
REPEATS = 3  # runs per figure, the best kept (this machine's timings vary by ~10 % run to run)
C_FLAGS = ("-O3", "-march=native", "-fopenmp-simd", "-pthread")


def run(cells: int = 1024, c: bool = True, compiler: str | None = None) -> dict[str, Any]:
    """Time the batched loop on ``cells`` cells (and the C yardstick when ``c``); the JSON figures."""
    laws = [ModelFreeSMC(2, float(lam), 0.1) for lam in np.geomspace(2.0, 200.0, cells)]
    plants = [mck_linear()] * cells
    threads = available_cpus()
    start = time.perf_counter()
    simulate_batch(plants[:8], laws[:8], Sine(), 0.01, TS, settle=0.0)  # compile, or load from the cache
    first = time.perf_counter() - start
    best = float("inf")
    for _ in range(REPEATS):
        start = time.perf_counter()
        metrics = simulate_batch(plants, laws, Sine(), STEPS * TS, TS, threads=threads)
        best = min(best, time.perf_counter() - start)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    middle = metrics[cells // 2]
    out: dict[str, Any] = {
        "cells": cells, "steps": STEPS, "threads": threads, "repeats": REPEATS, "wall_s": best, "first_call_s": first,
        "trajectory_steps_per_s": cells * STEPS / best, "peak_rss_mb": peak,
        "check": [middle["max_abs_error"][0], middle["u_total_variation"]],
    }  # fmt: skip
    c_figures = run_c(cells, threads, compiler=compiler) if c else None
    if c_figures is not None:
        wall, check, compiler = c_figures
        out |= {"c_wall_s": wall, "c_trajectory_steps_per_s": cells * STEPS / wall, "c_compiler": compiler,
                "c_check": check}  # fmt: skip
    return out


def run_c(cells: int, threads: int, steps: int = STEPS, repeats: int = REPEATS,
          compiler: str | None = None) -> tuple[float, list[float], str] | None:  # fmt: skip
    """Build the C yardstick and run it on the same cells; None when no C compiler is found.

    Returns the best wall time, the check values of the middle cell and the compiler used.
    """
    cc = c_compiler(compiler)
    if cc is None:
        return None
    with built_c("mf_lin2_sign_sweep.c", cc, C_FLAGS) as run_exe:
        wall, *check = run_exe(cells, steps, threads, repeats)
    return float(wall), [float(v) for v in check], f"{Path(cc).name} {' '.join(C_FLAGS)}"


if __name__ == "__main__":  # python -m mfsmc.bench.sweep CELLS [--no-c] [--cc COMPILER]
    argv = sys.argv[1:]
    cc = argv[argv.index("--cc") + 1] if "--cc" in argv else None
    words = [a for i, a in enumerate(argv) if a != "--no-c" and a != "--cc" and (i == 0 or argv[i - 1] != "--cc")]
    print(json.dumps(run(int(words[0]) if words else 1024, c="--no-c" not in argv, compiler=cc)))
