"""The league: each law tuned on each nominal plant with the same budget, then evaluated on what it was not tuned on.

**Tuning** (the same for every law): the gains a law's entry names are
searched on a log scale within their ranges. Half the budget of evaluations
is a seeded Latin hypercube (``scipy.stats.qmc``), run as one batch; the
other half is Nelder–Mead (``scipy.optimize``) from the best point. The cost
is the IAE of the position error plus ``weight`` times the total variation of
u (summed over channels), under the plant's actuator limits; a run that
diverges costs 10⁶ (plus the part of the horizon it missed).

**Evaluation**, with the tuned gains: the nominal plant; ``draws`` seeded
plants with every parameter uniform within ±``spread``; noise on the
measured derivatives with the highest one estimated by a filtered difference
(``noise_seeds`` seeds); a step and a sine input disturbance; actuator limits
cut to ``tight`` of the plant's. Every condition but the noise runs in the
batched loop.

**Compiled or not**: a pair's runs need three compiled loops (the batched
one, and the recording one with and without a sensor), some 9 s of compile
on a 2-core machine. A suite whose pair of runs would take less than that in
pure Python (``--quick``'s: 64,000 samples a pair, about 1.3 s) runs them in
pure Python instead; the numbers agree with the compiled ones to rounding.

**Ranking**: in each plant and condition the laws are ordered by the fraction
of runs that failed — diverged, or did not track (max |x̃| after ``settle``
above 10 % of the reference's range) — then by the median of max |x̃| over
the runs that did not fail (the position error, the worst channel); the
overall ranking is by the mean of those places over every plant and
condition a law ran in.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
from pydantic import ValidationError

from mfsmc.actuators.actuator import Actuator
from mfsmc.controllers import LAWS, ComputedTorque
from mfsmc.controllers.channels import PerChannel
from mfsmc.controllers.tde import TDEStabilityWarning
from mfsmc.disturbances.disturbance import SineDisturbance, StepDisturbance
from mfsmc.league.suite import LawEntry, PlantEntry, Suite
from mfsmc.plants.builtin import builtin_plant
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.plants.plant import Plant
from mfsmc.references.reference import Sine
from mfsmc.scenarios.loader import ScenarioError, explain, import_function
from mfsmc.sensors.sensor import Sensor
from mfsmc.simulation.batch import simulate_batch
from mfsmc.simulation.simulate import sample_count, simulate
from mfsmc.tuning.search import REFUSED_COST, per_channel, score, search

CONDITIONS = ("nominal", "variation", "noise", "step", "sine", "tight")
# What a sample costs in pure Python and what compiling a pair's three loops costs, as `mfsmc bench`
# measures them on a 2-core machine (15-20 µs a sample; 2-3 s a loop).
PYTHON_S_PER_SAMPLE = 20e-6
COMPILE_S_PER_PAIR = 9.0


def samples_per_pair(suite: Suite) -> int:
    """The samples one plant × law pair runs: its tuning budget, then every condition's runs."""
    lg, t, c = suite.league, suite.tuning, suite.conditions
    runs = 1 + c.draws + c.noise_seeds + 3  # nominal, variation, noise, step, sine, tight
    return t.evaluations * sample_count(t.t_final, lg.ts) + runs * sample_count(lg.t_final, lg.ts)


def compiles(suite: Suite) -> bool:
    """Whether the suite's runs are long enough that compiling their loops costs less than running them in Python.

    Decided from the suite alone, never from what happens to be cached, so a
    league gives the same numbers on a fresh install and after.

    Examples
    --------
    >>> from mfsmc.league.suite import load_suite
    >>> compiles(load_suite()), compiles(load_suite(quick_run=True))
    (True, False)
    """
    return samples_per_pair(suite) * PYTHON_S_PER_SAMPLE > COMPILE_S_PER_PAIR


