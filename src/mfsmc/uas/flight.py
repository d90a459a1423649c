"""A quadrotor flight in one compiled loop: the vehicle, its sensors and any controller of :mod:`mfsmc.uas.control`.

The sampled semantics of RotorPy's ``Environment``: at t_k = k·Ts the controller reads the measured
state (:mod:`mfsmc.uas.sensing`) and the reference, and the rotor-speed command it returns is held
over [t_k, t_k + Ts) while the vehicle (:class:`~mfsmc.uas.quadrotor.Quadrotor`, RotorPy's model)
moves under it and the wind of that sample. A 30 s flight costs tens of milliseconds where RotorPy's
loop takes seconds, which is what makes seeds, mismatch and maps affordable; the same controllers
fly in RotorPy itself through :class:`RotorPyController`, and the tests hold the two together.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from mfsmc.uas.control.dispatch import KINDS, controller_step
from mfsmc.uas.control.spec import Built
from mfsmc.uas.geometry import rotation
from mfsmc.uas.quadrotor import ROTORS, Q, Quadrotor, advance
from mfsmc.uas.sensing import Sensing

BOX = ((-10.0, 10.0), (-10.0, 10.0), (-1.0, 10.0))  # m: leaving it is a crash


@dataclass(frozen=True)
class Reference:
    """A reference sampled at t_k = k·Ts: position, velocity, acceleration (N, 3), yaw and yaw rate (N,)."""

    t: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    x_ddot: np.ndarray
    yaw: np.ndarray
    yaw_dot: np.ndarray

    @classmethod
    def sample(cls, trajectory: Any, ts: float, t_final: float) -> Reference:
        """Sample a trajectory with RotorPy's interface (``update(t)`` → ``x``, ``x_dot``, ``x_ddot``, ``yaw`` …).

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
        pick = {k: np.array([np.asarray(f.get(k, 0.0), dtype=np.float64) for f in flats])
                for k in ("x", "x_dot", "x_ddot", "yaw", "yaw_dot")}  # fmt: skip
        return cls(t, pick["x"], pick["x_dot"], pick["x_ddot"], pick["yaw"].reshape(-1), pick["yaw_dot"].reshape(-1))

    def packed(self) -> np.ndarray:
        """(N, 11): x_d, ẋ_d, ẍ_d, ψ_d, ψ̇_d: the controllers' ``ref`` rows."""
        return np.column_stack([self.x, self.x_dot, self.x_ddot, self.yaw, self.yaw_dot])


@dataclass(frozen=True)
class Flight:
    """The samples flown (fewer than the reference's when the vehicle crashed and the flight stopped there)."""

    t: np.ndarray
    x: np.ndarray
    q: np.ndarray
    rotor_speeds: np.ndarray
    command: np.ndarray
    reference: Reference
    crashed: bool
    vehicle: Quadrotor

    @property
    def x_ref(self) -> np.ndarray:
        return self.reference.x[: self.t.size]


