"""The building blocks of the scenario-file tables: strict, closed, finite (pydantic).

Every table of a scenario file, including a law's own ``[controller]`` table
(:mod:`mfsmc.controllers.registry`), derives from :class:`Table`: a wrong type,
an unknown key or a non-finite number is an error naming the key.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

Number = float
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Pair = Annotated[list[float], Field(min_length=2, max_length=2)]


class Table(BaseModel):
    """A scenario-file table: strict types, no unknown keys, finite numbers, frozen."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False)
