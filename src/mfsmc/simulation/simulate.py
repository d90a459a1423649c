"""simulate(): a sampled controller on a continuous plant, exactly as docs/method.md §2 defines it."""

from __future__ import annotations

import math
import numbers

import numpy as np

from mfsmc._jit import python_function
from mfsmc._resources import check_fits
from mfsmc._validation import check_count, check_nonnegative_int, check_positive, check_real, check_vector
from mfsmc.actuators.actuator import Actuator, ideal_parameters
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
from mfsmc.simulation.kernels import Pieces, compiled_kernel, python_kernel, run_kernel
from mfsmc.simulation.result import MetricStream, SimulationResult
from mfsmc.simulation.simulator import simulate_simulator


def sample_count(t_final: float, ts: float) -> int:
    """Samples t_k = k·Ts for k = 0 … ⌊t_final/Ts⌋ (a ratio within 1e-9 of an integer rounds to it)."""
    ratio = t_final / ts
    steps = round(ratio) if abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio) else math.floor(ratio)
    return int(steps) + 1


SEGMENT = 1 << 16  # samples per call of the loop when not every sample is kept (a multiple of 64)


def default_settle(t_final: float) -> float:
    """The default start of the steady-state metrics: 1 s, or half a horizon of 2 s or less."""
    return min(1.0, t_final / 2.0)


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
    if every != 1 and controller.band_follows_w and _switching(controller) in BAND_CONDITION:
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

    Returns
    -------
    SimulationResult
        Signals at t_k = k·Ts and :attr:`~SimulationResult.metrics`.

    Raises
    ------
    ResourceLimitError
        A ValueError, before anything is allocated, when recording the run
        would take more than the memory limit (half this machine's memory, or
        ``$MFSMC_MEMORY_LIMIT``); it says how much and what to do.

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
    channels = isinstance(plant, MultiChannelPlant)
    simulator = isinstance(plant, SimulatorPlant)
    if not isinstance(plant, Plant) and not channels and not simulator:
        raise TypeError(f"plant must be an mfsmc.Plant or a SimulatorPlant, got {type(plant).__name__}")
    if not isinstance(controller, SampledLaw):
        raise TypeError(f"controller must be an mfsmc controller (ModelFreeSMC, SlotineSMC), got {type(controller).__name__}")
    if not isinstance(reference, Reference) and not channels and not simulator:
        raise TypeError(f"reference must be an mfsmc reference (e.g. mfsmc.Sine), got {type(reference).__name__}")
    ts = check_positive("ts", ts)
    t_final = check_positive("t_final", t_final)
    if t_final < ts:
        raise ValueError(f"t_final must be >= ts = {ts}, got {t_final}")
    substeps = check_count("substeps", substeps)
    settle = default_settle(t_final) if settle is None else check_real("settle", settle)
    if not 0.0 <= settle < t_final:
        raise ValueError(f"settle must be in [0, t_final = {t_final}), got {settle}")
    bound = check_positive("bound", bound)
    delay = check_nonnegative_int("computation_delay", computation_delay)
    every = check_nonnegative_int("record_every", record_every)
    if simulator:
        if substeps != 1:
            raise ValueError(f"substeps must be 1 for a simulator plant, which integrates itself; got {substeps}")
        return simulate_simulator(plant, controller, reference, t_final, ts, x0, settle, bound, sensor, actuator,  # type: ignore[no-any-return]
                                  disturbance, delay, every)  # fmt: skip
    if channels:  # sensors, actuators, disturbances and references one per channel
        return simulate_channels(plant, controller, reference, t_final, ts, x0, substeps, settle, bound, compiled,  # type: ignore[return-value]
                                 sensor, actuator, disturbance, delay, every)  # fmt: skip
    if plant.order != controller.order:
        raise ValueError(f"plant order {plant.order} and controller order {controller.order} differ")
    for name, obj, kind in (("sensor", sensor, Sensor), ("actuator", actuator, Actuator),
                            ("disturbance", disturbance, Disturbance)):  # fmt: skip
        if obj is not None and not isinstance(obj, kind):
            raise TypeError(f"{name} must be an mfsmc.{kind.__name__} or None, got {type(obj).__name__}")
    if isinstance(controller, ModelFreeSMC):
        warn_if_unstable(plant.gain, controller.input_gain)
    n = plant.order
    samples = sample_count(t_final, ts)
    check_fits(f"simulate: {samples:,} samples of an order-{n} plant", _bytes_needed(samples, n, substeps, every, sensor,
               disturbance, controller), "record every k-th sample or none (record_every=k or 0; on the command line "
               "--record-every K), the metrics still taken from every sample")  # fmt: skip
    start = check_vector("x0", x0, n) if x0 is not None else reference.table(ts, 1, n)[0, :n].copy()
    meas0 = np.append(start, _check_drift(plant, start))  # x(0) … x^(n-1)(0) and f(0, x(0))
    sens = ideal_setup(n) if sensor is None else sensor.resolve(n, ts, meas0)
    draw = None if sensor is None else sensor.noise_source(sens.sigma)
    if actuator is None:
        actuate, pa, sa = ideal_parameters(delay)
    else:
        actuate, pa, sa = actuator.step, actuator.parameters(delay), actuator.memory(delay)
    whole_dist = None
    if disturbance is not None and not disturbance.pointwise:  # shaped over the whole run: tabulated once
        whole_dist = disturbance.table(ts, samples, substeps)
    pieces = Pieces(sens.sense, sens.estimate, actuate)
    kernel = compiled_kernel(plant, controller, pieces) if compiled else python_kernel(plant, controller, pieces)

    span = samples if every == 1 else min(SEGMENT, samples)  # samples per call of the loop
    kind = controller.kind
    eta = controller.eta if kind.sliding else None  # type: ignore[attr-defined]
    names = (("s", "sdot") if kind.sliding else ()) + kind.terms
    X = np.empty((span, n + 1))
    # One block for the scalar signals (t, u, u_cmd, the true s and ṡ of a sliding law, the law's terms):
    # large enough for transparent huge pages, which spares most of the page faults of new arrays.
    block = np.empty((3 + 2 * kind.sliding + len(kind.terms), span))
    T, U, UC = block[:3]
    S, SD = block[3:5] if kind.sliding else np.empty((2, 0))
    TERMS = block[3 + 2 * kind.sliding :].T  # (samples, terms)
    state = controller.initial_state()
    p_ctrl = controller.parameters.copy()
    x, carry = start.copy(), np.zeros(1)  # the state and the input acting at each piece's first sample
    stream = None
    if every != 1:
        stream = MetricStream(n, ts, settle, eta, _switching(controller),
                              lambda w_max: controller.quasi_sliding_gain(np.array([w_max])),
                              not controller.band_follows_w)  # fmt: skip
    kept: list[tuple[np.ndarray, ...]] = []  # the recorded samples of each piece: t, x, x_d, u, u_cmd, terms…
    done = 0
    for k0 in range(0, samples, span):
        m = min(span, samples - k0)
        more = k0 + m < samples  # a next piece: the interval after this piece's last sample is integrated too
        ref = reference.table(ts, m, n, k0)
        noise = draw(m) if draw is not None else np.zeros((m, 0))
        if whole_dist is not None:
            dist = whole_dist[2 * substeps * k0 : 2 * substeps * (k0 + m) + 1]
        else:
            dist = np.zeros(0) if disturbance is None else disturbance.table(ts, m + more, substeps, k0)
        args = (plant.param_array, plant.gain, p_ctrl, controller.variant, state, controller.coefficients, ref, x, ts, substeps, bound,
                sens.ps, sens.ss, noise, sens.pe, sens.se, pa, sa, dist, k0, samples - 1, carry,
                T[:m], X[:m], U[:m], UC[:m], S[:m], SD[:m], TERMS[:m])  # fmt: skip
        count, kernel = run_kernel(kernel, plant, controller, args, pieces)
        done += count
        columns = ([S[:count], SD[:count]] if kind.sliding else []) + [TERMS[:count, j] for j in range(len(kind.terms))]
        signals = (T[:count], X[:count], ref[:count], U[:count], UC[:count], *columns)
        if stream is not None:
            stream.add(signals[0], signals[1] - signals[2], signals[3], dict(zip(names, columns, strict=True)))
            if every:
                kept.append(tuple(a[(-k0) % every :: every].copy() for a in signals))
        else:
            kept.append(signals)
        if count < m:
            break

    diverged = done < samples
    t_diverged = done * ts if diverged else None
    recorded = join_pieces(kept, [(0,), (0, n + 1), (0, n + 1), *[(0,)] * (2 + len(names))])
    t_, x_, xd_, u_, uc_, *term_arrays = recorded
    terms = dict(zip(names, term_arrays, strict=True))
    gain = None
    if kind.sliding:
        gain = controller.quasi_sliding_gain(terms["w"] if stream is None else np.array([stream.w_max]))
    return SimulationResult(
        t=t_,
        x=x_,
        x_d=xd_,
        u=u_,
        u_commanded=uc_,
        terms=terms,
        ts=ts,
        settle=settle,
        eta=eta,
        switching=_switching(controller),
        quasi_sliding_gain=gain,
        diverged=diverged,
        t_diverged=t_diverged,
        info={
            "plant": plant.name,
            "controller": repr(controller),
            "law": kind.name,
            "substeps": substeps,
            "compiled": kernel.compiled,
            "specialised": kernel.compiled and kernel.specialised,
            "sensor": repr(sensor),
            "actuator": repr(actuator),
            "disturbance": repr(disturbance),
            "computation_delay": delay,
            "settle": settle,
            "t_end": (samples - 1) * ts,
        },
        record_every=every,
        streamed_metrics=None if stream is None else stream.metrics(diverged, t_diverged),
    )


def join_pieces(kept: list[tuple[np.ndarray, ...]], empty: list[tuple[int, ...]]) -> list[np.ndarray]:
    """The signals of a run recorded piece by piece, joined; arrays of the ``empty`` shapes when none was kept."""
    if len(kept) == 1:
        return list(kept[0])
    if kept:
        return [np.concatenate(parts) for parts in zip(*kept, strict=True)]
    return [np.zeros(shape) for shape in empty]  # record_every = 0


def _switching(controller: SampledLaw) -> str | None:
    """The switching function's name of a law with a sliding variable, else None."""
    return controller.switching.name if controller.kind.sliding else None  # type: ignore[attr-defined]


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
    with np.errstate(all="ignore"):
        return fn(0.0, x, plant.param_array) if plant.takes_params else fn(0.0, x)
