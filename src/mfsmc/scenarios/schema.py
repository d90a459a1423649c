"""The scenario file format: TOML tables checked on load (a pydantic model per table).

A scenario says which plant, reference, controller and simulation settings
to run::

    [plant]        # builtin = "mck-linear", params = {m = 2.0, c = 0.8, k = 2.0}
                   # or a user's own: function = "my_plants:drift", order = 3, gain = 1.0
    [reference]    # kind = "sine" (amplitude, omega, phase, offset), "polynomial"
                   # (coefficients) or "smooth_step" (t0, t1, y0, y1, smoothness);
                   # [[reference]], one table per channel, for a plant of many channels
    [controller]   # law = a registered law ("model_free", "slotine", …) and its own keys
                   # (each law's table: mfsmc.controllers.registry)
    [simulation]   # t_final, ts, substeps, settle, x0, computation_delay, tolerance, law_precision
    [sensor]       # noise_std, seed, bias, quantization, delay_samples, measured_up_to,
                   # estimator = "difference" | "filtered" (cutoff) | "levant" (L)
    [actuator]     # limits, rate_limit, lag, feedback = "applied" | "commanded"
    [disturbance]  # kind = "sine" (amplitude, frequency, phase), "step" (amplitude, time),
                   # "noise" (std, cutoff, seed) or "function" (function = "module:name");
                   # [[disturbance]] with channel = i for a plant of many channels
    [variation]    # runs, seed, params = {name = {dist = "uniform", low, high}, …}

The shipped thesis cases add a ``[published]`` table with the thesis's values.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field

from mfsmc.tables import NonNegative, Number, Pair, Positive, Table



Order = Annotated[int, Field(ge=1)]


class PlantTable(Table):
    """``[plant]``: a built-in plant by id, or a user's drift function ``module:name``.

    Many channels: ``order = [2, 2]``, a drift returning one value per channel,
    and ``gain`` an m×m matrix (a list: its diagonal) or ``gain_function =
    "module:name"``, B(t, X).
    """

    builtin: str | None = None
    function: str | None = None
    order: Order | Annotated[list[Order], Field(min_length=1)] | None = None
    gain: Positive | list[float] | list[list[float]] | None = None
    gain_function: str | None = None
    params: dict[str, float] = Field(default_factory=dict)
    name: str | None = None


class SineTable(Table):
    """``[reference]`` with ``kind = "sine"``."""

    kind: Literal["sine"] = "sine"
    amplitude: Number = 1.0
    omega: Positive = 1.5707963267948966
    phase: Number = 0.0
    offset: Number = 0.0


class PolynomialTable(Table):
    """``[reference]`` with ``kind = "polynomial"``: x_d = Σ coefficients[i]·t^i."""

    kind: Literal["polynomial"]
    coefficients: Annotated[list[float], Field(min_length=1)]


class SmoothStepTable(Table):
    """``[reference]`` with ``kind = "smooth_step"``."""

    kind: Literal["smooth_step"]
    t0: Number = 0.0
    t1: Number = 1.0
    y0: Number = 0.0
    y1: Number = 1.0
    smoothness: Annotated[int, Field(ge=1)] = 3


ReferenceTable = Annotated[SineTable | PolynomialTable | SmoothStepTable, Field(discriminator="kind")]


class SimulationTable(Table):
    """``[simulation]``: horizon, sample period, integration and computation delay."""

    t_final: Positive
    ts: Positive
    substeps: Annotated[int, Field(ge=1)] = 1
    settle: Annotated[float, Field(ge=0)] | None = None  # default: 1 s, or t_final/2 for a horizon of 2 s or less
    x0: list[float] | None = None
    computation_delay: Annotated[int, Field(ge=0)] = 0
    tolerance: Positive | None = None  # of "tracked": default 10 % of x_d's peak-to-peak range
    law_precision: Literal["float64", "float32"] = "float64"  # float32: the law's exported float C steps (its twin)


PerChannel = NonNegative | list[NonNegative]


class SensorTable(Table):
    """``[sensor]``: noise, bias, quantisation, delay; which derivatives are measured and how the rest are estimated."""

    noise_std: PerChannel = 0.0
    seed: Annotated[int, Field(ge=0)] = 0
    bias: float | list[float] = 0.0
    quantization: PerChannel = 0.0
    delay_samples: Annotated[int, Field(ge=0)] = 0
    measured_up_to: Annotated[int, Field(ge=0)] | None = None
    estimator: Literal["difference", "filtered", "levant"] | None = None
    cutoff: Positive | None = None
    L: Positive | None = None


class ActuatorTable(Table):
    """``[actuator]``: limits, rate limit, first-order lag, and which input the law feeds back."""

    limits: Pair | None = None
    rate_limit: Positive | None = None
    lag: NonNegative = 0.0
    feedback: Literal["applied", "commanded"] = "applied"


class SineDisturbanceTable(Table):
    """``[disturbance]`` with ``kind = "sine"``: amplitude·sin(2π·frequency·t + phase)."""

    kind: Literal["sine"]
    amplitude: Number
    frequency: Positive
    phase: Number = 0.0
    channel: Annotated[int, Field(ge=1)] | None = None  # [[disturbance]] of a plant of many channels


class StepDisturbanceTable(Table):
    """``[disturbance]`` with ``kind = "step"``: amplitude from ``time`` on."""

    kind: Literal["step"]
    amplitude: Number
    time: NonNegative = 0.0
    channel: Annotated[int, Field(ge=1)] | None = None  # [[disturbance]] of a plant of many channels


class NoiseDisturbanceTable(Table):
    """``[disturbance]`` with ``kind = "noise"``: band-limited Gaussian noise."""

    kind: Literal["noise"]
    std: NonNegative
    cutoff: Positive
    seed: Annotated[int, Field(ge=0)] = 0
    channel: Annotated[int, Field(ge=1)] | None = None  # [[disturbance]] of a plant of many channels


class FunctionDisturbanceTable(Table):
    """``[disturbance]`` with ``kind = "function"``: a user function d(t), ``module:name``."""

    kind: Literal["function"]
    function: str
    channel: Annotated[int, Field(ge=1)] | None = None  # [[disturbance]] of a plant of many channels


DisturbanceTable = Annotated[
    SineDisturbanceTable | StepDisturbanceTable | NoiseDisturbanceTable | FunctionDisturbanceTable,
    Field(discriminator="kind"),
]


class DistributionTable(Table):
    """One parameter's distribution: uniform (low, high), normal (mean, std) or loguniform (low, high)."""

    dist: Literal["uniform", "normal", "loguniform"]
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: NonNegative | None = None


class VariationTable(Table):
    """``[variation]``: N seeded runs with plant parameters (and ``gain``) drawn from distributions."""

    runs: Annotated[int, Field(ge=1, le=100_000)]
    seed: Annotated[int, Field(ge=0)] = 0
    params: dict[str, DistributionTable]


class PublishedTable(Table):
    """``[published]``: the thesis's values for a shipped case (error ranges lo, hi)."""

    figures: str
    law: str
    position: Pair
    velocity: Pair
    acceleration: Pair | None = None


class ScenarioFile(Table):
    """A whole scenario file."""

    id: str | None = None
    title: str | None = None
    description: str | None = None
    plant: PlantTable
    reference: ReferenceTable | Annotated[list[ReferenceTable], Field(min_length=1)] = Field(default_factory=SineTable)
    controller: dict[str, Any]  # the law's own table, checked by it (mfsmc.controllers.registry)
    simulation: SimulationTable
    sensor: SensorTable | None = None
    actuator: ActuatorTable | None = None
    disturbance: DisturbanceTable | Annotated[list[DisturbanceTable], Field(min_length=1)] | None = None
    variation: VariationTable | None = None
    published: PublishedTable | None = None
