"""What every quadrotor controller of :mod:`mfsmc.uas.control` shares: the nominal vehicle it is told of,
the first-order rotor model, the synchronised low-pass filters, and the compiled interface.

The interface. A controller is a compiled step and two arrays, its parameters ``p`` and its memory
``mem``; at every sample t_k = k·Ts the flight calls::

    step(p, mem, k, meas, ref, telemetry, command)

with ``meas`` the measured state (x 0:3, v 3:6, R row by row 6:15, ω 15:18 — what the sensors give,
never the truth unless the sensing is "ideal"), ``ref`` the reference (x_d 0:3, ẋ_d 3:6, ẍ_d 6:9, ψ_d 9,
ψ̇_d 10), ``telemetry`` the rotor speeds the ESCs report (read only when the controller was built to
read them), and ``command`` the rotor-speed commands it writes, within the rotors' limits.

``p`` starts with the nominal block (layout ``NOMINAL``, then f→(T, M) and its inverse); ``mem``
starts with the block of the estimates (layout ``MEMORY``). What follows each is the controller's own.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from mfsmc.controllers.registry import Layout
from mfsmc.uas.geometry import GRAVITY

NOMINAL = Layout(("mass", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz", "k_eta", "k_m", "speed_min", "speed_max", "tau_hat",
                  "decay_hat", "telemetry", "ts", "tan_tilt"))  # fmt: skip
(N_MASS, N_IXX, N_IYY, N_IZZ, N_IXY, N_IXZ, N_IYZ, N_KETA, N_KM, N_WMIN, N_WMAX, N_TAU, N_DECAY, N_TELEMETRY, N_TS,
 N_TAN_TILT) = range(NOMINAL.size)  # fmt: skip
MEMORY = ("rotor speeds believed (rotors)", "last v (3)", "last ω (3)", "filtered a (3)", "filtered ω̇ (3)",
          "filtered applied force (3)", "filtered applied moments (3)", "last applied force (3)", "last applied moments (3)")
M_LAST_V, M_LAST_W, M_ACC, M_WDOT, M_FORCE, M_MOMENTS, M_LAST_FORCE, M_LAST_MOMENTS = (0, 3, 6, 9, 12, 15, 18, 21)
REQUIRED = ("mass", "Ixx", "Iyy", "Izz", "num_rotors", "rotor_pos", "rotor_directions", "k_eta", "k_m",
            "rotor_speed_min", "rotor_speed_max")  # fmt: skip


@dataclass(frozen=True)
class Nominal:
    """The vehicle a controller is told of: RotorPy's parameters as the controller believes them.

    ``tau_hat`` is the controller's own estimate of the rotors' time constant (s), which its rotor
    model uses; it is never read from the vehicle. ``telemetry`` says whether the controller reads
    the rotor speeds the ESCs report instead of its model's.
    """

    params: Mapping[str, Any]
    rate: float
    tau_hat: float
    telemetry: bool = False
    max_tilt: float = 35.0  # degrees

    def __post_init__(self) -> None:
        missing = [k for k in REQUIRED if k not in self.params]
        if missing:
            raise ValueError(f"quad_params has no {missing}: give RotorPy's vehicle parameters")
        if not (isinstance(self.rate, int | float) and 0 < self.rate < math.inf):
            raise ValueError(f"rate must be a number of Hz > 0, got {self.rate!r}")
        if not (isinstance(self.tau_hat, int | float) and 0 < self.tau_hat < math.inf):
            raise ValueError(f"tau_hat must be a number of seconds > 0, got {self.tau_hat!r}")
        if not (0 < self.max_tilt < 90):
            raise ValueError(f"max_tilt must be between 0 and 90 degrees, got {self.max_tilt!r}")

    @property
    def ts(self) -> float:
        return 1.0 / float(self.rate)

    @property
    def rotors(self) -> int:
        return len(self.params["rotor_pos"])

    def mixer(self) -> tuple[np.ndarray, np.ndarray]:
        """f→(T, M) (4 × rotors: collective thrust, roll, pitch and yaw moments of the rotor thrusts) and its
        pseudo-inverse, in the order of ``rotor_pos``'s keys (as RotorPy's SE3Control builds it)."""
        p = self.params
        rotors = [np.asarray(p["rotor_pos"][k], dtype=np.float64) for k in p["rotor_pos"]]
        arms = np.array([np.cross(r, [0.0, 0.0, 1.0])[:2] for r in rotors]).T
        directions = np.asarray(p["rotor_directions"], dtype=np.float64)
        f_to_tm = np.vstack([np.ones(len(rotors)), arms, (float(p["k_m"]) / float(p["k_eta"])) * directions])
        return f_to_tm, np.linalg.pinv(f_to_tm)

    def hover_speed(self) -> float:
        return math.sqrt(float(self.params["mass"]) * GRAVITY / (self.rotors * float(self.params["k_eta"])))

    def block(self) -> np.ndarray:
        """The nominal block of ``p``: layout ``NOMINAL``, then f→(T, M) (4·rotors) and its inverse (rotors·4)."""
        p = self.params
        head = np.zeros(NOMINAL.size)
        head[[N_MASS, N_IXX, N_IYY, N_IZZ, N_IXY, N_IXZ, N_IYZ, N_KETA, N_KM, N_WMIN, N_WMAX]] = [
            float(p[k]) if k in p else 0.0 for k in ("mass", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz", "k_eta", "k_m",
                                                     "rotor_speed_min", "rotor_speed_max")]  # fmt: skip
        head[N_TAU], head[N_DECAY] = self.tau_hat, math.exp(-self.ts / self.tau_hat)
        head[N_TELEMETRY], head[N_TS] = 1.0 if self.telemetry else 0.0, self.ts
        head[N_TAN_TILT] = math.tan(math.radians(self.max_tilt))
        f_to_tm, tm_to_f = self.mixer()
        return np.concatenate([head, f_to_tm.ravel(), tm_to_f.ravel()])

    def memory(self) -> np.ndarray:
        """The estimates' block of ``mem`` at k = 0: the rotors believed at hover speed, everything else zero."""
        r = self.rotors
        return np.concatenate([np.full(r, self.hover_speed()), np.zeros(24)])


