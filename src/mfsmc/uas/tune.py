"""Every controller tuned alike: the same budget of flights, the same cost, on a path none is judged on.

The cost of a gain set is the mean over ``TUNE_SEEDS`` of

    RMS position error (m) + ``HF_WEIGHT`` × hf_tv / (ϖ_max − ϖ_min)

on the tuning flight — a 3-D ellipse (radii 0.6, 0.9, 0.2 m at 0.3, 0.15 and 0.25 Hz) for 12 s in
mfsmc's Dryden gusts, under RotorPy's motion-capture noise, the nominal vehicle, starting
``TUNE_OFFSET`` off the path's start (a step too; the errors are taken after 2 s) — so that a command
whose high-frequency part sweeps the rotors' whole range once a second costs as much as a centimetre
of RMS error. A crash costs ``CRASH_COST`` plus the part of the flight it missed. The search is the
one ``mfsmc tune`` and the league use, the same for every controller: its default gains first, then
a seeded Latin hypercube over its ranges (log scales) for half the budget, then Nelder–Mead from the
best point for the rest.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mfsmc.uas.control import Built, Spec
from mfsmc.uas.flight import Reference, fly
from mfsmc.uas.metrics import flight_metrics
from mfsmc.uas.quadrotor import Quadrotor
from mfsmc.uas.scenario import CONDITIONS, Options, gusts, vehicle_params

BUDGET = 96  # gain sets per controller and vehicle
TUNE_SEEDS = (1000, 1001)
HF_WEIGHT = 0.01  # m·s
CRASH_COST = 100.0
T_TUNE = 12.0  # s
TUNE_OFFSET = (0.5, -0.5, 0.4)  # m


def tuning_trajectory() -> Any:
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj

    return ThreeDCircularTraj(center=np.array([0.0, 0.0, 1.2]), radius=np.array([0.6, 0.9, 0.2]),
                              freq=np.array([0.3, 0.15, 0.25]))  # fmt: skip


def cost(metrics: Mapping[str, Any], speed_range: float, t_final: float) -> float:
    """The tuning cost of one flight's metrics (the module docstring)."""
    if metrics["crashed"] or metrics["rms_position_error"] is None:
        return CRASH_COST + (1.0 - metrics["flown"] / t_final)
    return float(metrics["rms_position_error"] + HF_WEIGHT * metrics["hf_tv"] / speed_range)


@dataclass
class Tuned:
    """What the tuning found for one controller on one vehicle."""

    controller: str
    vehicle: str
    gains: dict[str, float]
    cost: float
    default_cost: float
    evaluations: int
    at_edge: list[str] = field(default_factory=list)

    def row(self) -> dict[str, Any]:
        return {"controller": self.controller, "vehicle": self.vehicle, "gains": self.gains, "cost": self.cost,
                "default_cost": self.default_cost, "evaluations": self.evaluations, "at_edge": self.at_edge}  # fmt: skip


def tune(spec: Spec, vehicle: str, budget: int = BUDGET, options: Any = None, seed: int = 0) -> Tuned:
    """Tune ``spec`` on ``vehicle`` (a name of :data:`mfsmc.uas.scenario.VEHICLES`) with ``budget`` gain sets, each
    flown once per seed of ``TUNE_SEEDS`` at 100 Hz with the sensors and τ̂ of ``options``
    (:class:`mfsmc.uas.scenario.Options`): the search of :func:`mfsmc.tuning.search.search` (half a seeded Latin
    hypercube, half Nelder–Mead from its best point, the defaults tried first)."""
    from mfsmc.tuning.search import search

    if budget < 2:
        raise ValueError(f"budget must be at least 2 gain sets, got {budget}")
    options = Options() if options is None else options
    condition = CONDITIONS["gusts"]
    params = vehicle_params(vehicle)
    nominal = options.nominal(params, condition, spec.reads_rotor_model)
    rate, sensing = condition.rate, options.sensing()
    quad = Quadrotor.from_rotorpy(params)
    reference = Reference.sample(tuning_trajectory(), 1.0 / rate, T_TUNE)
    winds = [gusts("gusts", s, 1.0 / rate, reference.t.size) for s in TUNE_SEEDS]
    start_state = quad.state(x=reference.x[0] + np.array(TUNE_OFFSET), v=reference.x_dot[0])
    speed_range = float(params["rotor_speed_max"] - params["rotor_speed_min"])
    defaults = spec.defaults(nominal)
    ranges = spec.ranges(nominal)

    def evaluate(gains: Mapping[str, float]) -> float:
        built = Built.of(spec, nominal, **{**defaults, **gains})
        flights = [fly(quad, built, reference, sensing, seed=s, wind=w, state=start_state)
                   for s, w in zip(TUNE_SEEDS, winds, strict=True)]  # fmt: skip
        return float(np.mean([cost(flight_metrics(f), speed_range, T_TUNE) for f in flights]))

    default_cost = evaluate(defaults)
    if not ranges:
        return Tuned(spec.name, vehicle, defaults, default_cost, default_cost, 1)
    start = {k: defaults[k] for k in ranges}
    found = search(lambda points: [evaluate(p) for p in points], ranges, budget, seed=seed, start=start)
    gains = {**defaults, **found.gains}
    best = found.cost
    edges = [k for k, (lo, hi) in ranges.items()
             if min(np.log(gains[k] / lo), np.log(hi / gains[k])) < 0.02 * np.log(hi / lo)]  # fmt: skip
    return Tuned(spec.name, vehicle, gains, best, default_cost, budget, edges)
