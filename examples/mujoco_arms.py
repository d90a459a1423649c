"""The model-free law on the arms MuJoCo's packages ship, against a PD and computed torque.

dm_control's reacher (2 joints, strongly coupled) and Gymnasium's Pusher (7 joints, contacts
off), each joint tracking a sine at 1 kHz, the torques within the motors' ranges. The
model-free law runs twice: with B̄ from ``propose_input_gain`` over B = M(q)⁻¹ at states
around the path, and with the decentralised B̄ = diag(1/M_ii). Prints a Markdown table.

    python examples/mujoco_arms.py [--t-final S]

Needs ``pip install "mfsmc[mujoco]" dm_control "gymnasium[mujoco]"``.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import warnings

import numpy as np

from mfsmc import (
    PID,
    InverseDynamics,
    ModelFreeSMC,
    MujocoPlant,
    PerChannel,
    Sine,
    propose_input_gain,
    simulate,
    tde_margin,
)


def reacher() -> tuple[MujocoPlant, list[Sine], tuple[float, float]]:
    import dm_control

    plant = MujocoPlant(os.path.join(os.path.dirname(dm_control.__file__), "suite", "reacher.xml"), timestep=1e-3,
                        integrator="RK4")  # fmt: skip
    return plant, [Sine(0.5, omega=2.0), Sine(0.5, omega=2.0, offset=math.pi / 2)], (0.5, 0.05)


def pusher() -> tuple[MujocoPlant, list[Sine], tuple[float, float]]:
    import gymnasium

    path = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets", "pusher_v5.xml")
    plant = MujocoPlant(path, timestep=1e-3, integrator="RK4", contacts=False)
    mid = [(lo + hi) / 2 if limited else 0.0 for lo, hi, limited in (plant.joint_range(j) for j in plant.joints)]
    return plant, [Sine(0.2, omega=1.5, offset=c) for c in mid], (20.0, 2.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=10.0)
    args = parser.parse_args()
    print("| arm | law | ρ(I − B·B̄⁻¹) | RMS error, worst joint (rad) | torque peak / limit | wall (s) |")
    print("|---|---|---|---|---|---|")
    for arm, make in (("reacher (2 joints)", reacher), ("Pusher (7 joints)", pusher)):
        plant, refs, (kp, kd) = make()
        m, limits = plant.channels, plant.torque_limits
        gains = plant.input_matrices([r.table(1e-3, 1, 2)[0, 0] for r in refs], spread=0.6)  # B along the path
        found = propose_input_gain(gains, "full" if m <= 3 else "diagonal").input_gain
        decentral = np.diag(1.0 / np.diag(np.linalg.inv(gains[0])))
        laws = {
            "model-free, B̄ from propose_input_gain": (ModelFreeSMC((2,) * m, lam=10.0, eta=0.1, input_gain=found,
                                                                   u_limits=limits), found),  # fmt: skip
            "model-free, B̄ = diag(1/M_ii)": (ModelFreeSMC((2,) * m, lam=10.0, eta=0.1, input_gain=decentral,
                                                          u_limits=limits), decentral),  # fmt: skip
            f"PD (k_p = {kp}, k_d = {kd})": (PerChannel([PID(kp, 0.0, kd, output_limits=lim) for lim in limits]), None),
            "computed torque (mj_inverse, k_p = 100, k_d = 20)": (InverseDynamics(plant, kp=100.0, kd=20.0), None),
        }
        for name, (law, bbar) in laws.items():
            rho = "" if bbar is None else f"{tde_margin(gains, input_gain=bbar).spectral_radius:.2f}"
            start = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = simulate(plant, law, refs, args.t_final, 1e-3)
            wall = time.perf_counter() - start
            rms = max(c[0] for c in r.metrics["rms_error"])
            peak = max(u / lim[1] for u, lim in zip(r.metrics["u_max"], limits, strict=True))
            print(f"| {arm} | {name} | {rho} | {rms:.1e}{' (diverged)' if r.diverged else ''} | {peak:.0%} | {wall:.1f} |")


if __name__ == "__main__":
    main()
