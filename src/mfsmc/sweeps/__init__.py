"""Parameter sweeps: sweep files, chunked resumable runs, the labelled dataset and the boundary map."""

from mfsmc.sweeps.runner import SweepOutcome, open_sweep, run_sweep, run_sweep_on_dask
from mfsmc.sweeps.spec import Sweep, SweepError, load_sweep, shipped_sweep

__all__ = ["Sweep", "SweepError", "shipped_sweep", "SweepOutcome", "load_sweep", "open_sweep", "run_sweep", "run_sweep_on_dask"]