NOMINAL_SIZE = NOMINAL.size


@numba.njit(cache=True, inline="always")
def gains_start(rotors: int) -> int:
    """Where a controller's own parameters start in ``p``."""
    return NOMINAL_SIZE + 8 * rotors


@numba.njit(cache=True, inline="always")
def memory_start(rotors: int) -> int:
    """Where a controller's own memory starts in ``mem``."""
    return rotors + 24


def lowpass_alpha(cutoff: float, ts: float) -> float:
    """The step α of the first-order low-pass y_k = y_{k−1} + α·(v_k − y_{k−1}) of cutoff f_c (Hz): 1 − e^{−2π f_c Ts}
    (mfsmc's filtered difference; ∞ or f_c ≥ 1/Ts passes the signal through)."""
    return 1.0 - math.exp(-2.0 * math.pi * cutoff * ts)


@numba.njit(cache=True, error_model="numpy")
def measured_rotation(meas: np.ndarray, R: np.ndarray) -> None:
    for i in range(3):
        for j in range(3):
            R[i, j] = meas[6 + 3 * i + j]


@numba.njit(cache=True, error_model="numpy")
def wrench(p: np.ndarray, speeds: np.ndarray, moments: np.ndarray) -> float:
    """The collective thrust (returned) and body moments (into ``moments``) the nominal rotors give at ``speeds``."""
    r = speeds.shape[0]
    base = NOMINAL_SIZE
    thrust = 0.0
    for row in range(4):
        total = 0.0
        for j in range(r):
            total += p[base + row * r + j] * (p[N_KETA] * speeds[j] * speeds[j])
        if row == 0:
            thrust = total
        else:
            moments[row - 1] = total
    return thrust


