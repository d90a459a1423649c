"""Load and check scenario files, and build the objects they describe."""

from __future__ import annotations

import contextvars
import importlib
import importlib.util
import os
import sys
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from mfsmc.actuators.actuator import Actuator
from mfsmc.controllers import LAWS, LawKind, register
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.channels import PerChannel
from mfsmc.disturbances.disturbance import (
    BandLimitedNoise,
    Disturbance,
    FunctionDisturbance,
    SineDisturbance,
    StepDisturbance,
)
from mfsmc.plants.builtin import BUILTIN_PLANTS, builtin_plant
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.plants.plant import Plant
from mfsmc.references.reference import Polynomial, Reference, Sine, SmoothStep
from mfsmc.scenarios.schema import (
    PlantTable,
    PolynomialTable,
    PublishedTable,
    ScenarioFile,
    SineTable,
    SmoothStepTable,
    VariationTable,
)
from mfsmc.sensors.sensor import Sensor
from mfsmc.simulation.batch import simulate_batch
from mfsmc.simulation.grid import default_settle
from mfsmc.simulation.result import SimulationResult
from mfsmc.simulation.simulate import simulate
from mfsmc.variation.montecarlo import Distribution, MonteCarloResult, check_parameter_names, monte_carlo


class ScenarioError(ValueError):
    """A scenario file that cannot be run: names the file, the key or line, and what is allowed."""

    def __init__(self, source: str, where: str, message: str) -> None:
        self.source, self.where, self.message = source, where, message
        super().__init__(f"{source}: {where}: {message}" if where else f"{source}: {message}")


