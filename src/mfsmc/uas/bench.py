"""``mfsmc uas``: the model-free cascade against RotorPy's geometric controller, over vehicles, paths, winds, payloads.

A run flies one vehicle along one trajectory for ``t_final`` seconds at
100 Hz in RotorPy, under one wind, with the nominal mass or 30 % more that
the controller is not told of, with one controller: the model-free cascade
(:func:`mfsmc.uas.rotorpy_controller`) or RotorPy's ``SE3Control`` (Lee's
geometric controller, RotorPy's baseline). The errors are the distance to
the reference over t ≥ 2 s (metres); a run has **crashed** when the vehicle
leaves the box |x|, |y| ≤ 10 m, −1 ≤ z ≤ 10 m, tilts past 90°, or its state
turns non-finite (it is then stopped there).
"""

from __future__ import annotations

import importlib
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mfsmc._optional import require

VEHICLES = ("crazyflie", "hummingbird")
TRAJECTORIES = ("hover_step", "circle", "lissajous", "minsnap")
WINDS = ("none", "constant", "gusts")
PAYLOADS = ("nominal", "heavy")
CONTROLLERS = ("model_free", "se3")
HEAVY = 1.3  # the unknown payload: the true mass is this times the nominal one
RATE = 100.0  # Hz
SETTLE = 2.0  # s: the errors are taken after this
BOX = ((-10.0, 10.0), (-10.0, 10.0), (-1.0, 10.0))  # m: leaving it is a crash


@dataclass(frozen=True)
class Case:
    """One run of the matrix."""

    vehicle: str
    trajectory: str
    wind: str
    payload: str
    controller: str


@dataclass
class Flight:
    """What one run measured, and its signals for the report."""

    case: Case
    rms_position_error: float | None
    max_position_error: float | None
    crashed: bool
    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    rotor_speeds: np.ndarray

    def rotor_variation(self) -> float | None:
        """The rotors' total variation per second over t ≥ 2 s (rad/s per s, the mean over rotors): their chatter."""
        after = self.t >= SETTLE
        if self.crashed or after.sum() < 2:
            return None
        span = float(self.t[after][-1] - self.t[after][0])
        return float(np.abs(np.diff(self.rotor_speeds[after], axis=0)).sum(axis=0).mean() / span)

    def row(self) -> dict[str, Any]:
        return {**asdict(self.case), "rms_position_error": self.rms_position_error,
                "max_position_error": self.max_position_error, "crashed": self.crashed,
                "rotor_variation": self.rotor_variation()}  # fmt: skip


def matrix(vehicles: Sequence[str] = VEHICLES, quick: bool = False) -> list[Case]:
    """The runs: every vehicle × trajectory × wind × payload × controller (``quick``: the circle, calm and gusts)."""
    for v in vehicles:
        if v not in VEHICLES:
            raise ValueError(f"vehicle must be one of {VEHICLES}, got {v!r}")
    trajectories, winds, payloads = (("circle",), ("none", "gusts"), ("nominal",)) if quick else (TRAJECTORIES, WINDS, PAYLOADS)
    return [Case(*c) for c in itertools.product(vehicles, trajectories, winds, payloads, CONTROLLERS)]


def vehicle_params(name: str) -> dict[str, Any]:
    """RotorPy's parameters of a vehicle, by name."""
    require("rotorpy", "uas", "mfsmc uas")
    return dict(importlib.import_module(f"rotorpy.vehicles.{name}_params").quad_params)


def make_trajectory(name: str) -> tuple[Any, np.ndarray]:
    """A RotorPy trajectory and the vehicle's start (a hover step starts 0.5 m off its target in x, y and z)."""
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
    from rotorpy.trajectories.hover_traj import HoverTraj
    from rotorpy.trajectories.lissajous_traj import TwoDLissajous
    from rotorpy.trajectories.minsnap import MinSnap

    if name == "hover_step":
        return HoverTraj(x0=np.array([0.5, 0.5, 1.5])), np.array([0.0, 0.0, 1.0])
    if name == "circle":
        traj = ThreeDCircularTraj(center=np.array([0.0, 0.0, 1.0]), radius=np.array([1.0, 1.0, 0.0]),
                                  freq=np.array([0.2, 0.2, 0.0]))  # fmt: skip
    elif name == "lissajous":
        traj = TwoDLissajous(A=1.0, B=1.0, a=1.0, b=2.0, delta=0.0, height=1.0)
    elif name == "minsnap":
        points = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.5], [1.0, 1.0, 1.0], [0.0, 1.0, 1.5], [0.0, 0.0, 1.0]])
        traj = MinSnap(points=points, v_avg=0.8, verbose=False)
    else:
        raise ValueError(f"trajectory must be one of {TRAJECTORIES}, got {name!r}")
    return traj, np.asarray(traj.update(0.0)["x"], dtype=np.float64)


def make_wind(name: str, seed: int = 0) -> Any:
    from rotorpy.wind.default_winds import ConstantWind, NoWind

    from mfsmc.uas.wind import DrydenWind

    if name == "none":
        return NoWind()
    if name == "constant":
        return ConstantWind(2.0, 0.0, 0.0)
    if name == "gusts":
        return DrydenWind(mean=(2.0, 0.0, 0.0), sigma=(1.0, 1.0, 0.5), length=(50.0, 50.0, 10.0), seed=seed, dt=1 / RATE)
    raise ValueError(f"wind must be one of {WINDS}, got {name!r}")