def build_plant(entry: PlantEntry) -> Any:
    """The nominal plant of a suite entry."""
    if (entry.builtin is None) == (entry.function is None):
        raise ValueError("give exactly one of builtin (an id) or function ('module:name')")
    if entry.builtin is not None:
        return builtin_plant(entry.builtin, **entry.params)
    if entry.order is None:
        raise ValueError("order is required with function")
    drift = import_function(entry.function or "", "suite", f"plant {entry.name!r}.function")
    return Plant(entry.order, drift, gain=entry.gain or 1.0, name=entry.name, params=entry.params or None)


def references(entry: PlantEntry, plant: Any) -> Any:
    """The plant's reference, or one per channel."""
    if isinstance(plant, MultiChannelPlant):
        tables = entry.references or [entry.reference] * plant.channels
        if len(tables) != plant.channels:
            raise ValueError(f"references must hold one table per channel ({plant.channels}), got {len(tables)}")
        return [Sine(t.amplitude, t.omega, t.phase, t.offset) for t in tables]
    t = entry.reference
    return Sine(t.amplitude, t.omega, t.phase, t.offset)


def applicable(law: LawEntry, plant: Any) -> str | None:
    """Why a law cannot run on a plant (None when it can)."""
    kind = LAWS.find(law.law)
    if kind is None:
        raise ValueError(f"unknown law {law.law!r}; the registered laws are {sorted(LAWS)}")
    orders = plant.order if isinstance(plant, MultiChannelPlant) else (plant.order,)
    if law.law == "ipid" and any(n not in (1, 2) for n in orders):
        return "its ultra-local model is of order 1 or 2"
    if law.law == "computed_torque" and isinstance(plant, MultiChannelPlant):
        return "its model is of one channel"
    return None


def tuned_names(law: LawEntry, plant: Any) -> list[str]:
    """The gains searched for this law on this plant (an order-1 plant has no derivative gain kd)."""
    return [k for k in law.tune if not (k == "kd" and plant.order == 1)]


def midpoint(law: LawEntry, plant: Any) -> dict[str, float]:
    """The geometric middle of each range."""
    return {k: math.sqrt(law.tune[k][0] * law.tune[k][1]) for k in tuned_names(law, plant)}


def build_law(law: LawEntry, plant: Any, entry: PlantEntry, gains: dict[str, float]) -> Any:
    """The law of a suite entry with these gains, its output limited to the plant's actuator limits."""
    limits = [-entry.u_limit, entry.u_limit]
    if law.law == "computed_torque":  # the model-based ideal: the nominal plant's own model
        return ComputedTorque(plant.order, *nominal_model(plant), lam=gains["lam"], u_limits=(limits[0], limits[1]))
    kind = LAWS.find(law.law)
    assert kind is not None
    table = {"law": kind.name, **law.fixed, **gains}
    for key in ("u_limits", "output_limits"):  # a law's actuator limits, as its table names them
        if key in kind.table.model_fields:
            table[key] = limits
    try:
        checked = kind.table.model_validate(table)
    except ValidationError as err:  # named as a scenario file names it
        where, message = explain(err, table)
        raise ScenarioError("suite", f"controller.{where}", message) from None

    def no_imports(spec: str, key: str) -> Any:
        raise ValueError(f"{key}: a league law cannot import functions")

    if isinstance(plant, MultiChannelPlant) and not kind.channels:  # the same gains on every channel
        return PerChannel([kind.build(checked, n, no_imports) for n in plant.order])
    return kind.build(checked, plant.order, no_imports)


def nominal_model(plant: Plant) -> tuple[Any, Any]:
    """f̂(t, x) and ĝ(t, x) of the nominal plant, for the model-based law."""
    drift, p, gain = plant.drift, plant.param_array, float(plant.gain)
    if plant.takes_params:

        def fhat(t, x):  # type: ignore[no-untyped-def]
            return drift(t, x, p)

    else:

        def fhat(t, x):  # type: ignore[no-untyped-def]
            return drift(t, x)

    def ghat(t, x):  # type: ignore[no-untyped-def]
        return gain

    return fhat, ghat


def _worst(per_order: Any, j: int) -> float | None:
    """Entry j of the worst channel."""
    values = per_channel(per_order, j)
    return None if values is None else max(values)


