"""Parametric variation: Monte Carlo runs over plant parameters drawn from distributions."""

from mfsmc.variation.montecarlo import Distribution, MonteCarloResult, monte_carlo

__all__ = ["Distribution", "MonteCarloResult", "monte_carlo"]
