"""Run a sweep chunk by chunk, checkpointing each chunk, and assemble the labelled dataset.

Each chunk of cells is written to ``DIR/chunks/`` as soon as it is done (an
atomic rename), so a killed run loses only the chunks in flight: running the
same command again computes exactly the missing ones. ``DIR/chunks/sweep.json``
holds a fingerprint of the sweep, so checkpoints of another sweep are never
mixed in. When every chunk is there, ``DIR/sweep.nc`` (xarray, NetCDF) and
``DIR/boundary_map.png`` are written.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc._jit import fingerprint
from mfsmc.controllers.tde import TDEStabilityWarning
from mfsmc.simulation.batch import fingerprint_of_drift, simulate_batch
from mfsmc.sweeps.spec import Sweep, load_sweep

SCALARS = ("u_max", "u_total_variation", "sliding_condition", "sliding_violations", "t_diverged")
PER_ORDER = ("max_abs_error", "max_abs_error_all", "rms_error", "iae")


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep run did."""

    cells: int
    diverged: int
    wall_s: float
    throughput: float  # trajectory-steps per second over the chunks computed now
    computed_chunks: int
    already_done: bool
    dataset_path: Path

    def as_dict(self) -> dict[str, Any]:
        return {"cells": self.cells, "diverged": self.diverged, "wall_s": self.wall_s, "throughput": self.throughput,
                "computed_chunks": self.computed_chunks, "already_done": self.already_done,
                "dataset": str(self.dataset_path)}  # fmt: skip


def sweep_key(sweep: Sweep) -> str:
    """The fingerprint that ties checkpoints to one sweep."""
    return fingerprint(json.dumps(sweep.base, sort_keys=True), sweep.method,
                       tuple((k, v.tobytes()) for k, v in sweep.axes.items()))  # fmt: skip


def chunks(sweep: Sweep) -> list[range]:
    """The cells of each checkpoint chunk."""
    return [range(i, min(i + sweep.chunk, sweep.cells)) for i in range(0, sweep.cells, sweep.chunk)]


def _chunk_path(out: Path, index: int) -> Path:
    return out / "chunks" / f"chunk-{index:06d}.json"


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}-")
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(text)
    os.replace(tmp, path)


def run_chunk(sweep: Sweep, out: str, index: int, threads: int | None = None) -> tuple[int, int]:
    """Simulate one chunk's cells and checkpoint their metrics; returns (chunk, trajectory-steps).

    Cells that share a plant drift, a model-free law's kind, a reference, a disturbance and a time
    grid, with no sensor or computation delay, run together in the batched loop (each with its own
    actuator, if any), which streams the metrics; the others run one by one through :func:`mfsmc.simulate`. Both give the same metrics.
    The batched loop runs on ``threads`` threads (default: every CPU; 1 inside a worker pool,
    whose workers already fill the CPUs).
    """
    cells = chunks(sweep)[index]
    metrics: dict[int, dict[str, Any]] = {}
    steps = 0
    groups: dict[tuple[Any, ...], list[tuple[int, Any]]] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TDEStabilityWarning)  # a sweep crosses the limit on purpose: the map shows it
        for cell in cells:
            scenario = sweep.scenario(cell)
            key = _batch_key(scenario)
            if key is None:
                result = scenario.run()
                metrics[cell] = result.metrics
                steps += len(result.t) - 1
            else:
                groups.setdefault(key, []).append((cell, scenario))
        for members in groups.values():
            sc = members[0][1]
            batch = simulate_batch([m[1].plant for m in members], [m[1].controller for m in members], sc.reference,
                                   sc.t_final, sc.ts, [m[1].x0 for m in members], sc.substeps, sc.settle,
                                   disturbance=sc.disturbance, actuators=[m[1].actuator for m in members],
                                   threads=threads)  # fmt: skip
            for (cell, _), m in zip(members, batch, strict=True):
                metrics[cell] = m
                steps += max(m["samples"] - 1, 0)
    rows = [{"cell": cell, "metrics": metrics[cell]} for cell in cells]
    _write_atomic(_chunk_path(Path(out), index), json.dumps({"chunk": index, "rows": rows}, allow_nan=False))
    return index, steps


