"""Quadrotor controllers, compiled, all behind one interface (:mod:`mfsmc.uas.control.common`): the model-free
cascade and the controllers drone engineers fly — RotorPy's SE3Control (tuned, and with RotorPy's gains),
a PX4-style cascade and INDI — each declaring what it knows of the vehicle."""

from __future__ import annotations

from mfsmc.uas.control.cascade import MODEL_FREE, TDC_CASCADE
from mfsmc.uas.control.common import Nominal
from mfsmc.uas.control.indi import INDI
from mfsmc.uas.control.px4 import PX4_CASCADE
from mfsmc.uas.control.se3 import SE3, SE3_ROTORPY
from mfsmc.uas.control.spec import ITEMS, Built, Spec

CONTROLLERS: dict[str, Spec] = {s.name: s for s in (MODEL_FREE, SE3, SE3_ROTORPY, PX4_CASCADE, INDI, TDC_CASCADE)}
DEFAULT = ("model_free", "se3", "se3_rotorpy", "px4", "indi")


def controller(name: str) -> Spec:
    """The controller of this name (``CONTROLLERS``), or a ``ValueError`` listing them."""
    if name not in CONTROLLERS:
        raise ValueError(f"controller must be one of {tuple(CONTROLLERS)}, got {name!r}")
    return CONTROLLERS[name]


def information_table(names: tuple[str, ...] = DEFAULT) -> str:
    """What each controller knows of the vehicle and where it comes from, as a Markdown table, from the
    controllers' own declarations (``Spec.knows``).

    Examples
    --------
    >>> print(information_table(("se3_rotorpy",)).splitlines()[2])
    | state | motion capture (noisy): x, v, attitude, ω |
    """
    specs = [controller(n) for n in names]
    lines = ["| | " + " | ".join(s.label for s in specs) + " |", "|---" * (len(specs) + 1) + "|"]
    lines += ["| " + item + " | " + " | ".join(s.knows[item] for s in specs) + " |" for item in ITEMS]
    return "\n".join(lines)


__all__ = ["CONTROLLERS", "DEFAULT", "ITEMS", "Built", "Nominal", "Spec", "controller", "information_table"]
