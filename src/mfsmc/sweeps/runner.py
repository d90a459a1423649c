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
import contextlib
import os
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc._jit import fingerprint, package_fingerprint
from mfsmc._output import OutputError, check_output_target, publish, write_atomic
from mfsmc._processes import worker_pool
from mfsmc.controllers.tde import TDEStabilityWarning
from mfsmc.simulation.batch import fingerprint_of_drift, simulate_batch
from mfsmc.sweeps.spec import Sweep, axis_dimension, load_sweep

SCALARS = ("u_max", "u_total_variation", "sliding_condition", "sliding_violations", "t_diverged", "tolerance")
PER_ORDER = ("max_abs_error", "max_abs_error_all", "rms_error", "iae")


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep run did."""

    cells: int
    diverged: int
    failed: int  # diverged, or did not track
    wall_s: float
    throughput: float  # trajectory-steps per second over the chunks computed now
    computed_chunks: int
    already_done: bool
    dataset_path: Path

    def as_dict(self) -> dict[str, Any]:
        return {"cells": self.cells, "diverged": self.diverged, "failed": self.failed, "wall_s": self.wall_s,
                "throughput": self.throughput,
                "computed_chunks": self.computed_chunks, "already_done": self.already_done,
                "dataset": str(self.dataset_path)}  # fmt: skip


def sweep_key(sweep: Sweep) -> dict[str, str]:
    """What determines a sweep's numbers, each part fingerprinted: checkpoints are served only when all agree.

    The parts: the base scenario's values and the axes (``values``), mfsmc's own
    source (``mfsmc``), and the code of each user function the scenario imports,
    under its scenario key (``plant.function``, …), with what it calls.
    """
    parts = {
        "values": fingerprint(json.dumps(sweep.base, sort_keys=True), sweep.method,
                              tuple((k, v.tobytes()) for k, v in sweep.axes.items())),  # fmt: skip
        "mfsmc": package_fingerprint(),
    }
    for key, fn in sweep.scenario(0).functions().items():
        parts[key] = fingerprint(fn)
    return parts


def chunks(sweep: Sweep) -> list[range]:
    """The cells of each checkpoint chunk."""
    return [range(i, min(i + sweep.chunk, sweep.cells)) for i in range(0, sweep.cells, sweep.chunk)]


def _chunk_path(out: Path, index: int) -> Path:
    return out / "chunks" / f"chunk-{index:06d}.json"


def run_chunk(sweep: Sweep, out: str, index: int, threads: int | None = None) -> tuple[int, int]:
    """Simulate one chunk's cells and checkpoint their metrics; returns (chunk, trajectory-steps).

    Cells that share a plant drift, a law's kind and step, a reference, a disturbance and a time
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
                                   threads=threads, tolerance=sc.tolerance)  # fmt: skip
            for (cell, _), m in zip(members, batch, strict=True):
                metrics[cell] = m
                steps += max(m["samples"] - 1, 0)
    rows = [{"cell": cell, "metrics": metrics[cell]} for cell in cells]
    write_atomic(_chunk_path(Path(out), index), json.dumps({"chunk": index, "rows": rows}, allow_nan=False))
    return index, steps


def _batch_key(sc: Any) -> tuple[Any, ...] | None:
    """What cells must share to run in one batch, or None when a cell cannot be batched."""
    if not sc.batchable:
        return None
    each = sc.disturbance if isinstance(sc.disturbance, list) else [sc.disturbance]
    disturbance = [None if d is None else fingerprint(type(d).__qualname__, tuple(sorted(vars(d).items()))) for d in each]
    gain = getattr(sc.plant, "gain_function", None)  # a plant of many channels: its input matrix's function
    return (fingerprint_of_drift(sc.plant), None if gain is None else fingerprint(gain), sc.plant.param_array.shape[0],
            sc.controller.kernel_key(), repr(sc.reference), sc.t_final, sc.ts, sc.substeps, sc.settle, tuple(disturbance),
            sc.tolerance)  # fmt: skip


MANIFEST = Path("chunks") / "sweep.json"
OUTPUTS = ("sweep.nc", "boundary_map.png", "boundary_map.svg", "boundary_map.pdf")


