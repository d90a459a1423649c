"""The scenario file format: TOML tables checked on load (a pydantic model per table).

A scenario says which plant, reference, controller and simulation settings
to run::

    [plant]        # builtin = "mck-linear", params = {m = 2.0, c = 0.8, k = 2.0}
                   # or a user's own: function = "my_plants:drift", order = 3, gain = 1.0
    [reference]    # kind = "sine" (amplitude, omega, phase, offset), "polynomial"
                   # (coefficients) or "smooth_step" (t0, t1, y0, y1, smoothness)
    [controller]   # law = "model_free" | "slotine", lam, eta, K, switching, phi,
                   # reaching_gain, input_gain, u_limits; slotine: model = "slotine-li"
                   # or fhat = "module:name", bound = "module:name"
    [simulation]   # t_final, ts, substeps, settle, x0

The shipped thesis cases add a ``[published]`` table with the thesis's values.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

Number = float
Positive = Annotated[float, Field(gt=0)]
Pair = Annotated[list[float], Field(min_length=2, max_length=2)]


class _Table(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)


class PlantTable(_Table):
    """``[plant]``: a built-in plant by id, or a user's drift function ``module:name``."""

    builtin: str | None = None
    function: str | None = None
    order: Annotated[int, Field(ge=1)] | None = None
    gain: Positive | None = None
    params: dict[str, float] = Field(default_factory=dict)
    name: str | None = None


class SineTable(_Table):
    """``[reference]`` with ``kind = "sine"``."""

    kind: Literal["sine"] = "sine"
    amplitude: Number = 1.0
    omega: Positive = 1.5707963267948966
    phase: Number = 0.0
    offset: Number = 0.0


class PolynomialTable(_Table):
    """``[reference]`` with ``kind = "polynomial"``: x_d = Σ coefficients[i]·t^i."""

    kind: Literal["polynomial"]
    coefficients: Annotated[list[float], Field(min_length=1)]


class SmoothStepTable(_Table):
    """``[reference]`` with ``kind = "smooth_step"``."""

    kind: Literal["smooth_step"]
    t0: Number = 0.0
    t1: Number = 1.0
    y0: Number = 0.0
    y1: Number = 1.0
    smoothness: Annotated[int, Field(ge=1)] = 3


ReferenceTable = Annotated[SineTable | PolynomialTable | SmoothStepTable, Field(discriminator="kind")]


class ControllerTable(_Table):
    """``[controller]``: the law and its gains."""

    law: Literal["model_free", "slotine"] = "model_free"
    lam: Positive
    eta: Positive
    K: Number | None = None
    switching: Literal["sign", "sat", "boundary_layer"] = "sign"
    phi: Positive | None = None
    reaching_gain: Annotated[float, Field(ge=0)] | None = None
    input_gain: Positive = 1.0
    u_limits: Pair | None = None
    model: Literal["slotine-li"] | None = None
    fhat: str | None = None
    bound: str | None = None


class SimulationTable(_Table):
    """``[simulation]``: horizon, sample period and integration."""

    t_final: Positive
    ts: Positive
    substeps: Annotated[int, Field(ge=1)] = 1
    settle: Annotated[float, Field(ge=0)] = 1.0
    x0: list[float] | None = None


class PublishedTable(_Table):
    """``[published]``: the thesis's values for a shipped case (error ranges lo, hi)."""

    figures: str
    law: str
    position: Pair
    velocity: Pair
    acceleration: Pair | None = None


class ScenarioFile(_Table):
    """A whole scenario file."""

    id: str | None = None
    title: str | None = None
    description: str | None = None
    plant: PlantTable
    reference: ReferenceTable = Field(default_factory=SineTable)
    controller: ControllerTable
    simulation: SimulationTable
    published: PublishedTable | None = None
