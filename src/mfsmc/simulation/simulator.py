"""The sampled loop around a plant that is a simulator (docs/method.md §2), in Python.

Sample for sample the loop of the compiled plants, with the plant's
integration replaced by the simulator's own step:

1. the sample is the simulator's X(t_k) and, where it gives them, each
   channel's highest derivative under the inputs still held (else the
   estimators supply them from the measured derivatives);
2. each channel's sensor and estimator turn it into what the law reads;
3. the law writes the m commands and each actuator (limits, rate limit,
   computation delay; no lag, as the simulator holds its input) the inputs;
4. recorded: t_k, X with the highest derivatives under the new inputs (the
   estimate, when the simulator gives none), the inputs, the terms and, for
   a law with a sliding variable, s and ṡ;
5. the simulator advances by Ts under the inputs, held.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mfsmc._resources import check_fits
from mfsmc._validation import check_vector
from mfsmc.actuators.steps import PA_FEEDBACK_APPLIED, PA_TAU
from mfsmc.controllers.channels import MultiChannelLaw
from mfsmc.controllers.law import surface
from mfsmc.controllers.model_free import ModelFreeSMC, MultiChannelModelFreeSMC
from mfsmc.controllers.tde import warn_if_unstable_matrix
from mfsmc.plants.simulator import SimulatorPlant
from mfsmc.references.reference import Reference
from mfsmc.sensors.sensor import Sensor
from mfsmc.simulation.channels import (
    TDE_CHECKS,
    _actuators,
    _per_channel_objects,
    _sensors,
    _stream,
    many_channel_result,
)
from mfsmc.simulation.failure import Failure, UserFunctionError, function_name, likely_causes, stop_reason, stop_values
from mfsmc.simulation.grid import Ending, Parts, Records, RunGrid, switching_name
from mfsmc.simulation.result import MetricStream, SimulationResult, column_tolerance


def simulate_simulator(plant: SimulatorPlant, controller: Any, reference: Any, x0: object, grid: RunGrid,
                       parts: Parts) -> Any:  # fmt: skip
    """The run of :func:`mfsmc.simulate` for a :class:`~mfsmc.plants.simulator.SimulatorPlant`: the pieces checked,
    the simulator reset, the loop of the module docstring, the result."""
    refs = _checked_pieces(plant, controller, reference, parts.disturbance)
    ts = grid.ts
    table = _Table.of(plant, controller, refs, grid)
    start = _reset(plant, x0, table)
    io = _Io.of(plant, parts.sensor, parts.actuator, grid.delay, table, ts)
    rec = Records.for_channels(table.samples, table.width, plant.channels, controller.kind)
    done, last = _run(plant, controller, table, io, rec, ts, grid.bound)
    ending = Ending(done, table.samples, ts, _failure(controller, table, last, done, ts, grid.bound))
    _check_tde(plant, controller, [start, *rec.X[np.linspace(0, max(done - 1, 0), min(TDE_CHECKS, done)).astype(int)][:, table.state_cols]])
    info = {"plant": plant.name, "controller": repr(controller), "law": controller.kind.name, "substeps": 1,
            "compiled": False, "sensor": repr(io.sensor), "actuator": repr(parts.actuator), "disturbance": repr(None),
            "computation_delay": grid.delay, "settle": grid.settle, "t_end": (table.samples - 1) * ts,
            "simulator": repr(plant), "highest_derivative": "measured" if io.given else "estimated"}  # fmt: skip
    return _result(controller, table, rec, ending, info, grid)


def _checked_pieces(plant: SimulatorPlant, controller: Any, reference: Any, disturbance: Any) -> list[Reference]:
    """The references, one per channel, once the law fits the plant and no disturbance is given."""
    orders, m = plant.orders, plant.channels
    many = isinstance(controller, MultiChannelLaw)
    law_orders = tuple(controller.order) if many else (controller.order,)
    if law_orders != orders or (m > 1 and not many):
        raise ValueError(f"plant {plant.name!r} has channels of order {orders}; the controller's are {law_orders}")
    if disturbance is not None:
        raise ValueError("disturbance must be None for a simulator plant: disturb the simulator itself")
    if not many and not isinstance(reference, Reference):
        raise TypeError(f"reference must be an mfsmc reference (e.g. mfsmc.Sine), got {type(reference).__name__}")
    return [reference] if not many else _per_channel_objects("reference", reference, m, Reference, allow_none=False)


@dataclass(frozen=True)
class _Table:
    """The samples and the reference: a sample of all channels is x_i … x_i^(n_i) of each, channel i from ``lows[i]``."""

    samples: int
    orders: tuple[int, ...]
    many: bool
    width: int
    lows: list[int]
    state_cols: np.ndarray  # the columns of X (x_i … x_i^(n_i−1) of each channel) in a sample
    ref: np.ndarray

    @classmethod
    def of(cls, plant: SimulatorPlant, controller: Any, refs: list[Reference], grid: RunGrid) -> _Table:
        samples, orders, m, ts = grid.samples, plant.orders, plant.channels, grid.ts
        width = plant.state_size + m
        check_fits(f"simulate: {samples:,} samples of the simulator plant {plant.name!r}",
                   8.0 * samples * (3 * width + 1 + m * (4 + len(controller.kind.terms))),
                   "shorten the run: a simulator plant records every sample")  # fmt: skip
        ref = np.empty((samples, width))
        lows = [o + i for i, o in enumerate(plant.offsets)]
        for r, n, lo in zip(refs, orders, lows, strict=True):
            r.fill(ts, n, 0, ref[:, lo : lo + n + 1])
        state_cols = np.concatenate([np.arange(lo, lo + n) for lo, n in zip(lows, orders, strict=True)])
        return cls(samples, orders, isinstance(controller, MultiChannelLaw), width, lows, state_cols, ref)


def _reset(plant: SimulatorPlant, x0: object, grid: _Table) -> np.ndarray:
    """Reset the simulator (at ``x0``, or the reference's start where it can be set); returns the state it started at."""
    if x0 is not None and not plant.can_set_state:
        raise ValueError(f"x0 cannot be given for plant {plant.name!r}: it starts at its own initial state")
    start = check_vector("x0", x0, plant.state_size) if x0 is not None else grid.ref[0, grid.state_cols].copy()
    _call(plant, "reset", 0.0, start.copy() if plant.can_set_state else None)
    return start


@dataclass(frozen=True)
class _Io:
    """Each channel's sensor, estimator and actuator, compiled steps with their parameters and memory, and the noise."""

    given: bool  # whether the simulator gives the highest derivatives
    x0: np.ndarray  # X as the simulator measured it at t = 0
    sensor: Any
    sense: Any
    estimate: Any
    ps: Any
    ss: Any
    pe: Any
    se: Any
    noise: list[np.ndarray]
    actuate: Any
    pa: np.ndarray
    sa: Any

    @classmethod
    def of(cls, plant: SimulatorPlant, sensor: Any, actuator: Any, delay: int, grid: _Table, ts: float) -> _Io:
        orders, m = grid.orders, plant.channels
        x = _measured(plant, plant.state_size, 0.0)
        given = _call(plant, "highest", 0.0, np.zeros(m)) is not None
        if not given:
            sensor = _estimating(sensor, orders, plant.name)
        hd0 = _highest(plant, np.zeros(m), m, 0.0) if given else np.zeros(m)
        meas0 = [np.append(x[o : o + n], hd0[i]) for i, (o, n) in enumerate(zip(plant.offsets, orders, strict=True))]
        sense, estimate, ps, ss, pe, se, draws = _sensors(sensor, orders, ts, meas0)
        noise = [np.zeros((grid.samples, n + 1)) if d is None else d(grid.samples) for d, n in zip(draws, orders, strict=True)]
        actuate, pa, sa = _actuators(actuator, m, delay)
        if np.any(pa[:, PA_TAU] > 0.0):
            raise ValueError("actuator lag must be 0 for a simulator plant, which holds its input over a sample: "
                             "model the lag in the simulator")  # fmt: skip
        return cls(given, x, sensor, sense, estimate, ps, ss, pe, se, noise, actuate, pa, sa)


def _run(plant: SimulatorPlant, controller: Any, grid: _Table, io: _Io, rec: Records, ts: float,
         bound: float) -> tuple[int, tuple[Any, ...]]:  # fmt: skip
    """The loop (the module docstring's steps 1–5); returns the samples done and the last sample's (x, highest
    derivatives, inputs applied, inputs commanded)."""
    orders, m, nx = grid.orders, plant.channels, plant.state_size
    kind = controller.kind
    state, p_ctrl, step = controller.initial_state(), controller.parameters.copy(), controller.compiled_step
    coef, size, term_slots = np.atleast_2d(controller.coefficients), kind.memory.size, kind.term_slots
    true_meas, meas_i = [np.empty(n + 1) for n in orders], [np.empty(n + 1) for n in orders]
    meas, u_cmd, u_out = np.empty(grid.width), np.zeros(m), np.zeros(m)
    chans = list(enumerate(zip(plant.offsets, orders, grid.lows, strict=True)))
    x = io.x0
    done, hd_after, u0 = 0, np.zeros(m), np.zeros(m)
    for k in range(grid.samples):
        t = k * ts
        if k > 0:
            x = _measured(plant, nx, t)
        hd = _highest(plant, u_out, m, t) if io.given else np.zeros(m)
        for i, (o, n, lo) in chans:  # 1–2: what each channel's law reads
            true_meas[i][:n] = x[o : o + n]
            true_meas[i][n] = hd[i]
            u_fb = io.sense(io.ps[i], io.ss[i], k, true_meas[i], u_out[i], io.noise[i][k], meas_i[i])
            u_fb = io.estimate(io.pe[i], io.se[i], k, meas_i[i], u_fb, ts)
            if io.pa[i, PA_FEEDBACK_APPLIED] > 0.0:
                state[i * size] = u_fb  # u_{k-1}: the input that produced the measurement
            meas[lo : lo + n + 1] = meas_i[i]
        if grid.many:  # 3: the law and the actuators
            step(p_ctrl, state, meas, grid.ref[k], t, ts, u_cmd)
        else:
            u_cmd[0] = step(p_ctrl, state, meas, grid.ref[k], t, ts)
        u0 = np.array([io.actuate(io.pa[i], io.sa[i], k, u_cmd[i], u_out[i], ts)[0] for i in range(m)])
        hd_after = _highest(plant, u0, m, t) if io.given else np.array([meas_i[i][n] for i, n in enumerate(orders)])
        worst = max(np.abs(x).max(), np.abs(hd_after).max(), np.abs(u0).max(), np.abs(u_cmd).max())
        if not worst <= bound:  # beyond the bound, or not finite (NaN compares false)
            break
        rec.T[k] = t  # 4: recorded
        for i, (o, n, lo) in chans:
            rec.X[k, lo : lo + n] = x[o : o + n]
            rec.X[k, lo + n] = hd_after[i]
            if kind.sliding:
                rec.S[k, i], rec.SD[k, i] = surface(coef[i], 0, rec.X[k, lo : lo + n + 1], grid.ref[k, lo : lo + n + 1], n)  # eq. 41
            for j, slot in enumerate(term_slots):
                rec.TERMS[k, i, j] = state[i * size + slot]
        rec.U[k], rec.UC[k] = u0, u_cmd
        done = k + 1
        u_out = u0
        if k < grid.samples - 1:  # 5: the simulator advances
            _call(plant, "advance", t, u_out.copy(), ts)
    return done, (x, hd_after, u0, u_cmd)


def _failure(controller: Any, grid: _Table, last: tuple[Any, ...], done: int, ts: float, bound: float) -> Failure | None:
    """Why the run stopped early (``None`` when it ran to the end)."""
    if done >= grid.samples:
        return None
    x, hd_after, u0, u_cmd = last
    t_diverged = done * ts
    offsets = [lo - i for i, lo in enumerate(grid.lows)]
    rows = [[*x[o : o + n], hd_after[i]] for i, (o, n) in enumerate(zip(offsets, grid.orders, strict=True))]
    kind_, message = stop_reason(t_diverged, stop_values(rows, u0, u_cmd, grid.many), bound)
    return Failure(kind_, t_diverged, message, hints=likely_causes(None, controller, ts, False))


def _result(controller: Any, table: _Table, rec: Records, ending: Ending, info: dict[str, Any],
            grid: RunGrid) -> Any:  # fmt: skip
    """The result of the samples done: every ``every``-th kept, the metrics of all of them."""
    done, diverged, t_diverged, failure = ending.done, ending.diverged, ending.t_diverged, ending.failure
    ts, settle, every, tolerance = grid.ts, grid.settle, grid.every, grid.tolerance
    kind, orders, ref = controller.kind, table.orders, table.ref
    tolerances = [column_tolerance(ref[:, lo], tolerance) for lo in table.lows]
    names = (("s", "sdot") if kind.sliding else ()) + kind.terms
    columns = ([rec.S[:done], rec.SD[:done]] if kind.sliding else []) + [rec.TERMS[:done, :, j] for j in range(len(kind.terms))]
    signals = (rec.T[:done], rec.X[:done], ref[:done], rec.U[:done], rec.UC[:done])
    terms = dict(zip(names, columns, strict=True))
    streams = None
    if every != 1:  # the metrics of every sample; then only every k-th is kept
        streams = [_stream(controller, i, n, ts, settle) if table.many else
                   MetricStream(n, ts, settle, getattr(controller, "eta", None), switching_name(controller),
                                lambda w_max: controller.quasi_sliding_gain(np.array([w_max])), True)
                   for i, n in enumerate(orders)]  # fmt: skip
        for i, (n, lo) in enumerate(zip(orders, table.lows, strict=True)):
            cols = slice(lo, lo + n + 1)
            streams[i].add(rec.T[:done], rec.X[:done, cols] - ref[:done, cols], rec.U[:done, i],
                           {k: v[:, i] for k, v in terms.items()}, ref[:, lo])  # fmt: skip
        keep = slice(0, done, every) if every else slice(0, 0)
        signals = tuple(a[keep] for a in signals)
        terms = {k: v[keep] for k, v in terms.items()}
    if table.many:
        return many_channel_result(controller, orders, (signals, terms), grid, ending, {**info, "channels": len(orders)},
                                   (streams, tolerances))  # fmt: skip
    t_, x_, xd_, u_, uc_ = signals
    one = {k: v[:, 0] for k, v in terms.items()}
    gain = None
    if kind.sliding:
        gain = controller.quasi_sliding_gain(one["w"] if streams is None else np.array([streams[0].w_max]))
    return SimulationResult(t=t_, x=x_, x_d=xd_, u=u_[:, 0], u_commanded=uc_[:, 0], terms=one, ts=ts, settle=settle,
                            eta=getattr(controller, "eta", None) if kind.sliding else None,
                            switching=switching_name(controller), quasi_sliding_gain=gain, diverged=diverged,
                            t_diverged=t_diverged, info=info, record_every=every, failure=failure,
                            tolerance=tolerances[0], streamed_metrics=None if streams is None else
                            streams[0].metrics(diverged, t_diverged, tolerances[0]))  # fmt: skip


def _check_tde(plant: SimulatorPlant, controller: Any, states: list[np.ndarray]) -> None:
    """For a plant that gives its input matrix (``input_matrix(x)``) and a model-free law: warn when
    ρ(I − B·B̄⁻¹) ≥ 1 at a state of the run, as the compiled loops do."""
    gain_at = getattr(plant, "input_matrix", None)
    if gain_at is None or not isinstance(controller, MultiChannelModelFreeSMC | ModelFreeSMC):
        return
    Bs = np.array([np.atleast_2d(gain_at(x)) for x in states if np.all(np.isfinite(x))])
    if len(Bs):
        warn_if_unstable_matrix(Bs, np.atleast_2d(controller.input_gain), "at states of the run")


def _call(plant: SimulatorPlant, method: str, t: float, *args: Any) -> Any:
    """``plant.method(*args)``; an exception of the simulator's is a :class:`UserFunctionError` naming it and the time."""
    fn = getattr(plant, method)
    if type(plant).__module__.startswith("mfsmc."):  # mfsmc's own simulators (MuJoCo, FMU, …) say what is wrong
        return fn(*args)
    try:
        return fn(*args)
    except Exception as err:
        raise UserFunctionError(function_name(fn), err, t) from err


def _measured(plant: SimulatorPlant, nx: int, t: float) -> np.ndarray:
    x = np.asarray(_call(plant, "measure", t), dtype=np.float64).ravel()
    if x.shape != (nx,):
        raise ValueError(f"plant {plant.name!r}: measure() must return X, {nx} values (x_i … x_i^(n_i−1) of each "
                         f"channel), got {x.shape[0]}")  # fmt: skip
    return x


def _highest(plant: SimulatorPlant, u: np.ndarray, m: int, t: float) -> np.ndarray:
    hd = _call(plant, "highest", t, u.copy())
    if hd is None:
        raise ValueError(f"plant {plant.name!r}: highest() gave the highest derivatives once, then None")
    hd = np.asarray(hd, dtype=np.float64).ravel()
    if hd.shape != (m,):
        raise ValueError(f"plant {plant.name!r}: highest() must return {m} value(s), one per channel, got {hd.shape[0]}")
    return hd


def _estimating(sensor: Any, orders: tuple[int, ...], name: str) -> Any:
    """The sensors when the simulator gives no highest derivative: each must estimate it (a backward difference by default)."""
    if sensor is None:
        return [Sensor(measured_up_to=n - 1) for n in orders]
    sensors = sensor if isinstance(sensor, list | tuple) else [sensor] * len(orders)
    for s, n in zip(sensors, orders, strict=False):
        if s is None or s.measured_up_to is None or s.measured_up_to >= n:
            raise ValueError(f"plant {name!r} gives no highest derivative: each sensor must estimate it "
                             f"(measured_up_to < {n}, e.g. Sensor(measured_up_to={n - 1}))")  # fmt: skip
    return sensor
