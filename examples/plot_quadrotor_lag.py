"""
The quadrotor's rotor lag, and a controller that gets it wrong
==============================================================

The Crazyflie on a 1 m circle in gusts, under RotorPy's motion-capture noise, its rotors given time
constants from 5 ms to 200 ms, flown by the model-free cascade and by INDI, each believing the
rotors' time constant exactly or at half of it (their rotor model: neither reads rotor speeds).
Each flight is compiled (tens of milliseconds for 10 s); crashes are marked at the top. The gains
are each controller's defaults here; ``mfsmc uas-map`` tunes them first.
"""

import matplotlib.pyplot as plt
import numpy as np

from mfsmc.uas.lag_map import lag_map

taus = np.geomspace(0.005, 0.2, 8)
ds = lag_map("crazyflie", trajectories=["circle"], tau_m=taus, tau_ratio=[0.5, 1.0], controllers=["model_free", "indi"],
             seeds=1, t_final=10.0)
fig, ax = plt.subplots(figsize=(6.6, 3.4), layout="constrained")
for name in ds["controller"].values:
    for ratio in ds["tau_ratio"].values:
        cell = ds.sel(controller=name, trajectory="circle", bbar_scale=1.0, tau_ratio=ratio, seed=0)
        crashed, tau = cell["crashed"].values, ds["tau_m"].values
        (line,) = ax.loglog(tau[~crashed], cell["rms_position_error"].values[~crashed], "o-", ms=4,
                            label=f"{name}, τ̂ = {ratio:g} τ_m")
        ax.plot(tau[crashed], np.full(crashed.sum(), 1.0), "x", color=line.get_color())
ax.axvline(ds.attrs["nominal_tau_m"], color="0.45", ls=":")
ax.set_xlabel("rotor time constant τ_m (s)")
ax.set_ylabel("RMS position error (m; ×: crashed)")
ax.legend(fontsize=8)
plt.show()