def _batch_key(sc: Any) -> tuple[Any, ...] | None:
    """What cells must share to run in one batch, or None when a cell cannot be batched."""
    if not sc.batchable:
        return None
    d = sc.disturbance
    disturbance = None if d is None else fingerprint(type(d).__qualname__, tuple(sorted(vars(d).items())))
    return (fingerprint_of_drift(sc.plant), sc.plant.param_array.shape[0], repr(sc.reference), sc.t_final, sc.ts,
            sc.substeps, sc.settle, disturbance)  # fmt: skip


def _prepare(sweep: Sweep, out: Path) -> None:
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    manifest = out / "chunks" / "sweep.json"
    key = sweep_key(sweep)
    if manifest.exists():
        held = json.loads(manifest.read_text(encoding="utf-8")).get("key")
        if held != key:
            raise ValueError(f"{out} holds checkpoints of another sweep; give another --out or remove {out}")
    else:
        _write_atomic(manifest, json.dumps({"key": key, "source": sweep.source, "cells": sweep.cells}))


def run_sweep(
    path: str | os.PathLike[str] | Sweep,
    out: str | os.PathLike[str],
    jobs: int = 1,
    pool: Executor | None = None,
    progress: Callable[[int], None] | None = None,
) -> SweepOutcome:
    """Run (or resume) a sweep into ``out``.

    Parameters
    ----------
    path : path or Sweep
        The sweep file, or the sweep already loaded from it.
    out : path
        The output directory: checkpoints, ``sweep.nc``, ``boundary_map.png``.
    jobs : int
        Worker processes (1: in this process) when no ``pool`` is given.
    pool : concurrent.futures.Executor, optional
        Where to run the chunks (a Dask ``distributed.Client`` is one).
    progress : callable, optional
        Called with the number of cells each finished chunk held.
    """
    sweep = path if isinstance(path, Sweep) else load_sweep(path)
    out = Path(out)
    dataset_path = out / "sweep.nc"
    _prepare(sweep, out)
    all_chunks = chunks(sweep)
    todo = [i for i in range(len(all_chunks)) if not _chunk_path(out, i).exists()]
    if not todo and dataset_path.exists():
        ds = _open(dataset_path)
        return SweepOutcome(sweep.cells, int(ds["diverged"].sum()), 0.0, 0.0, 0, True, dataset_path)
    start = time.perf_counter()
    steps = 0
    for index, chunk_steps in _execute(sweep, str(out), todo, jobs, pool):
        steps += chunk_steps
        if progress is not None:
            progress(len(all_chunks[index]))
    wall = time.perf_counter() - start
    ds = assemble(sweep, out)
    _write_dataset(ds, dataset_path)
    from mfsmc.sweeps.boundary import boundary_map

    boundary_map(ds, out / "boundary_map.png")
    return SweepOutcome(sweep.cells, int(ds["diverged"].sum()), wall, steps / wall if wall > 0 else 0.0,
                        len(todo), False, dataset_path)  # fmt: skip


def _execute(sweep: Sweep, out: str, todo: list[int], jobs: int, pool: Executor | None) -> Iterator[tuple[int, int]]:
    # The loaded sweep travels to the workers (it pickles): no chunk reads and checks the file again.
    if pool is None and jobs <= 1:
        for index in todo:
            yield run_chunk(sweep, out, index)
        return
    own = pool is None
    executor = pool or ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = [executor.submit(run_chunk, sweep, out, index, 1) for index in todo]
        for done in as_completed(futures):
            yield done.result()
    finally:
        if own:
            executor.shutdown(cancel_futures=True)