def fly(vehicle: Quadrotor, controller: Built, reference: Reference, sensing: Sensing, seed: int = 0,
        wind: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0), state: np.ndarray | None = None,
        substeps: int | None = None) -> Flight:  # fmt: skip
    """Fly ``vehicle`` along ``reference`` under ``controller`` and ``sensing``, compiled.

    Parameters
    ----------
    vehicle : Quadrotor
        The plant as it is (its mass, inertia, k_η, τ_m … may differ from the controller's nominal vehicle).
    controller : Built
        Any controller of :mod:`mfsmc.uas.control`, built for the reference's sample rate; its memory is
        copied, so one built controller flies many flights.
    reference : Reference
        Sampled at the controller's period.
    sensing : Sensing
        The motion-capture noise (drawn from ``seed``) and the rotor telemetry, if any.
    seed : int
        The noise's seed.
    wind : sequence of float or numpy.ndarray
        The wind (m/s): one vector, or one per sample (N, 3); it acts through ``vehicle.aero``.
    state : numpy.ndarray, optional
        The state at t = 0 (default: at the reference's start and velocity, level, rotors at hover).
    substeps : int, optional
        RK4 steps per sample (default ``vehicle.substeps(Ts)``).

    Examples
    --------
    >>> from rotorpy.trajectories.hover_traj import HoverTraj
    >>> from mfsmc.uas.scenario import vehicle_params
    >>> from mfsmc.uas.control import CONTROLLERS, Built, Nominal
    >>> from mfsmc.uas.sensing import IDEAL
    >>> params = vehicle_params("hummingbird")
    >>> ctrl = Built.of(CONTROLLERS["model_free"], Nominal(params, 100.0, tau_hat=params["tau_m"]))
    >>> flight = fly(Quadrotor.from_rotorpy(params), ctrl, Reference.sample(HoverTraj(x0=[0.0, 0.0, 1.0]), 0.01, 3.0), IDEAL)
    >>> flight.crashed, float(abs(flight.x - flight.x_ref).max()) < 1e-6
    (False, True)
    """
    ts = controller.nominal.ts
    n = reference.t.shape[0]
    if n < 2 or not np.allclose(np.diff(reference.t), ts, rtol=1e-9, atol=0.0):
        raise ValueError(f"the reference must be sampled at the controller's period {ts:g} s")
    if controller.nominal.rotors != vehicle.rotors:
        raise ValueError(f"the controller mixes {controller.nominal.rotors} rotors, the vehicle has {vehicle.rotors}")
    if controller.nominal.telemetry and sensing.telemetry is None:
        raise ValueError("the controller reads rotor telemetry: give the sensing a Telemetry")
    winds = np.broadcast_to(np.asarray(wind, dtype=np.float64), (n, 3)).copy()
    if not np.all(np.isfinite(winds)):
        raise ValueError("wind must be finite")
    s = vehicle.state(x=reference.x[0], v=reference.x_dot[0]) if state is None else np.array(state, dtype=np.float64)
    if s.shape != (ROTORS + vehicle.rotors,) or not np.all(np.isfinite(s)):
        raise ValueError(f"state must be {ROTORS + vehicle.rotors} finite values, got shape {s.shape}")
    rng = np.random.default_rng(seed)
    noise = sensing.noise(n, 1.0 / ts, rng)
    telemetry = sensing.telemetry
    tel_noise = sensing.telemetry_noise(n, vehicle.rotors, rng)
    every = telemetry.every(1.0 / ts) if telemetry is not None else 1
    quantum = telemetry.quantum if telemetry is not None else 0.0
    v, inertia, inv_inertia, rotors = vehicle.packed()
    rec = {"x": np.full((n, 3), np.nan), "q": np.full((n, 4), np.nan), "rotors": np.full((n, vehicle.rotors), np.nan),
           "command": np.full((n, vehicle.rotors), np.nan)}  # fmt: skip
    with np.errstate(all="ignore"):
        flown = _fly(KINDS[controller.spec.kind], controller.p, controller.memory.copy(), s, v, inertia, inv_inertia, rotors,
                     vehicle.substeps(ts) if substeps is None else int(substeps), ts, reference.packed(), winds, noise,
                     tel_noise, every, quantum, np.array(BOX, dtype=np.float64), rec["x"], rec["q"], rec["rotors"],
                     rec["command"])  # fmt: skip
    return Flight(reference.t[:flown], rec["x"][:flown], rec["q"][:flown], rec["rotors"][:flown], rec["command"][:flown],
                  reference, flown < n, vehicle)  # fmt: skip