def make_controller(name: str, params: dict[str, Any], switching: str = "boundary_layer") -> Any:
    if name == "model_free":
        from mfsmc.uas.cascade import rotorpy_controller

        return rotorpy_controller(params, rate=RATE, switching=switching)
    if name == "se3":
        from rotorpy.controllers.quadrotor_control import SE3Control

        return SE3Control(params)
    raise ValueError(f"controller must be one of {CONTROLLERS}, got {name!r}")


def fly(case: Case, t_final: float = 10.0, seed: int = 0, switching: str = "boundary_layer") -> Flight:
    """One run of the matrix in RotorPy (about 0.4 s of computing per second of flight); ``switching`` is
    the model-free cascade's."""
    from rotorpy.environments import Environment
    from rotorpy.vehicles.multirotor import Multirotor

    nominal = vehicle_params(case.vehicle)
    true = dict(nominal)
    if case.payload == "heavy":
        true["mass"] = nominal["mass"] * HEAVY
    elif case.payload != "nominal":
        raise ValueError(f"payload must be one of {PAYLOADS}, got {case.payload!r}")
    traj, start = make_trajectory(case.trajectory)
    hover = math.sqrt(true["mass"] * 9.81 / 4.0 / true["k_eta"])
    state = {"x": start, "v": np.asarray(traj.update(0.0)["x_dot"], dtype=np.float64) if case.trajectory != "hover_step"
             else np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3), "wind": np.zeros(3),
             "rotor_speeds": np.full(4, hover)}  # fmt: skip
    controller = _Guard(make_controller(case.controller, nominal, switching))
    env = Environment(vehicle=Multirotor(true, initial_state=state), controller=controller, trajectory=traj,
                      wind_profile=make_wind(case.wind, seed), sim_rate=RATE)  # fmt: skip
    try:
        with np.errstate(all="ignore"):
            result = env.run(t_final=t_final, terminate=False, plot=False, animate_bool=False, verbose=False)
    except _Crash:
        result = None
    if result is None:
        return Flight(case, None, None, True, *controller.flown())
    t = np.asarray(result["time"])
    x, ref = np.asarray(result["state"]["x"]), np.asarray(result["flat"]["x"])
    rotors = np.asarray(result["state"]["rotor_speeds"])
    crashed = controller.crashed or not _inside(x, np.asarray(result["state"]["q"]))
    rms, most = position_errors(t, x, ref, crashed)
    return Flight(case, rms, most, rms is None, t, x, ref, rotors)


def position_errors(t: np.ndarray, x: np.ndarray, ref: np.ndarray, crashed: bool) -> tuple[float | None, float | None]:
    """The RMS and the largest distance to the reference over t ≥ 2 s (m); ``None`` for a crash or no such sample."""
    error = np.linalg.norm(x - ref, axis=1)
    after = (t >= SETTLE) & np.isfinite(error)
    if crashed or not after.any():
        return None, None
    return float(np.sqrt(np.mean(error[after] ** 2))), float(error[after].max())


class _Crash(Exception):
    """The vehicle left the box or tipped over: the run stops."""


class _Guard:
    """The controller, watched: it records the flight and stops the run when the vehicle has crashed."""

    def __init__(self, controller: Any) -> None:
        self.controller, self.crashed = controller, False
        self._t: list[float] = []
        self._x: list[np.ndarray] = []
        self._ref: list[np.ndarray] = []
        self._rotors: list[np.ndarray] = []

    def update(self, t: float, state: dict[str, Any], flat_output: dict[str, Any]) -> dict[str, Any]:
        self._t.append(t)
        self._x.append(np.asarray(state["x"], dtype=np.float64).copy())
        self._ref.append(np.asarray(flat_output["x"], dtype=np.float64).copy())
        self._rotors.append(np.asarray(state["rotor_speeds"], dtype=np.float64).copy())
        if not _inside(np.atleast_2d(state["x"]), np.atleast_2d(state["q"])):
            self.crashed = True
            raise _Crash
        return self.controller.update(t, state, flat_output)  # type: ignore[no-any-return]

    def flown(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return np.array(self._t), np.array(self._x), np.array(self._ref), np.array(self._rotors)


def _inside(x: np.ndarray, q: np.ndarray) -> bool:
    """Inside the box, upright (the body z axis above the horizon: R33 = 1 − 2(q_i² + q_j²) > 0) and finite."""
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(q))):
        return False
    for axis, (lo, hi) in enumerate(BOX):
        if np.any(x[:, axis] < lo) or np.any(x[:, axis] > hi):
            return False
    return bool(np.all(1.0 - 2.0 * (q[:, 0] ** 2 + q[:, 1] ** 2) > 0.0))


def run_matrix(cases: Sequence[Case], t_final: float = 10.0, jobs: int = 1,
               progress: Callable[[Case], None] | None = None) -> list[Flight]:  # fmt: skip
    """Fly every case, in ``jobs`` worker processes (which die with this one); the flights in the cases' order."""
    if jobs <= 1:
        flights = []
        for case in cases:
            flights.append(fly(case, t_final))
            if progress is not None:
                progress(case)
        return flights
    from mfsmc._processes import worker_pool

    with worker_pool(jobs) as pool:
        futures = [pool.submit(fly, case, t_final) for case in cases]
        flights = []
        for case, future in zip(cases, futures, strict=True):
            flights.append(future.result())
            if progress is not None:
                progress(case)
    return flights
