"""simulate() for a plant of m channels: the single-channel loop's semantics, channel by channel (docs/method.md §5)."""

from __future__ import annotations

import dataclasses
import numbers
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from mfsmc._jit import python_function
from mfsmc._resources import check_fits
from mfsmc._validation import check_vector
from mfsmc.actuators.actuator import Actuator, ideal_parameters
from mfsmc.actuators.steps import actuator_actuate
from mfsmc.controllers.channels import MultiChannelLaw
from mfsmc.controllers.model_free import MultiChannelModelFreeSMC
from mfsmc.controllers.switching import BAND_CONDITION
from mfsmc.controllers.tde import TDEStabilityWarning, tde_margin, warn_if_unstable_matrix
from mfsmc.disturbances.disturbance import Disturbance
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.references.reference import Reference
from mfsmc.sensors.sensor import Sensor, ideal_setup
from mfsmc.simulation.failure import Failure, function_name, likely_causes, stop_reason, stop_values, watched
from mfsmc.simulation.grid import (
    SEGMENT,
    Ending,
    Parts,
    Records,
    RunGrid,
    batch_metrics,
    join_pieces,
    run_on_threads,
    sample_count,
)
from mfsmc.simulation.kernels import Pieces, channels_kernel, checked, run_kernel
from mfsmc.simulation.result import (
    MetricStream,
    MultiChannelResult,
    SimulationResult,
    column_tolerance,
    merge_channels,
    reference_tolerance,
)

TDE_CHECKS = 64  # states of a run at which ρ(I − B·B̄⁻¹) is checked, when B depends on the state
REPLAY_SAMPLES = 20_000  # a run that turned non-finite before this sample is replayed in Python to name the function


def simulate_channels(plant: MultiChannelPlant, controller: Any, reference: Any, x0: object, grid: RunGrid,
                      parts: Parts, compiled: bool) -> MultiChannelResult:  # fmt: skip
    """The many-channel run of :func:`mfsmc.simulate`, its ``grid`` checked: the law checked against the plant, the
    run's samples, the start and its TDE check, the segments run, the result."""
    _check_law(plant, controller)
    ts, settle, every, bound, tolerance = grid.ts, grid.settle, grid.every, grid.bound, grid.tolerance
    sensor, actuator = parts.sensor, parts.actuator
    table = _ChannelGrid.of(plant, controller, reference, parts.disturbance, grid)
    start = check_vector("x0", x0, plant.state_size) if x0 is not None else table.ref_table(1, 0)[0, _state_columns(plant)]
    f_start, b_start = _check_functions(plant, start)
    warned = False  # one warning a run
    if isinstance(controller, MultiChannelModelFreeSMC):
        warned = not warn_if_unstable_matrix(b_start, controller.input_gain, "at the initial state").stable
    meas0 = [np.append(start[o : o + n], f_start[i]) for i, (o, n) in enumerate(zip(plant.offsets, plant.order, strict=True))]
    sense, estimate, ps, ss, pe, se, draws = _sensors(sensor, plant.order, ts, meas0)
    actuate, pa, sa = _actuators(actuator, plant.channels, grid.delay)
    pieces = Pieces(sense, estimate, actuate)
    kernel = channels_kernel(plant, controller, pieces, compiled=compiled)
    streams = [_stream(controller, i, n, ts, settle) for i, n in enumerate(plant.order)] if every != 1 else None
    run = _Segments(table, (ps, ss, pe, se, pa, sa), draws, streams, kernel, pieces)
    run.go(plant, controller, start, bound, every)
    tolerances = [tolerance] * plant.channels
    failure = None
    if run.done < table.samples:
        if tolerance is None:  # each reference's range over the whole run, not over the samples run
            tolerances = [reference_tolerance(r, ts, table.samples, n) for r, n in zip(table.refs, plant.order, strict=True)]
        failure = _channels_failure(plant, controller, run.done * ts, ts, run.stop, bound)
        if failure.kind == "non-finite" and compiled and checked(plant) and run.done < REPLAY_SAMPLES:
            # A checked function may have raised: the pure-Python loop up to the failing sample names it.
            replay = dataclasses.replace(grid, t_final=(run.done + 1) * ts, settle=min(settle, run.done * ts), every=0)
            simulate_channels(plant, controller, reference, x0, replay, parts, False)
    names = (("s", "sdot") if controller.kind.sliding else ()) + controller.kind.terms
    m, width = plant.channels, table.width
    t_, x_, xd_, u_, uc_, *term_arrays = join_pieces(run.kept, [(0,), (0, width), (0, width), *[(0, m)] * (2 + len(names))])
    if plant.gain_function is not None and isinstance(controller, MultiChannelModelFreeSMC) and not warned:
        _warn_along_the_run(plant, controller, run.b_states, x_)
    info = {"plant": plant.name, "controller": repr(controller), "law": controller.kind.name,
            "substeps": grid.substeps, "compiled": run.kernel.compiled,
            "specialised": run.kernel.compiled and run.kernel.specialised, "sensor": repr(sensor),
            "actuator": repr(actuator), "disturbance": repr(parts.disturbance), "computation_delay": grid.delay,
            "settle": settle, "t_end": (table.samples - 1) * ts, "channels": m}  # fmt: skip
    return many_channel_result(controller, plant.order, ((t_, x_, xd_, u_, uc_), dict(zip(names, term_arrays, strict=True))),
                               grid, Ending(run.done, table.samples, ts, failure), info, (streams, tolerances))  # fmt: skip


