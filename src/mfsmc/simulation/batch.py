"""simulate_batch(): many cells of the same plant drift and law at once, metrics only."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mfsmc._internals import NumbaError
from mfsmc._jit import fingerprint, python_function
from mfsmc._resources import check_fits
from mfsmc._validation import check_count, check_vector
from mfsmc.actuators.actuator import Actuator, ideal_parameters
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.controllers.switching import BAND_CONDITION
from mfsmc.controllers.tde import TDEStabilityWarning
from mfsmc.disturbances.disturbance import Disturbance
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.plants.plant import Plant
from mfsmc.references.reference import Reference
from mfsmc.simulation._batch import metric_columns
from mfsmc.simulation.channels import simulate_channels_batch
from mfsmc.simulation.grid import RunGrid, available_cpus, batch_metrics, run_on_threads, sample_count
from mfsmc.simulation.kernels import batch_kernel
from mfsmc.simulation.result import check_tolerance, column_tolerance
from mfsmc.simulation.simulate import simulate


def fingerprint_of_drift(plant: Plant) -> str:
    """What cells of one batch must share: the drift function and how it is called."""
    return fingerprint(python_function(plant.drift), plant.takes_params, plant.order)


def simulate_batch(
    plants: Sequence[Plant],
    controllers: Sequence[SampledLaw],
    reference: Reference,
    t_final: float,
    ts: float,
    x0: Sequence[Sequence[float] | None] | None = None,
    substeps: int = 1,
    settle: float | None = None,
    *,
    disturbance: Disturbance | None = None,
    actuators: Sequence[Actuator | None] | None = None,
    bound: float = 1e10,
    threads: int | None = None,
    compiled: bool = True,
    tolerance: float | None = None,
) -> list[dict[str, Any]]:
    """Run many cells at once and return each one's :attr:`~mfsmc.SimulationResult.metrics`.

    The cells share the plant's drift function and order, the reference, the
    disturbance, the time grid and the settling time, and their laws are of one
    kind with one compiled step (any registered law: the model-free law with any
    parameters and switching functions, Slotine & Li's with one model, a law of
    your own); each cell has its own plant parameters and gain, its own law's
    parameters and its own initial state. The loop keeps no trajectory: it streams the metrics, so memory
    grows with the cells, not with cells × steps. Each cell's metrics equal
    those of :func:`mfsmc.simulate` for it (maxima exactly, sums to rounding).

    Parameters
    ----------
    plants, controllers : sequences of equal length
        One plant and one law per cell.
    reference : Reference
        For plants of many channels, a list of one per channel; ``disturbance``
        too, and each cell's actuator may be a list of one per channel. Their
        cells run through the many-channel loop itself, one after another
        within a thread (see :func:`~mfsmc.simulation.channels.simulate_channels_batch`).
    t_final, ts, substeps, settle, bound
        As for :func:`mfsmc.simulate`.
    x0 : sequence, optional
        One initial state per cell (None: matched to the reference).
    disturbance : Disturbance, optional
        The additive input d(t) on the highest derivative, the same for every cell.
    actuators : sequence, optional
        One :class:`~mfsmc.Actuator` (limits, rate limit, lag, feedback) or None
        per cell (None: the ideal actuator), as ``simulate(actuator=...)``.
    threads : int, optional
        Threads to run the cells on (default: every CPU this process may use).
    tolerance : float, optional
        The tolerance of each cell's ``tracked``, as for :func:`mfsmc.simulate`
        (default: 10 % of x_d's peak-to-peak range).
    compiled : bool
        False runs each cell through ``simulate(..., compiled=False)`` instead,
        in pure Python: for a few short cells that costs less than compiling
        the batched loop (each cell is checked, and warned about, as
        ``simulate`` does).

    Examples
    --------
    >>> import mfsmc
    >>> laws = [mfsmc.ModelFreeSMC(2, lam, 0.1) for lam in (10.0, 20.0)]
    >>> m = simulate_batch([mfsmc.mck_linear()] * 2, laws, mfsmc.Sine(), 2.0, 1e-4)
    >>> m[1]["max_abs_error"][0] < m[0]["max_abs_error"][0]
    True
    """
    cells = len(plants)
    if cells == 0 or len(controllers) != cells:
        raise ValueError(f"give one controller per plant, at least one cell; got {cells} plants, {len(controllers)} controllers")
    tolerance = check_tolerance(tolerance)
    if not compiled:
        return _one_by_one(plants, controllers, reference, RunGrid(t_final, ts, substeps, settle, bound, tolerance=tolerance),
                           disturbance, (x0, actuators), compiled=False)  # fmt: skip
    threads = available_cpus() if threads is None else check_count("threads", threads)
    grid = RunGrid(t_final, ts, substeps, settle, bound, tolerance=tolerance).checked()
    if isinstance(plants[0], MultiChannelPlant):  # references, disturbances and x0 as simulate takes them for it
        return simulate_channels_batch(plants, controllers, reference, grid, disturbance, (x0, actuators), threads)
    _check_cells(plants, controllers)
    _warn_if_unstable(plants, controllers)
    if disturbance is not None and not isinstance(disturbance, Disturbance):
        raise TypeError(f"disturbance must be a Disturbance, got {type(disturbance).__name__}")
    arrays = _Cells.of(plants, controllers, reference, grid, x0, disturbance, actuators)
    out = _run_cells(arrays, plants[0], controllers, grid, threads)
    if out is None:  # a drift Numba cannot compile: simulate runs it in Python, and says so
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TDEStabilityWarning)  # warned above already
            return _one_by_one(plants, controllers, reference, grid, disturbance, (arrays.starts, arrays.actuators),
                               compiled=True)  # fmt: skip
    tol = column_tolerance(arrays.ref[:, 0], tolerance)
    metrics = [batch_metrics(out[i], arrays.n, grid.ts, arrays.samples, arrays.k_settle, arrays.sliding, tol)
               for i in range(cells)]  # fmt: skip
    if arrays.sliding:
        for m, c, bw in zip(metrics, controllers, arrays.band, strict=True):
            m["quasi_sliding_band"] = float(bw) if c.switching.name in BAND_CONDITION else None  # type: ignore[attr-defined]
    return metrics


def _check_cells(plants: Sequence[Plant], controllers: Sequence[SampledLaw]) -> None:
    """The cells share one drift and order, and their laws one kind and compiled step."""
    first = plants[0]
    key = fingerprint_of_drift(first)
    for i, c in enumerate(controllers):
        if not isinstance(c, SampledLaw):
            raise TypeError(f"controllers[{i}] must be an mfsmc law (ModelFreeSMC, …), got {type(c).__name__}")
    law_key = controllers[0].kernel_key()
    for i, (p, c) in enumerate(zip(plants, controllers, strict=True)):
        if c.kernel_key() != law_key:
            raise ValueError(f"controllers[{i}] must be of the first law's kind and step ({controllers[0].kind.name!r})")
        same_drift = p.drift is first.drift and p.takes_params == first.takes_params
        if not (same_drift or fingerprint_of_drift(p) == key) or p.order != first.order or c.order != first.order:
            raise ValueError(f"plants[{i}] must share the first plant's drift and order ({first.name!r}, {first.order})")


@dataclass(frozen=True)
class _Cells:
    """Every cell's arrays, as the batched loop takes them (one row a cell), and the tables the cells share."""

    n: int
    samples: int
    k_settle: int
    ref: np.ndarray
    dist: np.ndarray
    actuators: list[Actuator | None]
    P_act: np.ndarray
    decay: np.ndarray
    starts: np.ndarray
    P_plant: np.ndarray
    B: np.ndarray
    P_ctrl: np.ndarray
    MEM0: np.ndarray
    sliding: bool
    band: np.ndarray
    eta: np.ndarray

    @staticmethod
    def of(plants: Sequence[Plant], controllers: Sequence[SampledLaw], reference: Reference, grid: RunGrid,
           x0: Sequence[Any] | None, disturbance: Disturbance | None, actuators: Sequence[Any] | None) -> _Cells:  # fmt: skip
        """The cells' arrays, once it is known that they fit in memory."""
        cells, first, ts = len(plants), plants[0], grid.ts
        n, samples = first.order, sample_count(grid.t_final, ts)
        check_fits(f"simulate_batch: {cells:,} cells of {samples:,} samples",
                   8.0 * samples * ((n + 1) + (2 * grid.substeps if disturbance is not None else 0))
                   + 8.0 * cells * (64 + 8 * n),
                   "the reference table grows with the samples: shorten the horizon or lengthen ts, or run the cells "
                   "one by one through simulate with record_every=0")  # fmt: skip
        ref = reference.table(ts, samples, n)
        acts = [None] * cells if actuators is None else list(actuators)
        if len(acts) != cells or not all(a is None or isinstance(a, Actuator) for a in acts):
            raise ValueError(f"actuators must be one Actuator or None per cell ({cells})")
        starts = np.empty((cells, n))
        for i in range(cells):
            given = None if x0 is None else x0[i]
            starts[i] = ref[0, :n] if given is None else check_vector(f"x0[{i}]", given, n)
        P_plant = np.zeros((cells, max(1, first.param_array.shape[0])))
        for i, p in enumerate(plants):
            P_plant[i, : p.param_array.shape[0]] = p.param_array
        P_ctrl = np.stack([c.parameters for c in controllers])
        if len({p.shape for p in P_ctrl}) > 1:
            raise ValueError("the laws' parameter arrays must have one size (laws of one order)")
        sliding = controllers[0].kind.sliding
        if sliding and controllers[0].band_follows_w:
            raise ValueError(f"a {type(controllers[0]).__name__}'s quasi-sliding band follows the run's max |w|, which "
                             "the batched loop does not know in advance: run its cells through simulate")  # fmt: skip
        return _Cells(
            n, samples, int(np.argmax(np.arange(samples) * ts >= grid.settle - 1e-9 * ts)), ref,
            np.zeros(0) if disturbance is None else disturbance.table(ts, samples, grid.substeps), acts,
            np.stack([ideal_parameters(0)[1] if a is None else a.parameters(0) for a in acts]),
            np.array([_lag_decay(a, ts / grid.substeps) for a in acts]), starts, P_plant,
            np.array([p.gain for p in plants]), P_ctrl, np.stack([c.initial_state() for c in controllers]), sliding,
            np.array([2.0 * c.quasi_sliding_gain(np.zeros(0)) * ts if sliding else 0.0 for c in controllers]),
            np.array([c.eta if sliding else 0.0 for c in controllers]),  # type: ignore[attr-defined]
        )  # fmt: skip


def _run_cells(a: _Cells, first: Plant, controllers: Sequence[SampledLaw], grid: RunGrid,
               threads: int) -> np.ndarray | None:  # fmt: skip
    """The cells' metric columns (layout: ``_batch.py``), one compiled loop per law variant with or without an
    actuator, spans of cells on threads; None when Numba cannot compile the drift."""
    n = a.n
    OUT = np.zeros((len(controllers), metric_columns(n)))
    for j in range(n + 1):
        OUT[:, 1 + 5 * j + 3] = np.inf  # running min of x̃^(j)
        OUT[:, 1 + 5 * j + 4] = -np.inf  # running max
    kinds = np.array([c.variant for c in controllers]) * 2 + np.array([act is not None for act in a.actuators])
    for kind in np.unique(kinds):  # one kernel per variant (switching function), with or without an actuator
        rows = np.flatnonzero(kinds == kind)
        loop = batch_kernel(first, controllers[rows[0]], actuated=a.actuators[rows[0]] is not None)
        pl, b, pc, mem, x, bw, et, pa, dc = (a.P_plant[rows], a.B[rows], a.P_ctrl[rows], a.MEM0[rows], a.starts[rows],
                                             a.band[rows], a.eta[rows], a.P_act[rows], a.decay[rows])  # fmt: skip
        part = OUT[rows]

        def run(lo: int, hi: int) -> None:
            loop((pl[lo:hi], b[lo:hi], pc[lo:hi], mem[lo:hi], x[lo:hi], pa[lo:hi], dc[lo:hi]), (a.ref, a.dist),  # noqa: B023
                 (grid.ts, grid.substeps, grid.bound), (a.k_settle, bw[lo:hi], et[lo:hi]), part[lo:hi])  # fmt: skip  # noqa: B023

        try:
            run_on_threads(run, len(rows), threads)
        except NumbaError:
            return None
        OUT[rows] = part
    return OUT


def _one_by_one(plants: Sequence[Plant], controllers: Sequence[SampledLaw], reference: Any, grid: RunGrid,
                disturbance: Any, per_cell: tuple[Sequence[Any] | None, Sequence[Any] | None],
                compiled: bool) -> list[dict[str, Any]]:  # fmt: skip
    """Each cell's metrics from its own ``simulate`` (in pure Python unless ``compiled``); ``per_cell`` = (x0,
    actuators), each None or one entry per cell."""
    cells = len(plants)
    x0, actuators = per_cell
    for name, given in (("x0", x0), ("actuators", actuators)):
        if given is not None and len(given) != cells:
            raise ValueError(f"{name} must hold one entry per cell ({cells}), got {len(given)}")
    return [simulate(p, c, reference, grid.t_final, grid.ts, None if x0 is None else x0[i], grid.substeps, grid.settle,
                     bound=grid.bound, disturbance=disturbance, actuator=None if actuators is None else actuators[i],
                     compiled=compiled, tolerance=grid.tolerance).metrics
            for i, (p, c) in enumerate(zip(plants, controllers, strict=True))]  # fmt: skip


def _lag_decay(actuator: Actuator | None, h: float) -> tuple[float, float]:
    """The lag's decay over h/2 and h, as ``_loop.py`` computes it (0 without a lag)."""
    if actuator is None or actuator.lag <= 0.0:
        return 0.0, 0.0
    half = math.exp(-0.5 * h / actuator.lag)
    return half, half * half


def _warn_if_unstable(plants: Sequence[Plant], controllers: Sequence[SampledLaw]) -> None:
    """One warning for all the cells whose b/b̄ is outside (0, 2), as simulate gives one per run (model-free laws)."""
    if not isinstance(controllers[0], ModelFreeSMC):
        return
    ratios = np.array([p.gain / c.input_gain for p, c in zip(plants, controllers, strict=True)])  # type: ignore[attr-defined]
    bad = ratios[(ratios <= 0.0) | (ratios >= 2.0)]
    if bad.size:
        warnings.warn(
            f"{bad.size} of {ratios.size} cells have b/b̄ outside (0, 2) ({bad.min():.3g} to {bad.max():.3g}), "
            "where time-delay estimation is stable: expect them to diverge whatever K is",
            TDEStabilityWarning,
            stacklevel=3,
        )