@dataclass(frozen=True)
class Scenario:
    """A checked scenario: the objects to simulate and the settings to run them with."""

    id: str
    title: str
    source: str
    plant: Plant
    controller: SampledLaw
    reference: Reference
    t_final: float
    ts: float
    substeps: int
    settle: float
    x0: tuple[float, ...] | None
    published: PublishedTable | None
    spec: ScenarioFile
    sensor: Sensor | None = None
    actuator: Actuator | None = None
    disturbance: Disturbance | None = None
    computation_delay: int = 0
    variation: VariationTable | None = None
    tolerance: float | None = None  # of metrics["tracked"]; None: 10 % of x_d's peak-to-peak range
    imported: dict[str, Callable[..., Any]] = field(default_factory=dict)  # the user functions the law imported
    law_precision: str = "float64"  # "float32": the law's float32 twin steps (mfsmc.deploy.float32_twin)

    def run(self, t_final: float | None = None, plant: Plant | None = None, record_every: int = 1) -> SimulationResult:
        """Simulate the scenario, optionally over another horizon (settle shrinks to fit) or another plant.

        ``record_every`` is :func:`mfsmc.simulate`'s (k: every k-th sample kept, 0: none).
        """
        horizon, settle = self._horizon(t_final)
        return simulate(
            self.plant if plant is None else plant, self.controller, self.reference, horizon, self.ts,
            x0=self.x0, substeps=self.substeps, settle=settle, sensor=self.sensor, actuator=self.actuator,
            disturbance=self.disturbance, computation_delay=self.computation_delay, record_every=record_every,
            tolerance=self.tolerance, law_precision=self.law_precision,
        )  # fmt: skip

    def _horizon(self, t_final: float | None) -> tuple[float, float]:
        """The run's horizon and settling time: the scenario's, or a shorter horizon with settle shrunk to fit."""
        if t_final is None:
            return self.t_final, self.settle
        return t_final, min(self.settle, t_final / 2)

    def functions(self) -> dict[str, Callable[..., Any]]:
        """The user's functions the scenario imports, by the key that names them (``plant.function``, …)."""
        found = {}
        if self.spec.plant.function is not None:
            found["plant.function"] = self.plant.drift
        if self.spec.plant.gain_function is not None:
            found["plant.gain_function"] = self.plant.gain_function  # type: ignore[union-attr]
        found.update(self.imported)
        many = self.disturbance if isinstance(self.disturbance, list) else [self.disturbance]
        for i, d in enumerate(many):
            if isinstance(d, FunctionDisturbance):
                found["disturbance.function" if len(many) == 1 else f"disturbance[{i}].function"] = d.fn
        return found

    @property
    def batchable(self) -> bool:
        """Whether the scenario can run in the batched loop: no sensor, no computation delay, a band known in advance,
        the law in float64."""
        return not (self.sensor or self.computation_delay or self.controller.band_follows_w
                    or self.law_precision != "float64")  # fmt: skip

    def run_variation(self, t_final: float | None = None) -> MonteCarloResult | None:
        """The ``[variation]`` Monte Carlo runs (None when the scenario has none).

        A batchable scenario runs all its draws at once in the batched loop,
        which gives each the metrics ``simulate`` would.
        """
        v = self.variation
        if v is None:
            return None
        dists = {name: Distribution(**d.model_dump()) for name, d in v.params.items()}
        run_all = None
        if self.batchable:
            horizon, settle = self._horizon(t_final)
            controller = self.controller

            def run_all(plants: list[Plant]) -> list[dict[str, Any]]:
                return simulate_batch(plants, [controller] * len(plants), self.reference, horizon, self.ts,  # type: ignore[list-item]
                                      [self.x0] * len(plants), self.substeps, settle, disturbance=self.disturbance,
                                      actuators=[self.actuator] * len(plants), tolerance=self.tolerance)  # fmt: skip

        return monte_carlo(self.plant, lambda p: self.run(t_final, plant=p), dists, v.runs, v.seed, run_all=run_all)


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read, check and build a scenario file.

    Raises
    ------
    ScenarioError
        For a file that does not exist or parse, an unknown key, a wrong type,
        a missing field, an out-of-range value, or a function that does not import.
    """
    path = Path(path)
    return parse_scenario(read_toml(path, ScenarioError), str(path), default_id=path.stem, folder=path.parent)


MAX_FILE_BYTES = 1 << 20  # a scenario or sweep file is a few kB of TOML


def read_toml(path: Path, error: type[ScenarioError]) -> dict[str, Any]:
    """The parsed TOML file; ``error`` (one line, naming the file) when it cannot be read, is too big or is not TOML."""
    source = str(path)
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise error(source, "", f"is {size / 1e6:.3g} MB; a scenario or sweep file is a few kB of TOML "
                                    f"(the limit is {MAX_FILE_BYTES >> 20} MiB)")  # fmt: skip
        raw = path.read_bytes()
    except OSError as err:
        raise error(source, "", f"cannot read the file ({err.strerror or err})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise error(source, "", "is not a text file (TOML must be UTF-8)") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise error(source, "", f"TOML syntax error: {err}") from None


def load_scenario_or_case(name: str | os.PathLike[str]) -> Scenario:
    """A scenario file, or a shipped thesis case by its id when no such file exists (``mf-lin2-sign``)."""
    path = Path(name)
    if not path.exists() and str(name) in THESIS_CASES:
        return thesis_case(str(name))
    if not path.exists() and str(name) in EXAMPLES:
        return example(str(name))
    if not path.exists():
        hint = f"; the thesis cases are {', '.join(THESIS_CASES)}, the examples {', '.join(EXAMPLES)}" if path.suffix != ".toml" else ""
        raise ScenarioError(str(path), "", f"no such scenario file{hint}")
    return load_scenario(path)


_FOLDER: contextvars.ContextVar[Path | None] = contextvars.ContextVar("scenario_folder", default=None)


def parse_scenario(data: Mapping[str, Any], source: str = "<scenario>", default_id: str = "scenario",
                   folder: str | os.PathLike[str] | None = None) -> Scenario:  # fmt: skip
    """Check a scenario given as a mapping (the parsed TOML) and build it.

    ``folder``: the scenario file's folder, where its functions (``module:name``)
    are looked for first (:func:`import_function`).
    """
    token = _FOLDER.set(None if folder is None else Path(folder).resolve())
    try:
        return _parse_scenario(data, source, default_id)
    finally:
        _FOLDER.reset(token)


def _parse_scenario(data: Mapping[str, Any], source: str, default_id: str) -> Scenario:
    data = dict(data)
    if isinstance(data.get("reference"), dict):
        data["reference"] = {"kind": "sine", **data["reference"]}
    elif isinstance(data.get("reference"), list):  # [[reference]], one per channel
        data["reference"] = [{"kind": "sine", **r} if isinstance(r, dict) else r for r in data["reference"]]
    dist = data.get("disturbance")
    for i, d in enumerate(dist if isinstance(dist, list) else [dist]):
        if isinstance(d, dict) and "kind" not in d:
            where = "disturbance.kind" if isinstance(dist, dict) else f"disturbance[{i}].kind"
            raise ScenarioError(source, where, "missing (required): 'sine', 'step', 'noise' or 'function'")
    try:
        spec = ScenarioFile.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(source, *explain(err, data)) from None
    plant = _build("plant", source, lambda: _plant(spec.plant, source))
    imported: dict[str, Callable[..., Any]] = {}
    controller = _build("controller", source, lambda: _controller(spec.controller, plant.order, source, imported))
    channels = isinstance(plant, MultiChannelPlant)
    reference = _build("reference", source, lambda: _references(spec.reference, plant))
    sim = spec.simulation
    sensor = None if spec.sensor is None else _build("sensor", source, lambda: Sensor(**spec.sensor.model_dump()))
    actuator = None
    if spec.actuator is not None:
        a = spec.actuator
        limits = None if a.limits is None else (a.limits[0], a.limits[1])
        actuator = _build("actuator", source, lambda: Actuator(limits, a.rate_limit, a.lag, a.feedback))
    disturbance = None if spec.disturbance is None else _build(
        "disturbance", source, lambda: _disturbances(spec.disturbance, plant, source))  # fmt: skip
    if spec.variation is not None:
        _build("variation", source, lambda: _check_variation(spec.variation, plant))
    size = plant.state_size if channels else plant.order
    if sim.x0 is not None and len(sim.x0) != size:
        what = "X, each channel's x_i … x_i^(n_i-1)" if channels else "x … x^(n-1)"
        raise ScenarioError(source, "simulation.x0", f"must hold {size} values ({what}), got {len(sim.x0)}")
    if sim.t_final < sim.ts:
        raise ScenarioError(source, "simulation.t_final", f"must be >= ts = {sim.ts}, got {sim.t_final}")
    if sim.settle is not None and sim.settle >= sim.t_final:
        raise ScenarioError(source, "simulation.settle", f"must be < t_final = {sim.t_final}, got {sim.settle}")
    return Scenario(
        id=spec.id or default_id,
        title=spec.title or spec.id or default_id,
        source=source,
        plant=plant,
        controller=controller,
        reference=reference,
        t_final=sim.t_final,
        ts=sim.ts,
        substeps=sim.substeps,
        settle=default_settle(sim.t_final) if sim.settle is None else sim.settle,
        x0=None if sim.x0 is None else tuple(sim.x0),
        published=spec.published,
        spec=spec,
        sensor=sensor,
        actuator=actuator,
        disturbance=disturbance,
        computation_delay=sim.computation_delay,
        variation=spec.variation,
        tolerance=sim.tolerance,
        imported=imported,
        law_precision=sim.law_precision,
    )


def explain(err: ValidationError, data: Any) -> tuple[str, str]:
    """The key (``table.key[i]``) and the one-line message of a validation error's first problem.

    The key is read off the input itself: the parts of the error's location
    that are not keys or indices of the data (the validator's names for the
    alternatives of a union) are left out.
    """
    first = err.errors()[0]
    loc = [part for part in first["loc"] if not _internal(part)]
    if first["type"] == "union_tag_invalid":
        loc.append(str(first["ctx"]["discriminator"]).strip("'\""))
    node, where = data, ""
    for i, part in enumerate(loc):
        last = i == len(loc) - 1
        if isinstance(node, Mapping) and (part in node or (last and isinstance(part, str))):
            where += f".{part}" if where else str(part)
            node = node.get(part)
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            where += f"[{part}]"
            node = node[part]
    return where, _describe(first)


def _internal(part: object) -> bool:
    """A validator's own name for a union's alternative in an error's location (``tagged-union[…]``, ``function-…``)."""
    return isinstance(part, str) and ("[" in part or part.startswith(("tagged-union", "function-", "union[")))


