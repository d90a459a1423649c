"""Disturbances: an additive input d(t) on the highest derivative, x^(n) = f + b·u + d(t)."""

from mfsmc.disturbances.disturbance import (
    BandLimitedNoise,
    Disturbance,
    FunctionDisturbance,
    SineDisturbance,
    StepDisturbance,
)

__all__ = ["BandLimitedNoise", "Disturbance", "FunctionDisturbance", "SineDisturbance", "StepDisturbance"]
