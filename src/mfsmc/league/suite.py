"""The league's suite file: plants, laws with their tuning ranges, conditions (TOML, checked on load).

::

    [league]       ts, t_final (the evaluation horizon), settle
    [tuning]       evaluations (per law and plant), t_final, weight (of TV(u) in the cost), seed
    [conditions]   draws, spread (parameter variation ±spread), noise_std, noise_cutoff, noise_seeds,
                   step, sine, sine_frequency (input disturbances), tight (a fraction of u_limit)
    [[plant]]      name, builtin (an id) or function = "module:name" with order and gain,
                   params, u_limit (the actuator's ±limit in every run), reference = {…} or
                   references = [{…}, …] for many channels (Sine's amplitude, omega, phase, offset)
    [[law]]        name, law (a registered law), fixed = {key = value, …} (its table's keys),
                   tune = {key = [low, high], …} (searched on a log scale; every range > 0)

A user's suite adds to the default one: its plants and laws are appended
(one of the same name replaces it), its ``[league]``, ``[tuning]`` and
``[conditions]`` keys override. ``--quick`` shortens the horizons, the
tuning budget and the draws (:func:`quick`).
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, ValidationError

from mfsmc.scenarios.loader import ScenarioError, explain, read_toml
from mfsmc.tables import NonNegative, Positive, Table


class SuiteError(ScenarioError):
    """A suite file that cannot be run: names the file, the key and what is allowed."""


class LeagueTable(Table):
    ts: Positive = 1e-4
    t_final: Positive = 8.0
    settle: NonNegative = 1.0


class TuningTable(Table):
    evaluations: Annotated[int, Field(ge=4, le=10_000)] = 64
    t_final: Positive = 4.0
    weight: NonNegative = 1e-4
    seed: Annotated[int, Field(ge=0)] = 0


class ConditionsTable(Table):
    draws: Annotated[int, Field(ge=1, le=10_000)] = 32
    spread: Annotated[float, Field(ge=0, lt=1)] = 0.3
    noise_std: NonNegative = 1e-4
    noise_cutoff: Positive = 100.0
    noise_seeds: Annotated[int, Field(ge=1, le=1000)] = 8
    step: float = 1.0
    sine: float = 1.0
    sine_frequency: Positive = 1.0
    tight: Annotated[float, Field(gt=0, le=1)] = 0.5


class SineTable(Table):
    amplitude: float = 1.0
    omega: Positive = 1.5707963267948966
    phase: float = 0.0
    offset: float = 0.0


class PlantEntry(Table):
    name: str
    builtin: str | None = None
    function: str | None = None
    order: Annotated[int, Field(ge=1)] | None = None
    gain: Positive | None = None
    params: dict[str, float] = Field(default_factory=dict)
    u_limit: Positive
    reference: SineTable = Field(default_factory=SineTable)
    references: list[SineTable] | None = None


class LawEntry(Table):
    name: str
    law: str
    fixed: dict[str, Any] = Field(default_factory=dict)
    tune: dict[str, Annotated[list[Positive], Field(min_length=2, max_length=2)]]


class SuiteFile(Table):
    league: LeagueTable = Field(default_factory=LeagueTable)
    tuning: TuningTable = Field(default_factory=TuningTable)
    conditions: ConditionsTable = Field(default_factory=ConditionsTable)
    plant: list[PlantEntry] = Field(default_factory=list)
    law: list[LawEntry] = Field(default_factory=list)


@dataclass(frozen=True)
class Suite:
    """A checked suite: what to tune and evaluate, and the source it came from."""

    source: str
    league: LeagueTable
    tuning: TuningTable
    conditions: ConditionsTable
    plants: tuple[PlantEntry, ...]
    laws: tuple[LawEntry, ...]

    def as_data(self) -> dict[str, Any]:
        """The suite as plain data (what a worker process rebuilds it from, and what league.json records)."""
        return {"source": self.source, "league": self.league.model_dump(), "tuning": self.tuning.model_dump(),
                "conditions": self.conditions.model_dump(), "plant": [p.model_dump() for p in self.plants],
                "law": [law.model_dump() for law in self.laws]}  # fmt: skip


DEFAULT = "default.toml"


def default_data() -> dict[str, Any]:
    """The shipped default suite, parsed."""
    import tomllib

    return tomllib.loads(resources.files("mfsmc.league").joinpath(DEFAULT).read_text("utf-8"))


def load_suite(path: str | os.PathLike[str] | None = None, quick_run: bool = False) -> Suite:
    """The default suite, with a user's suite file merged in when given (see the module docstring)."""
    data = default_data()
    source = "the default suite"
    if path is not None:
        user = read_toml(Path(path), SuiteError)
        source = str(path)
        try:
            SuiteFile.model_validate(user)
        except ValidationError as err:
            raise SuiteError(source, *explain(err, user)) from None
        data = merge(data, user)
    suite = parse_suite(data, source)
    return quick(suite) if quick_run else suite