def _describe(error: Mapping[str, Any]) -> str:
    kind, msg = error["type"], error["msg"]
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "missing (required)"
    if kind == "union_tag_invalid":
        tags = ", ".join(t.strip().strip("'") for t in str(error["ctx"]["expected_tags"]).split(","))
        return f"{error['ctx']['tag']!r} is not one of {tags}"
    if kind == "finite_number":
        return f"must be a finite number, got {error['input']!r}"
    given = repr(error["input"])
    return f"{msg[0].lower()}{msg[1:]}, got {given if len(given) <= 80 else given[:77] + '...'}"


def _build(table: str, source: str, make: Callable[[], Any]) -> Any:
    try:
        return make()
    except ScenarioError:
        raise
    except (ValueError, TypeError) as err:
        raise ScenarioError(source, table, str(err)) from None


def import_function(spec: str, source: str, key: str) -> Callable[..., Any]:
    """Import ``module:name``: from the scenario file's folder first, then the working directory, then the installed packages.

    ``module`` may also be a file, ``path/to/plants.py:drift``, relative to
    the scenario file's folder (or the working directory) or absolute: the
    form ``mfsmc tune`` writes, so that a tuned file runs from anywhere.
    """
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise ScenarioError(source, key, f"must be 'module:name', got {spec!r}")
    folders = list(dict.fromkeys(str(f) for f in (_FOLDER.get(), Path.cwd().resolve()) if f is not None))
    added = [f for f in folders if f not in sys.path]
    sys.path[:0] = added
    try:
        module = _import_file(module_name, folders) if module_name.endswith(".py") else importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name != module_name.split(".")[0] and err.name != module_name:  # the module itself imports a missing one
            raise ScenarioError(source, key, f"cannot import module {module_name!r} (ModuleNotFoundError: {err})") from None
        where = " and ".join(f"the {what} ({f})" for what, f in zip(_searched(), folders, strict=False))
        raise ScenarioError(source, key, f"no module {module_name!r} in {where}, nor among the installed packages") from None
    except (Exception, SystemExit) as err:  # an import runs user code: any failure is reported the same way
        what = f"it called sys.exit({err.code!r})" if isinstance(err, SystemExit) else f"{type(err).__name__}: {err}"
        raise ScenarioError(source, key, f"cannot import module {module_name!r} ({what})") from None
    finally:
        for f in added:
            sys.path.remove(f)
    try:
        fn = getattr(module, attr)
    except AttributeError:
        raise ScenarioError(source, key, f"module {module_name!r} has no {attr!r}") from None
    if not callable(fn):
        raise ScenarioError(source, key, f"{spec!r} is not a function")
    return fn  # type: ignore[no-any-return]


