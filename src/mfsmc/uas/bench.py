"""``mfsmc uas``: the model-free cascade against the controllers drone engineers fly, on the compiled vehicle.

A **setting** is a vehicle, a trajectory and a condition; a **cell** a setting and a controller,
flown once per seed (``SEEDS`` = 20 by default: the motion-capture noise, the gusts and a start
offset of σ = 5 cm per axis all come from it, the same for every controller). Every controller
flies with the same information of the vehicle (its nominal parameters), RotorPy's motion-capture
noise, no rotor-speed measurement, and gains tuned alike (:mod:`mfsmc.uas.tune`); RotorPy's
SE3Control with its own gains is one labelled row.

Conditions (``CONDITIONS``): calm air; mfsmc's Dryden gusts (2 m/s mean, σ = 1, 1, 0.5 m/s);
RotorPy's DrydenGust with its σ made the one realised; +30 % mass in gusts; and, on the circle in
gusts, the controller's τ̂ at half and twice the rotors' τ_m, k_η and inertia ±30 %, the centre of
mass 10 % of an arm off, and sample rates of 250 and 500 Hz (gains tuned at 100 Hz). A run that
leaves the box |x|, |y| ≤ 10 m, −1 ≤ z ≤ 10 m, tilts past 90° or turns non-finite has crashed;
one whose RMS position error exceeds 0.1 m has failed (:mod:`mfsmc.uas.metrics`).
"""

from __future__ import annotations

import functools
import importlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mfsmc._optional import require

VEHICLES = ("crazyflie", "hummingbird")
TRAJECTORIES = ("hover_step", "circle", "lissajous", "minsnap")
SEEDS = 20
T_FINAL = 30.0  # s
START_SIGMA = 0.05  # m, per axis
GUST_MEAN, GUST_SIGMA = (2.0, 0.0, 0.0), (1.0, 1.0, 0.5)


@dataclass(frozen=True)
class Condition:
    """What the vehicle meets and how wrong the controller's nominal vehicle is."""

    wind: str = "none"  # "none", "gusts" (mfsmc's Dryden), "rotorpy_gusts" (RotorPy's DrydenGust, σ realised)
    mass: float = 1.0  # the true mass over the nominal
    k_eta: float = 1.0
    inertia: float = 1.0
    com: float = 0.0  # the centre of mass's offset along body x and y, in arm lengths
    tau_ratio: float = 1.0  # τ̂/τ_m: the controller's rotor time constant over the true one
    rate: float = 100.0  # Hz


CONDITIONS: dict[str, Condition] = {
    "calm": Condition(), "gusts": Condition("gusts"), "rotorpy_gusts": Condition("rotorpy_gusts"),
    "heavy": Condition("gusts", mass=1.3), "tau_half": Condition("gusts", tau_ratio=0.5),
    "tau_double": Condition("gusts", tau_ratio=2.0), "k_eta_plus": Condition("gusts", k_eta=1.3),
    "k_eta_minus": Condition("gusts", k_eta=0.7), "inertia_plus": Condition("gusts", inertia=1.3),
    "inertia_minus": Condition("gusts", inertia=0.7), "com_offset": Condition("gusts", com=0.1),
    "rate_250": Condition("gusts", rate=250.0), "rate_500": Condition("gusts", rate=500.0),
}  # fmt: skip
CORE = ("calm", "gusts", "heavy")  # on every trajectory; the others on the circle


@dataclass(frozen=True)
class Setting:
    vehicle: str
    trajectory: str
    condition: str


def settings(vehicles: Sequence[str] = VEHICLES, trajectories: Sequence[str] = TRAJECTORIES,
             conditions: Sequence[str] | None = None, quick: bool = False) -> list[Setting]:  # fmt: skip
    """The matrix's settings: every trajectory in the core conditions, the circle in the others
    (``quick``: the circle calm and in gusts); ``conditions`` picks some."""
    for v in vehicles:
        check_name("vehicle", v, VEHICLES)
    for t in trajectories:
        check_name("trajectory", t, TRAJECTORIES)
    for c in conditions or ():
        check_name("condition", c, tuple(CONDITIONS))
    if quick:
        pairs = [("circle", "calm"), ("circle", "gusts")]
    else:
        pairs = [(t, c) for t in trajectories for c in CORE]
        pairs += [("circle", c) for c in CONDITIONS if c not in CORE and "circle" in trajectories]
    if conditions:
        pairs = [(t, c) for t, c in pairs if c in conditions] or [(t, c) for t in trajectories for c in conditions]
    return [Setting(v, t, c) for v in vehicles for t, c in pairs]


