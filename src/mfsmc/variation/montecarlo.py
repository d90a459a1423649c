"""Monte Carlo over plant parameters: N seeded runs and the spread of every metric."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from mfsmc._validation import check_count, check_real
from mfsmc.plants.plant import Plant
from mfsmc.simulation.result import SimulationResult


@dataclass(frozen=True)
class Distribution:
    """A parameter's distribution: ``uniform(low, high)``, ``normal(mean, std)`` or ``loguniform(low, high)``.

    Examples
    --------
    >>> d = Distribution("uniform", low=1.0, high=3.0)
    >>> x = d.draw(np.random.default_rng(0), 1000)
    >>> bool(1.0 <= x.min() and x.max() <= 3.0)
    True
    """

    dist: str
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None

    def __post_init__(self) -> None:
        if self.dist in ("uniform", "loguniform"):
            if self.low is None or self.high is None:
                raise ValueError(f"{self.dist} needs low and high")
            check_real("low", self.low)
            check_real("high", self.high)
            if not self.low < self.high:
                raise ValueError(f"{self.dist} needs low < high, got ({self.low}, {self.high})")
            if self.dist == "loguniform" and self.low <= 0:
                raise ValueError(f"loguniform needs low > 0, got {self.low}")
        elif self.dist == "normal":
            if self.mean is None or self.std is None:
                raise ValueError("normal needs mean and std")
            check_real("mean", self.mean)
            if check_real("std", self.std) < 0:
                raise ValueError(f"std must be >= 0, got {self.std}")
        else:
            raise ValueError(f"dist must be 'uniform', 'normal' or 'loguniform', got {self.dist!r}")

    def draw(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """``size`` draws."""
        if self.dist == "uniform":
            return rng.uniform(self.low, self.high, size)
        if self.dist == "loguniform":
            return np.exp(rng.uniform(math.log(self.low), math.log(self.high), size))  # type: ignore[arg-type]
        return rng.normal(self.mean, self.std, size)


@dataclass(frozen=True)
class MonteCarloResult:
    """The draws and each run's metrics; :meth:`spread` summarises them."""

    draws: dict[str, np.ndarray]
    metrics: list[dict[str, Any]]

    @property
    def diverged(self) -> int:
        """How many runs diverged."""
        return sum(1 for m in self.metrics if m["diverged"])

    @property
    def failed(self) -> int:
        """How many runs failed: diverged, or did not track (``metrics["failed"]``)."""
        return sum(1 for m in self.metrics if m["failed"])

    def spread(self) -> dict[str, Any]:
        """Per metric (per entry for list metrics): mean, std, min, p5, median, p95, max over the runs
        that hold a value, and how many diverged and how many failed (diverged or did not track)."""
        out: dict[str, Any] = {"runs": len(self.metrics), "diverged": self.diverged, "failed": self.failed}
        for key, first in self.metrics[0].items():
            if key in VERDICT_KEYS:
                continue
            if isinstance(first, list):  # per order; for many channels per channel (and order)
                out[key] = _spread([m[key] for m in self.metrics], first)
            elif isinstance(first, float | int) and not isinstance(first, bool) and key != "samples":
                out[key] = _stats([m[key] for m in self.metrics])
        return out


VERDICT_KEYS = ("tolerance", "tracked", "tracked_channels", "failed")  # counted, not spread


def _spread(values: list[Any], first: Any) -> Any:
    """The statistics of each entry of a (nested) list metric over the runs."""
    if isinstance(first, list):
        return [_spread([v[j] for v in values], first[j]) for j in range(len(first))]
    return _stats(values)


def _stats(values: list[Any]) -> dict[str, float | int] | None:
    data = np.array([v for v in values if v is not None], dtype=np.float64)
    if data.size == 0:
        return None
    p5, p50, p95 = np.percentile(data, [5, 50, 95])
    return {"mean": float(data.mean()), "std": float(data.std()), "min": float(data.min()), "p5": float(p5),
            "median": float(p50), "p95": float(p95), "max": float(data.max()), "count": int(data.size)}  # fmt: skip


def check_parameter_names(plant: Plant, names: Iterable[str], what: str) -> None:
    """A ValueError unless every name is one of the plant's parameters or ``gain``."""
    unknown = set(names) - set(plant.params) - ({"gain"} if isinstance(plant, Plant) else set())
    if unknown:
        raise ValueError(f"{what} names unknown parameter(s) {sorted(unknown)}; plant {plant.name!r} has "
                         f"{sorted(plant.params)} and gain")  # fmt: skip


def monte_carlo(
    plant: Plant,
    run: Callable[[Plant], SimulationResult],
    distributions: Mapping[str, Distribution],
    runs: int,
    seed: int = 0,
    *,
    run_all: Callable[[list[Plant]], list[dict[str, Any]]] | None = None,
) -> MonteCarloResult:
    """Run ``run(plant_i)`` for ``runs`` plants with parameters drawn from ``distributions``.

    Parameters
    ----------
    plant : Plant
        The nominal plant; a distribution named ``gain`` draws its input gain b,
        the others its parameters by name (a built-in's b follows its m).
    run : callable
        Simulates one plant (e.g. ``lambda p: simulate(p, ctrl, ref, 5.0, 1e-4)``).
    distributions : mapping of str to Distribution
    runs : int
        N ≥ 1.
    seed : int
        The draws' seed: the same seed, the same plants.
    run_all : callable, optional
        Instead of ``run``: the metrics of all the drawn plants at once (e.g. by
        :func:`mfsmc.simulation.batch.simulate_batch`), in their order.
    """
    runs = check_count("runs", runs)
    check_parameter_names(plant, distributions, "variation")
    rng = np.random.default_rng(seed)
    draws = {name: dist.draw(rng, runs) for name, dist in distributions.items()}
    plants = []
    for i in range(runs):
        params = {k: float(v[i]) for k, v in draws.items() if k != "gain"}
        p = plant.with_params(**params) if params else plant
        if "gain" in draws:
            p = p.with_gain(float(draws["gain"][i]))
        plants.append(p)
    metrics = run_all(plants) if run_all is not None else [run(p).metrics for p in plants]
    return MonteCarloResult(draws, metrics)