@numba.njit(cache=True, error_model="numpy")
def mix(p: np.ndarray, thrust: float, M: np.ndarray, targets: np.ndarray) -> None:
    """(T, M) → rotor thrusts → the rotor speeds that give them (negative thrusts to zero), into ``targets``."""
    r = targets.shape[0]
    base = NOMINAL_SIZE + 4 * r
    for j in range(r):
        f = p[base + 4 * j] * thrust + p[base + 4 * j + 1] * M[0] + p[base + 4 * j + 2] * M[1] + p[base + 4 * j + 3] * M[2]
        targets[j] = math.sqrt(max(f, 0.0) / p[N_KETA])


@numba.njit(cache=True, error_model="numpy")
def clip_speeds(p: np.ndarray, command: np.ndarray) -> None:
    for j in range(command.shape[0]):
        command[j] = min(max(command[j], p[N_WMIN]), p[N_WMAX])


@numba.njit(cache=True, error_model="numpy")
def believed_speeds(p: np.ndarray, mem: np.ndarray, telemetry: np.ndarray) -> np.ndarray:
    """The rotor speeds the controller works with: the ESCs' telemetry when it reads it, else its rotor model's."""
    if p[N_TELEMETRY] != 0.0:
        return telemetry
    return mem[: telemetry.shape[0]]


@numba.njit(cache=True, error_model="numpy")
def advance_rotor_model(p: np.ndarray, mem: np.ndarray, command: np.ndarray) -> None:
    """The rotor model over the coming sample, exact for a first-order lag of time constant τ̂ under the command held:
    ϖ̂ ← ϖ_cmd + (ϖ̂ − ϖ_cmd)·e^{−Ts/τ̂}, within the limits."""
    d = p[N_DECAY]
    for j in range(command.shape[0]):
        mem[j] = min(max(command[j] + (mem[j] - command[j]) * d, p[N_WMIN]), p[N_WMAX])


@numba.njit(cache=True, error_model="numpy")
def filtered_accelerations(mem: np.ndarray, r: int, k: int, meas: np.ndarray, ts: float, a_pos: float,
                           a_att: float) -> None:  # fmt: skip
    """The accelerations a and ω̇ as backward differences of the measured v and ω, each through a first-order
    low-pass (α = ``a_pos``, ``a_att``), into the memory; zero at k = 0."""
    for i in range(3):
        if k == 0:
            mem[r + M_ACC + i], mem[r + M_WDOT + i] = 0.0, 0.0
        else:
            mem[r + M_ACC + i] += a_pos * ((meas[3 + i] - mem[r + M_LAST_V + i]) / ts - mem[r + M_ACC + i])
            mem[r + M_WDOT + i] += a_att * ((meas[15 + i] - mem[r + M_LAST_W + i]) / ts - mem[r + M_WDOT + i])
        mem[r + M_LAST_V + i], mem[r + M_LAST_W + i] = meas[3 + i], meas[15 + i]


@numba.njit(cache=True, error_model="numpy")
def synchronised_estimates(p: np.ndarray, mem: np.ndarray, k: int, meas: np.ndarray, R: np.ndarray, speeds: np.ndarray,
                           a_pos: float, a_att: float, moments: np.ndarray) -> None:  # fmt: skip
    """The time-delay estimate's two sides, through the same low-pass: the accelerations
    (:func:`filtered_accelerations`) and the wrench that produced them (the believed rotor speeds' force R·T e3
    and moments, over the last sample the mean of its ends). α = ``a_pos`` for the translation, ``a_att`` for
    the rotation."""
    r = speeds.shape[0]
    filtered_accelerations(mem, r, k, meas, p[N_TS], a_pos, a_att)
    thrust = wrench(p, speeds, moments)
    for i in range(3):
        force = thrust * R[i, 2]
        if k == 0:
            mem[r + M_FORCE + i], mem[r + M_MOMENTS + i] = force, moments[i]
        else:
            mean_force = 0.5 * (force + mem[r + M_LAST_FORCE + i])
            mean_moment = 0.5 * (moments[i] + mem[r + M_LAST_MOMENTS + i])
            mem[r + M_FORCE + i] += a_pos * (mean_force - mem[r + M_FORCE + i])
            mem[r + M_MOMENTS + i] += a_att * (mean_moment - mem[r + M_MOMENTS + i])
        mem[r + M_LAST_FORCE + i], mem[r + M_LAST_MOMENTS + i] = force, moments[i]