def _owned(out: Path, rel: Path) -> bool:
    """Whether ``rel`` inside a sweep directory is a file a sweep writes."""
    parts = rel.parts
    if len(parts) == 1:
        return parts[0] in OUTPUTS or parts[0].startswith((".sweep.nc-", ".boundary_map."))
    return len(parts) == 2 and parts[0] == "chunks" and (
        parts[1] == "sweep.json" or parts[1].startswith(("chunk-", ".chunk-", ".sweep.json-")))  # fmt: skip


def _claim(out: Path, force: bool) -> None:
    """Refuse an output directory that holds files no sweep wrote (with ``force``: unless they would be replaced)."""
    check_output_target(out)
    if not out.is_dir():
        return
    others = sorted(p.relative_to(out).as_posix() for p in out.rglob("*")
                    if not p.is_dir() and not _owned(out, p.relative_to(out)))  # fmt: skip
    if not (out / MANIFEST).exists():
        taken = [name for name in OUTPUTS if (out / name).exists()]
        if taken:
            raise OutputError(f"--out {out}: would replace {', '.join(taken)}, which mfsmc did not write; "
                              "move it away or give another directory")  # fmt: skip
    if others and not force:
        raise OutputError(f"--out {out}: holds files mfsmc did not write ({', '.join(others[:3])}); give a new or "
                          "empty directory, or --force to write beside them (none of them is touched)")  # fmt: skip


def prepare(sweep: Sweep, out: Path, force: bool = False, restart: bool = False) -> None:
    """Claim ``out`` for the sweep and check its checkpoints (see :func:`run_sweep`); a ValueError when it cannot be."""
    _claim(out, force)
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    manifest = out / MANIFEST
    parts = sweep_key(sweep)
    if manifest.exists():
        try:
            held = json.loads(manifest.read_text(encoding="utf-8")).get("parts", {})
        except (OSError, ValueError, AttributeError):
            held = {}
        if held != parts and not restart:
            raise ValueError(f"{out} holds checkpoints computed with {_what_differs(held, parts)}; run again with "
                             "--restart to discard them and recompute, or give another --out")  # fmt: skip
        if held == parts:
            return
        _discard(out)
    write_atomic(manifest, json.dumps({"parts": parts, "source": sweep.source, "cells": sweep.cells}))


def _what_differs(held: dict[str, str], parts: dict[str, str]) -> str:
    if not held:
        return "an earlier mfsmc (no record of their code)"
    said = []
    if held.get("values") != parts["values"]:
        said.append("other scenario values or axes")
    if held.get("mfsmc") != parts["mfsmc"]:
        said.append("another version of mfsmc's code")
    for key in sorted((set(held) | set(parts)) - {"values", "mfsmc"}):
        if held.get(key) != parts.get(key):
            said.append(f"other code of {key}")
    return ", ".join(said) or "another sweep"


