"""Parameter sweeps: sweep files, chunked resumable runs, the labelled dataset and the boundary map."""

from mfsmc.sweeps.runner import SweepOutcome, open_sweep, run_sweep
from mfsmc.sweeps.spec import Sweep, SweepError, load_sweep

__all__ = ["Sweep", "SweepError", "SweepOutcome", "load_sweep", "open_sweep", "run_sweep"]
