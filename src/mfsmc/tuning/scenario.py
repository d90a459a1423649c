"""``mfsmc tune``: the league's tuner on a user's own scenario, written back as a scenario file.

The gains of one law are searched (:func:`mfsmc.tuning.search.search`: a seeded Latin
hypercube, then Nelder–Mead, on a log scale within ranges) on the scenario exactly as it runs —
its plant, reference, sensor, actuator, disturbance, delay and horizon — for the league's cost:
the IAE of the position error after ``settle`` plus ``weight`` times the total variation of u.
The other keys of the scenario's ``[controller]`` stay as they are (η, the switching function,
the input limits …). The result is compared with the scenario's own law, run the same way.
"""

from __future__ import annotations

import copy
import json
import math
import os
import sys
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from mfsmc.controllers import LAWS
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.channels import PerChannel
from mfsmc.controllers.tde import TDEStabilityWarning
from mfsmc.plants.channels import MultiChannelPlant
from mfsmc.scenarios.loader import Scenario, ScenarioError, explain
from mfsmc.tuning.search import REFUSED_COST, score, search

# The gains searched per law, and their absolute ranges (the league's own ranges are relative to each plant's
# scales, :mod:`mfsmc.league.design`; a scenario's law is tuned in its own units).
SMC_RANGES = {"lam": (1.0, 100.0), "K": (0.1, 10.0), "reaching_gain": (0.1, 100.0), "input_gain": (0.1, 10.0)}
RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "model_free": SMC_RANGES,
    "model_free/sat": {**SMC_RANGES, "phi": (1e-4, 1.0)},
    "model_free/super_twisting": {"lam": (1.0, 100.0), "k1": (0.1, 10.0), "k2": (0.1, 100.0),
                                  "reaching_gain": (0.1, 100.0), "input_gain": (0.1, 10.0)},  # fmt: skip
    "tdc": {"lam": (1.0, 100.0), "reaching_gain": (0.1, 100.0), "input_gain": (0.1, 10.0)},
    "ipid": {"alpha": (0.1, 10.0), "kp": (0.1, 1e4), "ki": (0.1, 1e4), "kd": (0.1, 1e3)},
    "pid": {"kp": (0.1, 1e4), "ki": (0.1, 1e4), "kd": (0.01, 1e3)},
}
TUNABLE = ("model_free", "tdc", "ipid", "pid")
WEIGHT = 1e-4


