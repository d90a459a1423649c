"""The world the quadrotor controllers fly in: the vehicles, the paths, the winds, the conditions, and what
each controller is told of the vehicle.

A **condition** (``CONDITIONS``) says what the vehicle meets and how wrong the controller's nominal
vehicle is: calm air; mfsmc's Dryden gusts (2 m/s mean, σ = 1, 1, 0.5 m/s); RotorPy's DrydenGust
with its σ made the one realised; +30 % mass in gusts; the controller's τ̂ at half and twice the
rotors' τ_m; k_η and inertia ±30 %; the centre of mass 10 % of an arm off; sample rates of 250 and
500 Hz. A seed gives a flight its motion-capture noise, its gusts (seed + 10 000) and a start
offset of σ = ``START_SIGMA`` per axis (:func:`seeded_flights`).
"""

from __future__ import annotations

import functools
import importlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mfsmc._optional import require

VEHICLES = ("crazyflie", "hummingbird")
TRAJECTORIES = ("hover_step", "circle", "lissajous", "minsnap")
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
