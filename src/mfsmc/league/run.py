"""The league: each law tuned on each nominal plant with the same budget, then run on what it was not tuned on.

**Sensing** is realistic in every run but the labelled ``ideal`` one: x …
x^(n−1) measured with Gaussian noise (``noise_std``), x^(n) estimated by a
filtered backward difference (its cutoff tuned like a gain where a law reads
x^(n)), and a computation delay of ``delay`` samples; every law, PID
included, gets this sensor.

**Tuning** (the same for every law family): the relative design values an
entry names (:mod:`mfsmc.league.design`) are searched on a log scale within
their ranges by :func:`mfsmc.tuning.search.search` — a seeded Latin
hypercube, then Nelder–Mead — on the nominal plant under realistic sensing.
The entries of one family (the model-free law's switching functions) share
the family's budget equally, and the one of lowest tuned cost represents the
family. Three quarters of the budget go to a first search; a value it leaves
on an edge of its range (within ``edge`` of the log width) moves that edge
out by ``widen`` and the last quarter searches again from the best point
(otherwise it goes on within the same ranges): ``tuned.at_edge`` names what
is still on an edge after that. The cost of a run (:func:`mfsmc.league.scores.record`)
is the mean |x̃| after ``settle`` as a share of the reference's range plus
``weight`` times the high-frequency chatter of u as a share of u_limit; a run
that diverges costs 10⁶ (plus the part of the horizon it missed).

**Evaluation**, with the tuned values (see :data:`CONDITIONS`): ``ideal``
(exact sensing, no delay), ``nominal`` (``noise_seeds`` noise seeds other
than the tuning one), ``variation`` (``draws`` seeded plants, every parameter
within ±``spread`` and the input gain within a further ±``gain_spread``),
``step`` and ``sine`` input disturbances (a share of b·u_limit), ``tight``
(limits at ``tight`` of the nominal run's peak slow |u| after settling, so they
bind), ``lag`` (a first-order actuator lag no law knows of) and ``reference``
(the reference at ``reference_frequency`` × its frequency and
``reference_amplitude`` × its amplitude, from an initial offset).

**Compiled or not**: a suite whose pair of runs would take less than the
loops' compile time in pure Python (``--quick``'s) runs them in pure Python;
the numbers agree with the compiled ones to rounding.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError

from mfsmc.actuators.actuator import Actuator
from mfsmc.controllers import LAWS, ComputedTorque
from mfsmc.controllers.channels import PerChannel
from mfsmc.controllers.tde import TDEStabilityWarning
from mfsmc.disturbances.disturbance import SineDisturbance, StepDisturbance
from mfsmc.league import design
from mfsmc.league.scores import record, summarise
from mfsmc.league.suite import LawEntry, PlantEntry, Suite, SuiteError, parse_suite, read_suite
from mfsmc.plants.builtin import builtin_plant
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.plants.plant import Plant
from mfsmc.references.reference import Sine
from mfsmc.scenarios.loader import ScenarioError, explain, import_function
from mfsmc.sensors.sensor import Sensor
from mfsmc.simulation.grid import sample_count
from mfsmc.simulation.simulate import simulate
from mfsmc.tuning.search import REFUSED_COST, search

CONDITIONS = ("ideal", "nominal", "variation", "step", "sine", "tight", "lag", "reference")
# What a sample costs in pure Python (with a sensor) and what compiling a pair's loops costs, as
# `mfsmc bench` measures them on a 2-core machine.
PYTHON_S_PER_SAMPLE = 25e-6
COMPILE_S_PER_PAIR = 12.0
ROUNDS = (0.6, 0.2, 0.2)  # the budget's shares: a first search, then two that widen the edges a value sits on


def runs_per_pair(suite: Suite) -> int:
    """The evaluation runs of one pair: ideal, the nominal seeds, the draws and five more."""
    return 1 + suite.conditions.noise_seeds + suite.conditions.draws + 5


def load_suite(path: str | os.PathLike[str] | None = None, quick_run: bool = False) -> Suite:
    """The default suite, with a user's suite file merged in when given (:mod:`mfsmc.league.suite`), checked: its
    keys and ranges, and every plant × law pair built once, so that a bad key fails now, not in a worker.

    Examples
    --------
    >>> suite = load_suite(quick_run=True)
    >>> suite.families
    ['model-free', 'tdc', 'ipid', 'pid', 'pid-ff', 'computed-torque']
    """
    return check_pairs(read_suite(path, quick_run))


def check_pairs(suite: Suite) -> Suite:
    """Build every plant × law pair of the suite once (a :class:`SuiteError` naming the first that fails)."""
    for i, p in enumerate(suite.plants):
        try:
            s = setup(p, suite.league.ts)
        except (ValueError, TypeError) as err:
            raise SuiteError(suite.source, f"plant[{i}]", str(err)) from None
        for j, law in enumerate(suite.laws):
            where = f"law[{j}] ({law.name}) on plant {p.name!r}"
            try:
                if applicable(law, s.plant) is None:
                    build_law(law, s.plant, p, midpoint(law, s.plant), s.scales)
            except ScenarioError as err:
                raise SuiteError(suite.source, where, f"{err.where}: {err.message}") from None
            except (ValueError, TypeError) as err:
                raise SuiteError(suite.source, where, str(err)) from None
    return suite


def samples_per_pair(suite: Suite) -> int:
    """The samples one plant × law pair runs: its tuning budget, then every condition's runs."""
    lg, t = suite.league, suite.tuning
    return t.evaluations * sample_count(t.t_final, lg.ts) + runs_per_pair(suite) * sample_count(lg.t_final, lg.ts)


