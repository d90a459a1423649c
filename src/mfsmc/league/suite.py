"""The league's suite file: plants, laws with their tuning ranges, conditions (TOML, checked on load).

::

    [league]       ts, t_final (the evaluation horizon), settle, include_default
    [tuning]       evaluations (per law family and plant), t_final, weight (of the chatter in the cost),
                   seed, edge (a share of a range's log width that counts as its edge), widen (the factor
                   an edge moves out by when a gain sits on it)
    [conditions]   draws, spread (parameter variation ±spread), gain_spread (the input gain's ±spread),
                   noise_std, noise_cutoff (Hz, the estimator's cutoff where a law tunes none),
                   noise_seeds, delay (samples of computation delay), step, sine (input disturbances as
                   a share of b·u_limit), sine_frequency, tight (a share of the nominal run's peak slow |u|,
                   its moving average over chatter_window),
                   lag (s, an actuator lag), reference_frequency, reference_amplitude (factors of the
                   plant's reference), initial_offset (a share of its amplitude), chatter_window (s)
    [budget]       plant (the plant of the budget table; "" for none), evaluations (the budgets)
    [[plant]]      name, builtin (an id) or function = "module:name" with order and gain,
                   params, u_limit (the actuator's ±limit in every run), reference = {…} or
                   references = [{…}, …] for many channels (Sine's amplitude, omega, phase, offset)
    [[law]]        name, law (a registered law), family (entries of one family share its budget and
                   one, chosen on the tuning plant, represents it; default: the name), design
                   ("poles": gains from a pole and b̄, see :mod:`mfsmc.league.design`),
                   fixed = {key = value, …} (its table's keys), tune = {key = [low, high], …}
                   (searched on a log scale; 0 < low < high; relative to the plant's scales)

A user's suite adds to the default one: its plants and laws are appended
(one of the same name replaces it), its ``[league]``, ``[tuning]``,
``[conditions]`` and ``[budget]`` keys override; with ``[league]
include_default = false`` it is the whole suite. ``--quick`` shortens the
horizons, the tuning budget and the draws (:func:`quick`).
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError

from mfsmc.scenarios.loader import ScenarioError, explain, read_toml
from mfsmc.tables import NonNegative, Positive, Table


class SuiteError(ScenarioError):
    """A suite file that cannot be run: names the file, the key and what is allowed."""


Share = Annotated[float, Field(ge=0, lt=1)]


class LeagueTable(Table):
    ts: Positive = 1e-4
    t_final: Positive = 8.0
    settle: NonNegative = 1.0
    include_default: bool = True


class TuningTable(Table):
    evaluations: Annotated[int, Field(ge=4, le=10_000)] = 64
    t_final: Positive = 4.0
    weight: NonNegative = 1e-3
    seed: Annotated[int, Field(ge=0)] = 0
    edge: Annotated[float, Field(gt=0, lt=0.5)] = 0.02
    widen: Annotated[float, Field(gt=1)] = 10.0


class ConditionsTable(Table):
    draws: Annotated[int, Field(ge=1, le=10_000)] = 32
    spread: Share = 0.3
    gain_spread: Share = 0.3
    noise_std: NonNegative = 1e-4
    noise_cutoff: Positive = 100.0
    noise_seeds: Annotated[int, Field(ge=1, le=1000)] = 8
    delay: Annotated[int, Field(ge=0, le=100)] = 1
    step: float = 0.1
    sine: float = 0.1
    sine_frequency: Positive = 1.0
    tight: Annotated[float, Field(gt=0, le=1)] = 0.8
    lag: Positive = 2e-3
    reference_frequency: Positive = 2.0
    reference_amplitude: Positive = 0.5
    initial_offset: float = 0.1
    chatter_window: Positive = 0.05


class BudgetTable(Table):
    plant: str = ""
    evaluations: list[Annotated[int, Field(ge=4, le=100_000)]] = Field(default_factory=lambda: [64, 256, 1024])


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
    family: str | None = None
    design: Literal["poles"] | None = None
    fixed: dict[str, Any] = Field(default_factory=dict)
    tune: dict[str, Annotated[list[Positive], Field(min_length=2, max_length=2)]]

    @property
    def family_name(self) -> str:
        return self.family or self.name


class SuiteFile(Table):
    league: LeagueTable = Field(default_factory=LeagueTable)
    tuning: TuningTable = Field(default_factory=TuningTable)
    conditions: ConditionsTable = Field(default_factory=ConditionsTable)
    budget: BudgetTable = Field(default_factory=BudgetTable)
    plant: list[PlantEntry] = Field(default_factory=list)
    law: list[LawEntry] = Field(default_factory=list)


@dataclass(frozen=True)
class Suite:
    """A checked suite: what to tune and evaluate, and the source it came from."""

    source: str
    league: LeagueTable
    tuning: TuningTable
    conditions: ConditionsTable
    budget: BudgetTable
    plants: tuple[PlantEntry, ...]
    laws: tuple[LawEntry, ...]

    def as_data(self) -> dict[str, Any]:
        """The suite as plain data (what a worker process rebuilds it from, and what league.json records)."""
        return {"source": self.source, "league": self.league.model_dump(), "tuning": self.tuning.model_dump(),
                "conditions": self.conditions.model_dump(), "budget": self.budget.model_dump(),
                "plant": [p.model_dump() for p in self.plants],
                "law": [law.model_dump() for law in self.laws]}  # fmt: skip

    def family(self, law: LawEntry) -> tuple[LawEntry, ...]:
        """The entries of ``law``'s family (itself alone unless others share its family)."""
        return tuple(e for e in self.laws if e.family_name == law.family_name)

    @property
    def families(self) -> list[str]:
        """The law families, in the order their first entry comes."""
        return list(dict.fromkeys(e.family_name for e in self.laws))


