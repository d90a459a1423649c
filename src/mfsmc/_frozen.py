"""Values a law or a plant exposes that must not be edited in place: their edit would not reach the compiled step."""

from __future__ import annotations

from typing import Any, NoReturn

import numpy as np


def readonly(value: Any) -> Any:
    """A read-only copy of an array (writing to it raises ``ValueError``); any other value as it is.

    Examples
    --------
    >>> a = readonly(np.eye(2))
    >>> a[0, 0] = 5.0
    Traceback (most recent call last):
    ...
    ValueError: assignment destination is read-only
    """
    if not isinstance(value, np.ndarray):
        return value
    copy = value.copy()
    copy.flags.writeable = False
    return copy


class ReadOnlyDict(dict):  # type: ignore[type-arg]
    """A dict that refuses to change: a plant's parameters, fixed when it is made.

    ``plant.with_params(name=value)`` makes a changed copy.

    Examples
    --------
    >>> p = ReadOnlyDict(m=2.0)
    >>> p["m"] = 3.0
    Traceback (most recent call last):
    ...
    TypeError: the parameters are fixed when the plant is made: plant.with_params(m=...) makes a changed copy
    """

    def _refuse(self, *args: Any, **kwargs: Any) -> NoReturn:
        name = args[0] if args and isinstance(args[0], str) else "name"
        raise TypeError(f"the parameters are fixed when the plant is made: plant.with_params({name}=...) makes a "
                        "changed copy")  # fmt: skip

    __setitem__ = __delitem__ = update = pop = popitem = clear = setdefault = _refuse  # type: ignore[assignment]
    __ior__ = _refuse  # type: ignore[assignment]

    def __reduce__(self) -> tuple[Any, ...]:
        return (ReadOnlyDict, (dict(self),))

    def __repr__(self) -> str:
        return repr(dict(self))
