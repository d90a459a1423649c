"""The recorded closed-loop run and its figures of merit."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from mfsmc.controllers.switching import BAND_CONDITION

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
    "tolerance",
    "tracked",
    "failed",
)

TOLERANCE_SHARE = 0.1  # the default tolerance of "tracked": this share of x_d's peak-to-peak range


def check_tolerance(tolerance: float | None) -> float | None:
    """A tolerance of "tracked" given by the user: None (the default) or a real number > 0."""
    if tolerance is None:
        return None
    if isinstance(tolerance, bool) or not isinstance(tolerance, int | float | np.floating) or not tolerance > 0.0 \
            or not math.isfinite(tolerance):  # fmt: skip
        raise ValueError(f"tolerance must be a number > 0 (the largest max |x − x_d| after settling of a run that "
                         f"tracks), or None for {TOLERANCE_SHARE:.0%} of x_d's range; got {tolerance!r}")  # fmt: skip
    return float(tolerance)


def default_tolerance(lo: float, hi: float, largest: float) -> float | None:
    """10 % of x_d's peak-to-peak range ``hi − lo``; of max |x_d| = ``largest`` where x_d is constant; None where x_d ≡ 0.

    Examples
    --------
    >>> default_tolerance(-0.5, 0.5, 0.5), default_tolerance(2.0, 2.0, 2.0), default_tolerance(0.0, 0.0, 0.0)
    (0.1, 0.2, None)
    """
    scale = hi - lo if hi > lo else largest
    return TOLERANCE_SHARE * scale if math.isfinite(scale) and scale > 0.0 else None


def column_tolerance(xd: np.ndarray, given: float | None = None) -> float | None:
    """``given``, else the default tolerance of the recorded reference positions ``xd``."""
    if given is not None:
        return given
    return default_tolerance(float(xd.min()), float(xd.max()), float(np.abs(xd).max())) if xd.size else None


def reference_tolerance(reference: Any, ts: float, samples: int, order: int, chunk: int = 1 << 16) -> float | None:
    """The default tolerance of a reference over a whole run of ``samples`` samples (its tables taken in chunks)."""
    lo, hi, largest = math.inf, -math.inf, 0.0
    for k0 in range(0, samples, chunk):
        xd = reference.table(ts, min(chunk, samples - k0), order, k0)[:, 0]
        lo, hi, largest = min(lo, float(xd.min())), max(hi, float(xd.max())), max(largest, float(np.abs(xd).max()))
    return default_tolerance(lo, hi, largest)


def verdict(metrics: dict[str, Any], tolerance: float | None) -> dict[str, Any]:
    """``metrics`` with ``tolerance``, ``tracked`` and ``failed`` set, from max |x̃| after settling and ``diverged``.

    ``tracked`` is False for a run that diverged or has no sample after
    settling, None where no tolerance is known (x_d ≡ 0 and none given);
    ``failed`` is True for a run that diverged or did not track.
    """
    error = metrics["max_abs_error"][0]
    if metrics["diverged"] or error is None:
        tracked: bool | None = False
    else:
        tracked = None if tolerance is None else bool(error <= tolerance)
    metrics.update(tolerance=tolerance, tracked=tracked, failed=bool(metrics["diverged"] or tracked is False))
    return metrics


class SignalTable:
    """Writing a run's signals, named by :meth:`columns`, to CSV, NumPy, Parquet or pandas."""

    ts: float
    settle: float
    diverged: bool
    t_diverged: float | None
    info: dict[str, Any]

    def columns(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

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

    def to_parquet(self, path: str | Path) -> Path:
        """Write the signals to a Parquet file, one column per signal (needs pandas and pyarrow)."""
        path = Path(path)
        try:
            self.to_pandas().to_parquet(path)
        except ImportError as err:
            raise ImportError('to_parquet needs pandas and pyarrow: pip install "mfsmc[parquet]"') from err
        return path

    def to_timeresponse(self) -> Any:
        """The run as a python-control ``TimeResponseData`` with named signals (needs python-control).

        Its inputs are the applied inputs (``u``, or ``u_1`` … per channel), its
        outputs every other column of :meth:`columns` (x0 …, xd0 …, u_cmd, the
        law's terms), so python-control's plots and tools take the run as it is.

        Examples
        --------
        >>> from mfsmc import ModelFreeSMC, Sine, mck_linear, simulate
        >>> r = simulate(mck_linear(), ModelFreeSMC(2, lam=20.0, eta=0.1), Sine(), t_final=0.02, ts=1e-3)
        >>> resp = r.to_timeresponse()
        >>> resp.input_labels, resp.output_labels[:4], resp.outputs.shape   # x, ẋ, ẍ, x_d, … u_cmd, s, ṡ, φ, w
        (['u'], ['x0', 'x1', 'x2', 'xd0'], (11, 21))
        """
        from mfsmc._optional import require

        ct = require("control", "control", "to_timeresponse")
        cols = self.columns()
        t = cols.pop("t")
        inputs = [k for k in cols if k == "u" or (k.startswith("u_") and k[2:].isdigit())]
        outputs = [k for k in cols if k not in inputs]
        return ct.TimeResponseData(t, np.array([cols[k] for k in outputs]), inputs=np.array([cols[k] for k in inputs]),
                                   output_labels=outputs, input_labels=inputs, issiso=False,
                                   title=f"mfsmc: {self.info.get('controller', '')} on {self.info.get('plant', '')}",
                                   sysname=str(self.info.get("plant", "")))  # fmt: skip

    def plot(self) -> Any:
        """A figure of the run: x against x_d, the error after settling (the tolerance dotted), u; one row per channel.

        Returns the Matplotlib figure (a notebook shows it; ``fig.savefig(...)`` writes it).

        Examples
        --------
        >>> from mfsmc import ModelFreeSMC, Sine, mck_linear, simulate
        >>> r = simulate(mck_linear(), ModelFreeSMC(2, lam=20.0, eta=0.1), Sine(), t_final=2.0, ts=1e-3)
        >>> len(r.plot().axes)
        3
        """
        from mfsmc.reporting.notebook import plot

        return plot(self)

    def _repr_html_(self) -> str:
        """A compact HTML summary for notebooks: the plant, the law, the verdict and the headline metrics."""
        from mfsmc.reporting.notebook import html_summary

        return html_summary(self)

    def to_xarray(self) -> Any:
        """The signals as one ``xarray.Dataset``: time ``t`` (s) the coordinate, each column a variable,
        the run's settings and metrics (as JSON) its attributes.

        Examples
        --------
        >>> from mfsmc import ModelFreeSMC, Sine, mck_linear, simulate
        >>> ds = simulate(mck_linear(), ModelFreeSMC(2, lam=20.0, eta=0.1), Sine(), t_final=0.01, ts=1e-3).to_xarray()
        >>> ds.sizes["t"], ds["t"].attrs["units"], ds["xd1"].attrs["long_name"]
        (11, 's', 'x_d^(1)')
        """
        from mfsmc.reporting.notebook import to_xarray

        return to_xarray(self)

    def to_pandas(self) -> Any:
        """The signals as a pandas DataFrame indexed by t (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as err:  # pragma: no cover - depends on the environment
            raise ImportError("to_pandas needs pandas: pip install pandas") from err
        cols = self.columns()
        return pd.DataFrame({k: v for k, v in cols.items() if k != "t"}, index=pd.Index(cols["t"], name="t"))


@dataclass(frozen=True, eq=False)
class SimulationResult(SignalTable):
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
    terms : dict of str to ndarray, shape (N,)
        The law's terms at every sample, by name: for a sliding mode law ``s``
        and ``sdot`` (the true sliding variable and its rate during the
        interval), ``phi`` (the boundary-layer width, 0 for the sign law) and
        ``w`` (the switching term), also as the attributes ``s``, ``sdot``,
        ``phi``, ``w``; for another law what its descriptor names.
    eta, switching, quasi_sliding_gain : float, str, float or None
        η, the switching function and the gain of the quasi-sliding band of a
        sliding mode law (None for a law without a sliding variable).
    diverged : bool
        True when the run stopped early because the state left the bound or
        turned non-finite; the arrays then hold only the samples before.
    t_diverged : float or None
        The time of the first sample that failed.
    failure : Failure or None
        Why the run stopped early (None when it did not): a value past the
        bound, a non-finite value, or a function of the user's that returned
        one (named, with the time, the state and the input), and the likely
        causes mfsmc can tell (:class:`~mfsmc.simulation.failure.Failure`).
    tolerance : float or None
        The tolerance of ``metrics["tracked"]`` the run was given; for a run
        that stopped early without one, the default taken over the whole
        reference (None: the default, from the recorded x_d).
    record_every : int
        1: every sample is recorded; k > 1: the arrays hold every k-th sample
        (t_0, t_k, t_2k, …); 0: none. :attr:`metrics` are always those of
        every sample: with k ≠ 1 they were streamed during the run.
    """

    t: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    u: np.ndarray
    u_commanded: np.ndarray
    terms: dict[str, np.ndarray]
    ts: float
    settle: float
    eta: float | None = None
    switching: str | None = None
    quasi_sliding_gain: float | None = None
    diverged: bool = False
    t_diverged: float | None = None
    info: dict[str, Any] = field(default_factory=dict)
    record_every: int = 1
    streamed_metrics: dict[str, Any] | None = field(default=None, repr=False)
    failure: Any = None
    tolerance: float | None = None

    @property
    def sliding(self) -> bool:
        """Whether the law has a sliding variable (then ``terms`` holds s, ṡ, φ and w)."""
        return "s" in self.terms

    def _term(self, name: str) -> np.ndarray:
        try:
            return self.terms[name]
        except KeyError:
            raise AttributeError(f"this run's law has no {name!r}; its terms are {list(self.terms)}") from None

    @property
    def s(self) -> np.ndarray:
        """The sliding variable s (eq. 41) at every sample."""
        return self._term("s")

    @property
    def sdot(self) -> np.ndarray:
        """ṡ during the interval that starts at each sample."""
        return self._term("sdot")

    @property
    def phi(self) -> np.ndarray:
        """The boundary-layer width φ (0 for the sign law)."""
        return self._term("phi")

    @property
    def w(self) -> np.ndarray:
        """The switching term w."""
        return self._term("w")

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
        tolerance : float or None
            The tolerance of ``tracked``: the one the run was given, else
            10 % of x_d's peak-to-peak range over the run (of max |x_d| where
            x_d is constant; None where x_d ≡ 0).
        tracked : bool or None
            Whether max |x̃| after settle is within the tolerance (False for a
            run that diverged; None where no tolerance is known).
        failed : bool
            True when the run diverged or did not track: a run that fails is
            never judged by its error.

        Values over t ≥ settle are None when the run holds no such sample.
        """
        if self.streamed_metrics is not None:
            return dict(self.streamed_metrics)
        return compute_metrics(self)

    def columns(self) -> dict[str, np.ndarray]:
        """The signals as named columns: t, x0 … xn, xd0 … xdn, u, u_cmd, then the law's terms (s, sdot, phi, w).

        ``xj`` is the j-th derivative of x and ``xdj`` that of x_d.
        """
        cols: dict[str, np.ndarray] = {"t": self.t}
        for j in range(self.order + 1):
            cols[f"x{j}"] = self.x[:, j]
        for j in range(self.order + 1):
            cols[f"xd{j}"] = self.x_d[:, j]
        cols.update(u=self.u, u_cmd=self.u_commanded, **self.terms)
        return cols

    def __repr__(self) -> str:
        end = f"diverged at t = {self.t_diverged:g} s" if self.diverged else "completed"
        every = "" if self.record_every == 1 else f", record_every={self.record_every}"
        law = f", {self.switching}" if self.switching else ""
        return f"SimulationResult(order={self.order}, samples={len(self.t)}{every}, ts={self.ts:g}{law}, {end})"


class MetricStream:
    """The figures of merit of :attr:`SimulationResult.metrics`, taken from a run fed in pieces.

    Each :meth:`add` takes the next consecutive samples of one run; memory
    does not grow with the samples (but for a law whose quasi-sliding band
    follows max |w|, which keeps |s| of the samples off the strict condition
    until the band is known). Fed a whole run at once it is
    :func:`compute_metrics`; fed in pieces, it gives the same maxima and counts
    exactly and the same sums to rounding.

    Parameters
    ----------
    order : int
        The plant order n.
    ts, settle, eta : float
        The sample period, the time from which the steady-state metrics are
        taken, and η of the sliding condition.
    switching : str or None
        The law's switching function (``"sign"`` or another); None for a law
        without a sliding variable, whose runs have no sliding metrics.
    band_gain : callable
        ``band_gain(max |w|)`` → the gain of the quasi-sliding band 2·gain·Ts.
    band_known : bool
        Whether ``band_gain`` ignores its argument (the band is known before the run).
    """

    def __init__(self, order: int, ts: float, settle: float, eta: float | None = None, switching: str | None = None,
                 band_gain: Any = None, band_known: bool = True) -> None:  # fmt: skip
        self.n, self.ts, self.settle, self.eta, self.sign = order, ts, settle, eta, switching in BAND_CONDITION
        self.sliding = switching is not None
        self.band_gain, self.band_known = band_gain, band_known
        n1 = order + 1
        self.samples = self.after = self.held = 0
        self.max_all = np.zeros(n1)
        self.max_after, self.sum_sq, self.sum_abs = np.zeros(n1), np.zeros(n1), np.zeros(n1)
        self.err_min, self.err_max = np.full(n1, np.inf), np.full(n1, -np.inf)
        self.u_max = 0.0
        self.tv = 0.0
        self.u_last: float | None = None
        self.w_max = 0.0
        self.off_strict: list[np.ndarray] = []  # |s| where s·ṡ > −η|s|, while the band is not known
        self.xd_lo, self.xd_hi, self.xd_abs = math.inf, -math.inf, 0.0  # x_d's range, for the default tolerance

    def add(self, t: np.ndarray, error: np.ndarray, u: np.ndarray, terms: dict[str, np.ndarray],
            reference: np.ndarray | None = None) -> None:  # fmt: skip
        """Take the next samples: times, errors x̃^(j) (rows), input, the law's terms (s, ṡ, φ, w if sliding)
        and the reference x_d (for the default tolerance of ``tracked``)."""
        if t.shape[0] == 0:
            return
        self.samples += t.shape[0]
        if reference is not None:
            self.xd_lo = min(self.xd_lo, float(reference.min()))
            self.xd_hi = max(self.xd_hi, float(reference.max()))
            self.xd_abs = max(self.xd_abs, float(np.abs(reference).max()))
        e = np.ascontiguousarray(error.T)  # one row per derivative order: reductions run along memory
        abs_e = np.abs(e)
        self.max_all = np.maximum(self.max_all, abs_e.max(axis=1))
        first = int(np.searchsorted(t, self.settle - 1e-9 * self.ts))  # t is increasing: t ≥ settle from here
        if first < t.shape[0]:
            after, abs_after = e[:, first:], abs_e[:, first:]
            self.after += after.shape[1]
            self.max_after = np.maximum(self.max_after, abs_after.max(axis=1))
            self.err_min = np.minimum(self.err_min, after.min(axis=1))
            self.err_max = np.maximum(self.err_max, after.max(axis=1))
            self.sum_sq = self.sum_sq + np.einsum("ij,ij->i", after, after)
            self.sum_abs = self.sum_abs + abs_after.sum(axis=1)
        self.u_max = max(self.u_max, float(np.max(np.abs(u))))
        tv = float(np.sum(np.abs(np.diff(u))))
        if self.u_last is not None:
            tv += abs(float(u[0]) - self.u_last)  # the step between this piece and the last
        self.tv += tv
        self.u_last = float(u[-1])
        if not self.sliding:
            return
        s, sdot, phi, w = terms["s"], terms["sdot"], terms["phi"], terms["w"]
        self.w_max = max(self.w_max, float(np.max(np.abs(w))))
        if self.sign:
            strict = s * sdot <= -self.eta * np.abs(s)
            if self.band_known:
                band = 2.0 * self.band_gain(self.w_max) * self.ts
                self.held += int(np.count_nonzero(strict | (np.abs(s) <= band)))
            else:
                self.held += int(np.count_nonzero(strict))
                self.off_strict.append(np.abs(s[~strict]))
        else:
            self.held += int(np.count_nonzero(np.abs(s) <= phi))

    def tolerance(self, given: float | None = None) -> float | None:
        """The tolerance of ``tracked``: ``given``, else the default from the reference taken so far."""
        return given if given is not None else default_tolerance(self.xd_lo, self.xd_hi, self.xd_abs)

    def metrics(self, diverged: bool, t_diverged: float | None, tolerance: float | None = None) -> dict[str, Any]:
        """The metrics of the samples taken so far, as :func:`compute_metrics` gives them."""

        def per(values: np.ndarray) -> list[float | None]:
            return [None] * (self.n + 1) if self.after == 0 else [float(v) for v in values]

        m: dict[str, Any] = {
            "max_abs_error": per(self.max_after),
            "max_abs_error_all": [float(v) for v in self.max_all] if self.samples else [None] * (self.n + 1),
            "error_min": per(self.err_min),
            "error_max": per(self.err_max),
            "rms_error": per(np.sqrt(self.sum_sq / max(self.after, 1))),
            "iae": per(self.sum_abs * self.ts),
            "u_max": self.u_max if self.samples else None,
            "u_total_variation": self.tv,
        }
        if self.sliding:  # a law without a sliding variable has no sliding metrics (absent, not faked)
            held = self.held
            m["quasi_sliding_band"] = None
            if self.sign:
                # In discrete time the sign law keeps s in a quasi-sliding band of width ~K·Ts, where
                # s·ṡ changes sign every step: there the condition counts as held.
                band = 2.0 * self.band_gain(self.w_max) * self.ts
                held += sum(int(np.count_nonzero(a <= band)) for a in self.off_strict)
                m["quasi_sliding_band"] = band
            m["sliding_condition"] = held / self.samples if self.samples else None
            m["sliding_violations"] = self.samples - held
        m["samples"] = self.samples
        m["diverged"] = bool(diverged)
        m["t_diverged"] = t_diverged
        return verdict(m, self.tolerance(tolerance))


def compute_metrics(r: SimulationResult) -> dict[str, Any]:
    """The figures of merit of :attr:`SimulationResult.metrics`, from the recorded samples."""
    stream = MetricStream(r.order, r.ts, r.settle, r.eta, r.switching if r.sliding else None,
                          lambda w_max: r.quasi_sliding_gain)  # fmt: skip
    stream.add(r.t, r.error, r.u, r.terms, r.x_d[:, 0])
    return stream.metrics(r.diverged, r.t_diverged, r.tolerance)


RUN_KEYS = ("samples", "diverged", "t_diverged")  # the metrics of the run as a whole, not of a channel


def merge_channels(each: list[dict[str, Any]]) -> dict[str, Any]:
    """The metrics of a run of many channels from each channel's: one entry per channel, the run's keys once.

    ``tracked`` is the run's (every channel tracked; None where one has no
    tolerance and none failed), ``tracked_channels`` each channel's, and
    ``failed`` the run's (it diverged or a channel did not track).
    """
    merged: dict[str, Any] = {k: [m[k] for m in each] for k in each[0] if k not in RUN_KEYS}
    merged.update({k: each[0][k] for k in RUN_KEYS})
    channels = merged.pop("tracked")
    merged["tracked_channels"] = channels
    merged["tracked"] = False if False in channels else (None if None in channels else True)
    merged["failed"] = any(merged["failed"])
    return merged


@dataclass(frozen=True, eq=False)
class MultiChannelResult(SignalTable):
    """A run of a plant of m channels, sampled at t_k = k·Ts.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times.
    x, x_d : ndarray, shape (N, Σ (n_i + 1))
        Each channel's (x_i, …, x_i^(n_i)) one after the other, as the law
        reads them; the highest derivatives are those during the interval
        that starts at t_k. ``x_d`` the references.
    u, u_commanded : ndarray, shape (N, m)
        The inputs applied at t_k⁺ and the law's commands.
    terms : dict of str to ndarray, shape (N, m)
        The law's terms per channel (s, sdot, phi, w for a sliding mode law).
    channels : tuple of SimulationResult
        Channel i alone, as a single-channel run (views of the arrays above):
        its signals, terms and metrics.
    diverged, t_diverged, ts, settle, info, record_every, failure
        As :class:`SimulationResult`.
    """

    t: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    u: np.ndarray
    u_commanded: np.ndarray
    terms: dict[str, np.ndarray]
    channels: tuple[SimulationResult, ...]
    ts: float
    settle: float
    diverged: bool = False
    t_diverged: float | None = None
    info: dict[str, Any] = field(default_factory=dict)
    record_every: int = 1
    failure: Any = None

    @property
    def order(self) -> tuple[int, ...]:
        """The channels' orders (n_1, …, n_m)."""
        return tuple(c.order for c in self.channels)

    @property
    def error(self) -> np.ndarray:
        """Tracking errors, laid out as ``x``."""
        return self.x - self.x_d

    @cached_property
    def metrics(self) -> dict[str, Any]:
        """The figures of merit of :attr:`SimulationResult.metrics`, per channel.

        Every key of a single-channel run holds one entry per channel: the
        per-order lists (``max_abs_error``, ``rms_error``, …) become one list
        per channel, ``u_max`` and ``u_total_variation`` one value per channel;
        ``samples``, ``diverged`` and ``t_diverged`` are the run's, and so are
        ``tracked`` and ``failed`` (:func:`merge_channels`).
        """
        return merge_channels([c.metrics for c in self.channels])

    def columns(self) -> dict[str, np.ndarray]:
        """The signals as named columns: t, then channel i's columns with the suffix ``_i`` (1-based): x0_1, u_1, s_1 …"""
        cols: dict[str, np.ndarray] = {"t": self.t}
        for i, channel in enumerate(self.channels, start=1):
            cols.update({f"{name}_{i}": v for name, v in channel.columns().items() if name != "t"})
        return cols

    def __repr__(self) -> str:
        end = f"diverged at t = {self.t_diverged:g} s" if self.diverged else "completed"
        every = "" if self.record_every == 1 else f", record_every={self.record_every}"
        return f"MultiChannelResult(order={self.order}, samples={len(self.t)}{every}, ts={self.ts:g}, {end})"