def _discard(out: Path) -> None:
    """Remove a sweep's own checkpoints and outputs (files it wrote, by name)."""
    for path in [*(out / "chunks").glob("chunk-*.json"), *(out / name for name in OUTPUTS)]:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def run_sweep(
    path: str | os.PathLike[str] | Sweep,
    out: str | os.PathLike[str],
    jobs: int = 1,
    pool: Executor | None = None,
    progress: Callable[[int], None] | None = None,
    *,
    force: bool = False,
    restart: bool = False,
    figure_format: str = "png",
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
    force : bool
        Write into ``out`` even when it holds files no sweep wrote (beside them, never over them).
    restart : bool
        Discard checkpoints that were computed with other values or other code
        (without it, such checkpoints stop the run with a ValueError saying what differs).
    figure_format : {"png", "svg", "pdf"}
        The boundary map's format.

    Checkpoints are served only when the scenario's values, the axes, mfsmc's
    source and the code of every user function the scenario imports are those
    they were computed with (:func:`sweep_key`): a sweep never mixes numbers of
    two versions of a plant.
    """
    sweep = path if isinstance(path, Sweep) else load_sweep(path)
    out = Path(out)
    dataset_path = out / "sweep.nc"
    prepare(sweep, out, force, restart)
    all_chunks = chunks(sweep)
    todo = [i for i in range(len(all_chunks)) if not _chunk_path(out, i).exists()]
    if not todo and dataset_path.exists():
        ds = _open(dataset_path)
        return SweepOutcome(sweep.cells, int(ds["diverged"].sum()), int(ds["failed"].sum()), 0.0, 0.0, 0, True, dataset_path)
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

    boundary_map(ds, out / f"boundary_map.{figure_format}", figure_format)
    return SweepOutcome(sweep.cells, int(ds["diverged"].sum()), int(ds["failed"].sum()), wall, steps / wall if wall > 0 else 0.0,
                        len(todo), False, dataset_path)  # fmt: skip


def _execute(sweep: Sweep, out: str, todo: list[int], jobs: int, pool: Executor | None) -> Iterator[tuple[int, int]]:
    # The loaded sweep travels to the workers (it pickles): no chunk reads and checks the file again.
    if pool is None and jobs <= 1:
        for index in todo:
            yield run_chunk(sweep, out, index)
        return
    with contextlib.nullcontext(pool) if pool is not None else worker_pool(jobs) as executor:
        futures = [executor.submit(run_chunk, sweep, out, index, 1) for index in todo]
        try:
            for done in as_completed(futures):
                yield done.result()
        finally:
            for f in futures:
                f.cancel()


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
        dims = [axis_dimension(k) for k in sweep.axes]
        coords: dict[str, Any] = {axis_dimension(k): v for k, v in sweep.axes.items()}
    else:
        dims = ["point"]
        coords = {"point": np.arange(sweep.cells), **{axis_dimension(k): ("point", v) for k, v in sweep.axes.items()}}

    def grid(values: list[Any], dtype: Any) -> np.ndarray:
        return np.array(values, dtype=dtype).reshape(shape)

    ordered = [rows[i] for i in range(sweep.cells)]
    data_vars["diverged"] = (dims, grid([m["diverged"] for m in ordered], np.int8),
                             {"description": "1 if the run left the bound or turned non-finite"})  # fmt: skip
    data_vars["failed"] = (dims, grid([m["failed"] for m in ordered], np.int8),
                           {"description": "1 if the run diverged or did not track (max |x − x_d| after settling "
                                           "above the tolerance)"})  # fmt: skip
    many = isinstance(first["u_max"], list)  # a plant of many channels: a "channel" dimension
    channel_dims = ["channel"] if many else []
    for key in (k for k in SCALARS if k in first):  # a law without a sliding variable has no sliding metrics
        per = many and key != "t_diverged"
        values = [_nan(m[key]) if per else math.nan if m[key] is None else m[key] for m in ordered]
        attrs = {"description": f"metrics['{key}']" + (" per channel" if per else "")}
        if key == "t_diverged":
            attrs["missing"] = "NaN: the run did not diverge"
        data_vars[key] = ([*dims, *channel_dims] if per else dims, np.array(values, dtype=np.float64).reshape(
            *shape, *([len(first[key])] if per else [])), attrs)  # fmt: skip
    if many:  # each channel's list padded with NaN to the highest order + 1
        orders = max(len(v) for v in first["max_abs_error"])
    for key in PER_ORDER:
        rows_ = [[_nan(v) + [math.nan] * (orders - len(v)) for v in m[key]] if many else _nan(m[key]) for m in ordered]
        data_vars[key] = ([*dims, *channel_dims, "derivative"],
                          np.array(rows_, dtype=np.float64).reshape(*shape, *([len(first[key])] if many else []), orders),
                          {"description": f"metrics['{key}'] per {'channel and ' if many else ''}derivative order "
                                          "0 … n; NaN where a run diverged before settling"})  # fmt: skip
    if many:
        coords["channel"] = np.arange(1, len(first["u_max"]) + 1)
    coords["derivative"] = np.arange(orders)
    return xr.Dataset(data_vars, coords=coords, attrs={"sweep": sweep.source, "base_scenario": sweep.base_name,
                                                      "method": sweep.method, "axes": json.dumps(list(sweep.axes))})  # fmt: skip


def _nan(values: list[Any]) -> list[float]:
    return [math.nan if v is None else v for v in values]


def _write_dataset(ds: Any, path: Path) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}-", suffix=".nc")
    os.close(fd)
    try:
        ds.to_netcdf(tmp, engine="scipy")
        publish(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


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
    *,
    force: bool = False,
    restart: bool = False,
    figure_format: str = "png",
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
    _claim(Path(out), force)  # before a cluster is started
    if local_workers is not None:
        with LocalCluster(n_workers=local_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster, Client(cluster) as client:  # fmt: skip
            return run_sweep(path, out, pool=client.get_executor(), progress=progress, force=force, restart=restart,
                             figure_format=figure_format)
    with Client(address) as client:
        return run_sweep(path, out, pool=client.get_executor(), progress=progress, force=force, restart=restart,
                             figure_format=figure_format)
