"""The sampled closed-loop simulator and its results."""

from mfsmc.simulation.result import METRIC_KEYS, SimulationResult
from mfsmc.simulation.simulate import simulate

__all__ = ["METRIC_KEYS", "SimulationResult", "simulate"]
