"""How much memory a run may take, checked before anything is allocated.

The limit is half of this machine's physical memory, or what the environment
variable ``MFSMC_MEMORY_LIMIT`` says (bytes, or a number with a unit: ``500MB``,
``8GiB``, ``2.5G``). A run that would need more is refused with a
:class:`ResourceLimitError` that says how much it would take and what to do.
"""

from __future__ import annotations

import os
import re

ENV = "MFSMC_MEMORY_LIMIT"
_UNITS = {"": 1, "b": 1, "k": 1e3, "kb": 1e3, "kib": 2**10, "m": 1e6, "mb": 1e6, "mib": 2**20,
          "g": 1e9, "gb": 1e9, "gib": 2**30, "t": 1e12, "tb": 1e12, "tib": 2**40}  # fmt: skip


class ResourceLimitError(ValueError):
    """A run that would take more memory than the limit (see :func:`memory_limit`)."""


def parse_size(text: str, name: str = ENV) -> int:
    """Bytes from ``"123"``, ``"500MB"``, ``"8GiB"``, ``"2.5G"``; a ValueError naming ``name`` otherwise.

    Examples
    --------
    >>> parse_size("8GiB"), parse_size("500MB"), parse_size("1024")
    (8589934592, 500000000, 1024)
    """
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", text)
    unit = match.group(2).lower() if match else None
    if match is None or unit not in _UNITS or float(match.group(1)) <= 0:
        raise ValueError(f"{name} must be a size > 0 such as 4GiB, 500MB or 1e9, got {text!r}")
    return int(float(match.group(1)) * _UNITS[unit])


def physical_memory() -> int | None:
    """This machine's physical memory in bytes (None where it cannot be told)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def memory_limit() -> int:
    """The bytes one run may allocate: ``$MFSMC_MEMORY_LIMIT``, else half the physical memory (else 4 GiB)."""
    given = os.environ.get(ENV)
    if given:
        return parse_size(given)
    total = physical_memory()
    return total // 2 if total else 4 * 2**30


def human(nbytes: float) -> str:
    """``1.5 GB``-style sizes (powers of 1000).

    Examples
    --------
    >>> human(22.4e9), human(512)
    ('22.4 GB', '512 B')
    """
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if nbytes >= size:
            return f"{nbytes / size:.3g} {unit}"
    return f"{int(nbytes)} B"


def check_fits(what: str, nbytes: float, remedies: str) -> None:
    """Raise :class:`ResourceLimitError` when ``nbytes`` is over :func:`memory_limit`.

    ``what`` says what would take the memory, ``remedies`` how to proceed.
    """
    limit = memory_limit()
    if nbytes > limit:
        source = f"${ENV}" if os.environ.get(ENV) else "half this machine's memory"
        raise ResourceLimitError(f"{what} would take {human(nbytes)}, more than the limit of {human(limit)} "
                                 f"({source}); {remedies}, or raise the limit with {ENV}=SIZE")  # fmt: skip
