"""mfsmc: the model-free sliding mode controller, its plants and a fast sampled simulator.

The controller needs no model of the plant, only its order n and
measurements of x, ẋ, …, x^(n): it reads the unknown dynamics off the last
sample (time-delay estimation) and adds a switching term, or a boundary layer
against chattering.

Examples
--------
>>> import mfsmc
>>> ctrl = mfsmc.ModelFreeSMC(order=1, lam=20.0, eta=0.1, reaching_gain=20.0)
>>> r = mfsmc.simulate(mfsmc.first_order_linear(), ctrl, mfsmc.Sine(), t_final=2.0, ts=1e-4)
>>> r.metrics["max_abs_error"][0] < 2e-5   # the quasi-sliding band: about K·Ts
True
"""

from mfsmc._jit import PerformanceWarning
from mfsmc._version import __version__
from mfsmc.actuators import Actuator
from mfsmc.controllers import (
    LAWS,
    PID,
    TDC,
    BoundaryLayer,
    ComputedTorque,
    ConstantInput,
    IntelligentPID,
    LawKind,
    Layout,
    ModelFreeSMC,
    SampledLaw,
    Saturation,
    Sign,
    SlotineSMC,
    Terms,
    register,
    slotine_li_example,
)
from mfsmc.controllers.channels import PerChannel
from mfsmc.controllers.inverse_dynamics import InverseDynamics
from mfsmc.controllers.tde import MatrixTDEMargin, TDEMargin, TDEStabilityWarning, propose_input_gain, tde_margin
from mfsmc.deploy import export_c
from mfsmc.disturbances import BandLimitedNoise, FunctionDisturbance, SineDisturbance, StepDisturbance
from mfsmc.plants import (
    BUILTIN_PLANTS,
    FMUPlant,
    MujocoPlant,
    Plant,
    SimulatorPlant,
    builtin_plant,
    first_order_linear,
    first_order_nonlinear,
    mck_linear,
    mck_nonlinear,
    slotine,
    two_link_arm,
)
from mfsmc.references import FunctionReference, Polynomial, Reference, Sine, SmoothStep
from mfsmc.sensors import BackwardDifference, FilteredDifference, Levant, Sensor, levant_differentiate
from mfsmc.simulation import METRIC_KEYS, SimulationResult, simulate
from mfsmc.simulation.failure import Failure, UserFunctionError
from mfsmc.simulation.result import MultiChannelResult
from mfsmc.tuning import InputGainEstimate, estimate_input_gain

__all__ = [
    "BUILTIN_PLANTS",
    "METRIC_KEYS",
    "Actuator",
    "BackwardDifference",
    "BandLimitedNoise",
    "BoundaryLayer",
    "FilteredDifference",
    "FunctionDisturbance",
    "Levant",
    "Sensor",
    "SineDisturbance",
    "StepDisturbance",
    "TDEMargin",
    "TDEStabilityWarning",
    "levant_differentiate",
    "tde_margin",
    "propose_input_gain",
    "estimate_input_gain",
    "export_c",
    "InputGainEstimate",
    "MatrixTDEMargin",
    "MultiChannelResult",
    "ConstantInput",
    "FunctionReference",
    "LAWS",
    "PID",
    "PerChannel",
    "InverseDynamics",
    "TDC",
    "ComputedTorque",
    "IntelligentPID",
    "LawKind",
    "Layout",
    "SampledLaw",
    "Terms",
    "register",
    "ModelFreeSMC",
    "PerformanceWarning",
    "UserFunctionError",
    "Failure",
    "FMUPlant",
    "MujocoPlant",
    "Plant",
    "SimulatorPlant",
    "Polynomial",
    "Reference",
    "Saturation",
    "Sign",
    "SimulationResult",
    "SlotineSMC",
    "Sine",
    "SmoothStep",
    "__version__",
    "builtin_plant",
    "first_order_linear",
    "first_order_nonlinear",
    "mck_linear",
    "mck_nonlinear",
    "simulate",
    "slotine",
    "slotine_li_example",
    "two_link_arm",
]
