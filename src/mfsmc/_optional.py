"""The optional extras, imported when a feature needs one, with the install command when it is missing."""

from __future__ import annotations

import importlib
from typing import Any


def require(module: str, extra: str, what: str) -> Any:
    """Import ``module``, or raise an ImportError naming ``what`` needs it and the extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(f'{what} needs {module.split(".")[0]}: pip install "mfsmc[{extra}]"') from None
