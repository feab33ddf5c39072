"""The constrained number types and the strict base model every vehicle-file section uses."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field


def _not_bool(value):
    # pydantic's lax mode reads true/false as 1.0/0.0: `mass_kg = true` would be a 1 kg car
    if isinstance(value, bool):  # ValueError: pydantic reports it, a TypeError would escape as a traceback
        raise ValueError(f"must be a number, not {str(value).lower()}")  # noqa: TRY004
    return value


_NO_BOOL = BeforeValidator(_not_bool)  # (after the Field: the JSON Schema keeps its bounds)
Pos = Annotated[float, Field(gt=0), _NO_BOOL]
NonNeg = Annotated[float, Field(ge=0), _NO_BOOL]
Eff = Annotated[float, Field(gt=0, le=1), _NO_BOOL]
Frac = Annotated[float, Field(ge=0, le=1), _NO_BOOL]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
