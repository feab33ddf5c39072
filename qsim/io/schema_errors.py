"""Pydantic's validation errors as one qsim error: the file, the dotted key path and the fix."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from qsim.core.errors import VehicleError, did_you_mean
from qsim.io import schema

# pydantic names the branch of a union in the error location ("list[...]", "constrained-float",
# the tag of a discriminated union); these say nothing to the user and are left out of key paths
_UNION_TAGS = {"physical", "coastdown", "map", "loss_model", "dc"}


def _says_nothing(item, parts: list[str]) -> bool:
    """A union branch or a pydantic type name in the location: nothing the user wrote."""
    if item in _UNION_TAGS and parts and parts[-1] in ("road_load", "motor", "generator"):
        return True
    return isinstance(item, str) and (item.startswith(("function-", "constrained-")) or "[" in item
                                      or item in ("float", "int", "str", "bool", "list"))


def _format_loc(loc: tuple) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts[-1] = f"{parts[-1]}[{item}]" if parts else f"[{item}]"
        elif _says_nothing(item, parts):
            continue
        else:
            parts.append(str(item))
    return ".".join(parts)


def _model_for(loc: tuple):
    """The pydantic model class at a location, for 'did you mean' suggestions."""
    model: Any = schema.VehicleSpec
    for item in loc[:-1]:
        if isinstance(item, int):
            continue
        if item in ("physical",):
            model = schema.RoadLoadPhysical
            continue
        if item == "coastdown":
            model = schema.RoadLoadCoastdown
            continue
        if item in ("map", "loss_model", "dc") and model is None:
            continue
        fields = getattr(model, "model_fields", {})
        if item in fields:
            ann = fields[item].annotation
            model = _first_model(ann, item)
        elif item == "map":
            model = schema.MotorMap
        elif item == "loss_model":
            model = schema.MotorLossModel
        elif item == "dc":
            model = schema.MotorDC
    return model


def _first_model(annotation, name):
    import typing
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        m = _first_model(arg, name)
        if m is not None:
            return m
    return None


def _range_of(loc: tuple) -> str:
    """The range the key at ``loc`` accepts, e.g. ``0 … 100000`` or ``> 0 … 1e+09``, or ''."""
    names = [x for x in loc if isinstance(x, str) and not x.startswith(("function-", "constrained-"))]
    model = _model_for(loc)
    field = getattr(model, "model_fields", {}).get(names[-1]) if names else None
    if field is None:
        return ""
    lo = hi = ""
    for arg in (field.annotation, *field.metadata):
        for m in _constraints(arg):
            if getattr(m, "gt", None) is not None:
                lo = f"> {m.gt:g} …"
            if getattr(m, "ge", None) is not None:
                lo = f"{m.ge:g} …"
            if getattr(m, "lt", None) is not None:
                hi = f" < {m.lt:g}"
            if getattr(m, "le", None) is not None:
                hi = f" {m.le:g}"
    return f"{lo}{hi}".strip() if lo or hi else ""


def _constraints(annotation) -> list:
    """The annotated-types bounds (Gt, Ge, Lt, Le) inside an annotation (Optional, list, Annotated)."""
    import typing

    found = [m for m in getattr(annotation, "__metadata__", ()) if hasattr(m, "__dict__") or hasattr(m, "__slots__")]
    for arg in typing.get_args(annotation):
        if arg is not type(None):
            found += _constraints(arg)
    if hasattr(annotation, "gt") or hasattr(annotation, "ge") or hasattr(annotation, "lt") or hasattr(annotation, "le"):
        found.append(annotation)
    return found


def pydantic_error(exc, label: str) -> VehicleError:
    # an unknown key first: a misspelt required key is also reported missing, and the
    # "did you mean" of the unknown one is the useful message; then the most specific (deepest)
    # location, e.g. the bad list item rather than "not a float" for a float-or-list key
    errors = sorted(exc.errors(), key=lambda e: (e.get("type") != "extra_forbidden", -len(e.get("loc", ()))))
    err = errors[0]
    loc = tuple(err.get("loc", ()))
    path = _format_loc(loc)
    kind = err.get("type", "")
    ctx = err.get("ctx") or {}
    got = err.get("input")
    if kind == "extra_forbidden":
        model = _model_for(loc)
        choices = list(getattr(model, "model_fields", {}).keys()) if model else []
        hint = did_you_mean(str(loc[-1]), choices)
        fix = hint or (f"known keys here: {', '.join(choices)}" if choices else "remove it")
        return VehicleError(f"unknown key {path}", file=label, fix=fix)
    if kind == "missing":
        return VehicleError(f"missing key {path}", file=label, fix="add it (see 'qsim schema')")
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}[kind]
        bound = next(iter(ctx.values()))
        span = _range_of(loc)
        return VehicleError(f"{path} must be {op} {bound} (got {got!r})", file=label,
                            fix=f"give a value in {span}" if span else "correct the value")
    if kind == "finite_number":
        span = _range_of(loc)
        return VehicleError(f"{path} must be a finite number (got {got!r})", file=label,
                            fix=f"give a value in {span}" if span else "give a finite number")
    if kind == "literal_error":
        return VehicleError(f"{path}: {got!r} is not one of {ctx.get('expected')}", file=label,
                            fix="use one of the listed values")
    if kind == "union_tag_invalid":
        return VehicleError(f"{path}.model: {ctx.get('tag')!r} is not one of {ctx.get('expected_tags')}",
                            file=label, fix="name the stage's model explicitly")
    if kind == "union_tag_not_found":
        return VehicleError(f"{path}: missing key model", file=label,
                            fix="name the stage's model, e.g. model = \"physical\"")
    if kind == "value_error":
        msg = str(err.get("msg", "")).removeprefix("Value error, ")
        where = f"{path}: " if path else ""
        return VehicleError(f"{where}{msg}", file=label, fix="correct the vehicle file")
    if kind.endswith(("_type", "_parsing")):
        want = {"int": "an integer", "float": "a number", "string": "a string", "bool": "true or false",
                "list": "a list", "dict": "a table", "model": "a table"}.get(kind.split("_")[0], kind.split("_")[0])
        return VehicleError(f"{path} must be {want} (got {got!r})", file=label, fix="correct the type")
    if kind == "too_short":
        return VehicleError(f"{path} must not be empty", file=label, fix="give at least one value")
    return VehicleError(f"{path}: {err.get('msg')}", file=label, fix="see 'qsim schema'")
