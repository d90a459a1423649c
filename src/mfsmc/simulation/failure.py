"""Why a run stopped: the user's function that raised or returned a non-finite value, or the bound passed.

A compiled loop stops at the first sample whose state, highest derivative or
input is non-finite or beyond the bound; it does not say why. Where the values
at that sample are non-finite, :func:`mfsmc.simulate` replays the run's last
samples in Python with the user's functions watched (:func:`watched`): a
function that raises there gives a :class:`UserFunctionError` naming it, the
exception and the time; one that returns NaN or ±inf gives a :class:`Failure`
naming it, with the time, the state and the input. The replay reaches the
sample before the failure on the compiled loop, so it costs about what the run
did up to there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mfsmc._jit import python_function


class UserFunctionError(Exception):
    """A function of the user's (a drift, an input matrix, a law's step) raised during a run.

    The original exception is its ``__cause__``.

    Attributes
    ----------
    function : str
        The function, as ``module:name``.
    t : float or None
        The time of the call that raised (None when it is not known).
    state : tuple of float or None
        The state it was called with.
    """

    def __init__(self, function: str, error: BaseException, t: float | None, state: Any = None) -> None:
        self.function, self.error, self.t = function, error, t
        self.state = None if state is None else tuple(float(v) for v in np.ravel(state))
        when = "" if t is None else f" at t = {t:.6g} s"
        at = "" if self.state is None else f", x = [{', '.join(f'{v:.6g}' for v in self.state)}]"
        super().__init__(f"{function} raised {type(error).__name__}: {error}{when}{at}")


def function_name(fn: Callable[..., Any]) -> str:
    """``module:qualified name`` of a function, as a scenario file names it."""
    fn = python_function(fn)
    return f"{getattr(fn, '__module__', None) or '?'}:{getattr(fn, '__qualname__', None) or repr(fn)}"


@dataclass(frozen=True)
class Failure:
    """Why a run stopped early.

    Attributes
    ----------
    kind : str
        ``"bound"`` (a value passed the run's bound), ``"non-finite"`` (a
        value turned NaN or infinite where no user function was seen to
        return one: the law, a sensor's estimate, an actuator) or
        ``"function"`` (the user's function returned a non-finite value).
    t : float
        The time of the failure: of the sample where the loop stopped, or for
        ``"function"`` of the call (an RK4 stage may lie between two samples).
    message : str
        One line saying what happened, for a log or the command line.
    function : str or None
        The function (``module:name``) for ``"function"``.
    state, value, input : tuple of float, float, float or None
        For ``"function"``: the state it was called with, what it returned,
        and the input held over that interval.
    hints : tuple of str
        The likely causes mfsmc can tell from the settings (b/b̄ outside
        (0, 2), λ·Ts beyond the stable range, limits binding).
    """

    kind: str
    t: float
    message: str
    function: str | None = None
    state: tuple[float, ...] | None = None
    value: float | None = None
    input: float | None = None
    hints: tuple[str, ...] = ()

    def summary(self) -> str:
        """The message and, where there are any, the likely causes, on one line."""
        return self.message + (f" (likely: {'; '.join(self.hints)})" if self.hints else "")

    def to_dict(self) -> dict[str, Any]:
        """The failure as JSON-ready values."""
        return {"kind": self.kind, "t": self.t, "message": self.message, "function": self.function,
                "state": None if self.state is None else list(self.state), "value": _json_float(self.value),
                "input": self.input, "hints": list(self.hints)}  # fmt: skip


def _json_float(v: float | None) -> Any:
    return None if v is None else (v if math.isfinite(v) else str(v))


class NonFiniteValue(Exception):  # noqa: N818 - a signal of the replay, not an error shown to users
    """Raised by a watched function that returned a non-finite value for a finite state."""

    def __init__(self, function: str, t: float, state: np.ndarray, value: float) -> None:
        super().__init__(function)
        self.function, self.t, self.state, self.value = function, t, tuple(float(v) for v in state), value


# Python raises this where compiled code (Numba's NumPy error model) gives inf instead; a division by zero is
# the user's to hear of (ZeroDivisionError), though compiled code gives inf there too.
_ARITHMETIC = (OverflowError,)


def watched(fn: Callable[..., Any], name: str, stop: bool = True) -> Callable[..., Any]:
    """``fn`` in Python, raising :class:`UserFunctionError` where it raises and,
    with ``stop``, :class:`NonFiniteValue` where it returns a non-finite value for a finite state.

    ``fn(t, x, *rest)``: the first argument is the time, the second the state.
    An overflow or a math domain error counts as the non-finite value
    compiled code gives there (inf, NaN), returned as it is without ``stop``;
    a division by zero raises, as it does in Python.
    """

    def call(t: float, x: Any, *rest: Any) -> Any:
        try:
            value = fn(t, x, *rest)
        except _ARITHMETIC:
            value = math.inf
        except ValueError as err:
            if "math domain error" not in str(err):
                raise UserFunctionError(name, err, t, x) from err
            value = math.nan
        except Exception as err:
            raise UserFunctionError(name, err, t, x) from err
        if not stop or (isinstance(value, float) and math.isfinite(value)):  # the common case, without NumPy
            return value
        values = np.ravel(np.asarray(value, dtype=np.float64))
        if np.all(np.isfinite(np.asarray(x, dtype=np.float64))) and not np.all(np.isfinite(values)):
            raise NonFiniteValue(name, t, np.asarray(x, dtype=np.float64), float(values[~np.isfinite(values)][0]))
        return value

    return call


def stop_values(rows: list[Any], u: Any, u_cmd: Any, many: bool) -> dict[str, float]:
    """The values a loop checks at a sample, by name: each channel's x … x^(n) (``rows``), u and u_cmd.

    One channel's are ``x``, ``x^(1)`` …, ``u``, ``u_cmd``; with ``many``, each name takes the channel's
    number: ``x_2^(1)``, ``u_cmd_2``.
    """

    def name(stem: str, i: int) -> str:
        return f"{stem}_{i + 1}" if many else stem

    values = {}
    for i, row in enumerate(rows):
        for j, v in enumerate(row):
            values[name("x", i) + (f"^({j})" if j else "")] = float(v)
    for i, (a, c) in enumerate(zip(np.ravel(u), np.ravel(u_cmd), strict=True)):
        values[name("u", i)], values[name("u_cmd", i)] = float(a), float(c)
    return values


def stop_reason(t: float, values: dict[str, float], bound: float) -> tuple[str, str]:
    """The kind and message of a stop at a sample, from the values the loop checked there."""
    bad = [name for name, v in values.items() if not math.isfinite(v)]
    if bad:
        return "non-finite", f"the run stopped at t = {t:.6g} s: {', '.join(bad)} turned non-finite"
    over = [name for name, v in values.items() if abs(v) > bound] or ["a value"]
    return "bound", f"the run diverged at t = {t:.6g} s: |{over[0]}| passed the bound {bound:g}"


def likely_causes(gain: Any, controller: Any, ts: float, u_limited: bool) -> tuple[str, ...]:
    """The causes of a failure that mfsmc can tell from the plant's b, the law and the sample period.

    ``u_limited``: whether the applied input sat at an actuator limit for a
    good part of the run.
    """
    hints = []
    b_bar = getattr(controller, "input_gain", None)
    if b_bar is not None and gain is not None and np.ndim(b_bar) == 0 and np.ndim(gain) == 0:
        ratio = float(gain) / float(b_bar)
        if not 0.0 < ratio < 2.0:
            hints.append(f"b/b̄ = {ratio:.3g} is outside (0, 2), where the time-delay estimate is unstable")
    lam = getattr(controller, "lam", None)
    if lam is not None:
        worst = max(np.ravel(lam)) * ts
        if worst > LAM_TS_LIMIT:
            hints.append(f"λ·Ts = {worst:.3g} is beyond about {LAM_TS_LIMIT:g}, where the sampled loop stays stable")
    if u_limited:
        hints.append("the input sat at the actuator's limits")
    return tuple(hints)


LAM_TS_LIMIT = 1.0  # λ·Ts above this is outside what the tuning guide calls stable (the loop diverges from ~6)
