"""Sweep files: a base scenario, the axes to vary, and how to sample them.

::

    scenario = "base.toml"            # a scenario file (relative to the sweep file) or a thesis case id
    [axes]                            # any scenario key, dotted
    "controller.lam" = [5.0, 10.0, 20.0, 40.0]
    "plant.gain" = {start = 0.1, stop = 3.0, num = 30}          # linspace; log = true for geomspace
    [sampling]                        # optional: random or Latin-hypercube points instead of a grid
    method = "latin_hypercube"        # "grid" (default), "random", "latin_hypercube"
    samples = 200
    seed = 0
    [run]                             # optional
    chunk = 16                        # cells per checkpoint
"""

from __future__ import annotations

import copy
import math
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Discriminator, Field, Tag, ValidationError

from mfsmc._resources import check_fits
from mfsmc.tables import Table
from mfsmc.scenarios.loader import EXAMPLES, THESIS_CASES, Scenario, ScenarioError, explain, parse_scenario, read_toml


CELL_BYTES = 4096  # one cell while the dataset is assembled: about 2 kB of parsed metrics and values, doubled


class SweepError(ScenarioError):
    """A sweep file that cannot be run (same one-line form as a scenario error)."""


class Range(Table):
    """An axis as a range: ``num`` points from ``start`` to ``stop`` (geometric with ``log = true``)."""

    start: float
    stop: float
    num: Annotated[int, Field(ge=1, le=100_000)] | None = None
    log: bool = False


class Sampling(Table):
    """``[sampling]``: a grid (default), or random / Latin-hypercube points in the axes' [start, stop]."""

    method: Literal["grid", "random", "latin_hypercube"] = "grid"
    samples: Annotated[int, Field(ge=1, le=10_000_000)] | None = None
    seed: Annotated[int, Field(ge=0)] = 0


class RunTable(Table):
    """``[run]``: cells per checkpoint chunk."""

    chunk: Annotated[int, Field(ge=1, le=100_000)] = 16


def _axis_kind(value: Any) -> str:
    return "range" if isinstance(value, dict | Range) else "list"


# An axis is a list of values or a {start, stop, num} table: told apart by its type, so that
# an error in a range is reported as such (not as "not a valid list").
Axis = Annotated[
    Annotated[Range, Tag("range")] | Annotated[Annotated[list[float], Field(min_length=1)], Tag("list")],
    Discriminator(_axis_kind),
]


class SweepFile(Table):
    """A whole sweep file."""

    scenario: str
    axes: dict[str, Axis]
    sampling: Sampling = Field(default_factory=Sampling)
    run: RunTable = Field(default_factory=RunTable)


@dataclass(frozen=True)
class Sweep:
    """A checked sweep: its cells as scenarios, and how they are laid out."""

    source: str
    base: dict[str, Any]
    base_name: str
    axes: dict[str, np.ndarray]  # grid: the values of each axis; sampled: each point's value
    method: str
    chunk: int
    folder: Path | None = None  # the base scenario file's folder, where its functions are looked for first

    @property
    def gridded(self) -> bool:
        return self.method == "grid"

    @property
    def shape(self) -> tuple[int, ...]:
        """The dataset's shape: one dimension per axis (grid), or the number of points."""
        if self.gridded:
            return tuple(len(v) for v in self.axes.values())
        return (len(next(iter(self.axes.values()))),)

    @property
    def cells(self) -> int:
        return math.prod(self.shape)  # Python integers: no overflow however many cells

    def values(self, index: int) -> dict[str, float]:
        """The axis values of cell ``index`` (C order over the grid)."""
        if self.gridded:
            pos = np.unravel_index(index, self.shape)
            return {k: float(v[i]) for (k, v), i in zip(self.axes.items(), pos, strict=True)}
        return {k: float(v[index]) for k, v in self.axes.items()}

    def scenario(self, index: int) -> Scenario:
        """Cell ``index`` as a scenario."""
        data = copy.deepcopy(self.base)
        for key, value in self.values(index).items():
            apply(data, key, value)
        return parse_scenario(data, f"{self.source} (cell {index})", default_id=self.base_name, folder=self.folder)


def axis_dimension(key: str) -> str:
    """An axis key as the dataset's dimension name: ``controller.lam[1]`` → ``controller__lam_1``.

    Examples
    --------
    >>> axis_dimension("controller.input_gain[0][1]")
    'controller__input_gain_0_1'
    """
    return key.replace(".", "__").replace("][", "_").replace("[", "_").replace("]", "")


_ELEMENT = re.compile(r"^([^\[\]]+)((?:\[\d+\])*)$")


def apply(data: dict[str, Any], key: str, value: float) -> None:
    """Set the dotted ``key`` (``table.key``, ``table.params.name``) of a scenario mapping.

    A key may name one element of a list, ``controller.lam[1]`` (0-based) or
    ``controller.input_gain[0][1]``: for a plant of many channels, one
    channel's value. A value given once for every channel is first spread to
    one per channel (as many as the ``[[reference]]`` tables).

    Examples
    --------
    >>> d = {"reference": [{}, {}], "controller": {"lam": 20.0}}
    >>> apply(d, "controller.lam[1]", 5.0); d["controller"]["lam"]
    [20.0, 5.0]
    """
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ValueError(f"{key}: {part} is not a table")
    match = _ELEMENT.match(parts[-1])
    if match is None:
        raise ValueError(f"{key}: an element is named name[i] or name[i][j], with 0-based indices")
    name, index = match.group(1), [int(i) for i in re.findall(r"\d+", match.group(2))]
    if not index:
        old = node.get(name)
        node[name] = int(value) if isinstance(old, int) and not isinstance(old, bool) and float(value).is_integer() else value
        return
    if name not in node:
        raise ValueError(f"{key}: the scenario has no {name!r} to take an element of")
    channels = len(data["reference"]) if isinstance(data.get("reference"), list) else None
    holder: Any = node
    slot: Any = name
    for depth, i in enumerate(index):
        current = holder[slot]
        if not isinstance(current, list):
            if depth > 0 or channels is None or isinstance(current, dict):
                raise ValueError(f"{key}: {name} is not a list there (write the list out in the scenario to sweep one "
                                 "of its elements)")  # fmt: skip
            current = [copy.deepcopy(current) for _ in range(channels)]  # one value for all channels: one each
            holder[slot] = current
        if not 0 <= i < len(current):
            raise ValueError(f"{key}: index {i} is out of range: {name} has {len(current)} values there")
        holder, slot = current, i
    holder[slot] = value