@numba.njit(cache=True, error_model="numpy")
def _fly(kind, p, mem, s, v, inertia, inv_inertia, rotors, substeps, ts, refs, winds, noise, tel_noise, every, quantum,
         box, x_rec, q_rec, rotor_rec, cmd_rec):  # fmt: skip
    """The flight's loop; returns the samples flown (fewer than the reference's when the vehicle crashed)."""
    r = rotors.shape[0]
    scratch = np.zeros((6, s.shape[0]))
    meas, command, telemetry = np.zeros(18), np.zeros(r), np.zeros(r)
    R, dR = np.zeros((3, 3)), np.zeros((3, 3))
    for k in range(refs.shape[0]):
        finite = True
        for i in range(s.shape[0]):
            finite = finite and math.isfinite(s[i])
        if not finite or 1.0 - 2.0 * (s[Q] * s[Q] + s[Q + 1] * s[Q + 1]) <= 0.0:
            return k
        for i in range(3):
            if s[i] < box[i, 0] or s[i] > box[i, 1]:
                return k
            x_rec[k, i] = s[i]
        for i in range(4):
            q_rec[k, i] = s[Q + i]
        for j in range(r):
            rotor_rec[k, j] = s[ROTORS + j]
        rotation(s[Q : Q + 4], R)  # the measurement: the truth and its noise, the attitude perturbed on the body side
        rotation(noise[k, 6:10], dR)
        for i in range(3):
            meas[i], meas[3 + i], meas[15 + i] = s[i] + noise[k, i], s[3 + i] + noise[k, 3 + i], s[10 + i] + noise[k, 10 + i]
            for j in range(3):
                meas[6 + 3 * i + j] = R[i, 0] * dR[0, j] + R[i, 1] * dR[1, j] + R[i, 2] * dR[2, j]
        if k % every == 0:  # the ESCs report (read only by controllers built to read them)
            for j in range(r):
                reading = s[ROTORS + j] + tel_noise[k, j]
                telemetry[j] = reading if quantum <= 0.0 else quantum * math.floor(reading / quantum + 0.5)
        controller_step(kind, p, mem, k, meas, refs[k], telemetry, command)
        for j in range(r):
            cmd_rec[k, j] = command[j]
        advance(s, command, winds[k], ts, substeps, v, inertia, inv_inertia, rotors, scratch)
    return refs.shape[0]


class RotorPyController:
    """A controller of :mod:`mfsmc.uas.control` behind RotorPy's interface, ``update(t, state, flat_output) -> dict``.

    The same compiled step as :func:`fly`'s; with ``Environment(mocap=SampledMocap(noise)).run(use_mocap=True)``
    it reads what the compiled flight reads. ``telemetry`` (a function of RotorPy's state) is for
    controllers built to read rotor telemetry.
    """

    def __init__(self, controller: Built) -> None:
        if controller.nominal.telemetry:
            raise ValueError("RotorPy hands a controller no rotor telemetry: fly a telemetry-reading controller compiled")
        self.controller = controller
        self.memory = controller.memory.copy()
        self.k = 0
        self._telemetry = np.zeros(controller.nominal.rotors)

    def update(self, t: float, state: dict[str, Any], flat_output: dict[str, Any]) -> dict[str, Any]:
        from scipy.spatial.transform import Rotation

        R = Rotation.from_quat(state["q"]).as_matrix()
        meas = np.concatenate([state["x"], state["v"], R.ravel(), state["w"]]).astype(np.float64)
        ref = np.concatenate([flat_output["x"], flat_output["x_dot"], flat_output["x_ddot"],
                              [flat_output["yaw"], flat_output.get("yaw_dot", 0.0)]]).astype(np.float64)  # fmt: skip
        command = np.zeros(self.controller.nominal.rotors)
        controller_step(KINDS[self.controller.spec.kind], self.controller.p, self.memory, self.k, meas, ref,
                        self._telemetry, command)  # fmt: skip
        self.k += 1
        k_eta = float(self.controller.nominal.params["k_eta"])
        return {"cmd_motor_speeds": command, "cmd_motor_thrusts": k_eta * command**2, "cmd_thrust": 0.0,
                "cmd_moment": np.zeros(3), "cmd_q": np.array([0.0, 0.0, 0.0, 1.0]), "cmd_w": np.zeros(3),
                "cmd_v": np.zeros(3), "cmd_acc": np.zeros(3)}  # fmt: skip


