"""
The sign law's chattering, and the boundary layer that removes it
=================================================================

The thesis's second-order linear plant (2ẍ + 0.8ẋ + 2x = u) tracking x_d = sin(πt/2) under
the model-free law, with the sign switching term and with the moving boundary layer: the input
u, and its chattering index (total variation over range).
"""

import matplotlib.pyplot as plt
import numpy as np

from mfsmc.scenarios import thesis_case

fig, axes = plt.subplots(2, 1, sharex=True, figsize=(6.6, 4.4), layout="constrained")
for ax, case in zip(axes, ("mf-lin2-sign", "mf-lin2-bl"), strict=True):
    r = thesis_case(case).run(t_final=4.0)
    index = r.metrics["u_total_variation"] / np.ptp(r.u)
    ax.plot(r.t, r.u, lw=0.4)
    ax.set_title(f"{case}: TV(u)/range(u) = {index:,.0f}", fontsize=9)
    ax.set_ylabel("u")
axes[-1].set_xlabel("t (s)")
plt.show()