def check_name(kind: str, name: str, allowed: Sequence[str]) -> str:
    if name not in allowed:
        raise ValueError(f"{kind} must be one of {tuple(allowed)}, got {name!r}")
    return name


def vehicle_params(name: str) -> dict[str, Any]:
    """RotorPy's parameters of a vehicle, by name."""
    require("rotorpy", "uas", "mfsmc uas")
    check_name("vehicle", name, VEHICLES)
    return dict(importlib.import_module(f"rotorpy.vehicles.{name}_params").quad_params)


def make_trajectory(name: str) -> tuple[Any, np.ndarray]:
    """A RotorPy trajectory and the vehicle's start (a hover step starts 0.5 m off its target in x, y and z)."""
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
    from rotorpy.trajectories.hover_traj import HoverTraj
    from rotorpy.trajectories.lissajous_traj import TwoDLissajous
    from rotorpy.trajectories.minsnap import MinSnap

    check_name("trajectory", name, TRAJECTORIES)
    if name == "hover_step":
        return HoverTraj(x0=np.array([0.5, 0.5, 1.5])), np.array([0.0, 0.0, 1.0])
    if name == "circle":
        traj = ThreeDCircularTraj(center=np.array([0.0, 0.0, 1.0]), radius=np.array([1.0, 1.0, 0.0]),
                                  freq=np.array([0.2, 0.2, 0.0]))  # fmt: skip
    elif name == "lissajous":
        traj = TwoDLissajous(A=1.0, B=1.0, a=1.0, b=2.0, delta=0.0, height=1.0)
    else:
        points = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.5], [1.0, 1.0, 1.0], [0.0, 1.0, 1.5], [0.0, 0.0, 1.0]])
        traj = MinSnap(points=points, v_avg=0.8, verbose=False)
    return traj, np.asarray(traj.update(0.0)["x"], dtype=np.float64)


@functools.lru_cache(maxsize=32)
def sampled(trajectory: str, ts: float, t_final: float) -> tuple[np.ndarray, Any]:
    """The start and the sampled reference of a trajectory (sampled once per process: the reference is read only)."""
    from mfsmc.uas.flight import Reference

    traj, start = make_trajectory(trajectory)
    return start, Reference.sample(traj, ts, t_final)


def gusts(wind: str, seed: int, ts: float, n: int) -> np.ndarray:
    """(n, 3): the wind at the n samples of period ``ts``."""
    from mfsmc.uas.wind import DrydenWind, RotorPyDryden

    if wind == "none":
        return np.zeros((n, 3))
    if wind == "gusts":
        return DrydenWind(mean=GUST_MEAN, sigma=GUST_SIGMA, length=(50.0, 50.0, 10.0), seed=seed, dt=ts).series(n)
    if wind == "rotorpy_gusts":  # RotorPy's loop moves the vehicle over sample k under its (k+1)-th wind
        return RotorPyDryden(mean=GUST_MEAN, sigma=GUST_SIGMA, dt=ts, seed=seed).series(n + 1)[1:]
    raise ValueError(f"wind must be none, gusts or rotorpy_gusts, got {wind!r}")


def true_params(params: Mapping[str, Any], condition: Condition) -> dict[str, Any]:
    """RotorPy's parameters of the vehicle as it is under ``condition`` (the controller is told of ``params``):
    mass, k_η and inertia scaled, and the rotors moved by the centre of mass's offset (along body x and y)."""
    p = dict(params)
    p["mass"] = float(params["mass"]) * condition.mass
    p["k_eta"] = float(params["k_eta"]) * condition.k_eta
    for key in ("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz"):
        if key in params:
            p[key] = float(params[key]) * condition.inertia
    rotors = {k: np.asarray(v, dtype=np.float64) for k, v in params["rotor_pos"].items()}
    arm = float(np.linalg.norm(next(iter(rotors.values()))[:2]))
    offset = condition.com * arm * np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    p["rotor_pos"] = {k: v - offset for k, v in rotors.items()}
    return p


