"""Tuning: what a user measures to choose b̄ (:func:`estimate_input_gain`), and the gains searched on a scenario
(:func:`tune_scenario`, ``mfsmc tune``)."""

from mfsmc.tuning.input_gain import InputGainEstimate, estimate_input_gain
from mfsmc.tuning.scenario import TuneResult, tune_scenario

__all__ = ["InputGainEstimate", "TuneResult", "estimate_input_gain", "tune_scenario"]