@dataclass(frozen=True)
class Outcome:
    """One law on the scenario: its ``[controller]`` table, the cost and the run's metrics."""

    table: dict[str, Any]
    cost: float
    metrics: dict[str, Any]


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune_scenario` found: the scenario's own law (``before``), the tuned one (``after``)."""

    scenario: Scenario
    law: str
    ranges: dict[str, tuple[float, float]]
    before: Outcome
    after: Outcome
    evaluations: int
    weight: float
    seed: int
    source_data: dict[str, Any] = field(repr=False)

    @property
    def improvement(self) -> float:
        """The scenario's own cost over the tuned one's (> 1: better; inf when the own law diverged and the tuned
        one did not)."""
        return self.before.cost / self.after.cost if self.after.cost > 0 else math.inf

    def tuned_toml(self, folder: Path | None = None) -> str:
        """The scenario file with the tuned ``[controller]`` (its ``[published]`` values dropped: they are not
        this law's).

        ``folder``: where the file will be. A function the scenario imported
        from a module of its own folder or of the working directory is then
        named by its file, relative to ``folder`` (``../plants.py:drift``), so
        that the tuned file runs from any directory.
        """
        import tomli_w

        data = copy.deepcopy({k: v for k, v in self.source_data.items() if k != "published"})
        data["controller"] = self.after.table
        if folder is not None:
            _name_functions_by_file(data, self.scenario, folder)
        head = (f"# {self.scenario.source}, its [controller] tuned by `mfsmc tune` ({self.law}, {self.evaluations} runs, "
                f"seed {self.seed}):\n# cost {self.before.cost:.4g} -> {self.after.cost:.4g}"
                f" (IAE of the position error + {self.weight:g}·TV(u)), {self.improvement:.3g}x lower.\n")  # fmt: skip
        return head + tomli_w.dumps(data)

    def summary(self) -> dict[str, Any]:
        """The result as plain data (``tune.json``)."""
        def outcome(o: Outcome) -> dict[str, Any]:
            return {"controller": o.table, "cost": o.cost, "metrics": o.metrics}

        return {"scenario": self.scenario.source, "law": self.law, "ranges": {k: list(v) for k, v in self.ranges.items()},
                "evaluations": self.evaluations, "seed": self.seed, "weight": self.weight,
                "before": outcome(self.before), "after": outcome(self.after),
                "improvement": None if math.isinf(self.improvement) else self.improvement}  # fmt: skip

    def write(self, stage: Path, figure_format: str = "png", folder: Path | None = None) -> list[Path]:
        """``tuned.toml``, ``tune.json`` and the before-and-after figure, into ``stage`` (to be moved to ``folder``)."""
        from mfsmc.reporting import style

        (stage / "tuned.toml").write_text(self.tuned_toml(folder), encoding="utf-8")
        (stage / "tune.json").write_text(json.dumps(self.summary(), indent=1, allow_nan=False) + "\n", encoding="utf-8")
        figure = style.save(self.figure(), stage / f"before-after.{figure_format}", figure_format)
        return [stage / "tuned.toml", stage / "tune.json", figure]

    def figure(self) -> Any:
        """|x − x_d| and u over time, the scenario's own law against the tuned one."""
        from mfsmc.reporting import style

        fig, (err_ax, u_ax) = style.new_figure(rows=2, height=5.2)
        runs = (("as given", self.before, style.GREY), ("tuned", self.after, style.BLUE))
        for label, outcome, colour in runs:
            r = self.run(None if outcome is self.before else outcome.table, record=True)
            first = r.channels[0] if hasattr(r, "channels") else r
            err_ax.semilogy(first.t, np.maximum(np.abs(first.error[:, 0]), 1e-16), color=colour, linewidth=0.8,
                            label=label)  # fmt: skip
            u_ax.plot(first.t, first.u, color=colour, linewidth=0.6, label=label)
        style.mark_settle(err_ax, self.scenario.settle)
        err_ax.set_ylabel(r"$|x - x_d|$" + (" (channel 1)" if isinstance(self.scenario.plant, MultiChannelPlant) else ""))
        u_ax.set_ylabel("u")
        u_ax.set_xlabel("t (s)")
        err_ax.set_title(f"{self.scenario.id}: {self.law} tuned, cost {self.before.cost:.3g} → {self.after.cost:.3g}")
        style.legend_outside(err_ax)
        return fig

    def run(self, table: dict[str, Any] | None, record: bool = False) -> Any:
        """The scenario with this ``[controller]`` (``None``: its own law), recorded (thinned to about 20,000
        samples) or streamed."""
        return run_with(self.scenario, self.scenario.controller if table is None else build(table, self.scenario),
                        record)  # fmt: skip


def _name_functions_by_file(data: dict[str, Any], scenario: Scenario, folder: Path) -> None:
    """Rewrite the ``module:name`` of each function the scenario imported from a folder of the user's as
    ``path/to/module.py:name``, the path relative to ``folder`` (installed modules keep their names)."""
    roots = [Path(p).resolve() for p in ([Path(scenario.source).parent] if Path(scenario.source).is_file() else [])]
    roots.append(Path.cwd().resolve())
    for key, fn in scenario.functions().items():
        table, _, field_ = key.rpartition(".")
        name, index = (table.split("[")[0], int(table.split("[")[1].rstrip("]"))) if "[" in table else (table, None)
        if name == "controller" or name not in data:
            continue
        holder = data[name] if index is None else data[name][index]
        module = sys.modules.get(getattr(fn, "__module__", ""), None)
        file = getattr(module, "__file__", None)
        spec = holder.get(field_)
        if file is None or not isinstance(spec, str) or ":" not in spec:
            continue
        path = Path(file).resolve()
        if any(path.is_relative_to(r) for r in roots) and "site-packages" not in path.parts:
            holder[field_] = f"{Path(os.path.relpath(path, folder.resolve())).as_posix()}:{spec.rpartition(':')[2]}"


def run_with(scenario: Scenario, law: SampledLaw, record: bool = False) -> Any:
    """The scenario with another law, recorded (thinned to about 20,000 samples) or streamed (metrics only); the
    TDE warning silenced (a search crosses the limit on purpose)."""
    every = max(1, round(scenario.t_final / scenario.ts / 20_000)) if record else 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TDEStabilityWarning)
        return replace(scenario, controller=law).run(record_every=every)


def ranges_for(law: str, table: dict[str, Any]) -> dict[str, tuple[float, float]]:
    """The gains searched for ``law`` with the scenario's ``[controller]`` table (its switching function)."""
    if law == "model_free":
        switching = table.get("switching", "sign")
        if isinstance(switching, list):
            switching = switching[0]
        return dict(RANGES.get(f"model_free/{switching}", RANGES["model_free"]))
    return dict(RANGES[law])


def starting_gains(scenario: Scenario, law: str, ranges: dict[str, tuple[float, float]],
                   table: dict[str, Any]) -> dict[str, float] | None:  # fmt: skip
    """The scenario's own gains, where the search starts (a gain not in its table: the law's value of it, as built);
    ``None`` for another law, or gains of one value per channel."""
    if law != table.get("law", "model_free") or law != scenario.controller.kind.name:
        return None
    start = {}
    for name in ranges:
        value = table.get(name, getattr(scenario.controller, name, None))
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            return None
        start[name] = float(value)
    return start


def build(table: dict[str, Any], scenario: Scenario) -> SampledLaw:
    """The law of a ``[controller]`` table for the scenario's plant (a single-channel law on every channel of many)."""
    kind = LAWS.find(str(table.get("law", "model_free")))
    if kind is None or kind.table is None or kind.build is None:
        raise ValueError(f"law must be one of {sorted(LAWS)}, got {table.get('law')!r}")
    try:
        checked = kind.table.model_validate(table)
    except ValidationError as err:
        where, message = explain(err, table)
        raise ScenarioError(scenario.source, f"controller.{where}", message) from None

    def no_imports(spec: str, key: str) -> Any:
        raise ValueError(f"controller.{key}: a tuned law cannot import functions")

    order = scenario.plant.order
    if isinstance(scenario.plant, MultiChannelPlant) and not kind.channels:
        return PerChannel([kind.build(checked, n, no_imports) for n in order])
    return kind.build(checked, order, no_imports)  # type: ignore[no-any-return]


def tune_scenario(scenario: Scenario, law: str | None = None, budget: int = 64, seed: int = 0,
                  weight: float = WEIGHT) -> TuneResult:  # fmt: skip
    """Tune one law's gains on a scenario as it runs; the tuned ``[controller]`` and how much it gained.

    The search starts from the scenario's own gains (where they lie within the ranges); when it
    finds nothing better than the scenario's own law, that law is the result, unchanged.

    Parameters
    ----------
    scenario : Scenario
        A loaded scenario (:func:`mfsmc.scenarios.load_scenario`, or a thesis case).
    law : {"model_free", "tdc", "ipid", "pid"}, optional
        The law to tune; default the scenario's own. Its other ``[controller]`` keys are kept
        when it is the scenario's law; another law starts from its defaults and the scenario's
        input limits.
    budget : int
        Runs of the scenario, at least 4: half a seeded Latin hypercube, half Nelder–Mead.
    seed : int
        The Latin hypercube's seed: the same seed, the same tuned file.
    weight : float
        The cost's weight on the total variation of u (the league's 1e-4).

    Examples
    --------
    >>> from mfsmc.scenarios import parse_scenario
    >>> poor = parse_scenario({"plant": {"builtin": "mck-linear"}, "reference": {"amplitude": 1.0},
    ...     "controller": {"law": "model_free", "lam": 1.0, "eta": 0.1, "input_gain": 3.0,
    ...                    "switching": "boundary_layer"},
    ...     "simulation": {"t_final": 4.0, "ts": 1e-3, "x0": [0.5, 0.0]}}, default_id="poor")
    >>> result = tune_scenario(poor, budget=16)   # λ = 1 from 0.5 off the reference: slow
    >>> result.improvement > 100, sorted(result.ranges)
    (True, ['K', 'input_gain', 'lam', 'reaching_gain'])
    """
    own = dict(scenario.spec.controller)
    own.setdefault("law", "model_free")
    name = str(own["law"]) if law is None else law
    if name not in TUNABLE:
        why = "its law" if law is None else "law"
        raise ValueError(f"{why} must be one of {TUNABLE} to tune, got {name!r}"
                         + ("; pick one with --law" if law is None else ""))  # fmt: skip
    if not (isinstance(budget, int) and 4 <= budget <= 10_000):
        raise ValueError(f"budget must be an integer number of runs from 4 to 10000, got {budget!r}")
    if not (math.isfinite(weight) and weight >= 0):
        raise ValueError(f"weight must be a finite number >= 0, got {weight!r}")
    # the scenario as checked, to write back: every key given, the defaults left out (they load back alike)
    source_data = scenario.spec.model_dump(mode="json", exclude_none=True, exclude_defaults=True, by_alias=True)

    base = dict(own) if name == own["law"] else {"law": name}
    if name != own["law"]:  # another law: the scenario's input limits, where the law takes them
        kind = LAWS.find(name)
        for key in ("u_limits", "output_limits"):
            limits = own.get("u_limits", own.get("output_limits"))
            if limits is not None and kind is not None and key in kind.table.model_fields:
                base[key] = limits
    ranges = ranges_for(name, base)
    horizon = scenario.t_final

    def costs(tables: list[dict[str, Any]]) -> list[float]:
        out = []
        for table in tables:
            try:
                law_obj = build(table, scenario)
            except (ValueError, TypeError):
                out.append(REFUSED_COST)  # a point the law refuses (K < η, say)
                continue
            out.append(score(run_with(scenario, law_obj).metrics, horizon, weight))
        return out

    found = search(lambda points: costs([{**base, **p} for p in points]), ranges, budget, seed,
                   start=starting_gains(scenario, name, ranges, base))  # fmt: skip
    tuned = {**base, **found.gains}
    metrics = run_with(scenario, scenario.controller).metrics
    before = Outcome(own, score(metrics, horizon, weight), metrics)
    metrics = run_with(scenario, build(tuned, scenario)).metrics
    after = Outcome(tuned, score(metrics, horizon, weight), metrics)
    if after.cost >= before.cost and name == own["law"]:  # nothing better found: the scenario's own law stands
        after = before
    return TuneResult(scenario, name, ranges, before, after, found.evaluations, weight, seed, source_data)