def compiles(suite: Suite) -> bool:
    """Whether the suite's runs are long enough that compiling their loops costs less than running them in Python.

    Decided from the suite alone, never from what happens to be cached, so a
    league gives the same numbers on a fresh install and after.

    Examples
    --------
    >>> from mfsmc.league.suite import read_suite
    >>> compiles(read_suite()), compiles(read_suite(quick_run=True))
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


def references(entry: PlantEntry, plant: Any, amplitude: float = 1.0, frequency: float = 1.0) -> Any:
    """The plant's reference (one per channel for many), its amplitude and frequency scaled by these factors."""
    if isinstance(plant, MultiChannelPlant):
        tables = entry.references or [entry.reference] * plant.channels
        if len(tables) != plant.channels:
            raise ValueError(f"references must hold one table per channel ({plant.channels}), got {len(tables)}")
        return [Sine(t.amplitude * amplitude, t.omega * frequency, t.phase, t.offset) for t in tables]
    t = entry.reference
    return Sine(t.amplitude * amplitude, t.omega * frequency, t.phase, t.offset)


def orders(plant: Any) -> tuple[int, ...]:
    return plant.order if isinstance(plant, MultiChannelPlant) else (plant.order,)


def applicable(law: LawEntry, plant: Any) -> str | None:
    """Why a law cannot run on a plant (None when it can)."""
    if LAWS.find(law.law) is None:
        raise ValueError(f"unknown law {law.law!r}; the registered laws are {sorted(LAWS)}")
    if law.law == "ipid" and any(n not in (1, 2) for n in orders(plant)):
        return "its ultra-local model is of order 1 or 2"
    if law.design == "poles" and law.law == "pid" and any(n not in (1, 2) for n in orders(plant)):
        return "a PID cannot place the poles of a third-order chain (it has no ẍ term)"
    return None


def tuned_names(law: LawEntry, plant: Any) -> list[str]:
    """The values searched for this law on this plant: on a first-order plant neither a derivative gain kd nor a
    sliding surface's λ (s = x̃ there) is searched."""
    first = all(n == 1 for n in orders(plant))
    return [k for k in law.tune if not (first and k in ("kd", "lam"))]


def midpoint(law: LawEntry, plant: Any) -> dict[str, float]:
    """The geometric middle of each range (of every range: what a value not searched is held at)."""
    return {k: math.sqrt(law.tune[k][0] * law.tune[k][1]) for k in law.tune}


@dataclass(frozen=True)
class Setup:
    """One plant entry, built: the nominal plant, its references and each channel's units."""

    entry: PlantEntry
    plant: Any
    refs: Any
    scales: list[design.Scale]

    @property
    def many(self) -> bool:
        return isinstance(self.plant, MultiChannelPlant)


def setup(entry: PlantEntry, ts: float) -> Setup:
    plant = build_plant(entry)
    refs = references(entry, plant)
    return Setup(entry, plant, refs, design.scales(plant, refs if isinstance(plant, MultiChannelPlant) else [refs],
                                                   ts, entry.u_limit))  # fmt: skip