def true_vehicle(params: Mapping[str, Any], condition: Condition) -> Any:
    """The compiled vehicle of :func:`true_params`."""
    from mfsmc.uas.quadrotor import Quadrotor

    return Quadrotor.from_rotorpy(true_params(params, condition))


@dataclass(frozen=True)
class Run:
    """One flight of the matrix and what it measured."""

    setting: Setting
    controller: str
    seed: int
    metrics: dict[str, Any]

    def row(self) -> dict[str, Any]:
        return {**asdict(self.setting), "controller": self.controller, "seed": self.seed, **self.metrics}


@dataclass(frozen=True)
class Options:
    """What every flight of a matrix shares beyond its setting: the sensors, and the controllers' τ̂.

    ``noise`` scales RotorPy's motion-capture noise densities (0: ideal sensing); ``telemetry`` makes the
    controllers with a rotor model read rotor-speed telemetry instead; ``tau_hat`` (s) replaces every
    controller's estimate of the rotors' time constant (by default the vehicle's nominal τ_m times the
    condition's τ̂/τ_m).
    """

    noise: float = 1.0
    telemetry: Any = None  # a mfsmc.uas.sensing.Telemetry
    tau_hat: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise) and self.noise >= 0):
            raise ValueError(f"noise must be a finite number >= 0 (times RotorPy's motion-capture noise), got {self.noise!r}")
        if self.tau_hat is not None and not (math.isfinite(self.tau_hat) and self.tau_hat > 0):
            raise ValueError(f"tau_hat must be a finite number of seconds > 0, got {self.tau_hat!r}")

    def sensing(self) -> Any:
        from mfsmc.uas.sensing import ROTORPY_DENSITIES, Sensing

        return Sensing(tuple(self.noise * d for d in ROTORPY_DENSITIES), self.telemetry)  # type: ignore[arg-type]

    def nominal(self, params: Mapping[str, Any], condition: Condition, reads_rotors: bool) -> Any:
        """The vehicle a controller is told of under ``condition``."""
        from mfsmc.uas.control import Nominal

        tau = self.tau_hat if self.tau_hat is not None else condition.tau_ratio * float(params["tau_m"])
        if self.telemetry is not None:
            self.telemetry.every(condition.rate)  # refuses a telemetry rate above the control rate
        return Nominal(params, condition.rate, tau_hat=tau, telemetry=self.telemetry is not None and reads_rotors)


def fly_setting(setting: Setting, controller: str, gains: Mapping[str, float], seeds: Sequence[int],
                t_final: float = T_FINAL, options: Options = Options(), keep: bool = False) -> list[Any]:  # fmt: skip
    """Fly one cell for every seed: a ``Run`` each (``keep``: the ``Flight`` objects instead)."""
    from mfsmc.uas.control import Built
    from mfsmc.uas.control import controller as spec_of
    from mfsmc.uas.metrics import flight_metrics

    condition = CONDITIONS[setting.condition]
    params = vehicle_params(setting.vehicle)
    spec = spec_of(controller)
    built = Built.of(spec, options.nominal(params, condition, spec.reads_rotor_model), **gains)
    flights = seeded_flights(true_vehicle(params, condition), built, setting.trajectory, condition.wind, seeds, t_final,
                             options.sensing())  # fmt: skip
    return flights if keep else [Run(setting, controller, seed, flight_metrics(f)) for seed, f in zip(seeds, flights, strict=True)]


def seeded_flights(vehicle: Any, built: Any, trajectory: str, wind: str, seeds: Sequence[int], t_final: float,
                   sensing: Any) -> list[Any]:  # fmt: skip
    """One flight per seed along ``trajectory`` in ``wind``: each seed's noise, gusts (seed + 10 000) and start offset
    (σ = ``START_SIGMA`` per axis about the trajectory's start), at the controller's rate."""
    from mfsmc.uas.flight import fly

    ts = built.nominal.ts
    start, reference = sampled(trajectory, ts, t_final)
    out = []
    for seed in seeds:
        offset = np.random.default_rng([seed, 2]).normal(scale=START_SIGMA, size=3)
        state = vehicle.state(x=start + offset, v=reference.x_dot[0])
        out.append(fly(vehicle, built, reference, sensing, seed=seed, wind=gusts(wind, 10_000 + seed, ts, reference.t.size),
                       state=state))  # fmt: skip
    return out