def tune(suite: Suite, law: LawEntry, entry: PlantEntry) -> dict[str, Any]:
    """The law's gains on the nominal plant, by the suite's budget and cost; returns them, their cost and the trail."""
    plant = build_plant(entry)
    names = tuned_names(law, plant)
    t = suite.tuning
    refs = references(entry, plant)
    limits = Actuator(limits=(-entry.u_limit, entry.u_limit))
    settle = min(suite.league.settle, t.t_final / 2)
    compiled = compiles(suite)

    def costs(points: list[dict[str, float]]) -> list[float]:
        laws = []
        for gains in points:
            try:
                laws.append(build_law(law, plant, entry, gains))
            except (ValueError, TypeError):
                laws.append(None)  # a point the law refuses (K < eta, say): the worst cost
        ok = [i for i, c in enumerate(laws) if c is not None]
        out = [REFUSED_COST] * len(points)
        if ok:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", TDEStabilityWarning)  # a search crosses the limit on purpose
                metrics = simulate_batch([plant] * len(ok), [laws[i] for i in ok], refs, t.t_final, suite.league.ts,
                                         settle=settle, actuators=[limits] * len(ok), threads=1, compiled=compiled)  # fmt: skip
            for i, m in zip(ok, metrics, strict=True):
                out[i] = score(m, t.t_final, t.weight)
        return out

    found = search(costs, {k: (law.tune[k][0], law.tune[k][1]) for k in names}, t.evaluations, t.seed)
    return {"gains": found.gains, "cost": found.cost, "evaluations": found.evaluations}


def evaluate(suite: Suite, law: LawEntry, entry: PlantEntry, gains: dict[str, float]) -> dict[str, Any]:
    """Each condition's runs of the tuned law: the summary per condition, and the nominal run's signals."""
    plant = build_plant(entry)
    refs = references(entry, plant)
    ctrl = build_law(law, plant, entry, gains)
    lg, c = suite.league, suite.conditions
    limits = Actuator(limits=(-entry.u_limit, entry.u_limit))
    tight = Actuator(limits=(-c.tight * entry.u_limit, c.tight * entry.u_limit))
    many = isinstance(plant, MultiChannelPlant)
    m = plant.channels if many else 1
    compiled = compiles(suite)

    def dist(d: Any) -> Any:
        return [d] * m if many else d

    def batch(plants: list[Any], actuator: Actuator = limits, disturbance: Any = None) -> list[dict[str, Any]]:
        return simulate_batch(plants, [ctrl] * len(plants), refs, lg.t_final, lg.ts, settle=lg.settle,
                              disturbance=disturbance, actuators=[actuator] * len(plants), threads=1,
                              compiled=compiled)  # fmt: skip

    rng = np.random.default_rng(suite.tuning.seed)
    varied = []
    for _ in range(c.draws):
        params = {k: v * (1.0 + c.spread * rng.uniform(-1.0, 1.0)) for k, v in plant.params.items()}
        varied.append(plant.with_params(**params))
    runs: dict[str, list[dict[str, Any]]] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TDEStabilityWarning)
        nominal = simulate(plant, ctrl, refs, lg.t_final, lg.ts, settle=lg.settle, actuator=limits, compiled=compiled)
        runs["nominal"] = [nominal.metrics]
        runs["variation"] = batch(varied)
        order = plant.order
        noisy = []
        for seed in range(c.noise_seeds):
            sensors = [_noisy(n, c.noise_std, seed * 1000 + i, c.noise_cutoff) for i, n in
                       enumerate(order if many else [order])]  # fmt: skip
            noisy.append(simulate(plant, ctrl, refs, lg.t_final, lg.ts, settle=lg.settle, actuator=limits,
                                  sensor=sensors if many else sensors[0], compiled=compiled).metrics)  # fmt: skip
        runs["noise"] = noisy
        runs["step"] = batch([plant], disturbance=dist(StepDisturbance(c.step, lg.t_final / 2)))
        runs["sine"] = batch([plant], disturbance=dist(SineDisturbance(c.sine, c.sine_frequency)))
        runs["tight"] = batch([plant], actuator=tight)
    window = slice(max(0, len(nominal.t) - int(round(0.5 / lg.ts))), None)  # the last half second
    u = nominal.u[window]
    return {
        "conditions": {name: summarise(r) for name, r in runs.items()},
        "spread": [None if r["failed"] else _worst(r["max_abs_error"], 0) for r in runs["variation"]],
        "signal": {"t": nominal.t[window].tolist(), "u": (u if u.ndim == 1 else u[:, 0]).tolist()},
    }


