"""Plants: the user's own (:class:`Plant`) and the thesis's built-ins."""

from mfsmc.plants.builtin import (
    BUILTIN_PLANTS,
    builtin_plant,
    first_order_linear,
    first_order_nonlinear,
    mck_linear,
    mck_nonlinear,
    slotine,
    two_link_arm,
)
from mfsmc.plants.fmu import FMUPlant
from mfsmc.plants.mujoco_plant import MujocoPlant
from mfsmc.plants.plant import Plant
from mfsmc.plants.simulator import SimulatorPlant

__all__ = [
    "BUILTIN_PLANTS",
    "FMUPlant",
    "MujocoPlant",
    "Plant",
    "SimulatorPlant",
    "builtin_plant",
    "first_order_linear",
    "first_order_nonlinear",
    "mck_linear",
    "mck_nonlinear",
    "slotine",
    "two_link_arm",
]
