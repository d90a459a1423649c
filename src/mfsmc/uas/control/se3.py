"""RotorPy's ``SE3Control`` (Lee's geometric controller), compiled, with the integral term its users add.

The force F = m·(−k_p ∘ e_x − k_d ∘ e_v − k_i ∘ ∫e_x + ẍ_d + g e3), the thrust T = F·R e3, the desired
attitude R_d from F and ψ_d, and the moments M = I·(−k_R e_R − k_ω (ω − ω_d)) + ω × Iω, mixed to rotor
speeds ϖ = sign(f)·√(|f|/k_η) and commanded as they are: as RotorPy's source computes them (a test
holds the two to 1e-12). The integral of the position error is held within ±0.5·g/k_i per axis (it can
carry half the weight), and ``k_i = 0`` with RotorPy's gains is RotorPy's controller itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numba
import numpy as np

from mfsmc.uas.control.common import (
    N_IXX,
    N_IXY,
    N_IXZ,
    N_IYY,
    N_IYZ,
    N_IZZ,
    N_KETA,
    N_MASS,
    N_TS,
    NOMINAL_SIZE,
    Nominal,
    clip_speeds,
    gains_start,
    measured_rotation,
    memory_start,
)
from mfsmc.uas.control.spec import Spec
from mfsmc.uas.geometry import GRAVITY, attitude_error

KNOWS = {
    "state": "motion capture (noisy): x, v, attitude, ω",
    "mass": "nominal: the feed-forward of the weight and of ẍ_d",
    "inertia": "nominal, full matrix: M = I·(…) + ω × Iω",
    "k_eta": "nominal: the mixer",
    "k_m": "nominal: the mixer",
    "geometry": "nominal: the mixer",
    "tau_m": "not used",
    "rotor speeds": "not used",
}
GAINS = ("kp_xy", "kp_z", "kd_xy", "kd_z", "ki_xy", "ki_z", "kp_att", "kd_att")


def rotorpy_defaults(nominal: Nominal) -> dict[str, float]:
    """RotorPy's own gains (kp 6.5/6.5/15, kd 4/4/9, the vehicle's kp_att and kd_att or 310 and 57), no integral."""
    p = nominal.params
    return {"kp_xy": 6.5, "kp_z": 15.0, "kd_xy": 4.0, "kd_z": 9.0, "ki_xy": 0.0, "ki_z": 0.0,
            "kp_att": float(p.get("kp_att", 310.0)), "kd_att": float(p.get("kd_att", 57.0))}  # fmt: skip


def defaults(nominal: Nominal) -> dict[str, float]:
    """The starting point of the tuned SE3: RotorPy's gains with an integral term."""
    return {**rotorpy_defaults(nominal), "ki_xy": 2.0, "ki_z": 4.0}


def ranges(nominal: Nominal) -> dict[str, tuple[float, float]]:
    return {"kp_xy": (2.0, 100.0), "kp_z": (2.0, 100.0), "kd_xy": (1.0, 30.0), "kd_z": (1.0, 30.0),
            "ki_xy": (0.1, 100.0), "ki_z": (0.1, 100.0), "kp_att": (30.0, 3000.0),
            "kd_att": (5.0, 200.0)}  # fmt: skip


def pack(nominal: Nominal, gains: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """p: nominal block, the gains in the order of ``GAINS``; mem: the estimates' block (unused), ∫e_x."""
    for key in GAINS:
        if not (gains[key] >= 0 and math.isfinite(gains[key])):
            raise ValueError(f"{key} must be a finite number >= 0, got {gains[key]}")
    return (np.concatenate([nominal.block(), [gains[k] for k in GAINS]]),
            np.concatenate([nominal.memory(), np.zeros(3)]))  # fmt: skip


@numba.njit(cache=True, error_model="numpy")
def step(p: np.ndarray, mem: np.ndarray, k: int, meas: np.ndarray, ref: np.ndarray, telemetry: np.ndarray,
         command: np.ndarray) -> None:  # fmt: skip
    r = command.shape[0]
    g, m0 = gains_start(r), memory_start(r)
    m = p[N_MASS]
    F, e_r, M, TM = np.empty(3), np.empty(3), np.empty(3), np.empty(4)
    R, R_des = np.empty((3, 3)), np.empty((3, 3))
    measured_rotation(meas, R)
    for i in range(3):
        kp, kd, ki = (p[g], p[g + 2], p[g + 4]) if i < 2 else (p[g + 1], p[g + 3], p[g + 5])
        e = meas[i] - ref[i]
        if ki > 0.0:
            most = 0.5 * GRAVITY / ki
            mem[m0 + i] = min(max(mem[m0 + i] + e * p[N_TS], -most), most)
        F[i] = m * (-kp * e - kd * (meas[3 + i] - ref[3 + i]) - ki * mem[m0 + i] + ref[6 + i] + (GRAVITY if i == 2 else 0.0))
    TM[0] = attitude_error(F, ref[9], R, R_des, e_r)
    w0, w1, w2 = meas[15], meas[16], meas[17]
    ixx, iyy, izz, ixy, ixz, iyz = p[N_IXX], p[N_IYY], p[N_IZZ], p[N_IXY], p[N_IXZ], p[N_IYZ]
    for i in range(3):
        M[i] = -p[g + 6] * e_r[i] - p[g + 7] * (meas[15 + i] - (ref[10] if i == 2 else 0.0))
    h0, h1, h2 = ixx * w0 + ixy * w1 + ixz * w2, ixy * w0 + iyy * w1 + iyz * w2, ixz * w0 + iyz * w1 + izz * w2
    TM[1] = ixx * M[0] + ixy * M[1] + ixz * M[2] + (w1 * h2 - w2 * h1)
    TM[2] = ixy * M[0] + iyy * M[1] + iyz * M[2] + (w2 * h0 - w0 * h2)
    TM[3] = ixz * M[0] + iyz * M[1] + izz * M[2] + (w0 * h1 - w1 * h0)
    base = NOMINAL_SIZE + 4 * r
    for j in range(r):
        f = p[base + 4 * j] * TM[0] + p[base + 4 * j + 1] * TM[1] + p[base + 4 * j + 2] * TM[2] + p[base + 4 * j + 3] * TM[3]
        command[j] = math.copysign(math.sqrt(abs(f) / p[N_KETA]), f)
    clip_speeds(p, command)


SE3 = Spec("se3", "SE3Control, tuned", "se3", defaults, ranges, pack, KNOWS)
SE3_ROTORPY = Spec("se3_rotorpy", "SE3Control, RotorPy's gains", "se3", rotorpy_defaults, lambda n: {}, pack, KNOWS)
