"""Argument checks shared by the public entry points.

Every check raises ``ValueError`` (or ``TypeError`` for a wrong kind of
value) with a message that names the parameter, the value given and what is
allowed.
"""

from __future__ import annotations

import inspect
import math
import numbers
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np


def check_real(name: str, value: object) -> float:
    """Return ``value`` as a finite float, or raise naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def check_positive(name: str, value: object) -> float:
    """Return ``value`` as a float > 0, or raise naming ``name``."""
    value = check_real(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value}")
    return value


def check_nonnegative(name: str, value: object) -> float:
    """Return ``value`` as a float ≥ 0, or raise naming ``name``."""
    value = check_real(name, value)
    if value < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value}")
    return value


def check_order(value: object, name: str = "order") -> int:
    """Return a plant order as an int ≥ 1, or raise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer >= 1, got {value!r}")
    if value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value}")
    return int(value)


def check_count(name: str, value: object) -> int:
    """Return a count as an int ≥ 1, or raise."""
    return check_order(value, name)


def check_nonnegative_int(name: str, value: object) -> int:
    """Return a count as an int ≥ 0, or raise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer >= 0, got {value!r}")
    if value < 0:
        raise ValueError(f"{name} must be an integer >= 0, got {value}")
    return int(value)


def check_vector(name: str, value: object, length: int) -> np.ndarray:
    """Return a finite float64 vector of the given length, or raise."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise TypeError(f"{name} must be a sequence of {length} numbers, got {value!r}")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a sequence of {length} numbers, got {value!r}") from None
    if arr.ndim != 1 or arr.shape[0] != length:
        raise ValueError(f"{name} must have length {length}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return np.ascontiguousarray(arr)


def check_limits(name: str, value: object) -> tuple[float, float]:
    """Return ``(lo, hi)`` with lo < hi (either may be ±inf), or raise."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray) or len(value) != 2:
        raise TypeError(f"{name} must be a pair (lo, hi), got {value!r}")
    lo, hi = value
    for part in (lo, hi):
        if isinstance(part, bool) or not isinstance(part, numbers.Real) or math.isnan(part):
            raise TypeError(f"{name} must be a pair of numbers (lo, hi), got {value!r}")
    lo, hi = float(lo), float(hi)
    if not lo < hi:
        raise ValueError(f"{name} must have lo < hi, got ({lo}, {hi})")
    return lo, hi


def is_channels(order: object) -> bool:
    """Whether ``order`` names many channels (a sequence of orders) rather than one (an integer)."""
    return isinstance(order, Sequence | np.ndarray) and not isinstance(order, str | bytes)


def check_orders(value: object, name: str = "order") -> tuple[int, ...]:
    """Return the channels' orders (n_1, …, n_m), each an int ≥ 1, or raise."""
    if not is_channels(value) or len(value) == 0:  # type: ignore[arg-type]
        raise TypeError(f"{name} must be an integer >= 1 or a non-empty list of them (one per channel), got {value!r}")
    return tuple(check_order(v, f"{name}[{i}]") for i, v in enumerate(value))  # type: ignore[union-attr]


def per_channel(name: str, value: object, m: int) -> list[object]:
    """``value`` for each of m channels: a scalar (or None) broadcast, or a sequence of exactly m.

    Examples
    --------
    >>> per_channel("lam", 2.0, 3), per_channel("lam", [1, 2], 2)
    ([2.0, 2.0, 2.0], [1, 2])
    """
    if value is None or isinstance(value, str | bytes | numbers.Real):
        return [value] * m
    if not isinstance(value, Sequence | np.ndarray):
        raise TypeError(f"{name} must be a number or a list of {m} (one per channel), got {value!r}")
    if len(value) != m:
        raise ValueError(f"{name} must have one value per channel ({m}), got {len(value)}: {list(value)!r}")
    return list(value)


def check_gain_matrix(name: str, value: object, m: int, invertible: bool = False) -> np.ndarray:
    """An m×m finite matrix from a scalar (s·I), a list of m (a diagonal) or an m×m matrix, or raise.

    Examples
    --------
    >>> check_gain_matrix("input_gain", [1.0, 2.0], 2).tolist()
    [[1.0, 0.0], [0.0, 2.0]]
    """
    if isinstance(value, bool) or isinstance(value, str | bytes):
        raise TypeError(f"{name} must be a number, a list of {m} or an {m}×{m} matrix, got {value!r}")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, a list of {m} or an {m}×{m} matrix, got {value!r}") from None
    if arr.ndim == 0:
        arr = arr * np.eye(m)
    elif arr.ndim == 1 and arr.shape[0] == m:
        arr = np.diag(arr)
    if arr.shape != (m, m):
        raise ValueError(f"{name} must be a number, a list of {m} or an {m}×{m} matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if invertible and (not np.any(arr) or np.linalg.cond(arr) > 1e12):
        raise ValueError(f"{name} must be invertible, got the singular {arr.tolist()}")
    return np.ascontiguousarray(arr)


def positional_arity(fn: Callable[..., Any]) -> int:
    """How many positional arguments without a default ``fn`` (or a Numba dispatcher's Python function) takes; 2
    when its signature cannot be read."""
    fn = getattr(fn, "py_func", fn)
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return 2
    kinds = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return sum(1 for p in sig.parameters.values() if p.kind in kinds and p.default is inspect.Parameter.empty)