DEFAULT = "default.toml"


def default_data() -> dict[str, Any]:
    """The shipped default suite, parsed."""
    import tomllib

    return tomllib.loads(resources.files("mfsmc.league").joinpath(DEFAULT).read_text("utf-8"))


def read_suite(path: str | os.PathLike[str] | None = None, quick_run: bool = False) -> Suite:
    """The default suite, with a user's suite file merged in when given (see the module docstring); its keys and
    ranges checked (:func:`mfsmc.league.load_suite` also builds every plant × law pair)."""
    data = default_data()
    source = "the default suite"
    if path is not None:
        user = read_toml(Path(path), SuiteError)
        source = str(path)
        try:
            SuiteFile.model_validate(user)
        except ValidationError as err:
            raise SuiteError(source, *explain(err, user)) from None
        data = user if user.get("league", {}).get("include_default", True) is False else merge(data, user)
    suite = parse_suite(data, source)
    return quick(suite) if quick_run else suite


def merge(base: dict[str, Any], user: dict[str, Any]) -> dict[str, Any]:
    """The default suite with a user's: tables' keys override, plants and laws are added or replace by name."""
    out = copy.deepcopy(base)
    for table in ("league", "tuning", "conditions", "budget"):
        out.setdefault(table, {}).update(user.get(table, {}))
    for kind in ("plant", "law"):
        entries = {e["name"]: e for e in out.get(kind, [])}
        for entry in user.get(kind, []):
            entries[entry.get("name")] = entry
        out[kind] = list(entries.values())
    return out


def parse_suite(data: dict[str, Any], source: str) -> Suite:
    """Check a suite given as data (its keys, names and ranges) and make it."""
    try:
        spec = SuiteFile.model_validate(data)
    except ValidationError as err:
        raise SuiteError(source, *explain(err, data)) from None
    suite = Suite(source, spec.league, spec.tuning, spec.conditions, spec.budget, tuple(spec.plant), tuple(spec.law))
    if not suite.plants or not suite.laws:
        alone = " (include_default = false: the file's plants and laws are the whole suite)" if not spec.league.include_default else ""
        raise SuiteError(source, "plant" if not suite.plants else "law", "the suite needs at least one plant and one law" + alone)
    for kind, entries in (("plant", suite.plants), ("law", suite.laws)):
        names = [e.name for e in entries]
        if len(set(names)) != len(names):
            raise SuiteError(source, kind, f"names must be distinct, got {names}")
    if suite.league.settle >= min(suite.league.t_final, suite.tuning.t_final):
        raise SuiteError(source, "league.settle", "must be shorter than the tuning and evaluation horizons")
    if suite.budget.plant and suite.budget.plant not in names_of(suite.plants):
        raise SuiteError(source, "budget.plant", f"must name one of the plants {names_of(suite.plants)} (or be \"\" for none)")
    for j, law in enumerate(suite.laws):
        check_ranges(source, j, law)
    return suite


def names_of(entries: tuple[PlantEntry, ...]) -> list[str]:
    return [e.name for e in entries]


MAX_BRACKET = 1e4  # the widest b̄ bracket a suite may give (high/low)


def check_ranges(source: str, j: int, law: LawEntry) -> None:
    """Every range has 0 < low < high, finite; a b̄ bracket reaches above b/2 (time-delay estimation needs
    b/b̄ < 2) and spans at most :data:`MAX_BRACKET`; a design by poles names its pole and b̄ and no gain of its
    own."""
    from mfsmc.league.design import GAIN, POLE_LAWS

    where = f"law[{j}] ({law.name})"
    for key, (lo, hi) in law.tune.items():
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
            raise SuiteError(source, f"{where}.tune.{key}", f"needs 0 < low < high, both finite, got [{lo}, {hi}]")
        if key in GAIN and hi <= 0.5:
            raise SuiteError(source, f"{where}.tune.{key}", "a b̄ bracket (a factor of the nominal b) must reach above "
                             f"0.5: time-delay estimation needs b̄ > b/2, and [{lo}, {hi}] holds no such b̄")  # fmt: skip
        if key in GAIN and hi / lo > MAX_BRACKET:
            raise SuiteError(source, f"{where}.tune.{key}", f"a b̄ bracket wider than a factor {MAX_BRACKET:g} excludes "
                             f"nothing a designer would know of b; got [{lo}, {hi}]")  # fmt: skip
    if law.design == "poles":
        if law.law not in POLE_LAWS:
            raise SuiteError(source, f"{where}.design", f"'poles' is defined for the laws {list(POLE_LAWS)}, not {law.law!r}")
        own = sorted(set(law.tune) & {"kp", "ki", "kd", "lam"})
        if "pole" not in law.tune or own:
            raise SuiteError(source, f"{where}.tune", f"a design by poles searches 'pole' (and 'input_gain', 'cutoff'),"
                             f" not its gains; got {sorted(law.tune)}")  # fmt: skip


def quick(suite: Suite) -> Suite:
    """The suite with short horizons, a smaller tuning budget and fewer draws: a check that it all runs."""
    return Suite(
        suite.source,
        suite.league.model_copy(update={"t_final": 2.0, "settle": 0.5, "ts": max(suite.league.ts, 1e-3)}),
        suite.tuning.model_copy(update={"t_final": 1.0, "evaluations": 12}),
        suite.conditions.model_copy(update={"draws": 4, "noise_seeds": 2}),
        suite.budget.model_copy(update={"evaluations": [12, 24][: len(suite.budget.evaluations)]}),
        suite.plants,
        suite.laws,
    )
