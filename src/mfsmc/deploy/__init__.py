"""From simulation to the real loop: the laws as C99 for a flight computer or a microcontroller, their float32 twin,
and the exported law replayed on this computer or an emulated Cortex-M (:mod:`mfsmc.deploy.emulated`)."""

from mfsmc.deploy.c import TARGETS, c_code, export_c
from mfsmc.deploy.twin import float32_twin

__all__ = ["TARGETS", "c_code", "export_c", "float32_twin"]
