"""The sampled grid and what every loop of a run shares: the run's grid (:class:`RunGrid`), its parts and how it
ended, sample counts, the default settling time, the records a loop writes (:class:`Records`), joining recorded
pieces, spans of cells on threads, and the batched loop's metrics.

The lowest module of :mod:`mfsmc.simulation` after the kernels and results: the entry points
(``simulate.py``, ``channels.py``, ``simulator.py``, ``batch.py``) import it, it imports none of them.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from mfsmc._validation import check_count, check_nonnegative_int, check_positive, check_real
from mfsmc.controllers.base import SampledLaw
from mfsmc.simulation.result import check_tolerance, verdict

VECTOR = 4  # cells per AVX2 instruction on float64: threads get spans of whole vectors


def sample_count(t_final: float, ts: float) -> int:
    """Samples t_k = k·Ts for k = 0 … ⌊t_final/Ts⌋ (a ratio within 1e-9 of an integer rounds to it)."""
    ratio = t_final / ts
    steps = round(ratio) if abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio) else math.floor(ratio)
    return int(steps) + 1


@dataclass(frozen=True)
class RunGrid:
    """The time grid of a run and how it is recorded, as :func:`mfsmc.simulate` takes them.

    ``t_final`` and ``ts`` (s), RK4 ``substeps`` per sample, the start of the
    steady-state metrics ``settle`` (None: the default), the divergence
    ``bound``, the computation ``delay`` (samples), ``every`` (record every
    k-th sample; 0: none) and the ``tolerance`` of ``tracked`` (None: the
    default). :meth:`checked` checks them all.

    Examples
    --------
    >>> RunGrid(2.0, 1e-3).checked().settle
    1.0
    >>> RunGrid(2.0, 0.0).checked()
    Traceback (most recent call last):
    ...
    ValueError: ts must be > 0, got 0.0
    """

    t_final: float
    ts: float
    substeps: int = 1
    settle: float | None = None
    bound: float = 1e10
    delay: int = 0
    every: int = 1
    tolerance: float | None = None

    def checked(self) -> RunGrid:
        """This grid with every number checked (a ValueError naming the argument) and ``settle`` resolved."""
        ts = check_positive("ts", self.ts)
        t_final = check_positive("t_final", self.t_final)
        if t_final < ts:
            raise ValueError(f"t_final must be >= ts = {ts}, got {t_final}")
        return RunGrid(t_final, ts, check_count("substeps", self.substeps), checked_settle(self.settle, t_final),
                       check_positive("bound", self.bound), check_nonnegative_int("computation_delay", self.delay),
                       check_nonnegative_int("record_every", self.every), check_tolerance(self.tolerance))  # fmt: skip

    @property
    def samples(self) -> int:
        """The samples t_k = k·Ts of the run (:func:`sample_count`)."""
        return sample_count(self.t_final, self.ts)


@dataclass(frozen=True)
class Parts:
    """What stands between the law and the plant in a run: its sensor, actuator and disturbance (None: ideal, none)."""

    sensor: Any = None
    actuator: Any = None
    disturbance: Any = None


@dataclass(frozen=True)
class Ending:
    """How a run of ``samples`` samples ended: ``done`` of them recorded and, when fewer, why (``failure``)."""

    done: int
    samples: int
    ts: float
    failure: Any = None

    @property
    def diverged(self) -> bool:
        return self.done < self.samples

    @property
    def t_diverged(self) -> float | None:
        """The time of the first sample not recorded; None for a run that went to the end."""
        return self.done * self.ts if self.diverged else None


SEGMENT = 1 << 16  # samples per call of the loop when not every sample is kept (a multiple of 64)


def checked_settle(settle: float | None, t_final: float) -> float:
    """The start of the steady-state metrics: :func:`default_settle` when None, else a real number in [0, t_final)."""
    settle = default_settle(t_final) if settle is None else check_real("settle", settle)
    if not 0.0 <= settle < t_final:
        raise ValueError(f"settle must be in [0, t_final = {t_final}), got {settle}")
    return settle


def default_settle(t_final: float) -> float:
    """The default start of the steady-state metrics: 1 s, or half a horizon of 2 s or less."""
    return min(1.0, t_final / 2.0)


def join_pieces(kept: list[tuple[np.ndarray, ...]], empty: list[tuple[int, ...]]) -> list[np.ndarray]:
    """The signals of a run recorded piece by piece, joined; arrays of the ``empty`` shapes when none was kept."""
    if len(kept) == 1:
        return list(kept[0])
    if kept:
        return [np.concatenate(parts) for parts in zip(*kept, strict=True)]
    return [np.zeros(shape) for shape in empty]  # record_every = 0


def switching_name(controller: SampledLaw) -> str | None:
    """The switching function's name of a law with a sliding variable, else None."""
    return controller.switching.name if controller.kind.sliding else None  # type: ignore[attr-defined]


