"""The cases of a reproduction spread over worker processes (each case is independent)."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from mfsmc.reporting import report


def default_jobs() -> int:
    """One worker per core, at most two: the figures of ten cases fill two cores well."""
    return max(1, min(2, os.cpu_count() or 1))


def reproduce_parallel(
    out: Path,
    cases: Sequence[str] | None,
    t_final: float | None,
    figures: bool,
    jobs: int | None,
    progress: report.Progress | None = None,
) -> dict[str, Any]:
    """:func:`mfsmc.reporting.report.reproduce` with the cases run by ``jobs`` worker processes."""
    jobs = default_jobs() if jobs is None else jobs
    if jobs == 1:
        return report.reproduce(out, cases, t_final, figures, progress)
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        return report.reproduce(out, cases, t_final, figures, progress, pool=pool)