def _import_file(name: str, folders: list[str]) -> Any:
    """The module of a file ``path/to/file.py``, relative to the first of ``folders`` that has it (or absolute).

    It is registered under the file's stem, as ``import stem`` from its folder
    would, unless a module of that name from another file is loaded already.
    """
    candidates = [Path(name)] if Path(name).is_absolute() else [Path(f) / name for f in folders]
    path = next((c.resolve() for c in candidates if c.is_file()), None)
    if path is None:
        raise ModuleNotFoundError(f"no file {name!r}", name=name)
    loaded = sys.modules.get(path.stem)
    if loaded is not None and getattr(loaded, "__file__", None) and Path(loaded.__file__).resolve() == path:
        return loaded
    spec = importlib.util.spec_from_file_location(path.stem if loaded is None else f"mfsmc_user_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[spec.name]
        raise
    return module


def _searched() -> list[str]:
    """What the folders :func:`import_function` searches are, in order."""
    return (["scenario file's folder"] if _FOLDER.get() is not None else []) + ["working directory"]


def _plant(t: PlantTable, source: str) -> Plant:
    if (t.builtin is None) == (t.function is None):
        raise ScenarioError(source, "plant", "give exactly one of builtin (a built-in id) or function ('module:name')")
    if t.builtin is not None:
        if t.order is not None:
            raise ScenarioError(source, "plant.order", f"is fixed by the built-in plant {t.builtin!r}; remove it")
        if t.builtin not in BUILTIN_PLANTS:
            raise ScenarioError(source, "plant.builtin", f"must be one of {sorted(BUILTIN_PLANTS)}, got {t.builtin!r}")
        plant = builtin_plant(t.builtin, **t.params)
        if isinstance(plant, MultiChannelPlant) and (t.gain is not None or t.gain_function is not None):
            raise ScenarioError(source, "plant.gain", f"the input matrix of {t.builtin!r} follows its parameters; remove it")
        if t.gain_function is not None:
            raise ScenarioError(source, "plant.gain_function", "is for a plant of many channels (order = [n1, n2, …])")
        if t.gain is not None and not isinstance(t.gain, float):
            raise ScenarioError(source, "plant.gain", f"must be a number b > 0 for a plant of one channel, got {t.gain!r}")
        return plant.with_gain(t.gain) if t.gain is not None else plant
    if t.order is None:
        raise ScenarioError(source, "plant.order", "missing (required with function)")
    drift = import_function(t.function or "", source, "plant.function")
    if isinstance(t.order, list):
        if t.gain is not None and t.gain_function is not None:
            raise ScenarioError(source, "plant", "give gain (a matrix) or gain_function ('module:name'), not both")
        gain: Any = t.gain if t.gain_function is None else import_function(t.gain_function, source, "plant.gain_function")
        return Plant(t.order, drift, gain=1.0 if gain is None else gain, name=t.name, params=t.params or None)
    if t.gain_function is not None:
        raise ScenarioError(source, "plant.gain_function", "is for a plant of many channels (order = [n1, n2, …])")
    if t.gain is not None and not isinstance(t.gain, float):
        raise ScenarioError(source, "plant.gain", f"must be a number b > 0 for a plant of one channel, got {t.gain!r}")
    return Plant(t.order, drift, gain=1.0 if t.gain is None else t.gain, name=t.name, params=t.params or None)


def _controller(table: dict[str, Any], order: int, source: str, imported: dict[str, Callable[..., Any]]) -> SampledLaw:
    """The law a ``[controller]`` table names (``law``, default ``"model_free"``), checked by that law's own table."""
    name = table.get("law", "model_free")
    by_module = isinstance(name, str) and ":" in name
    if by_module:  # a law class of the user's own, "module:Class", registered by importing it
        cls = import_function(name, source, "controller.law")
        if not (isinstance(cls, type) and issubclass(cls, SampledLaw) and isinstance(getattr(cls, "kind", None), LawKind)):
            raise ScenarioError(source, "controller.law", f"{name!r} is not an mfsmc law (a SampledLaw with a kind)")
        register(cls)
        kind = cls.kind
        table = {**table, "law": kind.name}
    else:
        kind = LAWS.find(name) if isinstance(name, str) else None
        if kind is None:
            raise ScenarioError(source, "controller.law", f"must be one of {sorted(LAWS)} or 'module:LawClass', "
                                                          f"got {name!r}")  # fmt: skip
    checked = None
    if not (isinstance(order, tuple) and not kind.channels):
        try:
            checked = kind.table.model_validate(table)
        except ValidationError as err:
            where, message = explain(err, table)
            raise ScenarioError(source, f"controller.{where}" if where else "controller", message) from None

    def resolve(spec: str, key: str) -> Callable[..., Any]:
        fn = import_function(spec, source, key)
        imported[key] = fn
        return fn

    if isinstance(order, tuple) and not kind.channels:  # a law of one channel, one on each: PerChannel
        laws = []
        for c, n in enumerate(order):
            one = channel_table(kind.table, table, c, len(order))
            try:
                laws.append(kind.build(kind.table.model_validate(one), n, resolve))
            except ValidationError as err:
                where, message = explain(err, one)
                raise ScenarioError(source, f"controller.{where}" if where else "controller", f"channel {c + 1}: {message}") from None
            except (ValueError, TypeError) as err:
                raise ScenarioError(source, "controller", f"channel {c + 1}: {err}") from None
        law = PerChannel(laws)
    else:
        law = kind.build(checked, order, resolve)
    if by_module:
        imported["controller.law"] = law.compiled_step  # its code keys a sweep's checkpoints
    return law  # type: ignore[no-any-return]


def channel_table(model: Any, table: dict[str, Any], c: int, m: int) -> dict[str, Any]:
    """Channel c's table of a law of one channel, from a table whose keys hold one value or one per channel.

    A value the law's own table takes as it is (a number, or a pair for a key
    that is a pair) serves every channel; a list of m values that it does not
    take gives channel c its entry.

    Examples
    --------
    >>> from mfsmc.controllers.pid import PIDTable
    >>> channel_table(PIDTable, {"law": "pid", "kp": [1.0, 2.0], "output_limits": [-5.0, 5.0]}, 1, 2)
    {'law': 'pid', 'kp': 2.0, 'output_limits': [-5.0, 5.0]}
    """
    out = {}
    for key, value in table.items():
        if isinstance(value, list) and len(value) == m and not _takes(model, table, key, value):
            value = value[c]
        out[key] = value
    return out


def _takes(model: Any, table: dict[str, Any], key: str, value: Any) -> bool:
    """Whether the law's table accepts ``value`` for ``key`` as one value (the other keys aside)."""
    try:
        model.model_validate({k: v for k, v in table.items() if not isinstance(v, list) or k == key})
    except ValidationError as err:
        return not any(e["loc"] and e["loc"][0] == key for e in err.errors())
    return True


def _disturbance(t: Any, source: str) -> Disturbance:
    if t.kind == "sine":
        return SineDisturbance(t.amplitude, t.frequency, t.phase)
    if t.kind == "step":
        return StepDisturbance(t.amplitude, t.time)
    if t.kind == "noise":
        return BandLimitedNoise(t.std, t.cutoff, t.seed)
    return FunctionDisturbance(import_function(t.function, source, "disturbance.function"))


def _check_variation(v: VariationTable, plant: Plant) -> None:
    check_parameter_names(plant, v.params, "params")
    for name, d in v.params.items():
        try:
            Distribution(**d.model_dump())
        except ValueError as err:
            raise ValueError(f"params.{name}: {err}") from None


def _references(t: Any, plant: Any) -> Any:
    """The reference, or for a plant of many channels the list of one per channel ([[reference]])."""
    if not isinstance(plant, MultiChannelPlant):
        if isinstance(t, list):
            raise ValueError("[[reference]] gives one reference per channel; this plant has one: write [reference]")
        return _reference(t)
    if not isinstance(t, list) or len(t) != plant.channels:
        got = "one [reference] table" if not isinstance(t, list) else f"{len(t)}"
        raise ValueError(f"a plant of {plant.channels} channels needs [[reference]], one table per channel, got {got}")
    return [_reference(r) for r in t]


def _disturbances(t: Any, plant: Any, source: str) -> Any:
    """The disturbance, or for a plant of many channels one per channel ([[disturbance]] with ``channel``)."""
    tables = t if isinstance(t, list) else [t]
    if not isinstance(plant, MultiChannelPlant):
        if isinstance(t, list) or t.channel is not None:
            raise ValueError("[[disturbance]] and channel are for a plant of many channels: write one [disturbance]")
        return _disturbance(t, source)
    out: list[Disturbance | None] = [None] * plant.channels
    for d in tables:
        if d.channel is None or d.channel > plant.channels:
            raise ValueError(f"each [[disturbance]] of a plant of {plant.channels} channels needs channel = 1 … "
                             f"{plant.channels}, got {d.channel}")  # fmt: skip
        if out[d.channel - 1] is not None:
            raise ValueError(f"two disturbances on channel {d.channel}")
        out[d.channel - 1] = _disturbance(d, source)
    return out


def _reference(t: SineTable | PolynomialTable | SmoothStepTable) -> Reference:
    if isinstance(t, SineTable):
        return Sine(t.amplitude, t.omega, t.phase, t.offset)
    if isinstance(t, PolynomialTable):
        return Polynomial(t.coefficients)
    return SmoothStep(t.t0, t.t1, t.y0, t.y1, t.smoothness)


def thesis_case_ids() -> list[str]:
    """The ids of the ten thesis cases shipped with the package, in the thesis's order."""
    return list(THESIS_CASES)


def thesis_case(case_id: str) -> Scenario:
    """A shipped thesis case by its id (e.g. ``"mf-lin2-sign"``)."""
    if case_id not in THESIS_CASES:
        raise ValueError(f"unknown case {case_id!r}; the thesis cases are {THESIS_CASES}")
    with resources.as_file(resources.files("mfsmc.scenarios").joinpath("thesis", f"{case_id}.toml")) as path:
        return load_scenario(path)


def example(example_id: str) -> Scenario:
    """A shipped example scenario beyond the thesis by its id (e.g. ``"two-link-arm"``)."""
    if example_id not in EXAMPLES:
        raise ValueError(f"unknown example {example_id!r}; the examples are {EXAMPLES}")
    with resources.as_file(resources.files("mfsmc.scenarios").joinpath("examples", f"{example_id}.toml")) as path:
        return load_scenario(path)


EXAMPLES = ("two-link-arm",)

THESIS_CASES = (
    "mb-slotine-sign",
    "mb-slotine-bl",
    "mf-lin1-sign",
    "mf-lin2-sign",
    "mf-lin1-bl",
    "mf-lin2-bl",
    "mf-non1-sign",
    "mf-non2-sign",
    "mf-non1-bl",
    "mf-non2-bl",
)
