"""Tuning the model-free law: what a user measures to choose its parameters."""

from mfsmc.tuning.input_gain import InputGainEstimate, estimate_input_gain

__all__ = ["InputGainEstimate", "estimate_input_gain"]
