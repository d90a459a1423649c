"""Control laws: the model-free law, the model-based comparison, and the registry that makes any law a plug-in."""

from mfsmc.controllers.base import SampledLaw, SlidingModeLaw, Terms
from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.controllers.open_loop import ConstantInput
from mfsmc.controllers.registry import LAWS, LawKind, Layout, register
from mfsmc.controllers.slotine import SlotineSMC, slotine_li_example
from mfsmc.controllers.switching import BoundaryLayer, Saturation, Sign

__all__ = [
    "BoundaryLayer",
    "ConstantInput",
    "LAWS",
    "LawKind",
    "Layout",
    "ModelFreeSMC",
    "SampledLaw",
    "Saturation",
    "Sign",
    "SlidingModeLaw",
    "SlotineSMC",
    "Terms",
    "register",
    "slotine_li_example",
]
