"""The model-free cascade: each loop of the classic quadrotor cascade one model-free sliding mode law.

Per sample (Ts = 1/rate):

1. **Position** (x, y, z): one law per axis, x_i'' = f_i + (1/m)·F_i, whose input is the world force F
   the rotors are to give (b̄ = bbar_scale/m); f holds gravity, drag, wind and the payload, read off
   the last sample by time-delay estimation. F is kept within ``max_tilt`` of the vertical.
2. **Attitude**: F and the reference's yaw give the desired attitude R_d (as Lee's geometric
   controller builds it) and the collective thrust T = F·R e3; one law per body axis on the attitude
   error e_R and the body rate, ω_i' = f_i + M_i/I_i (b̄ = bbar_scale/I_i), gives the moments M.
3. **Mixer**: (T, M) → rotor thrusts → target speeds, and the command that brings each rotor
   ``inversion`` of the way to its target in one sample through a first-order lag τ̂ (the
   controller's own estimate: 1 inverts that lag fully, 0 commands the target).

What time-delay estimation needs and the vehicle does not measure is estimated, with the same
information a flight controller has: the accelerations are backward differences of the measured
v and ω, and the wrench that produced them comes from the rotor speeds the controller *believes* —
its own commands through a first-order rotor model of time constant τ̂, or the ESCs' telemetry
(an option) — never the true rotor speeds. Both sides of the estimate go through the same
first-order low-pass (``cutoff_pos``, ``cutoff_att``, Hz), as incremental dynamic inversion does:
f̂ = LPF(a) − b̄·LPF(u).
"""

from __future__ import annotations

from collections.abc import Mapping

import numba
import numpy as np

from mfsmc.controllers import TDC, ModelFreeSMC
from mfsmc.controllers.law import S_UPREV, model_free_step
from mfsmc.uas.control.common import (
    M_ACC,
    M_FORCE,
    M_MOMENTS,
    M_WDOT,
    N_DECAY,
    N_MASS,
    N_TAN_TILT,
    N_TS,
    Nominal,
    advance_rotor_model,
    believed_speeds,
    clip_speeds,
    gains_start,
    lowpass_alpha,
    measured_rotation,
    memory_start,
    mix,
    synchronised_estimates,
)
from mfsmc.uas.control.spec import Spec
from mfsmc.uas.geometry import attitude_error, tilt_limit

KNOWS = {
    "state": "motion capture (noisy): x, v, attitude, ω; a and ω̇ by filtered differences",
    "mass": "nominal: b̄ = 1/m of the position laws (the payload is read off as part of f)",
    "inertia": "nominal diagonal: b̄ = 1/I_i of the attitude laws",
    "k_eta": "nominal: the mixer and the believed wrench",
    "k_m": "nominal: the mixer",
    "geometry": "nominal: the mixer",
    "tau_m": "τ̂, its own estimate: the rotor model and the lag inversion",
    "rotor speeds": "not measured: its commands through the rotor model (ESC telemetry as an option)",
}


def defaults(nominal: Nominal) -> dict[str, float]:
    """The gains before tuning (λ, k_s in 1/s; K in m/s² and rad/s²; cutoffs in Hz)."""
    return {"lam_pos": 6.0, "reaching_pos": 6.0, "K_pos": 0.05, "lam_att": 20.0, "reaching_att": 20.0, "K_att": 0.5,
            "bbar_scale": 1.0, "cutoff_pos": 2.0, "cutoff_att": 8.0, "inversion": 1.0}  # fmt: skip


def ranges(nominal: Nominal) -> dict[str, tuple[float, float]]:
    top = min(50.0, 0.5 * nominal.rate)
    return {"lam_pos": (1.0, 30.0), "reaching_pos": (1.0, 30.0), "K_pos": (0.005, 1.0),
            "lam_att": (3.0, 100.0), "reaching_att": (3.0, 100.0), "K_att": (0.01, 10.0),
            "bbar_scale": (0.5, 4.0), "cutoff_pos": (0.02, top), "cutoff_att": (0.02, top),
            "inversion": (0.001, 1.0)}  # fmt: skip


def axis_laws(nominal: Nominal, gains: Mapping[str, float], law: str = "model_free") -> list[ModelFreeSMC | TDC]:
    """The six laws: x, y, z (b̄ = scale/m) and roll, pitch, yaw (b̄ = scale/I_i), boundary-layer switching."""
    p, g = nominal.params, gains
    bbars = [g["bbar_scale"] / float(p["mass"])] * 3 + [g["bbar_scale"] / float(p[k]) for k in ("Ixx", "Iyy", "Izz")]
    out: list[ModelFreeSMC | TDC] = []
    for i, bbar in enumerate(bbars):
        loop = "pos" if i < 3 else "att"
        lam, ks = g[f"lam_{loop}"], g[f"reaching_{loop}"]
        if law == "model_free":
            K = g[f"K_{loop}"]
            out.append(ModelFreeSMC(2, lam=lam, eta=K, K=K, reaching_gain=ks, input_gain=bbar, switching="boundary_layer"))
        else:
            out.append(TDC(2, lam=lam, reaching_gain=ks, input_gain=bbar))
    return out