def build_law(law: LawEntry, plant: Any, entry: PlantEntry, values: dict[str, float],
              scales: list[design.Scale]) -> tuple[Any, list[float | None]]:  # fmt: skip
    """The law of a suite entry with these relative values in these channels' units (:func:`setup`), limited to
    the plant's actuator limits, and each channel's sensor cutoff (None: the suite's ``noise_cutoff``)."""
    limits = [-entry.u_limit, entry.u_limit]
    tables, cutoffs = [], []
    for n, scale in zip(orders(plant), scales, strict=True):
        table, cutoff = design.law_table(law.law, law.design, law.fixed, values, n, scale)
        tables.append(table)
        cutoffs.append(cutoff)
    if law.law == "computed_torque":  # the model-based ideal: the nominal plant's own model
        t = tables[0]
        lam = [tb["lam"] for tb in tables] if isinstance(plant, MultiChannelPlant) else t["lam"]
        return ComputedTorque(plant.order, *nominal_model(plant), lam=lam, u_limits=(limits[0], limits[1]),
                              integral=bool(t.get("integral", False))), cutoffs  # fmt: skip
    kind = LAWS.find(law.law)
    assert kind is not None
    checked = [_checked(kind, {"law": kind.name, **table}, limits) for table in tables]
    if not isinstance(plant, MultiChannelPlant):
        return kind.build(checked[0], plant.order, _no_imports), cutoffs
    if kind.channels:  # one table with a list per channel: the many-channel law, B̄ diagonal
        merged = {k: [getattr(c, k) for c in checked] for k in tables[0] if k != "law"}
        joint = kind.table.model_validate({"law": kind.name, **merged, **_limit_keys(kind, limits)})
        return kind.build(joint, plant.order, _no_imports), cutoffs
    return PerChannel([kind.build(c, n, _no_imports) for c, n in zip(checked, plant.order, strict=True)]), cutoffs


def _limit_keys(kind: Any, limits: list[float]) -> dict[str, Any]:
    """A law's actuator limits, as its table names them."""
    return {key: limits for key in ("u_limits", "output_limits") if key in kind.table.model_fields}


def _checked(kind: Any, table: dict[str, Any], limits: list[float]) -> Any:
    table = {**table, **_limit_keys(kind, limits)}
    try:
        return kind.table.model_validate(table)
    except ValidationError as err:  # named as a scenario file names it
        where, message = explain(err, table)
        raise ScenarioError("suite", f"controller.{where}", message) from None


def _no_imports(spec: str, key: str) -> Any:
    raise ValueError(f"{key}: a league law cannot import functions")


def nominal_model(plant: Any) -> tuple[Any, Any]:
    """f̂(t, x) and ĝ(t, x) of the nominal plant (f̂(t, X) and Ĝ(t, X) for many channels), for the model-based law."""
    drift, p = plant.drift, plant.param_array
    if isinstance(plant, MultiChannelPlant):
        if plant.gain_function is None:
            bmat = plant.gain.copy()

            def gconst(t, x):  # type: ignore[no-untyped-def]
                return bmat

            gfn: Any = gconst
        else:
            fn = plant.gain_function
            if plant.gain_takes_params:

                def gparams(t, x):  # type: ignore[no-untyped-def]
                    return fn(t, x, p)

                gfn = gparams
            else:
                gfn = fn
    else:
        gain = float(plant.gain)

        def gfn(t, x):  # type: ignore[no-untyped-def]
            return gain

    if plant.takes_params:

        def fhat(t, x):  # type: ignore[no-untyped-def]
            return drift(t, x, p)

        return fhat, gfn
    return drift, gfn


def _sensor(setup: Setup, cutoffs: list[float | None], seed: int, std: float, default_cutoff: float) -> Any:
    """The realistic sensor: noise on x … x^(n−1), x^(n) by a filtered difference; one per channel for many."""
    sensors = [Sensor(noise_std=[std] * n + [0.0], seed=seed + 7919 * c, measured_up_to=n - 1, estimator="filtered",
                      cutoff=cutoff or default_cutoff)
               for c, (n, cutoff) in enumerate(zip(orders(setup.plant), cutoffs, strict=True))]  # fmt: skip
    return sensors if setup.many else sensors[0]


