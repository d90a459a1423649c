"""simulate(): a sampled controller on a continuous plant, exactly as docs/method.md §2 defines it."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mfsmc._jit import python_function
from mfsmc._resources import check_fits
from mfsmc._validation import check_vector
from mfsmc.actuators.actuator import Actuator, ideal_parameters
from mfsmc.actuators.steps import PA_HI, PA_LO
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.controllers.switching import BAND_CONDITION
from mfsmc.controllers.tde import warn_if_unstable
from mfsmc.disturbances.disturbance import Disturbance
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.plants.plant import Plant
from mfsmc.plants.simulator import SimulatorPlant
from mfsmc.references.reference import Reference
from mfsmc.sensors.sensor import Sensor, ideal_setup
from mfsmc.simulation.channels import simulate_channels
from mfsmc.simulation.failure import (
    Failure,
    NonFiniteValue,
    function_name,
    likely_causes,
    stop_reason,
    stop_values,
    watched,
)
from mfsmc.simulation.grid import SEGMENT, Parts, Records, RunGrid, join_pieces, switching_name
from mfsmc.simulation.kernels import Kernel, Pieces, compiled_kernel, python_kernel, run_kernel
from mfsmc.simulation.result import MetricStream, SimulationResult, reference_tolerance
from mfsmc.simulation.simulator import simulate_simulator


def _bytes_needed(samples: int, n: int, substeps: int, every: int, sensor: Sensor | None,
                  disturbance: Disturbance | None, controller: SampledLaw) -> float:  # fmt: skip
    """What a run allocates: the recorded samples, the pieces' working tables, the noise and disturbance tables."""
    row = 8.0 * (2 * (n + 1) + 7)  # x and x_d (n + 1 each) and up to seven scalar signals (t, u, u_cmd, terms)
    kept = samples if every == 1 else (0 if every == 0 else -(-samples // every))
    span = samples if every == 1 else min(SEGMENT, samples)
    per_span = row + (8.0 * (n + 1) if sensor is not None else 0.0) + (16.0 * substeps if disturbance else 0.0)
    total = row * kept + per_span * span
    if disturbance is not None and not disturbance.pointwise and every != 1:
        total += 16.0 * substeps * samples
    if every != 1 and controller.band_follows_w and switching_name(controller) in BAND_CONDITION:
        total += 8.0 * samples  # |s| off the strict condition, until the band is known
    return total


def simulate(
    plant: Plant,
    controller: SampledLaw,
    reference: Reference,
    t_final: float,
    ts: float,
    x0: object = None,
    substeps: int = 1,
    settle: float | None = None,
    *,
    bound: float = 1e10,
    compiled: bool = True,
    sensor: Sensor | None = None,
    actuator: Actuator | None = None,
    disturbance: Disturbance | None = None,
    computation_delay: int = 0,
    record_every: int = 1,
    tolerance: float | None = None,
    law_precision: str = "float64",
) -> SimulationResult:
    """Simulate the sampled closed loop and record every signal.

    Parameters
    ----------
    plant : Plant or SimulatorPlant
        The plant x^(n) = f(t, x) + b·u (of one channel or many), or a
        simulator mfsmc steps sample by sample (run in Python).
    controller : ModelFreeSMC or SlotineSMC
        The law, run every ``ts``; it is not changed by the run.
    reference : Reference
        The desired trajectory, e.g. :class:`mfsmc.Sine`.
    t_final : float
        Final time (s), ≥ ts.
    ts : float
        Sample period Ts > 0 (s). The input is held between samples.
    x0 : sequence of float, optional
        Initial (x, ẋ, …, x^(n-1)); default matched to the reference,
        x^(i)(0) = x_d^(i)(0).
    substeps : int, optional
        RK4 steps per sample interval (default 1).
    settle : float, optional
        Time after which the steady-state metrics are taken, 0 ≤ settle < t_final;
        default 1 s, or t_final/2 for a horizon of 2 s or less (the result's
        ``settle`` says which).
    bound : float, optional
        The run stops, marked ``diverged``, when |x^(i)|, |x^(n)| or |u| exceeds
        this or turns non-finite.
    compiled : bool, optional
        False runs the pure-Python twin of the same loop (for checks).
    sensor : Sensor, optional
        How the controller reads the derivatives (default: exactly, every one).
    actuator : Actuator, optional
        Limits, rate limit and lag between the command and the plant, and which
        input the law feeds back (default: the command, held).
    disturbance : Disturbance, optional
        An additive input d(t) on the highest derivative.
    computation_delay : int, optional
        Samples between computing an input and applying it: 1 applies the input
        computed at t_k over [t_{k+1}, t_{k+2}).
    record_every : int, optional
        1 (default) records every sample; k > 1 every k-th (t_0, t_k, …), and 0
        none. The metrics are those of every sample either way (streamed as the
        run goes), and the memory then does not grow with the horizon: a long
        run that would not fit recorded whole runs with ``record_every=0``.
    tolerance : float, optional
        The largest max |x − x_d| after ``settle`` of a run that tracks
        (``metrics["tracked"]``); default 10 % of the peak-to-peak range of
        x_d over the run (of |x_d| where x_d is constant).
    law_precision : {"float64", "float32"}, optional
        ``"float32"`` steps the law's float32 twin in its place
        (:func:`mfsmc.deploy.float32_twin`): its exported float C, compiled
        for this computer, the arithmetic a Cortex-M4F does, while the plant,
        sensor and actuator stay in float64. It runs on the loop's Python
        twin (tens of µs a sample) and needs a C compiler.

    Returns
    -------
    SimulationResult
        Signals at t_k = k·Ts and :attr:`~SimulationResult.metrics`.

    Raises
    ------
    UserFunctionError
        When the plant's drift (or another function of the user's) raises,
        at the first check or during the run; it names the function, the
        exception and the time, and is chained to the original exception.
        A drift that returns NaN or ±inf instead ends the run, diverged, with
        :attr:`~SimulationResult.failure` saying so.
    ResourceLimitError
        A ValueError, before anything is allocated, when recording the run
        would take more than the memory limit (the smallest in force: half this
        machine's memory, ``ulimit -v``, the control group's; or
        ``$MFSMC_MEMORY_LIMIT``); it says how much, which limit and what to do.

    Notes
    -----
    The samples are t_k = k·Ts up to the last one at or before ``t_final``
    (``result.info["t_end"]``).

    Examples
    --------
    >>> from mfsmc import ModelFreeSMC, Sine, mck_linear
    >>> ctrl = ModelFreeSMC(order=2, lam=20.0, eta=0.1)
    >>> r = simulate(mck_linear(), ctrl, Sine(), t_final=2.0, ts=1e-4)
    >>> r.metrics["max_abs_error"][0] < 1e-6, r.diverged, r.settle
    (True, False, 1.0)
    >>> thin = simulate(mck_linear(), ctrl, Sine(), t_final=2.0, ts=1e-4, record_every=100)
    >>> len(thin.t), thin.metrics["max_abs_error"] == r.metrics["max_abs_error"]
    (201, True)
    """
    _check_kinds(plant, controller, reference)
    grid = RunGrid(t_final, ts, substeps, settle, bound, computation_delay, record_every, tolerance).checked()
    if law_precision != "float64":
        controller, compiled = _law_in(law_precision, controller, grid.ts), False
    parts = Parts(sensor, actuator, disturbance)
    if isinstance(plant, SimulatorPlant):  # the simulator integrates itself, in Python
        if grid.substeps != 1:
            raise ValueError(f"substeps must be 1 for a simulator plant, which integrates itself; got {grid.substeps}")
        return simulate_simulator(plant, controller, reference, x0, grid, parts)  # type: ignore[no-any-return]
    if isinstance(plant, MultiChannelPlant):  # sensors, actuators, disturbances and references one per channel
        return simulate_channels(plant, controller, reference, x0, grid, parts, compiled)  # type: ignore[return-value]
    _check_pieces(plant, controller, parts)
    run = _prepare(plant, controller, reference, x0, grid, parts)
    kernel = compiled_kernel(plant, controller, run.pieces) if compiled else python_kernel(plant, controller, run.pieces)
    return _recorded(run, kernel, grid, parts)


def _law_in(precision: str, controller: SampledLaw, ts: float) -> SampledLaw:
    """The law in ``precision``: its float32 twin (its exported float C, stepped on the loop's Python twin)."""
    from mfsmc.deploy.twin import PRECISIONS, float32_twin

    if precision not in PRECISIONS:
        raise ValueError(f"law_precision must be one of {PRECISIONS}, got {precision!r}")
    return float32_twin(controller, ts)


def _check_kinds(plant: Any, controller: Any, reference: Any) -> None:
    """The plant, law and reference are of mfsmc's kinds (a TypeError naming the argument)."""
    channels, simulator = isinstance(plant, MultiChannelPlant), isinstance(plant, SimulatorPlant)
    if not isinstance(plant, Plant) and not channels and not simulator:
        raise TypeError(f"plant must be an mfsmc.Plant or a SimulatorPlant, got {type(plant).__name__}")
    if not isinstance(controller, SampledLaw):
        raise TypeError(f"controller must be an mfsmc controller (ModelFreeSMC, SlotineSMC), got {type(controller).__name__}")
    if not isinstance(reference, Reference) and not channels and not simulator:
        raise TypeError(f"reference must be an mfsmc reference (e.g. mfsmc.Sine), got {type(reference).__name__}")


def _check_pieces(plant: Plant, controller: SampledLaw, parts: Parts) -> None:
    """A single-channel run's law matches its plant's order and its pieces are mfsmc's; warns when the time-delay
    estimate is unstable for the model-free law's b̄."""
    if plant.order != controller.order:
        raise ValueError(f"plant order {plant.order} and controller order {controller.order} differ")
    for name, obj, kind in (("sensor", parts.sensor, Sensor), ("actuator", parts.actuator, Actuator),
                            ("disturbance", parts.disturbance, Disturbance)):  # fmt: skip
        if obj is not None and not isinstance(obj, kind):
            raise TypeError(f"{name} must be an mfsmc.{kind.__name__} or None, got {type(obj).__name__}")
    if isinstance(controller, ModelFreeSMC):
        warn_if_unstable(plant.gain, controller.input_gain)


def _recorded(run: _Run, kernel: Kernel, grid: RunGrid, parts: Parts) -> SimulationResult:
    """Run the loop over the whole grid, keeping every ``every``-th sample and streaming the metrics when not every
    one is kept, then build the result (with why the run stopped, if it did)."""
    plant, controller, ts, every = run.plant, run.controller, run.ts, run.every
    kind = controller.kind
    names = (("s", "sdot") if kind.sliding else ()) + kind.terms
    stream = None
    if every != 1:
        stream = MetricStream(plant.order, ts, grid.settle, run.eta, switching_name(controller),
                              lambda w_max: controller.quasi_sliding_gain(np.array([w_max])),
                              not controller.band_follows_w)  # fmt: skip
    kept: list[tuple[np.ndarray, ...]] = []  # the recorded samples of each piece: t, x, x_d, u, u_cmd, terms…

    def take(k0: int, signals: tuple[np.ndarray, ...]) -> None:
        if stream is not None:
            stream.add(signals[0], signals[1] - signals[2], signals[3], dict(zip(names, signals[5:], strict=True)),
                       signals[2][:, 0])  # fmt: skip
            if every:
                kept.append(tuple(a[(-k0) % every :: every].copy() for a in signals))
        else:
            kept.append(signals)

    done, kernel, stop = _execute(run, _fresh(run), kernel, 0, run.samples, take)
    failure = None if done == run.samples else _failure(run, kernel, done, stop)
    t_diverged = None if failure is None else done * ts
    tolerance = grid.tolerance
    if failure is not None and tolerance is None:  # the reference's range over the whole run, not the samples run
        tolerance = reference_tolerance(run.reference, ts, run.samples, plant.order)
    t_, x_, xd_, u_, uc_, *term_arrays = join_pieces(kept, [(0,), (0, plant.order + 1), (0, plant.order + 1),
                                                            *[(0,)] * (2 + len(names))])  # fmt: skip
    terms = dict(zip(names, term_arrays, strict=True))
    gain = None
    if kind.sliding:
        gain = controller.quasi_sliding_gain(terms["w"] if stream is None else np.array([stream.w_max]))
    info = {"plant": plant.name, "controller": repr(controller), "law": kind.name, "substeps": run.substeps,
            "compiled": kernel.compiled, "specialised": kernel.compiled and kernel.specialised,
            "sensor": repr(parts.sensor), "actuator": repr(parts.actuator), "disturbance": repr(parts.disturbance),
            "computation_delay": grid.delay, "settle": grid.settle, "t_end": (run.samples - 1) * ts}  # fmt: skip
    return SimulationResult(t=t_, x=x_, x_d=xd_, u=u_, u_commanded=uc_, terms=terms, ts=ts, settle=grid.settle,
                            eta=run.eta, switching=switching_name(controller), quasi_sliding_gain=gain,
                            diverged=failure is not None, t_diverged=t_diverged, info=info, record_every=every,
                            failure=failure, tolerance=tolerance,
                            streamed_metrics=None if stream is None else stream.metrics(failure is not None, t_diverged,
                                                                                        tolerance))  # fmt: skip


@dataclass(frozen=True)
class _Run:
    """One single-channel run, resolved: everything the loop needs but the memories it changes (:func:`_fresh`)."""

    plant: Plant
    controller: SampledLaw
    reference: Reference
    ts: float
    samples: int
    substeps: int
    bound: float
    start: np.ndarray  # x(0) … x^(n-1)(0)
    sensor: Sensor | None
    sens: Any  # the resolved sensor (SensorSetup)
    pieces: Pieces
    pa: np.ndarray  # the actuator's parameters
    sa: np.ndarray  # its memory at the start
    disturbance: Disturbance | None
    whole_dist: np.ndarray | None  # a disturbance shaped over the whole run, tabulated once
    every: int
    eta: float | None

    @property
    def span(self) -> int:
        """Samples per call of the loop."""
        return self.samples if self.every == 1 else min(SEGMENT, self.samples)


def _prepare(plant: Plant, controller: SampledLaw, reference: Reference, x0: object, grid: RunGrid,
             parts: Parts) -> _Run:  # fmt: skip
    """Check that the run fits in memory, then resolve its initial state, sensor, actuator and disturbance."""
    sensor, actuator, disturbance = parts.sensor, parts.actuator, parts.disturbance
    ts, substeps, every, delay = grid.ts, grid.substeps, grid.every, grid.delay
    n = plant.order
    samples = grid.samples
    check_fits(f"simulate: {samples:,} samples of an order-{n} plant", _bytes_needed(samples, n, substeps, every, sensor,
               disturbance, controller), "record every k-th sample or none (record_every=k or 0; on the command line "
               "--record-every K), the metrics still taken from every sample")  # fmt: skip
    start = check_vector("x0", x0, n) if x0 is not None else reference.table(ts, 1, n)[0, :n].copy()
    meas0 = np.append(start, _check_drift(plant, start))  # x(0) … x^(n-1)(0) and f(0, x(0))
    sens = ideal_setup(n) if sensor is None else sensor.resolve(n, ts, meas0)
    if actuator is None:
        actuate, pa, sa = ideal_parameters(delay)
    else:
        actuate, pa, sa = actuator.step, actuator.parameters(delay), actuator.memory(delay)
    whole = None
    if disturbance is not None and not disturbance.pointwise:  # shaped over the whole run: tabulated once
        whole = disturbance.table(ts, samples, substeps)
    eta = controller.eta if controller.kind.sliding else None  # type: ignore[attr-defined]
    return _Run(plant, controller, reference, ts, samples, substeps, grid.bound, start, sensor, sens,
                Pieces(sens.sense, sens.estimate, actuate), pa, sa, disturbance, whole, every, eta)  # fmt: skip


@dataclass
class _Memory:
    """What a run changes as it goes: the law's memory, the state, the input acting, the pieces' memories, the noise."""

    law: np.ndarray
    x: np.ndarray
    carry: np.ndarray
    ss: np.ndarray
    se: np.ndarray
    sa: np.ndarray
    draw: Any


def _fresh(run: _Run) -> _Memory:
    """The memories of a run at its start (a run replayed from them computes the same numbers)."""
    draw = None if run.sensor is None else run.sensor.noise_source(run.sens.sigma)
    return _Memory(run.controller.initial_state(), run.start.copy(), np.zeros(1), run.sens.ss.copy(), run.sens.se.copy(),
                   run.sa.copy(), draw)  # fmt: skip


def _execute(run: _Run, mem: _Memory, kernel: Kernel, first: int, stop: int,
             take: Callable[[int, tuple[np.ndarray, ...]], None] | None = None,
             buffers: Records | None = None) -> tuple[int, Kernel, tuple[float, ...]]:  # fmt: skip
    """Run samples ``first`` … ``stop − 1`` from ``mem``, piece by piece, handing each piece's signals to ``take``.

    Returns the samples run, the kernel (a compiled one that Numba could not
    compile is replaced by its Python twin) and, when the loop stopped early,
    the values it checked at the failing sample (t, x … x^(n−1), x^(n), u, u_cmd).
    """
    plant, controller, n, ts = run.plant, run.controller, run.plant.order, run.ts
    kind = controller.kind
    span = min(run.span, stop - first)
    b = Records.for_one_channel(span, run.plant.order, run.controller.kind) if buffers is None else buffers
    p_ctrl = controller.parameters.copy()
    sens = run.sens
    done = 0
    for k0 in range(first, stop, span):
        m = min(span, stop - k0)
        more = k0 + m < run.samples  # a next piece: the interval after this piece's last sample is integrated too
        ref = run.reference.table(ts, m, n, k0)
        noise = mem.draw(m) if mem.draw is not None else np.zeros((m, 0))
        if run.whole_dist is not None:
            dist = run.whole_dist[2 * run.substeps * k0 : 2 * run.substeps * (k0 + m) + 1]
        else:
            dist = np.zeros(0) if run.disturbance is None else run.disturbance.table(ts, m + more, run.substeps, k0)
        args = ((plant.param_array, plant.gain), (p_ctrl, controller.variant, mem.law, controller.coefficients),
                (sens.ps, mem.ss, sens.pe, mem.se), (run.pa, mem.sa), (ts, run.substeps, run.bound, run.samples - 1),
                (k0, ref, noise, dist, mem.x, mem.carry), b.head(m))  # fmt: skip
        count, kernel = run_kernel(kernel, plant, controller, args, run.pieces)
        done += count
        if take is not None:
            columns = [b.S[:count], b.SD[:count]] if kind.sliding else []
            columns += [b.TERMS[:count, j] for j in range(len(kind.terms))]
            take(k0, (b.T[:count], b.X[:count], ref[:count], b.U[:count], b.UC[:count], *columns))
        if count < m:
            return done, kernel, (float(b.T[count]), *map(float, b.X[count]), float(b.U[count]), float(b.UC[count]))
    return done, kernel, ()


def _failure(run: _Run, kernel: Kernel, k: int, stop: tuple[float, ...]) -> Failure:
    """Why the run stopped at sample k: a value past the bound, or non-finite (then replayed to find whose)."""
    n = run.plant.order
    kind, message = stop_reason(k * run.ts, stop_values([stop[1 : n + 2]], stop[-2], stop[-1], False), run.bound)
    hints = likely_causes(run.plant.gain, run.controller, run.ts, _limited(run, stop))
    if kind == "non-finite" and not isinstance(getattr(run.sensor, "seed", None), np.random.Generator):
        found = _replay(run, kernel, k)  # a generator of the caller's cannot be replayed: its draws have moved on
        if found is not None:
            return replace(found, hints=hints)
    return Failure(kind, k * run.ts, message, hints=hints)


def _replay(run: _Run, kernel: Kernel, k: int) -> Failure | None:
    """Run the first k − 1 samples again on the compiled loop, then the last two in Python, the drift watched.

    Raises :class:`UserFunctionError` where the drift raises; returns the
    failure where it returns a non-finite value; None where it does neither.
    """
    mem = _fresh(run)
    first = max(k - 1, 0)
    if first > 0:
        _execute(run, mem, kernel, 0, first)
    name = function_name(run.plant.drift)
    stop = min(k + 1, run.samples)
    buffers = Records.for_one_channel(stop - first, run.plant.order, run.controller.kind)
    acting = float(mem.carry[0])  # the input acting at the first replayed sample
    try:
        _execute(run, mem, python_kernel(run.plant, run.controller, run.pieces, replay=True), first, stop, None, buffers)
    except NonFiniteValue as found:
        j = math.ceil((found.t - first * run.ts) / run.ts - 1e-9) - 1  # the interval the call lies in (−1: before)
        held = acting if j < 0 else float(buffers.U[j])
        state = ", ".join(f"{v:.6g}" for v in found.state)
        return Failure("function", found.t, f"{name} returned {found.value} at t = {found.t:.6g} s, x = [{state}], "
                       f"u = {held:.6g}", name, found.state, found.value, held)  # fmt: skip
    return None


def _limited(run: _Run, stop: tuple[float, ...]) -> bool:
    """Whether the applied input was at an actuator limit where the run stopped."""
    lo, hi = run.pa[PA_LO], run.pa[PA_HI]
    u = stop[-2] if stop else math.nan
    return bool(math.isfinite(lo) or math.isfinite(hi)) and (u <= lo or u >= hi)


def _check_drift(plant: Plant, x0: np.ndarray) -> float:
    """Evaluate the drift once in Python at x0: it must return one real number, which is returned."""
    value = _raw_drift(plant, x0)
    if isinstance(value, np.ndarray) and value.shape == ():
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"drift of plant {plant.name!r} must return a real number, got {type(value).__name__}: {value!r}")
    return float(value)


def _raw_drift(plant: Plant, x0: np.ndarray) -> object:
    fn = python_function(plant.drift)
    x = x0.copy()
    call = watched(fn, function_name(plant.drift))
    with np.errstate(all="ignore"):
        try:
            return call(0.0, x, plant.param_array) if plant.takes_params else call(0.0, x)
        except NonFiniteValue as found:
            return found.value  # the run stops at t = 0, and its failure says so
