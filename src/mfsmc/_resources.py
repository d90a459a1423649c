"""How much memory a run may take, checked before anything is allocated.

The limit is the smallest of the limits in force — half of this machine's
physical memory, the address-space and data limits (``ulimit -v``, ``-d``) and
the control group's memory limit, each less what is used already — or what the
environment variable ``MFSMC_MEMORY_LIMIT`` says (bytes, or a number with a
unit: ``500MB``, ``8GiB``, ``2.5G``). A run that would need more is refused with a
:class:`ResourceLimitError` that says how much it would take and what to do.
"""

from __future__ import annotations

import functools
import os
import re
from pathlib import Path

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


@functools.cache
def physical_memory() -> int | None:
    """This machine's physical memory in bytes (None where it cannot be told)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return None


def memory_limit() -> int:
    """The bytes one run may allocate: ``$MFSMC_MEMORY_LIMIT``, else the smallest of the limits in force (:func:`limits`)."""
    return limit_and_source()[0]


def limit_and_source() -> tuple[int, str]:
    """The bytes one run may allocate, and what sets them (for the error message)."""
    given = os.environ.get(ENV)
    if given:
        return parse_size(given), f"${ENV}"
    return min(limits(), key=lambda pair: pair[0])


def limits() -> list[tuple[int, str]]:
    """Every limit in force on what this process may still allocate, with what sets it.

    Half the physical memory (4 GiB where it cannot be told); the address
    space (``ulimit -v``, RLIMIT_AS) and data segment (RLIMIT_DATA) limits
    less what the process maps already; the control group's memory limit
    (cgroup v2 ``memory.max``, v1 ``memory.limit_in_bytes``) less what the
    group uses already.
    """
    total = physical_memory()
    found = [(total // 2, "half this machine's memory") if total else (4 * 2**30, "4 GiB: the machine's memory is not known")]
    try:
        import resource

        for which, what in ((resource.RLIMIT_AS, "the address-space limit (ulimit -v)"),
                            (resource.RLIMIT_DATA, "the data-segment limit (ulimit -d)")):  # fmt: skip
            soft = resource.getrlimit(which)[0]
            if soft != resource.RLIM_INFINITY and soft > 0:
                found.append((max(0, soft - _mapped_bytes()), f"{what} less what this process maps"))
    except (ImportError, OSError, ValueError):
        pass
    group = _cgroup_room()
    if group is not None:
        found.append((group, "the control group's memory limit less its use"))
    return found


def _mapped_bytes() -> int:
    """What this process maps already (its virtual size), 0 where it cannot be told."""
    try:
        with open("/proc/self/statm", encoding="ascii") as fh:
            return int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):
        return 0


CGROUP = Path("/sys/fs/cgroup")


def _cgroup_room(root: Path = CGROUP) -> int | None:
    """The memory this process's control group may still take: its limit less its use (None without a limit)."""
    files = _cgroup_files(root)
    if files is None:
        return None
    limit, usage = _read_int(files[0]), _read_int(files[1])
    return None if limit is None else max(0, limit - (usage or 0))


@functools.lru_cache(maxsize=8)
def _cgroup_files(root: Path) -> tuple[Path, Path] | None:
    """The files of the limit and the use of this process's control group, found once (a run reads just them)."""
    group = _own_cgroup(root)
    for limit_file, usage_file in (("memory.max", "memory.current"), ("memory.limit_in_bytes", "memory.usage_in_bytes")):
        for folder in (group, root, root / "memory"):
            if folder is None:
                continue
            limit = _read_int(folder / limit_file)
            if limit is not None and limit < 2**60:  # v1 shows "no limit" as a huge number
                return folder / limit_file, folder / usage_file
    return None


def _own_cgroup(root: Path) -> Path | None:
    """The cgroup v2 folder of this process (from /proc/self/cgroup), None where there is none."""
    try:
        for line in Path("/proc/self/cgroup").read_text(encoding="ascii").splitlines():
            hierarchy, _, path = line.split(":", 2)
            if hierarchy == "0":
                return root / path.lstrip("/")
    except (OSError, ValueError):
        pass
    return None


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text(encoding="ascii").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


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
    limit, source = limit_and_source()
    if nbytes > limit:
        raise ResourceLimitError(f"{what} would take {human(nbytes)}, more than the limit of {human(limit)} "
                                 f"({source}); {remedies}, or raise the limit with {ENV}=SIZE")  # fmt: skip