def assemble(sweep: Sweep, out: Path) -> Any:
    """The labelled dataset from the checkpoints: one dimension per axis (grid) or per point (sampled)."""
    import xarray as xr

    rows: dict[int, dict[str, Any]] = {}
    for index in range(len(chunks(sweep))):
        for row in json.loads(_chunk_path(out, index).read_text(encoding="utf-8"))["rows"]:
            rows[row["cell"]] = row["metrics"]
    if len(rows) != sweep.cells:
        raise ValueError(f"checkpoints hold {len(rows)} of {sweep.cells} cells")
    first = rows[0]
    orders = len(first["max_abs_error"])
    shape = sweep.shape
    data_vars: dict[str, Any] = {}
    if sweep.gridded:
        dims = [_dim(k) for k in sweep.axes]
        coords: dict[str, Any] = {_dim(k): v for k, v in sweep.axes.items()}
    else:
        dims = ["point"]
        coords = {"point": np.arange(sweep.cells), **{_dim(k): ("point", v) for k, v in sweep.axes.items()}}

    def grid(values: list[Any], dtype: Any) -> np.ndarray:
        return np.array(values, dtype=dtype).reshape(shape)

    ordered = [rows[i] for i in range(sweep.cells)]
    data_vars["diverged"] = (dims, grid([m["diverged"] for m in ordered], np.int8),
                             {"description": "1 if the run left the bound or turned non-finite"})  # fmt: skip
    for key in SCALARS:
        values = [math.nan if m[key] is None else m[key] for m in ordered]
        attrs = {"description": f"metrics['{key}']"}
        if key == "t_diverged":
            attrs["missing"] = "NaN: the run did not diverge"
        data_vars[key] = (dims, grid(values, np.float64), attrs)
    for key in PER_ORDER:
        values = [[math.nan if v is None else v for v in m[key]] for m in ordered]
        data_vars[key] = ([*dims, "derivative"], np.array(values, dtype=np.float64).reshape(*shape, orders),
                          {"description": f"metrics['{key}'] per derivative order 0 … n; NaN where a run "
                                          "diverged before settling"})  # fmt: skip
    coords["derivative"] = np.arange(orders)
    return xr.Dataset(data_vars, coords=coords, attrs={"sweep": sweep.source, "base_scenario": sweep.base_name,
                                                      "method": sweep.method, "axes": json.dumps(list(sweep.axes))})  # fmt: skip


def _dim(key: str) -> str:
    return key.replace(".", "__")


def _write_dataset(ds: Any, path: Path) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}-", suffix=".nc")
    os.close(fd)
    ds.to_netcdf(tmp, engine="scipy")
    os.replace(tmp, path)


def _open(path: Path) -> Any:
    import xarray as xr

    with xr.open_dataset(path, engine="scipy") as ds:
        return ds.load()


def open_sweep(path: str | os.PathLike[str]) -> Any:
    """Load a finished sweep's dataset (``DIR/sweep.nc`` or the file itself)."""
    p = Path(path)
    return _open(p / "sweep.nc" if p.is_dir() else p)


def run_sweep_on_dask(
    path: str | os.PathLike[str] | Sweep,
    out: str | os.PathLike[str],
    address: str | None = None,
    local_workers: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> SweepOutcome:
    """:func:`run_sweep` with the chunks as Dask tasks: on a running scheduler at ``address``,
    or on a ``distributed.LocalCluster`` of ``local_workers`` processes on loopback.

    The checkpoints are the same files, so a sweep started on Dask resumes locally and vice versa.
    Needs the ``dask`` extra: ``pip install "mfsmc[dask]"``.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ValueError('Dask is not installed: pip install "mfsmc[dask]"') from None
    if (address is None) == (local_workers is None):
        raise ValueError("give either a scheduler address or a number of local workers")
    if local_workers is not None:
        with LocalCluster(n_workers=local_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster, Client(cluster) as client:  # fmt: skip
            return run_sweep(path, out, pool=client.get_executor(), progress=progress)
    with Client(address) as client:
        return run_sweep(path, out, pool=client.get_executor(), progress=progress)
