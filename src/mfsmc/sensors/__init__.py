"""Sensor models and derivative estimators (backward difference, filtered, Levant)."""

from mfsmc.sensors.levant import levant_differentiate
from mfsmc.sensors.sensor import BackwardDifference, FilteredDifference, Levant, Sensor

__all__ = ["BackwardDifference", "FilteredDifference", "Levant", "Sensor", "levant_differentiate"]
