"""
The quadrotor's rotor lag, with the applied wrench fed back and without it
==========================================================================

The Crazyflie on a 1 m circle, its rotors given time constants from 2 ms to 200 ms, under the
model-free cascade of ``mfsmc uas``: with the applied wrench fed back to both loops, to the
position loops only, or to neither. Each flight is compiled (about 10 ms for 10 s); crashes are
marked at the top.
"""

import matplotlib.pyplot as plt
import numpy as np

from mfsmc.uas.lag_map import lag_map

taus = np.geomspace(0.002, 0.2, 9)
ds = lag_map("crazyflie", tau_m=taus, bbar_scale=[1.0], feedback=["both", "position", "none"], lag_inversion=[True])
fig, ax = plt.subplots(figsize=(6.6, 3.4), layout="constrained")
for fb in ds["feedback"].values:
    cell = ds.sel(feedback=fb, lag_inversion=True, bbar_scale=1.0)
    crashed = cell["crashed"].values
    (line,) = ax.loglog(taus[~crashed], cell["rms_position_error"].values[~crashed], "o-", ms=4, label=f"fed back: {fb}")
    ax.plot(taus[crashed], np.full(crashed.sum(), 1.0), "x", color=line.get_color())
ax.axvline(ds.attrs["nominal_tau_m"], color="0.45", ls=":")
ax.set_xlabel("rotor time constant τ_m (s)")
ax.set_ylabel("RMS position error (m; ×: crashed)")
ax.legend()
plt.show()