def merge(base: dict[str, Any], user: dict[str, Any]) -> dict[str, Any]:
    """The default suite with a user's: tables' keys override, plants and laws are added or replace by name."""
    out = copy.deepcopy(base)
    for table in ("league", "tuning", "conditions"):
        out.setdefault(table, {}).update(user.get(table, {}))
    for kind in ("plant", "law"):
        entries = {e["name"]: e for e in out.get(kind, [])}
        for entry in user.get(kind, []):
            entries[entry.get("name")] = entry
        out[kind] = list(entries.values())
    return out


def parse_suite(data: dict[str, Any], source: str) -> Suite:
    """Check a suite given as data and build it; every plant × law pair is built once, so a bad key fails now."""
    try:
        spec = SuiteFile.model_validate(data)
    except ValidationError as err:
        raise SuiteError(source, *explain(err, data)) from None
    suite = Suite(source, spec.league, spec.tuning, spec.conditions, tuple(spec.plant), tuple(spec.law))
    if not suite.plants or not suite.laws:
        raise SuiteError(source, "plant" if not suite.plants else "law", "the suite needs at least one plant and one law")
    for kind, entries in (("plant", suite.plants), ("law", suite.laws)):
        names = [e.name for e in entries]
        if len(set(names)) != len(names):
            raise SuiteError(source, kind, f"names must be distinct, got {names}")
    if suite.league.settle >= min(suite.league.t_final, suite.tuning.t_final):
        raise SuiteError(source, "league.settle", "must be shorter than the tuning and evaluation horizons")
    from mfsmc.league.run import applicable, build_law, build_plant, midpoint

    for i, p in enumerate(suite.plants):
        try:
            plant = build_plant(p)
        except (ValueError, TypeError) as err:
            raise SuiteError(source, f"plant[{i}]", str(err)) from None
        for j, law in enumerate(suite.laws):
            try:
                if applicable(law, plant) is not None:
                    continue
                build_law(law, plant, p, midpoint(law, plant))
            except ScenarioError as err:
                raise SuiteError(source, f"law[{j}] ({law.name}) on plant {p.name!r}", f"{err.where}: {err.message}") from None
            except (ValueError, TypeError) as err:
                raise SuiteError(source, f"law[{j}] ({law.name}) on plant {p.name!r}", str(err)) from None
    return suite


def quick(suite: Suite) -> Suite:
    """The suite with short horizons, a smaller tuning budget and fewer draws: a check that it all runs."""
    return Suite(
        suite.source,
        suite.league.model_copy(update={"t_final": 2.0, "settle": 0.5, "ts": max(suite.league.ts, 5e-4)}),
        suite.tuning.model_copy(update={"t_final": 1.0, "evaluations": 12}),
        suite.conditions.model_copy(update={"draws": 4, "noise_seeds": 2}),
        suite.plants,
        suite.laws,
    )
