"""Sliding mode laws: the model-free law and the model-based comparison."""

from mfsmc.controllers.base import LawTerms, SampledLaw
from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.controllers.open_loop import ConstantInput
from mfsmc.controllers.slotine import SlotineSMC, slotine_li_example
from mfsmc.controllers.switching import BoundaryLayer, Saturation, Sign

__all__ = [
    "BoundaryLayer",
    "ConstantInput",
    "LawTerms",
    "ModelFreeSMC",
    "SampledLaw",
    "Saturation",
    "Sign",
    "SlotineSMC",
    "slotine_li_example",
]
