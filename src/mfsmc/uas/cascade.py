"""A quadrotor controller for RotorPy made of mfsmc laws: the classic cascade, each loop one law.

Per sample (Ts = 1/rate):

1. **Position** (x, y, z): one law per axis, x_i'' = f_i + (1/m)·F_i, whose input
   is the world force F the rotors are to give (b̄ = 1/m); f holds gravity,
   drag and wind, read off the last sample by time-delay estimation. F is
   kept within ``max_tilt`` of the vertical.
2. **Attitude**: F and the reference's yaw give the desired attitude R_d
   (as Lee's geometric controller builds it) and the collective thrust
   T = F·R e3; one law per body axis on the attitude error e_R and the body
   rate, ω_i' = f_i + M_i/I_i (b̄ = 1/I_i), gives the moments M.
3. **Mixer**: (T, M) → rotor thrusts → rotor speeds, and, since RotorPy's
   rotors follow their command through a first-order lag τ_m, the speed
   command that brings each rotor to its target in one sample
   (ω_cmd = (ω_target − ω·e^{−Ts/τ})/(1 − e^{−Ts/τ})), within the rotors' limits.

What time-delay estimation needs and RotorPy does not hand over: the
accelerations (backward differences of v and ω), and the input that produced
them — the force and moments *applied*, rebuilt from the measured rotor
speeds (over the last sample, the mean of its ends), not the last command:
with the Crazyflie's 72 ms rotor lag they differ, and a law fed its own
commands diverges there.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from mfsmc.controllers import PID, TDC, IntelligentPID, ModelFreeSMC
from mfsmc.controllers.base import SampledLaw
from mfsmc.controllers.channels import PerChannel
from mfsmc.uas import geometry

LAWS = ("model_free", "tdc", "ipid", "pid")
DEFAULTS: dict[str, float] = {
    "lam_pos": 6.0,  # λ of the position loops (1/s)
    "reaching_pos": 6.0,  # k_s of the position loops (1/s)
    "K_pos": 0.05,  # switching gain of the position loops (m/s², through 1/b̄)
    "lam_att": 20.0,  # λ of the attitude loops
    "reaching_att": 20.0,  # k_s of the attitude loops
    "K_att": 0.5,  # switching gain of the attitude loops (rad/s²)
    "bbar_scale": 1.0,  # b̄ = bbar_scale × (1/m, 1/I_i): the estimate of the input gain, scaled
    "max_tilt": 35.0,  # degrees: the force asked of the rotors is kept within this of the vertical
}


def axis_law(law: str, order: int, lam: float, reaching: float, K: float, bbar: float,
             switching: str = "boundary_layer") -> SampledLaw:
    """One axis's law of the cascade, from the surface slope λ, the reaching gain k_s and b̄.

    The companions get the gains that make them the model-free law without its
    switching term: TDC is exactly that; the intelligent PID gets k_p = λ·k_s,
    k_d = λ + k_s and α = b̄; the PID the same PD on the error through 1/b̄, an
    integral for the steady force it has no estimate of, and no estimate at all.
    """
    if law == "model_free":
        return ModelFreeSMC(order, lam=lam, eta=K, K=K, reaching_gain=reaching, input_gain=bbar, switching=switching)
    if law == "tdc":
        return TDC(order, lam=lam, reaching_gain=reaching, input_gain=bbar)
    if law == "ipid":
        return IntelligentPID(order, alpha=bbar, kp=lam * reaching, kd=lam + reaching)
    if law == "pid":
        return PID(kp=lam * reaching / bbar, ki=0.2 * lam * reaching / bbar, kd=(lam + reaching) / bbar, order=order)
    raise ValueError(f"law must be one of {LAWS}, got {law!r}")


class CascadeController:
    """RotorPy's controller interface, ``update(t, state, flat_output) -> dict``, over mfsmc laws.

    Made by :func:`rotorpy_controller`; the attributes ``position`` and
    ``attitude`` are the two :class:`~mfsmc.PerChannel` laws (x, y, z and
    roll, pitch, yaw).
    """

    def __init__(self, quad_params: Mapping[str, Any], law: str, rate: float, gains: Mapping[str, float],
                 switching: str = "boundary_layer", applied_feedback: Any = True) -> None:  # fmt: skip
        self.ts = 1.0 / rate
        self.mass = float(quad_params["mass"])
        self.inertia = np.array([quad_params["Ixx"], quad_params["Iyy"], quad_params["Izz"]], dtype=np.float64)
        self.k_eta, self.k_m = float(quad_params["k_eta"]), float(quad_params["k_m"])
        self.tau_m = float(quad_params["tau_m"])
        self.speed_limits = (float(quad_params["rotor_speed_min"]), float(quad_params["rotor_speed_max"]))
        rotors = [np.asarray(quad_params["rotor_pos"][k], dtype=np.float64) for k in sorted(quad_params["rotor_pos"])]
        directions = np.asarray(quad_params["rotor_directions"], dtype=np.float64)
        arms = np.array([np.cross(r, [0.0, 0.0, 1.0])[:2] for r in rotors]).T  # (2, rotors): roll and pitch arms
        self.f_to_TM = np.vstack([np.ones(len(rotors)), arms, (self.k_m / self.k_eta) * directions])
        self.TM_to_f = np.linalg.pinv(self.f_to_TM)
        self.law, self.gains = law, dict(gains)
        self.applied_feedback = feedback_loops(applied_feedback)
        g = self.gains
        scale = g["bbar_scale"]
        self.position = PerChannel([axis_law(law, 2, g["lam_pos"], g["reaching_pos"], g["K_pos"], scale / self.mass,
                                             switching) for _ in range(3)])  # fmt: skip
        self.attitude = PerChannel([axis_law(law, 2, g["lam_att"], g["reaching_att"], g["K_att"], scale / i, switching)
                                    for i in self.inertia])  # fmt: skip
        self.decay = float(np.exp(-self.ts / self.tau_m)) if self.tau_m > 0 else 0.0
        self.tan_tilt = float(np.tan(np.radians(self.gains["max_tilt"])))
        self._last: dict[str, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the flight: the next update is a first sample."""
        self.position.reset()
        self.attitude.reset()
        self._last = None

    def tilt_limited(self, F: np.ndarray) -> np.ndarray:
        """The force the position laws ask for, at least a tenth of the weight upwards and within ``max_tilt``
        of the vertical (the laws learn what was applied at the next sample, from the rotor speeds)."""
        out = np.array(F, dtype=np.float64)
        geometry.tilt_limit(out, self.mass, self.tan_tilt)
        return out

    def applied_wrench(self, rotor_speeds: np.ndarray) -> tuple[float, np.ndarray]:
        """The collective thrust (N) and body moments (N·m) the rotors give at these speeds."""
        moments = np.zeros(3)
        thrust = geometry.applied_wrench(np.asarray(rotor_speeds, dtype=np.float64), self.f_to_TM, self.k_eta, moments)
        return thrust, moments

    def update(self, t: float, state: Mapping[str, Any], flat_output: Mapping[str, Any]) -> dict[str, Any]:
        from scipy.spatial.transform import Rotation

        R = np.zeros((3, 3))
        geometry.rotation(np.asarray(state["q"], dtype=np.float64), R)
        x, v, w = (np.asarray(state[k], dtype=np.float64) for k in ("x", "v", "w"))
        thrust, moments = self.applied_wrench(state["rotor_speeds"])
        force = thrust * R[:, 2]  # the world force applied by the rotors
        last = self._last
        acc = np.zeros(3) if last is None else (v - last["v"]) / self.ts
        wdot = np.zeros(3) if last is None else (w - last["w"]) / self.ts
        if last is None:  # the first sample: the wrench applied now
            self.position.set_applied(force)
            self.attitude.set_applied(moments)
        else:  # the input that produced the measured accelerations: the mean applied wrench over the last sample
            if "position" in self.applied_feedback:
                self.position.set_applied(0.5 * (force + last["force"]))
            if "attitude" in self.applied_feedback:
                self.attitude.set_applied(0.5 * (moments + last["moments"]))
        self._last = {"v": v, "w": w, "force": force, "moments": moments}

        xd, vd, ad = (np.asarray(flat_output[k], dtype=np.float64) for k in ("x", "x_dot", "x_ddot"))
        meas = np.column_stack([x, v, acc]).ravel()
        ref = np.column_stack([xd, vd, ad]).ravel()
        F = self.tilt_limited(self.position.step(meas, ref, t=t, dt=self.ts))
        R_des, e_R = np.zeros((3, 3)), np.zeros(3)
        T = geometry.attitude_error(F, float(flat_output["yaw"]), R, R_des, e_R)
        M = self.attitude.step(np.column_stack([e_R, w, wdot]).ravel(), np.zeros(9), t=t, dt=self.ts)
        command = np.zeros(self.f_to_TM.shape[1])  # the speeds that reach the mixer's targets in one sample
        geometry.rotor_commands(T, M, self.TM_to_f, self.k_eta, np.asarray(state["rotor_speeds"], dtype=np.float64),
                                self.decay, *self.speed_limits, command)  # fmt: skip
        return {"cmd_motor_speeds": command, "cmd_motor_thrusts": self.k_eta * command**2, "cmd_thrust": T,
                "cmd_moment": M, "cmd_q": Rotation.from_matrix(R_des).as_quat(), "cmd_w": np.zeros(3),
                "cmd_v": vd, "cmd_acc": F / self.mass}  # fmt: skip


