"""
Where time-delay estimation breaks: b/b̄ against the sample period
=================================================================

Time-delay estimation is stable for 0 < b/b̄ < 2. Fifty cells in one batched call — b/b̄
from 0.1 to 2.4 at two sample periods — show the limit and the error inside it.
"""

import warnings

import matplotlib.pyplot as plt
import numpy as np

import mfsmc
from mfsmc.simulation.batch import simulate_batch

ratios = np.linspace(0.1, 2.4, 24)
fig, ax = plt.subplots(figsize=(6.6, 3.4), layout="constrained")
for ts in (1e-4, 1e-2):
    plants = [mfsmc.mck_linear(m=2.0, c=0.8, k=2.0).with_gain(float(b)) for b in ratios]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mfsmc.TDEStabilityWarning)  # past 2 on purpose
        cells = simulate_batch(plants, [mfsmc.ModelFreeSMC(2, lam=20.0, eta=0.1)] * len(plants), mfsmc.Sine(), 5.0, ts)
    ok = np.array([not c["diverged"] for c in cells])
    err = np.array([c["max_abs_error"][0] if not c["diverged"] else np.nan for c in cells])
    (line,) = ax.semilogy(ratios[ok], err[ok], "o-", ms=3, label=f"Ts = {ts:g}")
    ax.plot(ratios[~ok], np.full((~ok).sum(), 1.0), "x", color=line.get_color())
ax.axvline(2.0, color="0.45", ls=":")
ax.set_xlabel("b / b̄")
ax.set_ylabel("max |x − x_d| after 1 s (×: diverged)")
ax.legend()
plt.show()
