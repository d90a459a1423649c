"""The model-free cascade flying the compiled quadrotor, the whole flight in one compiled loop.

:func:`fly_compiled` runs what :class:`~mfsmc.uas.CascadeController` does in RotorPy — the
same laws, with their parameters and memory taken from the controller object, the same
estimates, tilt limit, mixer and lag inversion — against :class:`~mfsmc.uas.quadrotor.Quadrotor`
in the sampled semantics of RotorPy's ``Environment``: at t_k the controller reads the state and
the reference, and the rotor-speed command it returns is held over [t_k, t_k + Ts). A flight of
10 s costs milliseconds, where RotorPy's loop takes seconds: fast enough to map where the
cascade breaks (:mod:`mfsmc.uas.lag_map`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numba
import numpy as np

from mfsmc.controllers.law import model_free_step
from mfsmc.uas.bench import BOX, position_errors
from mfsmc.uas.cascade import CascadeController
from mfsmc.uas.geometry import applied_wrench, attitude_error, rotation, rotor_commands, tilt_limit
from mfsmc.uas.quadrotor import ROTORS, Q, Quadrotor, V, W, advance


@dataclass(frozen=True)
class Reference:
    """A reference sampled at t_k = k·Ts: position, velocity, acceleration (N, 3) and yaw (N,)."""

    t: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    x_ddot: np.ndarray
    yaw: np.ndarray

    @classmethod
    def sample(cls, trajectory: Any, ts: float, t_final: float) -> Reference:
        """Sample a trajectory with RotorPy's interface (``update(t)`` → ``x``, ``x_dot``, ``x_ddot``, ``yaw``).

        Examples
        --------
        >>> from rotorpy.trajectories.hover_traj import HoverTraj
        >>> ref = Reference.sample(HoverTraj(x0=[0.0, 0.0, 1.0]), 0.01, 1.0)
        >>> ref.x.shape, float(ref.t[-1])
        ((101, 3), 1.0)
        """
        if not (math.isfinite(ts) and ts > 0):
            raise ValueError(f"ts must be a finite number > 0, got {ts}")
        if not (math.isfinite(t_final) and t_final >= ts):
            raise ValueError(f"t_final must be a finite number >= ts, got {t_final}")
        t = np.arange(round(t_final / ts) + 1) * ts
        flats = [trajectory.update(float(tk)) for tk in t]
        pick = {k: np.array([np.asarray(f[k], dtype=np.float64) for f in flats]) for k in ("x", "x_dot", "x_ddot", "yaw")}
        return cls(t, pick["x"], pick["x_dot"], pick["x_ddot"], pick["yaw"].reshape(-1))


@dataclass(frozen=True)
class CompiledFlight:
    """A flight of the compiled quadrotor: the samples flown, and whether it crashed (stopped there)."""

    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    rotor_speeds: np.ndarray
    crashed: bool

    @cached_property
    def _errors(self) -> tuple[float | None, float | None]:
        return position_errors(self.t, self.x, self.x_ref, self.crashed)

    @property
    def rms_position_error(self) -> float | None:
        """RMS distance to the reference over t ≥ 2 s (m); ``None`` when it crashed."""
        return self._errors[0]

    @property
    def max_position_error(self) -> float | None:
        """The largest distance to the reference over t ≥ 2 s (m); ``None`` when it crashed."""
        return self._errors[1]


def fly_compiled(vehicle: Quadrotor, controller: CascadeController, reference: Reference,
                 state: np.ndarray | None = None, wind: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
                 substeps: int | None = None) -> CompiledFlight:  # fmt: skip
    """Fly ``vehicle`` along ``reference`` under ``controller``, compiled; the controller is left untouched.

    Parameters
    ----------
    vehicle : Quadrotor
        The plant (its mass, rotor lag … may differ from what the controller was built from).
    controller : CascadeController
        A cascade of sliding mode laws (``law="model_free"`` or ``"tdc"``); its rate is the
        sample rate, and its laws start from their memory at k = 0.
    reference : Reference
        Sampled at the controller's period.
    state : numpy.ndarray, optional
        The state at t = 0 (:meth:`Quadrotor.state`); default at the reference's start, at its
        velocity, level, rotors at hover speed.
    wind : sequence of float or numpy.ndarray
        The wind (m/s): one vector, or one per sample (N, 3). It acts through ``vehicle.aero``.
    substeps : int, optional
        RK4 steps per sample (default ``vehicle.substeps(Ts)``).

    Examples
    --------
    >>> from rotorpy.vehicles.hummingbird_params import quad_params
    >>> from rotorpy.trajectories.hover_traj import HoverTraj
    >>> from mfsmc.uas import rotorpy_controller
    >>> ctrl = rotorpy_controller(quad_params)
    >>> flight = fly_compiled(Quadrotor.from_rotorpy(quad_params), ctrl,
    ...                       Reference.sample(HoverTraj(x0=[0.0, 0.0, 1.0]), ctrl.ts, 3.0))
    >>> flight.crashed, flight.rms_position_error < 1e-6
    (False, True)
    """
    laws = list(controller.position.channel_laws) + list(controller.attitude.channel_laws)
    if any(law.compiled_step is not model_free_step for law in laws):
        raise ValueError(f"the compiled flight runs the sliding mode laws (model_free, tdc); the cascade has {controller.law!r}")
    ts = controller.ts
    if reference.t.shape[0] < 2 or not np.allclose(np.diff(reference.t), ts, rtol=1e-9, atol=0.0):
        raise ValueError(f"the reference must be sampled at the controller's period {ts:g} s")
    n = reference.t.shape[0]
    winds = np.broadcast_to(np.asarray(wind, dtype=np.float64), (n, 3)).copy()
    if not np.all(np.isfinite(winds)):
        raise ValueError("wind must be finite")
    s = vehicle.state(x=reference.x[0], v=reference.x_dot[0]) if state is None else np.array(state, dtype=np.float64)
    if s.shape != (ROTORS + vehicle.rotors,):
        raise ValueError(f"state must have {ROTORS + vehicle.rotors} values, got shape {s.shape}")
    if controller.f_to_TM.shape[1] != vehicle.rotors:
        raise ValueError(f"the controller mixes {controller.f_to_TM.shape[1]} rotors, the vehicle has {vehicle.rotors}")
    p = np.array([law.parameters for law in laws])
    memory = np.array([law.initial_state() for law in laws])
    v, inertia, inv_inertia, rotors = vehicle.packed()
    x_rec = np.full((n, 3), np.nan)
    rotor_rec = np.full((n, vehicle.rotors), np.nan)
    lo, hi = controller.speed_limits
    box = np.array(BOX, dtype=np.float64)
    with np.errstate(all="ignore"):
        flown = _fly(s, v, inertia, inv_inertia, rotors, vehicle.substeps(ts) if substeps is None else int(substeps),
                     p, memory, controller.f_to_TM, controller.TM_to_f, controller.mass, controller.k_eta,
                     controller.decay, lo, hi, math.tan(math.radians(controller.gains["max_tilt"])),
                     "position" in controller.applied_feedback, "attitude" in controller.applied_feedback, ts,
                     reference.x, reference.x_dot, reference.x_ddot, reference.yaw, winds, box, x_rec, rotor_rec)  # fmt: skip
    return CompiledFlight(reference.t[:flown], x_rec[:flown], reference.x[:flown], rotor_rec[:flown], flown < n)


@numba.njit(cache=True, error_model="numpy")
def _fly(s, v, inertia, inv_inertia, rotors, substeps, p, memory, f_to_tm, tm_to_f, c_mass, c_k_eta, decay, lo, hi,
         tan_tilt, feedback_position, feedback_attitude, ts, ref_x, ref_v, ref_a, ref_yaw, winds, box, x_rec, rotor_rec):  # fmt: skip
    """The flight's loop: :meth:`CascadeController.update` sample by sample, its geometry the same compiled
    functions; returns the samples flown (fewer than the reference's when the vehicle crashed)."""
    n_rotors = rotors.shape[0]
    scratch = np.zeros((6, s.shape[0]))
    meas, ref = np.zeros(3), np.zeros(3)
    force, moments, last_force, last_moments = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    last_v, last_w = np.zeros(3), np.zeros(3)
    F, M, e_r = np.zeros(3), np.zeros(3), np.zeros(3)
    R, R_des = np.zeros((3, 3)), np.zeros((3, 3))
    command = np.zeros(n_rotors)
    for k in range(ref_x.shape[0]):
        t = k * ts
        finite = True
        for i in range(s.shape[0]):
            finite = finite and math.isfinite(s[i])
        if not finite or 1.0 - 2.0 * (s[Q] * s[Q] + s[Q + 1] * s[Q + 1]) <= 0.0:
            return k
        for i in range(3):
            if s[i] < box[i, 0] or s[i] > box[i, 1]:
                return k
            x_rec[k, i] = s[i]
        for j in range(n_rotors):
            rotor_rec[k, j] = s[ROTORS + j]
        rotation(s[Q : Q + 4], R)
        thrust = applied_wrench(s[ROTORS:], f_to_tm, c_k_eta, moments)  # what the rotors apply now
        for i in range(3):
            force[i] = thrust * R[i, 2]
        for i in range(3):  # the position laws: x_i'' = f_i + F_i/m
            if k == 0:
                memory[i, 0] = force[i]
            elif feedback_position:
                memory[i, 0] = 0.5 * (force[i] + last_force[i])
            meas[0], meas[1], meas[2] = s[i], s[V + i], 0.0 if k == 0 else (s[V + i] - last_v[i]) / ts
            ref[0], ref[1], ref[2] = ref_x[k, i], ref_v[k, i], ref_a[k, i]
            F[i] = model_free_step(p[i], memory[i], meas, ref, t, ts)
        tilt_limit(F, c_mass, tan_tilt)
        thrust = attitude_error(F, ref_yaw[k], R, R_des, e_r)
        for i in range(3):  # the attitude laws: ω_i' = f_i + M_i/I_i
            a = 3 + i
            if k == 0:
                memory[a, 0] = moments[i]
            elif feedback_attitude:
                memory[a, 0] = 0.5 * (moments[i] + last_moments[i])
            meas[0], meas[1], meas[2] = e_r[i], s[W + i], 0.0 if k == 0 else (s[W + i] - last_w[i]) / ts
            ref[0], ref[1], ref[2] = 0.0, 0.0, 0.0
            M[i] = model_free_step(p[a], memory[a], meas, ref, t, ts)
        for i in range(3):
            last_v[i], last_w[i] = s[V + i], s[W + i]
            last_force[i], last_moments[i] = force[i], moments[i]
        rotor_commands(thrust, M, tm_to_f, c_k_eta, s[ROTORS:], decay, lo, hi, command)
        advance(s, command, winds[k], ts, substeps, v, inertia, inv_inertia, rotors, scratch)
    return ref_x.shape[0]
