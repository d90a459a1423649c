"""A PX4-style cascade: position P → velocity PID → attitude P → body-rate PID, with PX4's structure,
feed-forwards and the ratios of its documented default gains.

* Position: v_sp = K_x ∘ (x_d − x) + ẋ_d (velocity feed-forward); PX4's MPC_XY_P = 0.95, MPC_Z_P = 1.0.
* Velocity: a_sp = K_v ∘ e_v + K_vi ∘ ∫e_v − K_vd ∘ LPF(v̇) + ẍ_d (the derivative on the measurement,
  its low-pass MPC_VELD_LP = 5 Hz); MPC_XY_VEL_P/I/D_ACC = 1.8/0.4/0.2, MPC_Z_VEL_P/I/D_ACC = 4/2/0;
  each integral holds at most g of acceleration. The thrust vector is m̂·(a_sp + g e3), within
  MPC_TILTMAX_AIR = 45°, and gives the desired attitude and the collective thrust.
* Attitude: the rate setpoint ω_sp = −K_att ∘ e_R + (0, 0, ψ̇_d); MC_ROLL_P = MC_PITCH_P = 6.5, MC_YAW_P = 2.8.
* Body rates: α = K_r ∘ e_ω + K_ri ∘ ∫e_ω − K_rd ∘ LPF(ω̇) (derivative on the gyro, its low-pass
  IMU_DGYRO_CUTOFF = 30 Hz, at most a quarter of the rate), the moments Î·α; the ratios of
  MC_ROLLRATE_P/I/D = 0.15/0.2/0.003 and MC_YAWRATE_P/I/D = 0.2/0.1/0; each integral holds at most
  0.3·K_r rad/s² (MC_RR_INT_LIM = 0.3 of the P term's scale).

PX4's rate gains act on normalised torque; here the rate loop's output is an angular acceleration
(1/s for K_r) multiplied by the nominal inertia, so the ratios carry over and the scale is tuned.
As PX4 users tune it, the search moves one scale per loop (position, velocity, attitude) and the
roll/pitch rate gain K_r (with I and D in PX4's ratios), and nothing else.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numba
import numpy as np

from mfsmc.uas.control.common import (
    M_ACC,
    M_WDOT,
    N_IXX,
    N_MASS,
    N_TS,
    Nominal,
    clip_speeds,
    filtered_accelerations,
    gains_start,
    lowpass_alpha,
    measured_rotation,
    memory_start,
    mix,
)
from mfsmc.uas.control.spec import Spec
from mfsmc.uas.geometry import GRAVITY, attitude_error, tilt_limit

KNOWS = {
    "state": "motion capture (noisy): x, v, attitude, ω; v̇ and ω̇ by filtered differences (D terms)",
    "mass": "nominal: the hover thrust (the velocity integral takes up the rest)",
    "inertia": "nominal diagonal: the rate loop's moments Î·α",
    "k_eta": "nominal: the mixer",
    "k_m": "nominal: the mixer",
    "geometry": "nominal: the mixer",
    "tau_m": "not used",
    "rotor speeds": "not used",
}
PX4 = {"pos_p": (0.95, 0.95, 1.0), "vel_p": (1.8, 1.8, 4.0), "vel_i": (0.4, 0.4, 2.0), "vel_d": (0.2, 0.2, 0.0),
       "att_p": (6.5, 6.5, 2.8), "rate_p": (0.15, 0.15, 0.2), "rate_i": (0.2, 0.2, 0.1), "rate_d": (0.003, 0.003, 0.0),
       "veld_lp": 5.0, "dgyro_cutoff": 30.0, "tilt_max": 45.0}  # fmt: skip  # PX4's documented defaults


def defaults(nominal: Nominal) -> dict[str, float]:
    """Scales of PX4's defaults per loop (1 = PX4's), and the roll/pitch rate gain K_r (1/s)."""
    return {"scale_pos": 1.0, "scale_vel": 1.0, "scale_att": 1.0, "rate_p": 20.0}


def ranges(nominal: Nominal) -> dict[str, tuple[float, float]]:
    return {"scale_pos": (0.25, 32.0), "scale_vel": (0.25, 8.0), "scale_att": (0.25, 8.0),
            "rate_p": (2.0, 300.0)}  # fmt: skip


def pack(nominal: Nominal, gains: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """p: nominal block, then K_x, K_v, K_vi, K_vd, K_att, K_r, K_ri, K_rd (3 each), α_v, α_ω, tan(tilt max);
    mem: the estimates' block, ∫e_v, ∫e_ω."""
    for key in ("scale_pos", "scale_vel", "scale_att", "rate_p"):
        if not (gains[key] > 0 and math.isfinite(gains[key])):
            raise ValueError(f"{key} must be a finite number > 0, got {gains[key]}")
    rate = gains["rate_p"] / PX4["rate_p"][0]  # the normalised gains' scale in 1/s
    vectors = [np.multiply(PX4["pos_p"], gains["scale_pos"])]
    vectors += [np.multiply(PX4[k], gains["scale_vel"]) for k in ("vel_p", "vel_i", "vel_d")]
    vectors += [np.multiply(PX4["att_p"], gains["scale_att"])]
    vectors += [np.multiply(PX4[k], rate) for k in ("rate_p", "rate_i", "rate_d")]
    cutoff = min(PX4["dgyro_cutoff"], 0.25 * nominal.rate)
    tail = [lowpass_alpha(PX4["veld_lp"], nominal.ts), lowpass_alpha(cutoff, nominal.ts), math.tan(math.radians(PX4["tilt_max"]))]
    return np.concatenate([nominal.block(), *vectors, tail]), np.concatenate([nominal.memory(), np.zeros(6)])