def _check_law(plant: MultiChannelPlant, controller: Any) -> None:
    if not isinstance(controller, MultiChannelLaw):
        raise TypeError(f"a plant of {plant.channels} channels needs a law over channels, e.g. "
                        f"ModelFreeSMC(order={plant.order}, …); got {type(controller).__name__}")  # fmt: skip
    if controller.order != plant.order:
        raise ValueError(f"plant orders {plant.order} and controller orders {controller.order} differ")


@dataclasses.dataclass(frozen=True)
class _ChannelGrid:
    """The run's samples, what of them is kept in memory at once (``span``), the references and disturbances."""

    plant: MultiChannelPlant
    ts: float
    substeps: int
    samples: int
    span: int
    width: int
    refs: list[Any]
    dists: list[Any]

    @classmethod
    def of(cls, plant: MultiChannelPlant, controller: Any, reference: Any, disturbance: Any,
           grid: RunGrid) -> _ChannelGrid:  # fmt: skip
        """The run's samples on ``grid``, once they are known to fit in memory."""
        m, ts, substeps, every = plant.channels, grid.ts, grid.substeps, grid.every
        width = plant.state_size + m
        refs = _per_channel_objects("reference", reference, m, Reference, allow_none=False)
        dists = _per_channel_objects("disturbance", disturbance, m, Disturbance)
        samples = grid.samples
        n_terms = 2 * controller.kind.sliding + len(controller.kind.terms)
        row = 8.0 * (2 * width + 1 + m * (2 + n_terms))
        kept = samples if every == 1 else (0 if every == 0 else -(-samples // every))
        span = samples if every == 1 else min(SEGMENT, samples)
        shaped = sum(1 for d in dists if d is not None and not d.pointwise)  # tabulated over the whole run
        check_fits(f"simulate: {samples:,} samples of a plant of {m} channels",
                   row * (kept + span) + 16.0 * substeps * samples * shaped,
                   "record every k-th sample or none (record_every=k or 0), the metrics still taken from every sample")  # fmt: skip
        return cls(plant, ts, substeps, samples, span, width, refs, dists)

    def ref_table(self, rows: int, start: int) -> np.ndarray:
        """The references of ``rows`` samples from sample ``start``: x_d … x_d^(n) of each channel side by side."""
        out = np.empty((rows, self.width))
        for i, (r, n) in enumerate(zip(self.refs, self.plant.order, strict=True)):
            lo = self.plant.offsets[i] + i
            r.fill(self.ts, n, start, out[:, lo : lo + n + 1])
        return out


class _Segments:
    """The compiled loop run a segment of ``span`` samples at a time, what is kept of each, and where it stopped."""

    def __init__(self, grid: _ChannelGrid, io: tuple[Any, ...], draws: list[Any], streams: list[MetricStream] | None,
                 kernel: Any, pieces: Pieces) -> None:  # fmt: skip
        self.grid, self.io, self.draws, self.streams, self.kernel, self.pieces = grid, io, draws, streams, kernel, pieces
        self.kept: list[tuple[np.ndarray, ...]] = []
        self.b_states: list[np.ndarray] = []  # states at which B is checked, when it depends on them
        self.done = 0
        self.stop: tuple[float, ...] = ()

    def go(self, plant: MultiChannelPlant, controller: Any, start: np.ndarray, bound: float, every: int) -> None:
        grid, m = self.grid, plant.channels
        kind, span, samples, ts = controller.kind, grid.span, grid.samples, grid.ts
        names = (("s", "sdot") if kind.sliding else ()) + kind.terms
        rec = Records.for_channels(span, grid.width, m, kind)
        T, X, U, UC, S, SD, TERMS = rec.head(span)
        bmat = plant.B(0.0, start) if plant.gain_function is None else np.zeros((m, m))
        state, p_ctrl, coef = controller.initial_state(), controller.parameters.copy(), controller.coefficients
        x, carry = start.copy(), np.zeros(m)
        whole = [None if d is None or d.pointwise else d.table(ts, samples, grid.substeps) for d in grid.dists]
        ps, ss, pe, se, pa, sa = self.io
        for k0 in range(0, samples, span):
            rows = min(span, samples - k0)
            ref = grid.ref_table(rows, k0)
            noise = np.zeros((rows, m, max(plant.order) + 1))
            for i, draw in enumerate(self.draws):
                if draw is not None:
                    noise[:, i, : plant.order[i] + 1] = draw(rows)
            dist = _disturbance_rows(grid.dists, whole, ts, rows + (k0 + rows < samples), grid.substeps, k0)
            if plant.gain_function is not None:
                self.b_states.append(x.copy())
            args = ((plant.param_array, bmat), (p_ctrl, state, coef), (ps, ss, pe, se), (pa, sa),
                    (ts, grid.substeps, bound, samples - 1), (k0, ref, noise, dist, x, carry),
                    rec.head(rows))  # fmt: skip
            count, self.kernel = run_kernel(self.kernel, plant, controller, args, self.pieces)  # type: ignore[arg-type]
            self.done += count
            columns = ([S[:count], SD[:count]] if kind.sliding else []) + [TERMS[:count, :, j] for j in range(len(kind.terms))]
            signals = (T[:count], X[:count], ref[:count], U[:count], UC[:count], *columns)
            self._keep(plant, signals, names, columns, k0, every)
            if count < rows:
                self.stop = (float(T[count]), *map(float, X[count]), *map(float, U[count]), *map(float, UC[count]))
                return

    def _keep(self, plant: MultiChannelPlant, signals: tuple[np.ndarray, ...], names: tuple[str, ...],
              columns: list[np.ndarray], k0: int, every: int) -> None:  # fmt: skip
        """A segment's samples into the metric streams, and every ``every``-th of them into what is kept."""
        if self.streams is None:
            self.kept.append(signals)
            return
        for i, stream in enumerate(self.streams):
            lo, hi = plant.offsets[i] + i, plant.offsets[i] + i + plant.order[i] + 1
            stream.add(signals[0], signals[1][:, lo:hi] - signals[2][:, lo:hi], signals[3][:, i],
                       {name: col[:, i] for name, col in zip(names, columns, strict=True)}, signals[2][:, lo])  # fmt: skip
        if every:
            self.kept.append(tuple(a[(-k0) % every :: every].copy() for a in signals))


def _warn_along_the_run(plant: MultiChannelPlant, controller: Any, b_states: list[np.ndarray], x_: np.ndarray) -> None:
    """ρ(I − B·B̄⁻¹) at the segments' starts and at states along the recorded run, when B depends on the state."""
    rows = np.linspace(0, len(x_) - 1, min(TDE_CHECKS, len(x_))).astype(int)
    states = list(x_[rows][:, _state_columns(plant)])
    Bs = np.array([plant.B(0.0, s) for s in [*b_states, *states] if np.all(np.isfinite(s))])
    if len(Bs):
        warn_if_unstable_matrix(Bs, controller.input_gain, "at states of the run")


def _channels_failure(plant: MultiChannelPlant, controller: Any, t: float, ts: float, stop: tuple[float, ...],
                      bound: float) -> Failure:  # fmt: skip
    """Why a many-channel run stopped at t, from the values its loop checked there (t, X, U, U_cmd)."""
    m, row = plant.channels, stop[1 : 1 + plant.state_size + plant.channels]
    rows = [row[o + i : o + i + n + 1] for i, (o, n) in enumerate(zip(plant.offsets, plant.order, strict=True))]
    u, u_cmd = stop[-2 * m : -m], stop[-m:]
    kind, message = stop_reason(t, stop_values(rows, u, u_cmd, True), bound)
    if kind == "non-finite" and checked(plant):
        message += " (a function of the plant's may have raised: run with compiled=False to see which)"
    return Failure(kind, t, message, hints=likely_causes(None, controller, ts, False))


def many_channel_result(controller: Any, orders: tuple[int, ...], recorded: tuple[tuple[np.ndarray, ...], dict[str, np.ndarray]],
                        grid: RunGrid, ending: Ending, info: dict[str, Any],
                        metrics: tuple[list[MetricStream] | None, list[float | None] | None]) -> MultiChannelResult:  # fmt: skip
    """The result of a many-channel run from what it recorded, ``recorded`` = (signals, terms): the signals (t, X,
    X_d, U, U_cmd) and the law's terms, with each channel's own result. ``metrics`` = (streams, tolerances): the
    channels' metric streams when the run streamed them, and the tolerance of each channel's ``tracked`` (None:
    the default)."""
    (signals, terms), (streams, tolerances) = recorded, metrics
    ts, settle, every = grid.ts, grid.settle, grid.every
    diverged, t_diverged, failure = ending.diverged, ending.t_diverged, ending.failure
    t_, x_, xd_, u_, uc_ = signals
    tolerances = tolerances or [None] * len(orders)
    channels = []
    lo = 0
    for i, n in enumerate(orders):
        law_i = _sliding_law(controller, i)
        streamed = None if streams is None else streams[i].metrics(diverged, t_diverged, tolerances[i])
        channel_terms = {name: a[:, i] for name, a in terms.items()}
        gain = None
        if law_i is not None:
            w = channel_terms["w"] if streams is None else np.array([streams[i].w_max])
            gain = law_i.quasi_sliding_gain(w)
        channels.append(SimulationResult(
            t=t_, x=x_[:, lo : lo + n + 1], x_d=xd_[:, lo : lo + n + 1], u=u_[:, i], u_commanded=uc_[:, i],
            terms=channel_terms, ts=ts, settle=settle, eta=None if law_i is None else law_i.eta,
            switching=None if law_i is None else law_i.switching.name, quasi_sliding_gain=gain, diverged=diverged,
            t_diverged=t_diverged, info={**info, "channel": i + 1}, record_every=every, streamed_metrics=streamed,
            failure=failure, tolerance=tolerances[i],
        ))  # fmt: skip
        lo += n + 1
    return MultiChannelResult(t=t_, x=x_, x_d=xd_, u=u_, u_commanded=uc_, terms=terms, channels=tuple(channels), ts=ts,
                              settle=settle, diverged=diverged, t_diverged=t_diverged, info=info, record_every=every,
                              failure=failure)  # fmt: skip


def _state_columns(plant: MultiChannelPlant) -> np.ndarray:
    """The columns of X within the recorded (x_i, …, x_i^(n_i)) of every channel."""
    return np.array([o + i + j for i, (o, n) in enumerate(zip(plant.offsets, plant.order, strict=True)) for j in range(n)])


def _sliding_law(controller: Any, i: int) -> Any:
    """Channel i's own law when the law has a sliding variable (its η, switching and band), else None."""
    laws = getattr(controller, "channel_laws", None)
    return laws[i] if laws is not None and controller.kind.sliding else None


def _stream(controller: Any, i: int, n: int, ts: float, settle: float) -> MetricStream:
    law_i = _sliding_law(controller, i)
    if law_i is None:
        return MetricStream(n, ts, settle)
    return MetricStream(n, ts, settle, law_i.eta, law_i.switching.name,
                        lambda w_max: law_i.quasi_sliding_gain(np.array([w_max])), not law_i.band_follows_w)  # fmt: skip


def _per_channel_objects(name: str, value: Any, m: int, kind: type, allow_none: bool = True) -> list[Any]:
    """One object per channel from a list of m (None where a channel has none)."""
    if value is None and allow_none:
        return [None] * m
    if isinstance(value, kind) or not isinstance(value, Sequence) or isinstance(value, str):
        raise TypeError(f"{name} of a plant of {m} channels must be a list of {m}, one per channel "
                        f"(mfsmc.{kind.__name__}{' or None' if allow_none else ''}), got {value!r}")  # fmt: skip
    if len(value) != m:
        raise ValueError(f"{name} must have one entry per channel ({m}), got {len(value)}")
    for i, v in enumerate(value):
        if not (isinstance(v, kind) or (allow_none and v is None)):
            raise TypeError(f"{name}[{i}] must be an mfsmc.{kind.__name__}{' or None' if allow_none else ''}, got {v!r}")
    return list(value)


def _check_functions(plant: MultiChannelPlant, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate the drift and the gain once in Python at x0: m real values, an m×m real matrix."""
    m = plant.channels
    p = plant.param_array
    drift = watched(python_function(plant.drift), function_name(plant.drift), False)
    with np.errstate(all="ignore"):
        value = drift(0.0, x0.copy(), p) if plant.takes_params else drift(0.0, x0.copy())
    f = _reals(value, (m,), f"drift of plant {plant.name!r}", f"{m} values, one per channel (a tuple)")
    if plant.gain_function is None:
        return f, plant.B(0.0, x0)
    fn = watched(python_function(plant.gain_function), function_name(plant.gain_function), False)
    with np.errstate(all="ignore"):
        value = fn(0.0, x0.copy(), p) if plant.gain_takes_params else fn(0.0, x0.copy())
    B = _reals(value, (m, m), f"gain of plant {plant.name!r}", f"an {m}×{m} matrix (m rows of m values)")
    return f, B


def _reals(value: object, shape: tuple[int, ...], what: str, expected: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{what} must return {expected}, got {value!r}") from None
    if arr.shape != shape or isinstance(value, numbers.Number):
        raise ValueError(f"{what} must return {expected}, got shape {arr.shape}: {value!r}")
    return arr


def _sensors(sensor: Any, orders: tuple[int, ...], ts: float, meas0: list[np.ndarray]) -> tuple[Any, ...]:
    """Each channel's sensor resolved for its order: the shared steps, their tables one row per channel, the noise."""
    m = len(orders)
    if sensor is None:
        setups = [ideal_setup(n) for n in orders]
        draws: list[Any] = [None] * m
    else:
        sensors = [sensor] * m if isinstance(sensor, Sensor) else _per_channel_objects("sensor", sensor, m, Sensor)
        if isinstance(sensor, Sensor) and isinstance(sensor.seed, numbers.Integral):  # independent noise per channel
            sensors = [dataclasses.replace(sensor, seed=int(np.random.SeedSequence([int(sensor.seed), i]).generate_state(1)[0]))
                       for i in range(m)]  # fmt: skip
        if any(s is None for s in sensors) and any(s is not None for s in sensors):
            sensors = [Sensor() if s is None else s for s in sensors]
        setups = [ideal_setup(n) if s is None else s.resolve(n, ts, meas0[i]) for i, (s, n) in enumerate(zip(sensors, orders, strict=True))]
        draws = [None if s is None else s.noise_source(setup.sigma) for s, setup in zip(sensors, setups, strict=True)]
    for what in ("sense", "estimate"):
        if len({getattr(s, what) for s in setups}) > 1:
            raise ValueError("every channel's sensor must use the same estimator (or none): the loop runs one "
                             f"{what} step for all channels; got {[getattr(s, what).__name__ for s in setups]}")  # fmt: skip
    return (setups[0].sense, setups[0].estimate, _rows([s.ps for s in setups]), _rows([s.ss for s in setups]),
            _rows([s.pe for s in setups]), _rows([s.se for s in setups]), draws)  # fmt: skip


def _actuators(actuator: Any, m: int, delay: int) -> tuple[Any, np.ndarray, np.ndarray]:
    """Each channel's actuator step parameters and memory, one row per channel (one step for all)."""
    if actuator is None:
        step, pa, sa = ideal_parameters(delay)
        return step, np.tile(pa, (m, 1)), np.tile(sa, (m, 1))
    acts = [actuator] * m if isinstance(actuator, Actuator) else _per_channel_objects("actuator", actuator, m, Actuator)
    acts = [Actuator() if a is None else a for a in acts]
    return actuator_actuate, _rows([a.parameters(delay) for a in acts]), _rows([a.memory(delay) for a in acts])


def _rows(arrays: list[np.ndarray]) -> np.ndarray:
    """One row per channel, padded with zeros to the longest."""
    width = max(a.shape[0] for a in arrays)
    out = np.zeros((len(arrays), width))
    for i, a in enumerate(arrays):
        out[i, : a.shape[0]] = a
    return out


def _disturbance_rows(dists: list[Any], whole: list[Any], ts: float, rows: int, substeps: int, k0: int) -> np.ndarray:
    """Each channel's disturbance on the half-step grid of this piece (no columns when there is none)."""
    if all(d is None for d in dists):
        return np.zeros((len(dists), 0))
    count = 2 * substeps * (rows - 1) + 1
    out = np.zeros((len(dists), count))
    for i, (d, table) in enumerate(zip(dists, whole, strict=True)):
        if table is not None:
            part = table[2 * substeps * k0 : 2 * substeps * k0 + count]
            out[i, : part.shape[0]] = part
        elif d is not None:
            out[i] = d.table(ts, rows, substeps, k0)
    return out


def simulate_channels_batch(plants: Sequence[MultiChannelPlant], controllers: Sequence[Any], reference: Any,
                            grid: RunGrid, disturbance: Any, per_cell: tuple[Any, Any],
                            threads: int) -> list[dict[str, Any]]:  # fmt: skip
    """:func:`mfsmc.simulation.batch.simulate_batch` for plants of many channels: each cell's metrics, per channel.

    The cells share the plant's drift and gain functions, the law's step and
    sizes, the references, the disturbances and the time grid; a constant
    input matrix, the parameters, the laws' parameters, the initial states
    and the actuators are each cell's own. One compiled call runs a span of
    cells, each through the very loop :func:`mfsmc.simulate` runs, into
    scratch records whose metrics it streams (the cells one after another,
    spans on threads): each cell's metrics are those ``simulate`` gives it.
    ``per_cell`` = (x0, actuators), each None or one entry per cell.
    """
    from mfsmc.simulation.kernels import channels_module

    x0, actuators = per_cell
    t_final, ts, substeps, settle, bound, tolerance = grid.t_final, grid.ts, grid.substeps, grid.settle, grid.bound, grid.tolerance

    first, law0 = plants[0], controllers[0]
    _check_cells(plants, controllers)
    m, samples = first.channels, sample_count(t_final, ts)
    ref, dist = _batch_inputs(first, len(plants), reference, disturbance, samples, ts, substeps)
    columns = _state_columns(first)
    starts = np.array([ref[0, columns] if x0 is None or x0[i] is None else check_vector(f"x0[{i}]", x0[i], first.state_size)
                       for i in range(len(plants))])  # fmt: skip
    acts = [None] * len(plants) if actuators is None else list(actuators)
    actuated = any(a is not None for a in acts)
    rows = [_actuators((Actuator() if a is None else a) if actuated else None, m, 0) for a in acts]
    actuate = rows[0][0]
    PA, SA = np.stack([r[1] for r in rows]), np.stack([r[2] for r in rows])
    P_plant = np.stack([np.append(p.param_array, 0.0) for p in plants])  # never empty
    bmat = np.stack([p.B(0.0, starts[i]) if p.gain_function is None else np.zeros((m, m)) for i, p in enumerate(plants)])
    P_ctrl, MEM0 = np.stack([c.parameters for c in controllers]), np.stack([c.initial_state() for c in controllers])
    band, eta, sign = _bands(controllers, m, ts)
    if isinstance(law0, MultiChannelModelFreeSMC):
        _warn_at_the_starts(plants, controllers, starts)
    k_settle = int(np.argmax(np.arange(samples) * ts >= settle - 1e-9 * ts))
    OUT = np.zeros((len(plants), m, 1 + 5 * (max(first.order) + 1) + 3))
    for j in range(max(first.order) + 1):
        OUT[:, :, 1 + 5 * j + 3] = np.inf
        OUT[:, :, 1 + 5 * j + 4] = -np.inf
    module = channels_module(first, law0, Pieces(actuate=actuate))
    phi_term = law0.kind.terms.index("phi") if law0.kind.sliding else 0

    def run(lo: int, hi: int) -> None:
        module.batch_cells((P_plant[lo:hi], bmat[lo:hi], P_ctrl[lo:hi], MEM0[lo:hi], starts[lo:hi], PA[lo:hi], SA[lo:hi]),
                           (law0.coefficients, ref, dist), (ts, substeps, bound),
                           (k_settle, band[lo:hi], eta[lo:hi], sign[lo:hi], phi_term), OUT[lo:hi])  # fmt: skip

    run_on_threads(run, len(plants), threads)
    tolerances = [column_tolerance(ref[:, first.offsets[i] + i], tolerance) for i in range(m)]
    out = []
    for c in range(len(plants)):
        each = []
        for i, n in enumerate(first.order):
            metric = batch_metrics(OUT[c, i], n, ts, samples, k_settle, law0.kind.sliding, tolerances[i])
            if law0.kind.sliding:
                metric["quasi_sliding_band"] = float(band[c, i]) if sign[c, i] else None
            each.append(metric)
        out.append(merge_channels(each))
    return out


def _check_cells(plants: Sequence[MultiChannelPlant], controllers: Sequence[Any]) -> None:
    """The cells must share the first plant's order, drift and gain function and the first law's kind and step."""
    first, law0 = plants[0], controllers[0]
    for i, (p, c) in enumerate(zip(plants, controllers, strict=True)):
        if not isinstance(p, MultiChannelPlant) or p.order != first.order or p.drift is not first.drift \
                or p.gain_function is not first.gain_function:  # fmt: skip
            raise ValueError(f"plants[{i}] must share the first plant's order {first.order}, drift and gain function")
        if not isinstance(c, MultiChannelLaw) or c.kernel_key() != law0.kernel_key() or c.order != first.order:
            raise ValueError(f"controllers[{i}] must be of the first law's kind, step and orders ({law0.kind.name!r})")


def _batch_inputs(first: MultiChannelPlant, cells: int, reference: Any, disturbance: Any, samples: int, ts: float,
                  substeps: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The cells' shared reference table and disturbance rows over the whole run, once they are known to fit."""
    m = first.channels
    refs = _per_channel_objects("reference", reference, m, Reference, allow_none=False)
    dists = _per_channel_objects("disturbance", disturbance, m, Disturbance)
    width = first.state_size + m
    check_fits(f"simulate_batch: {cells:,} cells of {samples:,} samples of {m} channels",
               8.0 * samples * (width + 2 * substeps * m) + 8.0 * cells * m * 64,
               "the reference table grows with the samples: shorten the horizon or lengthen ts")  # fmt: skip
    ref = np.empty((samples, width))
    for i, (r, n) in enumerate(zip(refs, first.order, strict=True)):
        lo = first.offsets[i] + i
        r.fill(ts, n, 0, ref[:, lo : lo + n + 1])
    whole = [None if d is None else d.table(ts, samples, substeps) for d in dists]
    return ref, _disturbance_rows(dists, whole, ts, samples, substeps, 0)


def _bands(controllers: Sequence[Any], m: int, ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each cell's channels' quasi-sliding band 2·K·Ts, η, and whether the sliding condition is checked against it."""
    laws = [[_sliding_law(c, i) for i in range(m)] for c in controllers]
    band = np.array([[0.0 if a is None else 2.0 * a.quasi_sliding_gain(np.zeros(0)) * ts for a in row] for row in laws])
    eta = np.array([[0.0 if a is None else a.eta for a in row] for row in laws])
    sign = np.array([[a is not None and a.switching.name in BAND_CONDITION for a in row] for row in laws])
    return band, eta, sign


def _warn_at_the_starts(plants: Sequence[MultiChannelPlant], controllers: Sequence[Any], starts: np.ndarray) -> None:
    for i, (p, c) in enumerate(zip(plants, controllers, strict=True)):
        if not tde_margin(p.B(0.0, starts[i]), c.input_gain).stable:
            warnings.warn(f"cells of this batch (the first: {i}) have ρ(I − B·B̄⁻¹) >= 1 at their initial state: "
                          "expect them to diverge whatever K is", TDEStabilityWarning, stacklevel=4)  # fmt: skip
            return
