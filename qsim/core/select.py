"""Picking one candidate per interval from flows evaluated for several candidates at once.

Gear choice evaluates every gear in one array pass (candidates on the leading axis) and then keeps,
per interval, the chosen candidate of every flow array.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from _typeshed import DataclassInstance  # (typeshed only: no runtime module)

T = TypeVar("T", bound="DataclassInstance")

_FIELDS: dict[type, tuple[tuple[str, ...], bool]] = {}


def _layout(cls: type) -> tuple[tuple[str, ...], bool]:
    """A flow class's field names, and whether an instance can be filled directly (a plain dataclass:
    no ``__post_init__``, no slots), several times faster than its generated ``__init__``."""
    got = _FIELDS.get(cls)
    if got is None:
        fields = dataclasses.fields(cls)
        # (a field without an __init__ argument is a cache: replace() starts it afresh, a copy would share it)
        direct = not hasattr(cls, "__post_init__") and not hasattr(cls, "__slots__") and all(f.init for f in fields)
        got = _FIELDS[cls] = (tuple(f.name for f in fields), direct)
    return got


def with_fields(obj: T, **changes: Any) -> T:
    """``dataclasses.replace(obj, **changes)`` for a flow or parameter dataclass, filled directly
    where its class allows it (:func:`_layout`): several times faster than its ``__init__``."""
    if not _layout(type(obj))[1]:
        return dataclasses.replace(obj, **changes)
    new = object.__new__(type(obj))
    new.__dict__.update(obj.__dict__)
    new.__dict__.update(changes)
    return new


def take(flows: Sequence[DataclassInstance | None], index: NDArray[np.intp], shape: tuple[int, ...]) -> tuple[Any, ...]:
    """Copies of the dataclasses ``flows`` (a sequence; ``None`` entries pass through) with each array
    field reduced to the candidates in ``index``.

    ``shape`` is the full (candidates, …, time) shape. Fields without the candidate axis (fewer
    dimensions, or a leading axis of length 1) are the same for every candidate and are kept as they
    are (without that axis); only fields that differ between candidates are gathered, each array
    once however many fields hold it (one stage's output is often the next one's input).
    """
    nd = len(shape)
    rest = math.prod(shape[1:])
    flat: NDArray[np.intp] | None = None
    done: dict[int, NDArray[Any]] = {}
    out: list[DataclassInstance | None] = []
    for flow in flows:
        if flow is None:
            out.append(None)
            continue
        names = _layout(type(flow))[0]
        values: dict[str, object] = {}
        for name in names:
            v = getattr(flow, name)
            if not isinstance(v, np.ndarray) or v.ndim < nd:
                values[name] = v
            elif v.shape[0] == 1:
                values[name] = v[0]
            elif id(v) in done:
                values[name] = done[id(v)]
            else:
                if flat is None:  # positions in the C-order flattening of the full shape, shaped as one candidate
                    flat = index * rest + np.arange(rest).reshape(shape[1:])
                full = np.broadcast_to(v, shape) if v.shape != shape else v
                values[name] = done[id(v)] = full.take(flat)  # (ndarray.take: the fastest gather here)
        out.append(with_fields(flow, **values))
    return tuple(out)