@numba.njit(cache=True, error_model="numpy")
def step(p: np.ndarray, mem: np.ndarray, k: int, meas: np.ndarray, ref: np.ndarray, telemetry: np.ndarray,
         command: np.ndarray) -> None:  # fmt: skip
    r = command.shape[0]
    g, m0 = gains_start(r), memory_start(r)
    ts, m = p[N_TS], p[N_MASS]
    kx, kv, kvi, kvd, katt, kr, kri, krd = g, g + 3, g + 6, g + 9, g + 12, g + 15, g + 18, g + 21
    filtered_accelerations(mem, r, k, meas, ts, p[g + 24], p[g + 25])
    F, e_r, M = np.empty(3), np.empty(3), np.empty(3)
    R, R_des = np.empty((3, 3)), np.empty((3, 3))
    measured_rotation(meas, R)
    for i in range(3):
        e_v = p[kx + i] * (ref[i] - meas[i]) + ref[3 + i] - meas[3 + i]
        if p[kvi + i] > 0.0:
            most = GRAVITY / p[kvi + i]
            mem[m0 + i] = min(max(mem[m0 + i] + e_v * ts, -most), most)
        a_sp = p[kv + i] * e_v + p[kvi + i] * mem[m0 + i] - p[kvd + i] * mem[r + M_ACC + i] + ref[6 + i]
        F[i] = m * (a_sp + (GRAVITY if i == 2 else 0.0))
    tilt_limit(F, m, p[g + 26])
    thrust = attitude_error(F, ref[9], R, R_des, e_r)
    for i in range(3):
        e_w = -p[katt + i] * e_r[i] + (ref[10] if i == 2 else 0.0) - meas[15 + i]
        if p[kri + i] > 0.0:
            most = 0.3 * p[kr + i] / p[kri + i]
            mem[m0 + 3 + i] = min(max(mem[m0 + 3 + i] + e_w * ts, -most), most)
        alpha = p[kr + i] * e_w + p[kri + i] * mem[m0 + 3 + i] - p[krd + i] * mem[r + M_WDOT + i]
        M[i] = p[N_IXX + i] * alpha
    mix(p, thrust, M, command)
    clip_speeds(p, command)


PX4_CASCADE = Spec("px4", "PX4-style cascade", "px4", defaults, ranges, pack, KNOWS)