def run_matrix(settings_: Sequence[Setting], controllers: Sequence[str], seeds: Sequence[int], budget: int,
               t_final: float = T_FINAL, options: Options = Options(), jobs: int = 1,
               progress: Callable[[str, int], None] | None = None) -> tuple[list[Run], list[Any]]:  # fmt: skip
    """Tune every controller on every vehicle of the settings, then fly every (setting, controller) cell for every
    seed, in ``jobs`` worker processes (which die with this one). Returns the runs (in the cells' order) and the
    tuning results. ``progress(stage, done)`` hears of each task done."""
    from mfsmc._processes import worker_pool
    from mfsmc.uas.control import controller as spec_of

    for c in controllers:
        spec_of(c)
    vehicles = list(dict.fromkeys(s.vehicle for s in settings_))
    pairs = [(c, v) for c in controllers for v in vehicles]
    cells = [(s, c) for s in settings_ for c in controllers]
    with worker_pool(max(1, jobs)) as pool:
        tuning = [pool.submit(_tune, c, v, budget, options) for c, v in pairs]
        tuned = []
        for future in tuning:
            tuned.append(future.result())
            if progress is not None:
                progress("tune", 1)
        gains = {(t.controller, t.vehicle): t.gains for t in tuned}
        futures = [pool.submit(fly_setting, s, c, gains[(c, s.vehicle)], list(seeds), t_final, options) for s, c in cells]
        runs: list[Run] = []
        for future in futures:
            runs += future.result()
            if progress is not None:
                progress("fly", len(seeds))
    return runs, tuned


def _tune(controller: str, vehicle: str, budget: int, options: Options) -> Any:
    from mfsmc.uas.control import controller as spec_of
    from mfsmc.uas.tune import tune

    return tune(spec_of(controller), vehicle, budget, options)


ROTORPY_SUBSET = (("crazyflie", "circle", "gusts"), ("hummingbird", "circle", "gusts"))


def rotorpy_agreement(gains: Mapping[tuple[str, str], Mapping[str, float]], controllers: Sequence[str],
                      t_final: float = T_FINAL, options: Options = Options(), seed: int = 0) -> list[dict[str, Any]]:  # fmt: skip
    """The documented subset flown in RotorPy itself (its ``Environment`` and ``Multirotor`` with their default
    integrator; the same controller, noise samples, gusts and start as the compiled flight of ``seed``) beside
    the compiled flight: a row per (setting, controller) with both RMS position errors."""
    from mfsmc.uas.control import Built
    from mfsmc.uas.control import controller as spec_of
    from mfsmc.uas.flight import fly_rotorpy
    from mfsmc.uas.metrics import flight_metrics

    rows = []
    for vehicle, trajectory, condition_name in ROTORPY_SUBSET:
        if vehicle not in {v for _, v in gains}:
            continue
        condition = CONDITIONS[condition_name]
        params = vehicle_params(vehicle)
        for name in controllers:
            spec = spec_of(name)
            built = Built.of(spec, options.nominal(params, condition, spec.reads_rotor_model), **gains[(name, vehicle)])
            compiled = seeded_flights(true_vehicle(params, condition), built, trajectory, condition.wind, [seed], t_final,
                                      options.sensing())[0]  # fmt: skip
            traj, start = make_trajectory(trajectory)
            ts = built.nominal.ts
            state = true_vehicle(params, condition).state(x=compiled.x[0], v=traj.update(0.0)["x_dot"])
            wind = gusts(condition.wind, 10_000 + seed, ts, compiled.reference.t.size)
            theirs = fly_rotorpy(true_params(params, condition), built, traj, t_final, options.sensing(), seed, wind, state)
            ours, rp = flight_metrics(compiled), flight_metrics(theirs)
            rows.append({"vehicle": vehicle, "trajectory": trajectory, "condition": condition_name, "controller": name,
                         "seed": seed, "compiled_rms_position_error": ours["rms_position_error"],
                         "rotorpy_rms_position_error": rp["rms_position_error"], "rotorpy_crashed": rp["crashed"],
                         "largest_distance": float(np.abs(compiled.x[: theirs.x.shape[0]] - theirs.x[: compiled.x.shape[0]]).max())})  # fmt: skip
    return rows
