"""The sweep benchmark: 1,024 cells × 300,000 steps of mf-lin2-sign in the batched loop.

Run as ``python -m mfsmc.bench.sweep [CELLS]`` (``mfsmc bench --sweep`` runs it in a
child process, so that the peak memory it reports is the sweep's own). Prints one
JSON object: cells, steps, wall_s (best of 2), first_call_s, trajectory_steps_per_s,
peak_rss_mb.
"""

from __future__ import annotations

import json
import resource
import sys
import time

import numpy as np

from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.plants.builtin import mck_linear
from mfsmc.references.reference import Sine
from mfsmc.simulation.batch import simulate_batch

STEPS = 300_000
TS = 1e-4


def run(cells: int = 1024) -> dict[str, float]:
    laws = [ModelFreeSMC(2, float(lam), 0.1) for lam in np.geomspace(2.0, 200.0, cells)]
    plants = [mck_linear()] * cells
    start = time.perf_counter()
    simulate_batch(plants[:8], laws[:8], Sine(), 0.01, TS, settle=0.0)  # compile, or load from the cache
    first = time.perf_counter() - start
    best = float("inf")
    for _ in range(2):
        start = time.perf_counter()
        simulate_batch(plants, laws, Sine(), STEPS * TS, TS)
        best = min(best, time.perf_counter() - start)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"cells": cells, "steps": STEPS, "wall_s": best, "first_call_s": first,
            "trajectory_steps_per_s": cells * STEPS / best, "peak_rss_mb": peak}  # fmt: skip


if __name__ == "__main__":
    print(json.dumps(run(int(sys.argv[1]) if len(sys.argv) > 1 else 1024)))
