"""Incremental nonlinear dynamic inversion (INDI): on the body rates as Smeur et al. (2016) fly it on the
Crazyflie, and on the position as Tal and Karaman (2021) do.

* Position: a_cmd = −K_x ∘ e_x − K_v ∘ e_v + ẍ_d, and the force increment on the filtered one applied:
  F = LPF(F_applied) + m̂·(a_cmd − LPF(a)), within ``max_tilt``; F gives R_d and the thrust T.
* Attitude: ω_ref = −K_att ∘ e_R + (0, 0, ψ̇_d); ν = K_ω ∘ (ω_ref − ω), and the moment increment
  M = LPF(M_applied) + Î·(ν − LPF(ω̇)).
* Mixer: (T, M) → rotor speeds, commanded as they are (INDI leaves the lag to its synchronised filter).

As the Crazyflie's ``controller_indi.c`` does, there is no rotor-speed measurement: the applied
wrench is that of the commands through a first-order actuator model of time constant τ̂ (or the
ESCs' telemetry, as an option), and the same low-pass (first-order, ``cutoff_pos`` and ``cutoff_att``
Hz) is applied to the measured acceleration and to that wrench. This is the same estimate as the
model-free cascade's; INDI has no sliding surface, no switching term, and a linear outer loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numba
import numpy as np

from mfsmc.uas.control.common import (
    M_ACC,
    M_FORCE,
    M_MOMENTS,
    M_WDOT,
    N_IXX,
    N_MASS,
    N_TAN_TILT,
    Nominal,
    advance_rotor_model,
    believed_speeds,
    clip_speeds,
    gains_start,
    lowpass_alpha,
    measured_rotation,
    mix,
    synchronised_estimates,
)
from mfsmc.uas.control.spec import Spec
from mfsmc.uas.geometry import attitude_error, tilt_limit

KNOWS = {
    "state": "motion capture (noisy): x, v, attitude, ω; a and ω̇ by filtered differences",
    "mass": "nominal: the force increment m̂·(a_cmd − a)",
    "inertia": "nominal diagonal: the moment increment Î·(ν − ω̇)",
    "k_eta": "nominal: the mixer and the modelled wrench",
    "k_m": "nominal: the mixer",
    "geometry": "nominal: the mixer",
    "tau_m": "τ̂, its own estimate: the actuator model",
    "rotor speeds": "not measured: its commands through the actuator model (ESC telemetry as an option)",
}
GAINS = ("kx_xy", "kx_z", "kv_xy", "kv_z", "katt_rp", "katt_y", "kw_rp", "kw_y")


def defaults(nominal: Nominal) -> dict[str, float]:
    """The gains before tuning (1/s² and 1/s), the Crazyflie INDI's 8 Hz filter on the rates."""
    return {"kx_xy": 36.0, "kx_z": 36.0, "kv_xy": 12.0, "kv_z": 12.0, "katt_rp": 20.0, "katt_y": 10.0, "kw_rp": 40.0,
            "kw_y": 20.0, "cutoff_pos": 2.0, "cutoff_att": 8.0}  # fmt: skip


def ranges(nominal: Nominal) -> dict[str, tuple[float, float]]:
    top = min(50.0, 0.5 * nominal.rate)
    return {"kx_xy": (1.0, 300.0), "kx_z": (1.0, 300.0), "kv_xy": (1.0, 60.0), "kv_z": (1.0, 60.0),
            "katt_rp": (2.0, 100.0), "katt_y": (1.0, 60.0), "kw_rp": (5.0, 300.0),
            "kw_y": (2.0, 200.0), "cutoff_pos": (0.02, top), "cutoff_att": (0.02, top)}  # fmt: skip


def pack(nominal: Nominal, gains: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """p: nominal block, the gains of ``GAINS``, α_pos, α_att; mem: the estimates' block."""
    for key in (*GAINS, "cutoff_pos", "cutoff_att"):
        if not (gains[key] > 0 and math.isfinite(gains[key])):
            raise ValueError(f"{key} must be a finite number > 0, got {gains[key]}")
    alphas = [lowpass_alpha(gains["cutoff_pos"], nominal.ts), lowpass_alpha(gains["cutoff_att"], nominal.ts)]
    return np.concatenate([nominal.block(), [gains[k] for k in GAINS], alphas]), nominal.memory()


@numba.njit(cache=True, error_model="numpy")
def step(p: np.ndarray, mem: np.ndarray, k: int, meas: np.ndarray, ref: np.ndarray, telemetry: np.ndarray,
         command: np.ndarray) -> None:  # fmt: skip
    r = command.shape[0]
    g = gains_start(r)
    m = p[N_MASS]
    R, R_des = np.empty((3, 3)), np.empty((3, 3))
    measured_rotation(meas, R)
    speeds = believed_speeds(p, mem, telemetry)
    moments, F, M, e_r = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    synchronised_estimates(p, mem, k, meas, R, speeds, p[g + 8], p[g + 9], moments)
    for i in range(3):
        kx, kv = (p[g], p[g + 2]) if i < 2 else (p[g + 1], p[g + 3])
        a_cmd = -kx * (meas[i] - ref[i]) - kv * (meas[3 + i] - ref[3 + i]) + ref[6 + i]
        F[i] = mem[r + M_FORCE + i] + m * (a_cmd - mem[r + M_ACC + i])
    tilt_limit(F, m, p[N_TAN_TILT])
    thrust = attitude_error(F, ref[9], R, R_des, e_r)
    for i in range(3):
        katt, kw = (p[g + 4], p[g + 6]) if i < 2 else (p[g + 5], p[g + 7])
        w_ref = -katt * e_r[i] + (ref[10] if i == 2 else 0.0)
        nu = kw * (w_ref - meas[15 + i])
        M[i] = mem[r + M_MOMENTS + i] + p[N_IXX + i] * (nu - mem[r + M_WDOT + i])
    mix(p, thrust, M, command)
    clip_speeds(p, command)
    advance_rotor_model(p, mem, command)


INDI = Spec("indi", "INDI", "indi", defaults, ranges, pack, KNOWS, True)