def available_cpus() -> int:
    """The CPUs this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def run_on_threads(run: Callable[[int, int], None], cells: int, threads: int) -> None:
    """Call ``run(lo, hi)`` on spans covering ``range(cells)``, on up to ``threads`` threads.

    The loop releases the GIL, so the spans run in parallel. Spans start at
    whole vectors of cells; a few spans per thread even out blocks that stop
    early because all their cells diverged.
    """
    vectors = -(-cells // VECTOR)
    spans = min(vectors, 4 * threads) if threads > 1 else 1
    edges = [VECTOR * (vectors * i // spans) for i in range(spans)] + [cells]
    if spans == 1:
        run(0, cells)
        return
    with ThreadPoolExecutor(max_workers=threads) as pool:
        for _ in pool.map(run, edges[:-1], edges[1:]):  # re-raises a span's error
            pass


def batch_metrics(row: np.ndarray, n: int, ts: float, samples: int, k_settle: int, sliding: bool,
             tolerance: float | None) -> dict[str, Any]:  # fmt: skip
    """A cell's metrics from its output columns (layout: ``_batch.py``), as ``compute_metrics`` gives them."""
    count = int(row[0])
    after = max(0, count - k_settle)
    tail = 1 + 5 * (n + 1)

    def col(j: int, i: int) -> float:
        return float(row[1 + 5 * j + i])

    def per(fn: Any) -> list[float | None]:
        return [None if after == 0 else float(fn(j)) for j in range(n + 1)]

    max_after = per(lambda j: max(-col(j, 3), col(j, 4)))  # max |x̃| = max(−min x̃, max x̃)
    m: dict[str, Any] = {
        "max_abs_error": max_after,
        "max_abs_error_all": [max(col(j, 0), max_after[j] or 0.0) if count else None for j in range(n + 1)],
        "error_min": per(lambda j: col(j, 3)),
        "error_max": per(lambda j: col(j, 4)),
        "rms_error": per(lambda j: np.sqrt(col(j, 1) / after)),
        "iae": per(lambda j: col(j, 2) * ts),
        "u_max": float(row[tail]) if count else None,
        "u_total_variation": float(row[tail + 1]),
    }
    if sliding:
        m["sliding_condition"] = float(row[tail + 2] / count) if count else None
        m["sliding_violations"] = int(count - row[tail + 2])
    diverged = count < samples
    m["samples"] = count
    m["diverged"] = diverged
    m["t_diverged"] = count * ts if diverged else None
    return verdict(m, tolerance)


@dataclass(frozen=True)
class Records:
    """The arrays a loop writes, row k for sample k: t_k, the sample (x_i … x_i^(n_i) of each channel), the applied
    and the commanded inputs, the true s and ṡ (a law with a sliding variable), the law's terms."""

    T: np.ndarray
    X: np.ndarray
    U: np.ndarray
    UC: np.ndarray
    S: np.ndarray
    SD: np.ndarray
    TERMS: np.ndarray

    @staticmethod
    def for_one_channel(rows: int, order: int, kind: Any) -> Records:
        """The records of the single-channel loop: one input column, the scalar signals rows of one block, large
        enough for transparent huge pages, which spares most of the page faults of new arrays."""
        block = np.empty((3 + 2 * kind.sliding + len(kind.terms), rows))
        S, SD = block[3:5] if kind.sliding else np.empty((2, 0))
        return Records(block[0], np.empty((rows, order + 1)), block[1], block[2], S, SD, block[3 + 2 * kind.sliding :].T)

    @staticmethod
    def for_channels(rows: int, width: int, m: int, kind: Any) -> Records:
        """The records of m channels (samples ``width`` wide), cut from one staggered block (:func:`carve`)."""
        rows_s = rows if kind.sliding else 0
        return Records(*carve([(rows,), (rows, width), (rows, m), (rows, m), (rows_s, m), (rows_s, m),
                               (rows, m, len(kind.terms))]))  # fmt: skip

    def head(self, m: int) -> tuple[np.ndarray, ...]:
        """The first m rows of each array, in the loops' order (T, X, U, UC, S, SD, TERMS)."""
        return self.T[:m], self.X[:m], self.U[:m], self.UC[:m], self.S[:m], self.SD[:m], self.TERMS[:m]


def carve(shapes: list[tuple[int, ...]]) -> list[np.ndarray]:
    """Float arrays of these shapes, cut from one block, each starting 320 bytes further into a 4 KiB page.

    The loop writes all of them at every sample. Arrays allocated apart start
    at the same offset in their pages, and stores to many addresses 4 KiB apart
    stall each other on x86 (4K aliasing): one block, staggered, avoids that.
    """
    sizes = [int(np.prod(shape)) for shape in shapes]
    stagger = 40  # float64s: 320 bytes
    out, at = [], 0
    block = np.empty(sum(sizes) + 512 * len(sizes))
    for i, (shape, size) in enumerate(zip(shapes, sizes, strict=True)):
        at += (stagger * (i + 1) - at) % 512  # the start of array i is i·320 bytes past a 4 KiB boundary, mod 4 KiB
        out.append(block[at : at + size].reshape(shape))
        at += size
    return out
