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

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mfsmc.uas.scenario import (
    CONDITIONS,
    TRAJECTORIES,
    VEHICLES,
    Options,
    check_name,
    gusts,
    make_trajectory,
    seeded_flights,
    true_params,
    true_vehicle,
    vehicle_params,
)
from mfsmc.uas.tune import tune

SEEDS = 20
T_FINAL = 30.0  # s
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


@dataclass(frozen=True)
class Run:
    """One flight of the matrix and what it measured."""

    setting: Setting
    controller: str
    seed: int
    metrics: dict[str, Any]

    def row(self) -> dict[str, Any]:
        return {**asdict(self.setting), "controller": self.controller, "seed": self.seed, **self.metrics}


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
        truth, quad = true_params(params, condition), true_vehicle(params, condition)
        traj, _ = make_trajectory(trajectory)
        for name in controllers:
            spec = spec_of(name)
            built = Built.of(spec, options.nominal(params, condition, spec.reads_rotor_model), **gains[(name, vehicle)])
            compiled = seeded_flights(quad, built, trajectory, condition.wind, [seed], t_final, options.sensing())[0]
            state = quad.state(x=compiled.x[0], v=compiled.reference.x_dot[0])  # the compiled flight's start
            wind = gusts(condition.wind, 10_000 + seed, built.nominal.ts, compiled.reference.t.size)
            theirs = fly_rotorpy(truth, built, traj, t_final, options.sensing(), seed, wind, state)
            ours, rp = flight_metrics(compiled), flight_metrics(theirs)
            rows.append({"vehicle": vehicle, "trajectory": trajectory, "condition": condition_name, "controller": name,
                         "seed": seed, "compiled_rms_position_error": ours["rms_position_error"],
                         "rotorpy_rms_position_error": rp["rms_position_error"], "rotorpy_crashed": rp["crashed"],
                         "largest_distance": float(np.abs(compiled.x[: theirs.x.shape[0]] - theirs.x[: compiled.x.shape[0]]).max())})  # fmt: skip
    return rows
