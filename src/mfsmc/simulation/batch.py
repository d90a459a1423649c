"""simulate_batch(): many cells of the same plant drift and law at once, metrics only."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mfsmc._jit import fingerprint, python_function
from mfsmc._validation import check_count, check_positive, check_real, check_vector
from mfsmc.controllers.model_free import ModelFreeSMC
from mfsmc.plants.plant import Plant
from mfsmc.references.reference import Reference
from mfsmc.simulation.kernels import batch_kernel
from mfsmc.simulation.simulate import sample_count


def fingerprint_of_drift(plant: Plant) -> str:
    """What cells of one batch must share: the drift function and how it is called."""
    return fingerprint(python_function(plant.drift), plant.takes_params, plant.order)


def simulate_batch(
    plants: Sequence[Plant],
    controllers: Sequence[ModelFreeSMC],
    reference: Reference,
    t_final: float,
    ts: float,
    x0: Sequence[Sequence[float] | None] | None = None,
    substeps: int = 1,
    settle: float = 1.0,
    *,
    bound: float = 1e10,
) -> list[dict[str, Any]]:
    """Run many cells at once and return each one's :attr:`~mfsmc.SimulationResult.metrics`.

    The cells share the plant's drift function and order, the reference, the
    time grid and the settling time; each has its own plant parameters and
    gain, its own model-free law (any parameters, any switching) and initial
    state. The loop keeps no trajectory: it streams the metrics, so memory
    grows with the cells, not with cells × steps. Each cell's metrics equal
    those of :func:`mfsmc.simulate` for it (maxima exactly, sums to rounding).

    Parameters
    ----------
    plants, controllers : sequences of equal length
        One plant and one law per cell.
    reference : Reference
    t_final, ts, substeps, settle, bound
        As for :func:`mfsmc.simulate`.
    x0 : sequence, optional
        One initial state per cell (None: matched to the reference).

    Examples
    --------
    >>> import mfsmc
    >>> laws = [mfsmc.ModelFreeSMC(2, lam, 0.1) for lam in (10.0, 20.0)]
    >>> m = simulate_batch([mfsmc.mck_linear()] * 2, laws, mfsmc.Sine(), 2.0, 1e-4)
    >>> m[1]["max_abs_error"][0] < m[0]["max_abs_error"][0]
    True
    """
    cells = len(plants)
    if cells == 0 or len(controllers) != cells:
        raise ValueError(f"give one controller per plant, at least one cell; got {cells} plants, {len(controllers)} controllers")
    first = plants[0]
    key = fingerprint_of_drift(first)
    for i, (p, c) in enumerate(zip(plants, controllers, strict=True)):
        if not isinstance(c, ModelFreeSMC):
            raise TypeError(f"controllers[{i}] must be a ModelFreeSMC, got {type(c).__name__}")
        if fingerprint_of_drift(p) != key or p.order != first.order or c.order != first.order:
            raise ValueError(f"plants[{i}] must share the first plant's drift and order ({first.name!r}, {first.order})")
    n = first.order
    ts = check_positive("ts", ts)
    t_final = check_positive("t_final", t_final)
    substeps = check_count("substeps", substeps)
    settle = check_real("settle", settle)
    if not 0.0 <= settle < t_final:
        raise ValueError(f"settle must be in [0, t_final = {t_final}), got {settle}")
    samples = sample_count(t_final, ts)
    ref = reference.table(ts, samples, n)
    starts = np.empty((cells, n))
    for i in range(cells):
        given = None if x0 is None else x0[i]
        starts[i] = ref[0, :n] if given is None else check_vector(f"x0[{i}]", given, n)
    pp = max(1, first.param_array.shape[0])
    P_plant = np.zeros((cells, pp))
    for i, p in enumerate(plants):
        P_plant[i, : p.param_array.shape[0]] = p.param_array
    B = np.array([p.gain for p in plants])
    P_ctrl = np.stack([c.parameters for c in controllers])
    memory = np.stack([c.initial_state() for c in controllers])
    coef = np.stack([c.coefficients for c in controllers])
    band = np.array([2.0 * c.quasi_sliding_gain(np.zeros(0)) * ts for c in controllers])
    eta = np.array([c.eta for c in controllers])
    is_sign = np.array([1.0 if c.switching.name == "sign" else 0.0 for c in controllers])
    k_settle = int(np.argmax(np.arange(samples) * ts >= settle - 1e-9 * ts))
    width = 2 + 6 * (n + 1) + 5
    OUT = np.zeros((cells, width))
    for j in range(n + 1):
        OUT[:, 2 + 6 * j + 4] = np.inf  # running min of x̃^(j)
        OUT[:, 2 + 6 * j + 5] = -np.inf  # running max
    loop = batch_kernel(first, controllers[0])
    loop(P_plant, B, P_ctrl, memory, coef, ref, starts, ts, substeps, check_positive("bound", bound),
         k_settle, band, eta, is_sign, np.zeros(0), OUT)  # fmt: skip
    out = [_metrics(OUT[i], n, ts) for i in range(cells)]
    for m, c, bw in zip(out, controllers, band, strict=True):
        m["quasi_sliding_band"] = float(bw) if c.switching.name == "sign" else None
    return out


def _metrics(row: np.ndarray, n: int, ts: float) -> dict[str, Any]:
    tail = 2 + 6 * (n + 1)
    count = int(row[tail + 4])
    after = int(row[tail + 3])
    diverged = bool(row[0])

    def per(col: int, fn: Any) -> list[float | None]:
        return [None if after == 0 else float(fn(row[2 + 6 * j + col])) for j in range(n + 1)]

    m: dict[str, Any] = {
        "max_abs_error": per(0, float),
        "max_abs_error_all": [float(row[2 + 6 * j + 1]) if count else None for j in range(n + 1)],
        "error_min": per(4, float),
        "error_max": per(5, float),
        "rms_error": per(2, lambda v: np.sqrt(v / after)),
        "iae": per(3, lambda v: v * ts),
        "u_max": float(row[tail]) if count else None,
        "u_total_variation": float(row[tail + 1]),
        "sliding_condition": float(row[tail + 2] / count) if count else None,
        "sliding_violations": int(count - row[tail + 2]),
    }
    m["samples"] = count
    m["diverged"] = diverged
    m["t_diverged"] = int(row[1]) * ts if diverged else None
    return m