def _actuator(setup: Setup, limits: list[float], lag: float = 0.0) -> Any:
    acts = [Actuator(limits=(-lim, lim), lag=lag) for lim in limits]
    return acts if setup.many else acts[0]


@dataclass(frozen=True)
class Run:
    """What one run differs in from the nominal one (None: as nominal)."""

    seed: int | None = 0  # None: ideal sensing, no delay
    plant: Any = None
    limits: list[float] | None = None
    lag: float = 0.0
    disturbance: Any = None
    refs: Any = None
    x0: Any = None


def run(suite: Suite, setup: Setup, ctrl: Any, cutoffs: list[float | None], how: Run, t_final: float,
        compiled: bool) -> dict[str, Any]:  # fmt: skip
    """One run of the tuned law and its record (:func:`mfsmc.league.scores.record`)."""
    c, lg = suite.conditions, suite.league
    limits = how.limits or [setup.entry.u_limit] * len(setup.scales)
    sensor = None if how.seed is None else _sensor(setup, cutoffs, how.seed, c.noise_std, c.noise_cutoff)
    settle = min(lg.settle, t_final / 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TDEStabilityWarning)  # a search crosses the limit on purpose
        result = simulate(how.plant or setup.plant, ctrl, how.refs or setup.refs, t_final, lg.ts, x0=how.x0,
                          settle=settle, sensor=sensor, actuator=_actuator(setup, limits, how.lag),
                          disturbance=how.disturbance, computation_delay=0 if how.seed is None else c.delay,
                          compiled=compiled)  # fmt: skip
    return record(result, limits, suite.tuning.weight, c.chatter_window)