def packer(law: str):  # type: ignore[no-untyped-def]
    def pack(nominal: Nominal, gains: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """p: nominal block, α_pos, α_att, inversion, the laws' lengths, the six laws' parameters; mem: the
        estimates' block, the six laws' memories."""
        laws = axis_laws(nominal, gains, law)
        params = [np.asarray(x.parameters, dtype=np.float64) for x in laws]
        memories = [np.asarray(x.initial_state(), dtype=np.float64) for x in laws]
        head = [lowpass_alpha(gains["cutoff_pos"], nominal.ts), lowpass_alpha(gains["cutoff_att"], nominal.ts),
                gains["inversion"], params[0].size, memories[0].size]  # fmt: skip
        p = np.concatenate([nominal.block(), head, *params])
        return p, np.concatenate([nominal.memory(), *memories])

    return pack


@numba.njit(cache=True, error_model="numpy")
def step(p: np.ndarray, mem: np.ndarray, k: int, meas: np.ndarray, ref: np.ndarray, telemetry: np.ndarray,
         command: np.ndarray) -> None:  # fmt: skip
    """One sample of the cascade (the module docstring), the rotor-speed commands into ``command``."""
    r = command.shape[0]
    g, m0 = gains_start(r), memory_start(r)
    lp, lm = int(p[g + 3]), int(p[g + 4])
    ts = p[N_TS]
    R, R_des = np.empty((3, 3)), np.empty((3, 3))
    measured_rotation(meas, R)
    speeds = believed_speeds(p, mem, telemetry)
    moments, F, M, e_r = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    synchronised_estimates(p, mem, k, meas, R, speeds, p[g], p[g + 1], moments)
    law_meas, law_ref = np.empty(3), np.empty(3)
    for i in range(3):  # position: x_i'' = f_i + F_i/m, its u_{k−1} the filtered applied force
        law_p, law_m = p[g + 5 + i * lp : g + 5 + (i + 1) * lp], mem[m0 + i * lm : m0 + (i + 1) * lm]
        law_m[S_UPREV] = mem[r + M_FORCE + i]
        law_meas[0], law_meas[1], law_meas[2] = meas[i], meas[3 + i], mem[r + M_ACC + i]
        law_ref[0], law_ref[1], law_ref[2] = ref[i], ref[3 + i], ref[6 + i]
        F[i] = model_free_step(law_p, law_m, law_meas, law_ref, k * ts, ts)
    tilt_limit(F, p[N_MASS], p[N_TAN_TILT])
    thrust = attitude_error(F, ref[9], R, R_des, e_r)
    for i in range(3):  # attitude: ω_i' = f_i + M_i/I_i on e_R and ω − ω_d, ω_d = (0, 0, ψ̇_d)
        a = 3 + i
        law_p, law_m = p[g + 5 + a * lp : g + 5 + (a + 1) * lp], mem[m0 + a * lm : m0 + (a + 1) * lm]
        law_m[S_UPREV] = mem[r + M_MOMENTS + i]
        law_meas[0], law_meas[1], law_meas[2] = e_r[i], meas[15 + i] - (ref[10] if i == 2 else 0.0), mem[r + M_WDOT + i]
        law_ref[0], law_ref[1], law_ref[2] = 0.0, 0.0, 0.0
        M[i] = model_free_step(law_p, law_m, law_meas, law_ref, k * ts, ts)
    mix(p, thrust, M, command)
    lead = p[g + 2] * p[N_DECAY] / (1.0 - p[N_DECAY])
    for j in range(r):  # ϖ_cmd = target + inversion·(target − ϖ̂)·d/(1 − d): full inversion reaches it in one sample
        command[j] += lead * (command[j] - speeds[j])
    clip_speeds(p, command)
    advance_rotor_model(p, mem, command)


MODEL_FREE = Spec("model_free", "model-free cascade", "cascade", defaults, ranges, packer("model_free"), KNOWS, True)
TDC_CASCADE = Spec("tdc", "TDC cascade", "cascade", lambda n: {k: v for k, v in defaults(n).items() if not k.startswith("K_")},
                   lambda n: {k: v for k, v in ranges(n).items() if not k.startswith("K_")},
                   packer("tdc"), KNOWS, True)  # fmt: skip