FEEDBACK_LOOPS = ("position", "attitude")


def feedback_loops(applied_feedback: Any) -> frozenset[str]:
    """The loops ``applied_feedback`` names: ``True`` both, ``False`` none, or a collection of loop names.

    Examples
    --------
    >>> sorted(feedback_loops(True)), sorted(feedback_loops(["attitude"]))
    (['attitude', 'position'], ['attitude'])
    """
    if isinstance(applied_feedback, bool | np.bool_):
        return frozenset(FEEDBACK_LOOPS) if applied_feedback else frozenset()
    if isinstance(applied_feedback, str) or not hasattr(applied_feedback, "__iter__"):
        raise ValueError(f"applied_feedback must be True, False or a collection of {FEEDBACK_LOOPS}, "
                         f"got {applied_feedback!r}")  # fmt: skip
    loops = frozenset(applied_feedback)
    if not loops <= set(FEEDBACK_LOOPS):
        raise ValueError(f"applied_feedback names loops of {FEEDBACK_LOOPS}, got {sorted(map(str, loops))}")
    return loops


def rotorpy_controller(quad_params: Mapping[str, Any], law: str = "model_free", rate: float = 100.0,
                       switching: str = "boundary_layer", applied_feedback: Any = True,
                       **options: float) -> CascadeController:  # fmt: skip
    """A RotorPy controller: the cascade of :mod:`mfsmc.uas.cascade`, each loop an mfsmc law.

    Parameters
    ----------
    quad_params : mapping
        RotorPy's vehicle parameters (``rotorpy.vehicles.crazyflie_params.quad_params`` …): the
        mass, inertia and rotor constants set b̄, the mixer and the lag inversion.
    law : {"model_free", "tdc", "ipid", "pid"}
        The law of every loop.
    rate : float
        The rate (Hz) RotorPy calls ``update`` at: its ``Environment(sim_rate=…)``.
    switching : {"boundary_layer", "sign", "sat", "super_twisting"}
        The model-free law's switching function (``law="model_free"``): the boundary layer by
        default, which tracks as the sign does with a fifth of its rotor-speed chatter.
    applied_feedback : bool or collection of {"position", "attitude"}
        The loops whose laws take as u_{k-1} the wrench applied, rebuilt from the measured
        rotor speeds: both (``True``, the default), some, or none (``False``); the others take
        their own last output, as a plain time-delay estimator does (from the wrench applied at
        the first sample). Without it the position loops diverge: the attitude loop and the
        tilt limit stand between the force they ask for and the force applied.
    **options : float
        Overrides of the gains: ``lam_pos``, ``reaching_pos``, ``K_pos``, ``lam_att``,
        ``reaching_att``, ``K_att``, ``bbar_scale``, and ``max_tilt`` (degrees; defaults in ``DEFAULTS``).

    Examples
    --------
    >>> from rotorpy.vehicles.crazyflie_params import quad_params
    >>> ctrl = rotorpy_controller(quad_params)
    >>> round(ctrl.position.channel_laws[2].input_gain, 3), ctrl.attitude.channels   # b̄ = 1/m for z
    (33.333, 3)
    """
    if law not in LAWS:
        raise ValueError(f"law must be one of {LAWS}, got {law!r}")
    if not (isinstance(rate, int | float) and 0 < rate < np.inf):
        raise ValueError(f"rate must be a number of Hz > 0, got {rate!r}")
    unknown = sorted(set(options) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown option(s) {unknown}; the gains are {sorted(DEFAULTS)}")
    for key in ("mass", "Ixx", "Iyy", "Izz", "k_eta", "k_m", "tau_m", "rotor_speed_min", "rotor_speed_max", "rotor_pos",
                "rotor_directions"):  # fmt: skip
        if key not in quad_params:
            raise ValueError(f"quad_params has no {key!r}: give RotorPy's vehicle parameters")
    gains = {**DEFAULTS, **{k: float(v) for k, v in options.items()}}
    for key, value in gains.items():
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{key} must be a finite number > 0, got {value}")
    if switching != "boundary_layer" and law != "model_free":
        raise ValueError(f"switching is the model-free law's; law {law!r} has none")
    return CascadeController(quad_params, law, float(rate), gains, switching, applied_feedback)

