"""The on-disk cache of loop copies: where it lives, and loading a template's copy under a key.

Numba caches machine code only for functions that live in a source file, so
each loop template (``_loop.py``, ``_channels_loop.py``, ``_batch.py``) is
copied into :func:`cache_dir` under a name made from its key and imported as a
module of its own; a second process finds the copy and Numba's machine code
beside it. Owns the directory, the copies and the modules loaded in this
process; called by :mod:`.templates` and :mod:`.first_tier`.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import tempfile
import threading
from pathlib import Path
from types import ModuleType

import numba

from mfsmc._internals import (
    has_machine_code,
)
from mfsmc._version import __version__

_TEMPLATE = Path(__file__).resolve().parents[1] / "_loop.py"


_LOCK = threading.Lock()


_MODULES: dict[str, ModuleType] = {}


def cache_dir() -> Path:
    """The directory holding the generated loop copies and their machine code."""
    env = os.environ.get("MFSMC_CACHE_DIR")
    if env:
        base = Path(env)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        base = (Path(xdg) if xdg else Path.home() / ".cache") / "mfsmc"
    path = base / f"kernels-{__version__}-numba{numba.__version__}"
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}"
        probe.touch()
        probe.unlink()
    except OSError:
        path = Path(tempfile.gettempdir()) / f"mfsmc-{os.getuid() if hasattr(os, 'getuid') else 'user'}" / path.name
        path.mkdir(parents=True, exist_ok=True)
    return path


def _copy_path(key: str, prefix: str = "mfsmc_loop") -> Path:
    return cache_dir() / f"{prefix}_{key}.py"


def _load_copy(key: str, template: Path = _TEMPLATE, prefix: str = "mfsmc_loop") -> ModuleType:
    with _LOCK:
        if key in _MODULES:
            return _MODULES[key]
        name = f"{prefix}_{key}"
        path = _copy_path(key, prefix)
        if not path.exists():
            # Written once, atomically: Numba's cache trusts the file's time stamp.
            source = template.read_text(encoding="utf-8") + f"\n# kernel {key}\n"
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(source)
            os.replace(tmp, path)
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        _MODULES[key] = module
        return module


def _specialised_on_disk(key: str, prefix: str) -> bool:
    """Whether the loop specialised to ``key`` has machine code: compiled in this process, or in Numba's cache."""
    module = _MODULES.get(key)
    if module is None:
        if not _copy_path(key, prefix).exists():
            return False
        module = _load_copy(key, _CHANNELS_TEMPLATE if prefix == "mfsmc_channels" else _TEMPLATE, prefix)
    return has_machine_code(module.closed_loop)


_CHANNELS_TEMPLATE = Path(__file__).resolve().parents[1] / "_channels_loop.py"


_BATCH_TEMPLATE = Path(__file__).resolve().parents[1] / "_batch.py"
