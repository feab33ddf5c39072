"""The constrained number types and the strict base model every vehicle-file section uses.

Every number of a vehicle file is checked at this boundary: a number (a string such as ``"2.22"``,
or ``true``, is an error naming the key: strict types), finite (no nan or inf), and inside a range.
Keys with a physical range of their own say it (:data:`Mass`: 0 … 100 t; :data:`TemperatureC`:
−60 … 80 °C; :data:`Ratio`: a gear or drive ratio up to 100); every other positive number is at most
:data:`LARGEST` (1e9: a power of 1 GW, a rate of 1e9 per second — far above any vehicle's, far
below where float arithmetic overflows), so that ``1e308`` is an error, not a run of nan or inf.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field


def _not_bool(value):
    # pydantic's lax mode reads true/false as 1.0/0.0: `mass_kg = true` would be a 1 kg car
    if isinstance(value, bool):  # ValueError: pydantic reports it, a TypeError would escape as a traceback
        raise ValueError(f"must be a number, not {str(value).lower()}")  # noqa: TRY004
    return value


_NO_BOOL = BeforeValidator(_not_bool)  # (after the Field: the JSON Schema keeps its bounds)
#: the largest value of a key without a physical range of its own
LARGEST = 1e9
#: the heaviest vehicle (or part of one) a file may describe, kg
MAX_MASS_KG = 100_000.0
Pos = Annotated[float, Field(gt=0, le=LARGEST), _NO_BOOL]
NonNeg = Annotated[float, Field(ge=0, le=LARGEST), _NO_BOOL]
Eff = Annotated[float, Field(gt=0, le=1), _NO_BOOL]
Frac = Annotated[float, Field(ge=0, le=1), _NO_BOOL]
#: a signed number (a coast-down B term, an offset): finite and within ±LARGEST
Signed = Annotated[float, Field(ge=-LARGEST, le=LARGEST), _NO_BOOL]
Mass = Annotated[float, Field(ge=0, le=MAX_MASS_KG), _NO_BOOL]
PosMass = Annotated[float, Field(gt=0, le=MAX_MASS_KG), _NO_BOOL]
#: an ambient or cell temperature, °C (the coldest and hottest places cars are driven, with margin)
TemperatureC = Annotated[float, Field(ge=-60, le=80), _NO_BOOL]
#: a gear or drive ratio
Ratio = Annotated[float, Field(gt=0, le=100), _NO_BOOL]


class Strict(BaseModel):
    # strict: a number written as a string ("2.22") is an error naming the key, not a silent
    # conversion; allow_inf_nan=False: nan and ±inf are errors wherever a float is read
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)