def _base(spec: SweepFile, path: Path) -> tuple[dict[str, Any], str, Path]:
    """The base scenario's data, its name, and the folder where its functions are looked for first."""
    target = path.parent / spec.scenario
    if spec.scenario in THESIS_CASES and not target.exists():
        text = resources.files("mfsmc.scenarios").joinpath("thesis", f"{spec.scenario}.toml").read_text("utf-8")
        data = tomllib.loads(text)
        data.pop("published", None)
        return data, spec.scenario, path.parent
    if spec.scenario in EXAMPLES and not target.exists():
        text = resources.files("mfsmc.scenarios").joinpath("examples", f"{spec.scenario}.toml").read_text("utf-8")
        return tomllib.loads(text), spec.scenario, path.parent
    if not target.exists():
        raise SweepError(str(path), "scenario", f"no scenario file {str(target)!r} and no thesis case or example of that id")
    return read_toml(target, SweepError), target.stem, target.parent


def _axis_values(name: str, axis: list[float] | Range, sampling: Sampling, source: str) -> np.ndarray:
    if isinstance(axis, list):
        return np.array(axis, dtype=np.float64)
    if axis.num is None:
        raise SweepError(source, f"axes.{name}.num", "missing (required for a grid)")
    if axis.log:
        if axis.start <= 0 or axis.stop <= 0:
            raise SweepError(source, f"axes.{name}", "log = true needs start > 0 and stop > 0")
        return np.geomspace(axis.start, axis.stop, axis.num)
    return np.linspace(axis.start, axis.stop, axis.num)


def _sampled(axes: Mapping[str, list[float] | Range], sampling: Sampling, source: str) -> dict[str, np.ndarray]:
    if sampling.samples is None:
        raise SweepError(source, "sampling.samples", f"missing (required with method = {sampling.method!r})")
    rng = np.random.default_rng(sampling.seed)
    n, d = sampling.samples, len(axes)
    if sampling.method == "random":
        unit = rng.random((n, d))
    else:  # Latin hypercube: one point in each of n strata per axis, strata shuffled per axis
        unit = (np.argsort(rng.random((d, n)), axis=1).T + rng.random((n, d))) / n
    out = {}
    for j, (name, axis) in enumerate(axes.items()):
        if not isinstance(axis, Range):
            raise SweepError(source, f"axes.{name}", "random and Latin-hypercube sampling need {start, stop} ranges")
        if axis.log:
            if axis.start <= 0 or axis.stop <= 0:
                raise SweepError(source, f"axes.{name}", "log = true needs start > 0 and stop > 0")
            out[name] = np.exp(np.log(axis.start) + unit[:, j] * (np.log(axis.stop) - np.log(axis.start)))
        else:
            out[name] = axis.start + unit[:, j] * (axis.stop - axis.start)
    return out


def load_sweep(path: str | os.PathLike[str]) -> Sweep:
    """Read and check a sweep file; every cell's scenario is checked too (the first and the extremes built).

    Raises
    ------
    SweepError
        One line naming the file, the key and what is allowed.
    """
    path = Path(path)
    source = str(path)
    data = read_toml(path, SweepError)
    try:
        spec = SweepFile.model_validate(data)
    except ValidationError as err:
        raise SweepError(source, *explain(err, data)) from None
    if not spec.axes:
        raise SweepError(source, "axes", "give at least one axis")
    base, base_name, folder = _base(spec, path)
    if spec.sampling.method == "grid":
        axes = {k: _axis_values(k, a, spec.sampling, source) for k, a in spec.axes.items()}
    else:
        axes = _sampled(spec.axes, spec.sampling, source)
    sweep = Sweep(source, base, base_name, axes, spec.sampling.method, spec.run.chunk, folder)
    check_fits(f"{source}: a sweep of {sweep.cells:,} cells", sweep.cells * CELL_BYTES,
               "use fewer points on the axes (or fewer samples), or split the sweep into several")  # fmt: skip
    # Check each axis on the base scenario at its extremes: a wrong key or value fails now, not mid-run.
    for name, values in axes.items():
        for value in dict.fromkeys((float(values.min()), float(values.max()))):
            trial = copy.deepcopy(base)
            try:
                apply(trial, name, value)
                parse_scenario(trial, source, folder=folder)
            except ScenarioError as err:
                raise SweepError(source, f"axes.{name}", f"= {value:g} gives a bad scenario: {err.where}: {err.message}") from None
            except ValueError as err:
                raise SweepError(source, f"axes.{name}", str(err)) from None
    return sweep


SHIPPED = ("gain-ts", "lam-k")


def shipped_sweep(name: str) -> Path | None:
    """The path of a sweep shipped with the package (``gain-ts``, ``lam-k``), or None."""
    stem = name.removesuffix(".toml")
    if stem not in SHIPPED:
        return None
    return Path(str(resources.files("mfsmc.sweeps").joinpath("shipped", f"{stem}.toml")))
