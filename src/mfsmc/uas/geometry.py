"""The quadrotor controllers' geometry, compiled once: what every controller of :mod:`mfsmc.uas.control`
computes around its laws.

Attitude from a unit quaternion, the tilt limit on the force the position laws ask for, the
desired attitude and its error (as Lee's geometric controller builds them); the mixer and the
rotor model are in :mod:`mfsmc.uas.control.common`. Each writes into arrays the caller owns.
"""

from __future__ import annotations

import math

import numba
import numpy as np

GRAVITY = 9.81  # m/s², RotorPy's


@numba.njit(cache=True, error_model="numpy")
def rotation(q: np.ndarray, R: np.ndarray) -> None:
    """R (3×3) of the quaternion q = (i, j, k, w), SciPy's order, normalised first (as SciPy's ``from_quat``)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    qi, qj, qk, qw = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (qj * qj + qk * qk), 2 * (qi * qj - qk * qw), 2 * (qi * qk + qj * qw)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (qi * qj + qk * qw), 1 - 2 * (qi * qi + qk * qk), 2 * (qj * qk - qi * qw)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (qi * qk - qj * qw), 2 * (qj * qk + qi * qw), 1 - 2 * (qi * qi + qj * qj)


@numba.njit(cache=True, error_model="numpy")
def tilt_limit(F: np.ndarray, mass: float, tan_tilt: float) -> None:
    """F in place: at least a tenth of the weight upwards, within the tilt whose tangent is ``tan_tilt``."""
    up = max(F[2], 0.1 * mass * GRAVITY)
    side = math.hypot(F[0], F[1])
    most = up * tan_tilt
    scale = 1.0 if side <= most else most / side
    F[0], F[1], F[2] = F[0] * scale, F[1] * scale, up


@numba.njit(cache=True, error_model="numpy")
def attitude_error(F: np.ndarray, yaw: float, R: np.ndarray, R_des: np.ndarray, e_r: np.ndarray) -> float:
    """The desired attitude R_d (body z along F, heading ``yaw``), e_R = ½·vee(R_dᵀR − RᵀR_d) into ``e_r``;
    returns the collective thrust F·R e3."""
    norm = math.sqrt(F[0] ** 2 + F[1] ** 2 + F[2] ** 2)
    b3x, b3y, b3z = F[0] / norm, F[1] / norm, F[2] / norm
    cx, cy = math.cos(yaw), math.sin(yaw)
    b2x, b2y, b2z = -b3z * cy, b3z * cx, b3x * cy - b3y * cx  # b3 × (cos ψ, sin ψ, 0)
    nb = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    b2x, b2y, b2z = b2x / nb, b2y / nb, b2z / nb
    R_des[0, 0], R_des[1, 0], R_des[2, 0] = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x
    R_des[0, 1], R_des[1, 1], R_des[2, 1] = b2x, b2y, b2z
    R_des[0, 2], R_des[1, 2], R_des[2, 2] = b3x, b3y, b3z
    e_r[0] = -0.5 * (_dot_cols(R_des, R, 1, 2) - _dot_cols(R, R_des, 1, 2))
    e_r[1] = 0.5 * (_dot_cols(R_des, R, 0, 2) - _dot_cols(R, R_des, 0, 2))
    e_r[2] = -0.5 * (_dot_cols(R_des, R, 0, 1) - _dot_cols(R, R_des, 0, 1))
    return F[0] * R[0, 2] + F[1] * R[1, 2] + F[2] * R[2, 2]


@numba.njit(cache=True, inline="always", error_model="numpy")
def _dot_cols(A: np.ndarray, B: np.ndarray, i: int, j: int) -> float:  # (AᵀB)[i, j]
    return A[0, i] * B[0, j] + A[1, i] * B[1, j] + A[2, i] * B[2, j]
