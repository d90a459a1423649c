"""The recorded closed-loop run and its figures of merit."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

METRIC_KEYS = (
    "max_abs_error",
    "max_abs_error_all",
    "error_min",
    "error_max",
    "rms_error",
    "iae",
    "u_max",
    "u_total_variation",
    "sliding_condition",
    "sliding_violations",
    "quasi_sliding_band",
    "samples",
    "diverged",
    "t_diverged",
)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A closed-loop run sampled at t_k = k·Ts.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times.
    x : ndarray, shape (N, n+1)
        ``x[:, j]`` is x^(j)(t_k); the last column is the highest derivative
        during the interval that starts at t_k, f(t_k, x) + b·u_k.
    x_d : ndarray, shape (N, n+1)
        The reference and its derivatives.
    u : ndarray, shape (N,)
        The input applied at t_k⁺ (held over [t_k, t_k+1), or the start of a lag's response).
    u_commanded : ndarray, shape (N,)
        The law's command at t_k, before the actuator.
    s, sdot : ndarray, shape (N,)
        The sliding variable and its rate during the interval.
    phi : ndarray, shape (N,)
        The boundary-layer width (0 for the sign law).
    w : ndarray, shape (N,)
        The switching term.
    diverged : bool
        True when the run stopped early because the state left the bound or
        turned non-finite; the arrays then hold only the samples before.
    t_diverged : float or None
        The time of the first sample that failed.
    """

    t: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    u: np.ndarray
    u_commanded: np.ndarray
    s: np.ndarray
    sdot: np.ndarray
    phi: np.ndarray
    w: np.ndarray
    ts: float
    settle: float
    eta: float
    switching: str
    quasi_sliding_gain: float
    diverged: bool = False
    t_diverged: float | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def order(self) -> int:
        """The plant order n."""
        return self.x.shape[1] - 1

    @property
    def error(self) -> np.ndarray:
        """Tracking errors x̃^(j) = x^(j) − x_d^(j), shape (N, n+1)."""
        return self.x - self.x_d

    @cached_property
    def metrics(self) -> dict[str, Any]:
        """Figures of merit, as plain Python values (JSON-ready).

        Keys
        ----
        max_abs_error : list of float
            max |x̃^(j)| over t ≥ settle, one entry per derivative order 0 … n.
        max_abs_error_all : list of float
            The same over the whole run.
        error_min, error_max : list of float
            The signed range of x̃^(j) over t ≥ settle.
        rms_error : list of float
            RMS of x̃^(j) over t ≥ settle.
        iae : list of float
            Integral of |x̃^(j)| dt over t ≥ settle.
        u_max : float
            max |u|.
        u_total_variation : float
            Σ|u_{k+1} − u_k|, the chattering measure.
        sliding_condition : float
            The share of samples where the sliding condition holds. Sign law:
            s·ṡ ≤ −η|s|, or s inside the quasi-sliding band |s| ≤ 2·K·Ts where
            the sampled law chatters. Saturation and boundary layer: |s| ≤ φ.
        sliding_violations : int
            The number of samples where it does not hold.
        quasi_sliding_band : float or None
            2·K·Ts for the sign law, None otherwise.
        samples : int
            Samples recorded.
        diverged : bool, t_diverged : float or None
            Whether and when the run left the bound.

        Values over t ≥ settle are None when the run holds no such sample.
        """
        return compute_metrics(self)

    def columns(self) -> dict[str, np.ndarray]:
        """The signals as named columns: t, x0 … xn, xd0 … xdn, u, u_cmd, s, sdot, phi, w.

        ``xj`` is the j-th derivative of x and ``xdj`` that of x_d.
        """
        cols: dict[str, np.ndarray] = {"t": self.t}
        for j in range(self.order + 1):
            cols[f"x{j}"] = self.x[:, j]
        for j in range(self.order + 1):
            cols[f"xd{j}"] = self.x_d[:, j]
        cols.update(u=self.u, u_cmd=self.u_commanded, s=self.s, sdot=self.sdot, phi=self.phi, w=self.w)
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write the signals to a CSV file (one row per sample, full precision)."""
        path = Path(path)
        cols = self.columns()
        data = np.column_stack(list(cols.values()))
        with path.open("w", newline="", encoding="utf-8") as fh:
            csv.writer(fh).writerow(cols)
            np.savetxt(fh, data, delimiter=",", fmt="%.17g")
        return path

    def to_npz(self, path: str | Path) -> Path:
        """Write the signals and run settings to a compressed NumPy archive."""
        path = Path(path)
        np.savez_compressed(
            path,
            **self.columns(),
            ts=self.ts,
            settle=self.settle,
            diverged=self.diverged,
            t_diverged=np.nan if self.t_diverged is None else self.t_diverged,
        )
        return path

    def to_pandas(self) -> Any:
        """The signals as a pandas DataFrame indexed by t (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as err:  # pragma: no cover - depends on the environment
            raise ImportError("to_pandas needs pandas: pip install pandas") from err
        cols = self.columns()
        return pd.DataFrame({k: v for k, v in cols.items() if k != "t"}, index=pd.Index(cols["t"], name="t"))

    def __repr__(self) -> str:
        end = f"diverged at t = {self.t_diverged:g} s" if self.diverged else "completed"
        return f"SimulationResult(order={self.order}, samples={len(self.t)}, ts={self.ts:g}, {self.switching}, {end})"


def _per_order(values: np.ndarray, fn: Any) -> list[float | None]:
    if values.shape[0] == 0:
        return [None] * values.shape[1]
    return [float(v) for v in fn(values)]


def compute_metrics(r: SimulationResult) -> dict[str, Any]:
    """The figures of merit of :attr:`SimulationResult.metrics`."""
    e = r.error
    after = e[r.t >= r.settle - 1e-9 * r.ts]
    abs_after = np.abs(after)
    m: dict[str, Any] = {
        "max_abs_error": _per_order(abs_after, lambda a: a.max(axis=0)),
        "max_abs_error_all": _per_order(np.abs(e), lambda a: a.max(axis=0)),
        "error_min": _per_order(after, lambda a: a.min(axis=0)),
        "error_max": _per_order(after, lambda a: a.max(axis=0)),
        "rms_error": _per_order(after, lambda a: np.sqrt(np.mean(a * a, axis=0))),
        "iae": _per_order(abs_after, lambda a: a.sum(axis=0) * r.ts),
        "u_max": float(np.max(np.abs(r.u))) if r.u.size else None,
        "u_total_variation": float(np.sum(np.abs(np.diff(r.u)))),
    }
    if r.switching == "sign":
        # In discrete time the sign law keeps s in a quasi-sliding band of width ~K·Ts, where
        # s·ṡ changes sign every step: there the condition counts as held (SPEC §1).
        band = 2.0 * r.quasi_sliding_gain * r.ts
        held = (np.abs(r.s) <= band) | (r.s * r.sdot <= -r.eta * np.abs(r.s))
        m["quasi_sliding_band"] = band
    else:
        held = np.abs(r.s) <= r.phi
        m["quasi_sliding_band"] = None
    m["sliding_condition"] = float(held.mean()) if held.size else None
    m["sliding_violations"] = int(held.size - held.sum())
    m["samples"] = len(r.t)
    m["diverged"] = bool(r.diverged)
    m["t_diverged"] = r.t_diverged
    return m