class SampledWind:
    """RotorPy's wind-profile interface over a sampled wind: RotorPy's loop moves the vehicle over [t_k, t_{k+1})
    under the wind it asks for at t_{k+1}, which is here the k-th sample — the wind of the compiled flight's sample k."""

    def __init__(self, wind: np.ndarray, ts: float) -> None:
        self.wind, self.ts = np.asarray(wind, dtype=np.float64), float(ts)

    def update(self, t: float, position: np.ndarray) -> np.ndarray:
        k = min(max(round(t / self.ts) - 1, 0), self.wind.shape[0] - 1)
        return self.wind[k].copy()


def fly_rotorpy(params: Any, controller: Built, trajectory: Any, t_final: float, sensing: Sensing, seed: int = 0,
                wind: np.ndarray | None = None, state: np.ndarray | None = None, tight: bool = False) -> Flight:  # fmt: skip
    """The flight of :func:`fly`, flown in RotorPy's own ``Environment`` and ``Multirotor`` (``params``: the true
    vehicle's RotorPy parameters), the controller reading the same noise samples through ``use_mocap``.

    ``tight`` integrates RotorPy's vehicle to 1e-11 (DOP853) rather than with its default ``solve_ivp``
    tolerances. A few seconds of computing per second of flight.
    """
    from rotorpy.environments import Environment
    from rotorpy.vehicles.multirotor import Multirotor

    from mfsmc.uas.sensing import SampledMocap

    ts = controller.nominal.ts
    n = round(t_final / ts) + 1
    vehicle = Quadrotor.from_rotorpy(params)
    reference = Reference.sample(trajectory, ts, t_final)
    s = vehicle.state(x=reference.x[0], v=reference.x_dot[0]) if state is None else np.asarray(state, dtype=np.float64)
    start = {"x": s[0:3].copy(), "v": s[3:6].copy(), "q": s[6:10].copy(), "w": s[10:13].copy(), "wind": np.zeros(3),
             "rotor_speeds": s[ROTORS:].copy()}  # fmt: skip
    kwargs = {"integrator_kwargs": {"method": "DOP853", "rtol": 1e-11, "atol": 1e-12}} if tight else {}
    winds = np.zeros((n, 3)) if wind is None else np.asarray(wind, dtype=np.float64)
    noise = sensing.noise(n, 1.0 / ts, np.random.default_rng(seed))
    env = Environment(vehicle=Multirotor(dict(params), initial_state=start, **kwargs), controller=RotorPyController(controller),
                      trajectory=trajectory, wind_profile=SampledWind(winds, ts), sim_rate=1.0 / ts,
                      mocap=SampledMocap(noise))  # fmt: skip
    with np.errstate(all="ignore"):
        r = env.run(t_final=t_final, use_mocap=True, terminate=False, plot=False, animate_bool=False, verbose=False)
    m = min(n, len(r["time"]))
    x, q = np.asarray(r["state"]["x"])[:m], np.asarray(r["state"]["q"])[:m]
    inside = np.all(np.isfinite(x), axis=1) & (1 - 2 * (q[:, 0] ** 2 + q[:, 1] ** 2) > 0)
    for axis, (lo, hi) in enumerate(BOX):
        inside &= (x[:, axis] >= lo) & (x[:, axis] <= hi)
    flown = int(np.argmin(inside)) if not inside.all() else m
    return Flight(reference.t[:flown], x[:flown], q[:flown], np.asarray(r["state"]["rotor_speeds"])[:flown],
                  np.asarray(r["control"]["cmd_motor_speeds"])[:flown], reference, flown < n, vehicle)  # fmt: skip
