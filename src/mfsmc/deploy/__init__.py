"""From simulation to the real loop: the laws as C99 for a flight computer or a microcontroller."""

from mfsmc.deploy.c import c_code, export_c

__all__ = ["c_code", "export_c"]
