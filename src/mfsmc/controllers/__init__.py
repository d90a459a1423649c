"""Control laws: the model-free law, the model-based comparison, and the registry that makes any law a plug-in."""

from mfsmc.controllers.base import SampledLaw, SlidingModeLaw, Terms
from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.controllers.computed_torque import ComputedTorque
from mfsmc.controllers.ipid import IntelligentPID
from mfsmc.controllers.open_loop import ConstantInput
from mfsmc.controllers.pid import PID
from mfsmc.controllers.registry import LAWS, LawKind, Layout, register
from mfsmc.controllers.slotine import SlotineSMC, slotine_li_example
from mfsmc.controllers.switching import BoundaryLayer, Saturation, Sign
from mfsmc.controllers.tdc import TDC

__all__ = [
    "BoundaryLayer",
    "ComputedTorque",
    "ConstantInput",
    "IntelligentPID",
    "LAWS",
    "LawKind",
    "Layout",
    "ModelFreeSMC",
    "PID",
    "SampledLaw",
    "Saturation",
    "Sign",
    "SlidingModeLaw",
    "SlotineSMC",
    "TDC",
    "Terms",
    "register",
    "slotine_li_example",
]