def _noisy(n: int, std: float, seed: int, cutoff: float) -> Sensor:
    """Noise on x … x^(n-1), the highest derivative estimated by a filtered backward difference."""
    return Sensor(noise_std=[std] * n + [0.0], seed=seed, measured_up_to=n - 1, estimator="filtered", cutoff=cutoff)


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The shares of runs that diverged and that failed (diverged or did not track); median and p95 of
    max |x̃|, medians of the RMS error, TV(u) and u_max over the runs that did not fail."""
    ok = [r for r in runs if not r["failed"]]

    def stat(values: list[float | None], q: float) -> float | None:
        v = [x for x in values if x is not None and math.isfinite(x)]
        return float(np.percentile(v, q)) if v else None

    def total(x: Any) -> float:
        return float(sum(x)) if isinstance(x, list) else float(x)

    err = [_worst(r["max_abs_error"], 0) for r in ok]
    return {
        "runs": len(runs),
        "diverged": sum(1 for r in runs if r["diverged"]) / len(runs),
        "failed": (len(runs) - len(ok)) / len(runs),
        "max_error_median": stat(err, 50),
        "max_error_p95": stat(err, 95),
        "rms_median": stat([_worst(r["rms_error"], 0) for r in ok], 50),
        "tv_median": stat([total(r["u_total_variation"]) for r in ok], 50),
        "u_max_median": stat([max(r["u_max"]) if isinstance(r["u_max"], list) else r["u_max"] for r in ok], 50),
    }


def run_pair(suite_data: dict[str, Any], plant_name: str, law_name: str) -> dict[str, Any]:
    """Tune and evaluate one law on one plant (a worker's task: the suite comes as plain data)."""
    from mfsmc.league.suite import parse_suite

    suite = parse_suite({k: v for k, v in suite_data.items() if k != "source"}, suite_data["source"])
    entry = next(p for p in suite.plants if p.name == plant_name)
    law = next(a for a in suite.laws if a.name == law_name)
    plant = build_plant(entry)
    why = applicable(law, plant)
    if why is not None:
        return {"plant": plant_name, "law": law_name, "skipped": why}
    tuned = tune(suite, law, entry)
    return {"plant": plant_name, "law": law_name, "tuned": tuned, **evaluate(suite, law, entry, tuned["gains"])}


def rank(results: list[dict[str, Any]], plants: list[str], laws: list[str]) -> dict[str, Any]:
    """Places per plant and condition, and the overall ranking by mean place (see the module docstring)."""
    places: dict[str, list[int]] = {law: [] for law in laws}
    tables: dict[str, dict[str, list[str]]] = {}
    by = {(r["plant"], r["law"]): r for r in results if "skipped" not in r}
    for plant in plants:
        tables[plant] = {}
        for cond in CONDITIONS:
            entries = [(law, by[(plant, law)]["conditions"][cond]) for law in laws if (plant, law) in by]
            entries.sort(key=lambda e: (e[1]["failed"], math.inf if e[1]["max_error_median"] is None
                                        else e[1]["max_error_median"]))  # fmt: skip
            tables[plant][cond] = [law for law, _ in entries]
            for place, (law, _) in enumerate(entries, start=1):
                places[law].append(place)
    overall = sorted((law for law in laws if places[law]), key=lambda law: float(np.mean(places[law])))
    return {"places": tables, "overall": [{"law": law, "mean_place": float(np.mean(places[law])),
                                          "ran_in": len(places[law])} for law in overall]}  # fmt: skip