def tune(suite: Suite, law: LawEntry, entry: PlantEntry, evaluations: int | None = None) -> dict[str, Any]:
    """The law's relative values on the nominal plant, by its share of the family's budget (see the module
    docstring): the values, the cost, the evaluations, the final ranges, the names widened and those still on an
    edge, and the law they make."""
    s = setup(entry, suite.league.ts)
    names = tuned_names(law, s.plant)
    t = suite.tuning
    budget = max(4, (evaluations or t.evaluations) // len(suite.family(law)))
    compiled = compiles(suite)

    def costs(points: list[dict[str, float]]) -> list[float]:
        out = []
        for values in points:
            try:
                ctrl, cutoffs = build_law(law, s.plant, entry, values, s.scales)
            except (ValueError, TypeError, ScenarioError):
                out.append(REFUSED_COST)  # a point the law refuses (K < eta, say): the worst cost
                continue
            out.append(run(suite, s, ctrl, cutoffs, Run(seed=1_000_003), t.t_final, compiled)["cost"])
        return out

    held = {k: v for k, v in midpoint(law, s.plant).items() if k not in names}

    def of_searched(points: list[dict[str, float]]) -> list[float]:
        return costs([{**held, **p} for p in points])

    ranges = {k: (law.tune[k][0], law.tune[k][1]) for k in names}
    spent, best, widened = 0, None, set()
    for r, share in enumerate(ROUNDS):
        n = budget - spent if r == len(ROUNDS) - 1 else max(2, round(budget * share))
        if n <= 0:
            break
        if best is not None:  # a value on an edge moves that edge out; the search goes on from the best point
            edges = design.at_edge(best.gains, ranges, t.edge)
            ranges = design.widened(ranges, edges, t.widen)
            widened |= {k for k, _ in edges}
        found = search(of_searched, ranges, n, t.seed + r, start=None if best is None else best.gains,
                       latin=0.5 if best is None else 0.0)  # fmt: skip
        spent += found.evaluations
        best = found if best is None or found.cost < best.cost else best
    assert best is not None
    values = {**held, **best.gains}
    ctrl, _ = build_law(law, s.plant, entry, values, s.scales)
    return {"gains": values, "held": sorted(held), "cost": best.cost, "evaluations": spent,
            "ranges": {k: list(v) for k, v in ranges.items()}, "widened": sorted(widened),
            "at_edge": sorted({k for k, _ in design.at_edge(best.gains, ranges, t.edge)}), "law": repr(ctrl)}


def evaluate(suite: Suite, law: LawEntry, entry: PlantEntry, values: dict[str, float]) -> dict[str, Any]:
    """Each condition's runs of the tuned law: the summary per condition, the variation's errors, and the
    nominal run's input over its last half second."""
    s = setup(entry, suite.league.ts)
    ctrl, cutoffs = build_law(law, s.plant, entry, values, s.scales)
    lg, c = suite.league, suite.conditions
    compiled = compiles(suite)

    def go(how: Run) -> dict[str, Any]:
        return run(suite, s, ctrl, cutoffs, how, lg.t_final, compiled)

    rng = np.random.default_rng(suite.tuning.seed)
    runs: dict[str, list[dict[str, Any]]] = {"ideal": [go(Run(seed=None))]}
    runs["nominal"] = [go(Run(seed=seed)) for seed in range(1, c.noise_seeds + 1)]
    runs["variation"] = [go(Run(seed=100_000 + d, plant=varied(s.plant, c.spread, c.gain_spread, rng)))
                         for d in range(c.draws)]  # fmt: skip
    accel = [sc.acceleration for sc in s.scales]
    runs["step"] = [go(Run(seed=200_001, disturbance=_channels(s, [StepDisturbance(c.step * a, lg.t_final / 2) for a in accel])))]
    runs["sine"] = [go(Run(seed=200_002, disturbance=_channels(s, [SineDisturbance(c.sine * a, c.sine_frequency) for a in accel])))]
    peak = runs["nominal"][0]["u_peak"]
    runs["tight"] = [go(Run(seed=200_003, limits=[max(c.tight * v, 1e-12) for v in peak]))] if peak else []
    runs["lag"] = [go(Run(seed=200_004, lag=c.lag))]
    refs = references(entry, s.plant, c.reference_amplitude, c.reference_frequency)
    runs["reference"] = [go(Run(seed=200_005, refs=refs, x0=offset_start(s, refs, c.initial_offset)))]
    stats = {name: summarise(r, "p95" if name == "variation" else "median") for name, r in runs.items()}
    signal = runs["nominal"][0].pop("signal")
    for rs in runs.values():
        for r in rs:
            r.pop("signal", None)
    return {"conditions": stats, "spread": [None if r["failed"] else r["max_error"] for r in runs["variation"]],
            "signal": signal, "tight_limits": [c.tight * v for v in peak] if peak else None}  # fmt: skip


def _channels(s: Setup, values: list[Any]) -> Any:
    return values if s.many else values[0]


def varied(plant: Any, spread: float, gain_spread: float, rng: np.random.Generator) -> Any:
    """A seeded draw of the plant: every parameter within ±spread, and (one channel) the input gain within a
    further ±gain_spread; the input matrix of many channels varies through the parameters it depends on."""
    params = {k: v * (1.0 + spread * rng.uniform(-1.0, 1.0)) for k, v in plant.params.items()}
    out = plant.with_params(**params) if params else plant
    factor = 1.0 + gain_spread * rng.uniform(-1.0, 1.0)
    return out if isinstance(out, MultiChannelPlant) else out.with_gain(float(out.gain) * factor)


def offset_start(s: Setup, refs: Any, offset: float) -> np.ndarray:
    """The reference's start with each position moved by ``offset`` × its amplitude."""
    parts = []
    for r, n in zip(refs if s.many else [refs], orders(s.plant), strict=True):
        x = list(r.derivatives(0.0, n)[:n])
        x[0] += offset * r.amplitude
        parts += x
    return np.array(parts)


def run_pair(suite_data: dict[str, Any], plant_name: str, law_name: str, evaluations: int | None = None) -> dict[str, Any]:
    """Tune and evaluate one law on one plant (a worker's task: the suite comes as plain data)."""
    suite = parse_suite({k: v for k, v in suite_data.items() if k != "source"}, suite_data["source"])
    entry = next(p for p in suite.plants if p.name == plant_name)
    law = next(a for a in suite.laws if a.name == law_name)
    head = {"plant": plant_name, "law": law_name, "family": law.family_name}
    if evaluations is not None:
        head["budget"] = evaluations
    why = applicable(law, build_plant(entry))
    if why is not None:
        return {**head, "skipped": why}
    tuned = tune(suite, law, entry, evaluations)
    return {**head, "tuned": tuned, **evaluate(suite, law, entry, tuned["gains"])}

