"""simulate(): a sampled controller on a continuous plant, exactly as SPEC §2 defines it."""

from __future__ import annotations

import math
import numbers

import numpy as np

from mfsmc._jit import python_function
from mfsmc._validation import check_count, check_nonnegative_int, check_positive, check_real, check_vector
from mfsmc.actuators.actuator import Actuator, ideal_parameters
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.controllers.tde import warn_if_unstable
from mfsmc.disturbances.disturbance import Disturbance
from mfsmc.plants.plant import Plant
from mfsmc.references.reference import Reference
from mfsmc.sensors.sensor import Sensor, ideal_setup
from mfsmc.simulation.kernels import Pieces, compiled_kernel, python_kernel, run_kernel
from mfsmc.simulation.result import SimulationResult


def sample_count(t_final: float, ts: float) -> int:
    """Samples t_k = k·Ts for k = 0 … ⌊t_final/Ts⌋ (a ratio within 1e-9 of an integer rounds to it)."""
    ratio = t_final / ts
    steps = round(ratio) if abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio) else math.floor(ratio)
    return int(steps) + 1


def simulate(
    plant: Plant,
    controller: SampledLaw,
    reference: Reference,
    t_final: float,
    ts: float,
    x0: object = None,
    substeps: int = 1,
    settle: float = 1.0,
    *,
    bound: float = 1e10,
    compiled: bool = True,
    sensor: Sensor | None = None,
    actuator: Actuator | None = None,
    disturbance: Disturbance | None = None,
    computation_delay: int = 0,
) -> SimulationResult:
    """Simulate the sampled closed loop and record every signal.

    Parameters
    ----------
    plant : Plant
        The plant x^(n) = f(t, x) + b·u.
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
        Time after which the steady-state metrics are taken, 0 ≤ settle < t_final.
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

    Returns
    -------
    SimulationResult
        Signals at t_k = k·Ts and :attr:`~SimulationResult.metrics`.

    Examples
    --------
    >>> from mfsmc import ModelFreeSMC, Sine, mck_linear
    >>> ctrl = ModelFreeSMC(order=2, lam=20.0, eta=0.1)
    >>> r = simulate(mck_linear(), ctrl, Sine(), t_final=2.0, ts=1e-4)
    >>> r.metrics["max_abs_error"][0] < 1e-6, r.diverged
    (True, False)
    """
    if not isinstance(plant, Plant):
        raise TypeError(f"plant must be an mfsmc.Plant, got {type(plant).__name__}")
    if not isinstance(controller, SampledLaw):
        raise TypeError(f"controller must be an mfsmc controller (ModelFreeSMC, SlotineSMC), got {type(controller).__name__}")
    if not isinstance(reference, Reference):
        raise TypeError(f"reference must be an mfsmc reference (e.g. mfsmc.Sine), got {type(reference).__name__}")
    if plant.order != controller.order:
        raise ValueError(f"plant order {plant.order} and controller order {controller.order} differ")
    ts = check_positive("ts", ts)
    t_final = check_positive("t_final", t_final)
    if t_final < ts:
        raise ValueError(f"t_final must be >= ts = {ts}, got {t_final}")
    substeps = check_count("substeps", substeps)
    settle = check_real("settle", settle)
    if not 0.0 <= settle < t_final:
        raise ValueError(f"settle must be in [0, t_final = {t_final}), got {settle}")
    bound = check_positive("bound", bound)
    delay = check_nonnegative_int("computation_delay", computation_delay)
    for name, obj, kind in (("sensor", sensor, Sensor), ("actuator", actuator, Actuator),
                            ("disturbance", disturbance, Disturbance)):  # fmt: skip
        if obj is not None and not isinstance(obj, kind):
            raise TypeError(f"{name} must be an mfsmc.{kind.__name__} or None, got {type(obj).__name__}")
    if isinstance(controller, ModelFreeSMC):
        warn_if_unstable(plant.gain, controller.input_gain)
    n = plant.order
    samples = sample_count(t_final, ts)
    ref = reference.table(ts, samples, n)
    start = ref[0, :n].copy() if x0 is None else check_vector("x0", x0, n)
    meas0 = np.append(start, _check_drift(plant, start))  # x(0) … x^(n-1)(0) and f(0, x(0))
    sens = ideal_setup(n) if sensor is None else sensor.resolve(n, ts, meas0)
    noise = np.zeros((1, n + 1)) if sensor is None else sensor.noise(samples, sens.sigma)
    if actuator is None:
        actuate, pa, sa = ideal_parameters(delay)
    else:
        actuate, pa, sa = actuator.step, actuator.parameters(delay), actuator.memory(delay)
    dist = np.zeros(0) if disturbance is None else disturbance.table(ts, samples, substeps)
    pieces = Pieces(sens.sense, sens.estimate, actuate)

    X = np.empty((samples, n + 1))
    # One block for the scalar signals: large enough for transparent huge pages.
    T, U, UC, S, SD, PHI, W = np.empty((7, samples))
    state = controller.initial_state()
    args = (plant.param_array, plant.gain, controller.parameters.copy(), state, controller.coefficients, ref, start,
            ts, substeps, bound, sens.ps, sens.ss, noise, sens.pe, sens.se, pa, sa, dist,
            T, X, U, UC, S, SD, PHI, W)  # fmt: skip
    if compiled:
        kernel = compiled_kernel(plant, controller, pieces)
    else:
        kernel = python_kernel(plant, controller, pieces)
    count, kernel = run_kernel(kernel, plant, controller, args, pieces)

    diverged = count < samples
    return SimulationResult(
        t=T[:count],
        x=X[:count],
        x_d=ref[:count],
        u=U[:count],
        u_commanded=UC[:count],
        s=S[:count],
        sdot=SD[:count],
        phi=PHI[:count],
        w=W[:count],
        ts=ts,
        settle=settle,
        eta=controller.eta,
        switching=controller.switching.name,
        quasi_sliding_gain=controller.quasi_sliding_gain(W[:count]),
        diverged=diverged,
        t_diverged=count * ts if diverged else None,
        info={
            "plant": plant.name,
            "controller": repr(controller),
            "substeps": substeps,
            "compiled": kernel.compiled,
            "sensor": repr(sensor),
            "actuator": repr(actuator),
            "disturbance": repr(disturbance),
            "computation_delay": delay,
        },
    )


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
