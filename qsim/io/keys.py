"""A human-readable reference of the vehicle file's keys, generated from its JSON Schema.

Each key of :class:`qsim.io.schema.VehicleSpec` (walked through the JSON Schema that ``qsim schema``
prints) becomes a :class:`Key`: its dotted name, the unit its suffix names, its type, default, range,
description, and an example value taken from the first bundled vehicle that sets it.
``docs/vehicle-keys.md`` is :func:`markdown` (written by ``scripts/gen_vehicle_keys.py``), and
``qsim keys [SECTION]`` prints the same keys in the terminal.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

# Unit suffixes of the key names, longest first where one ends another (README's glossary)
UNITS: dict[str, str] = {
    "_w_per_nm2": "W/(N·m)²", "_w_per_radps3": "W/(rad/s)³", "_w_per_radps": "W/(rad/s)", "_w_per_k": "W/K",
    "_v_per_krpm": "V/(1000 rpm)", "_ns2pm2": "N/(m/s)²", "_nspm": "N/(m/s)", "_kgpm3": "kg/m³", "_kgm2": "kg·m²",
    "_kgps": "kg/s", "_kgpl": "kg/l", "_jpkg": "J/kg", "_gpkwh": "g/kWh", "_gps": "g/s", "_gpg": "g/g",
    "_radps": "rad/s", "_mps": "m/s", "_spm": "s/m", "_1pm": "1/m", "_per_s": "1/s", "_m2": "m²", "_kg": "kg",
    "_nm": "N·m", "_ohm": "Ω", "_ah": "Ah", "_rad": "rad", "_pct": "%", "_kmh": "km/h", "_mm": "mm", "_m": "m",
    "_w": "W", "_j": "J", "_s": "s", "_v": "V", "_a": "A", "_c": "°C", "_k": "K", "_h": "H",
}


def unit_of(name: str) -> str:
    """The unit a key's suffix names, or "—" (dimensionless or text)."""
    for suffix, unit in UNITS.items():
        if name.endswith(suffix):
            return unit
    return "—"


@dataclass(frozen=True)
class Key:
    key: str           # dotted, e.g. battery.cells_series
    section: str       # first part, or "(top level)"
    variant: str       # e.g. 'model = "physical"' for one member of a tagged union, else ""
    type: str
    unit: str
    default: str       # "required" when the key has none
    range: str
    description: str
    example: str


def _resolve(node: dict[str, Any], defs: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in node:
        node = defs[node["$ref"].rsplit("/", 1)[1]]
    return node


def _type(node: dict[str, Any], defs: dict[str, Any]) -> str:
    node = _resolve(node, defs)
    if "enum" in node:
        return " | ".join(json.dumps(v) for v in node["enum"])
    if "const" in node:
        return json.dumps(node["const"])
    if "anyOf" in node:
        return " | ".join(t for t in (_type(n, defs) for n in node["anyOf"]) if t != "null") or "null"
    t = node.get("type", "object")
    if t == "array":
        return f"list of {_type(node.get('items', {}), defs)}"
    return {"number": "number", "integer": "integer", "string": "text", "boolean": "true/false"}.get(t, t)


def _range(node: dict[str, Any], defs: dict[str, Any]) -> str:
    node = _resolve(node, defs)
    for sub in node.get("anyOf", []):
        r = _range(sub, defs)
        if r:
            return r
    if node.get("type") == "array":
        r = _range(node.get("items", {}), defs)
        n = node.get("minItems")
        return ", ".join(x for x in (r and f"each {r}", n and f"at least {n} values") if x)
    lo = ("> ", node["exclusiveMinimum"]) if "exclusiveMinimum" in node else ("≥ ", node.get("minimum"))
    hi = ("< ", node["exclusiveMaximum"]) if "exclusiveMaximum" in node else ("≤ ", node.get("maximum"))
    parts = [f"{op}{v:g}" for op, v in (lo, hi) if v is not None]
    return ", ".join(parts)


def _is_object(node: dict[str, Any], defs: dict[str, Any]) -> list[dict[str, Any]]:
    """The object schemas ``node`` may be (a section, a tagged union's members); [] for a value."""
    node = _resolve(node, defs)
    if node.get("type") == "object" and "properties" in node:
        return [node]
    members = node.get("oneOf") or node.get("anyOf") or []
    objs = [o for m in members for o in _is_object(m, defs)]
    return objs


def _examples() -> dict[tuple[str, str], Any]:
    """The first bundled vehicle's value of every dotted key it sets, by (key, variant): the variant
    is ``model = "…"`` of the key's section, so a key of a tagged union gets an example of its member."""
    from qsim.io.resources import bundled_names, data_dir
    from qsim.io.vehicle import read_vehicle_toml

    found: dict[tuple[str, str], Any] = {}

    def walk(prefix: str, node: dict[str, Any]) -> None:
        variant = f'model = "{node["model"]}"' if isinstance(node.get("model"), str) else ""
        for k, v in node.items():
            if isinstance(v, dict):
                walk(f"{prefix}{k}.", v)
            else:
                found.setdefault((f"{prefix}{k}", variant), v)
                found.setdefault((f"{prefix}{k}", ""), v)

    for name in bundled_names("vehicles"):
        raw, _ = read_vehicle_toml(data_dir("vehicles") / f"{name}.toml")
        walk("", raw)
    return found


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    return json.dumps(v, ensure_ascii=False) if isinstance(v, (str, list)) else str(v)


def all_keys() -> list[Key]:
    """Every key of the vehicle file, in the schema's order (sections depth first)."""
    from qsim.io.schema import VehicleSpec

    schema = VehicleSpec.model_json_schema()
    defs = schema.get("$defs", {})
    examples = _examples()
    out: list[Key] = []

    def walk(prefix: str, obj: dict[str, Any], variant: str) -> None:
        required = set(obj.get("required", ()))
        for name, node in obj["properties"].items():
            key = f"{prefix}{name}"
            members = _is_object(node, defs)
            if members:
                for m in members:
                    tag = next((f'model = "{p["const"]}"' for n, p in m["properties"].items()
                                if n == "model" and "const" in p), "")
                    walk(f"{key}.", m, tag if len(members) > 1 else variant)
                continue
            desc = node.get("description") or _resolve(node, defs).get("description") or ""
            default = "required" if name in required else _fmt(node["default"]) if "default" in node else "—"
            if default == "null":
                default = "—"
            out.append(Key(key=key, section=key.split(".")[0] if "." in key else "(top level)", variant=variant,
                           type=_type(node, defs), unit=unit_of(name), default=default, range=_range(node, defs),
                           description=desc, example=_fmt(examples[key, variant]) if (key, variant) in examples else ""))

    walk("", schema, "")
    return out


def sections() -> list[str]:
    return list(dict.fromkeys(k.section for k in all_keys()))


def markdown() -> str:
    """docs/vehicle-keys.md: one table per section."""
    lines = ["# Vehicle file keys", "",
             ("<!-- generated by scripts/gen_vehicle_keys.py from the vehicle file's JSON Schema "
              "(qsim/io/schema.py); do not edit -->"), "",
             ("Every key of a vehicle TOML file, by section: its unit (named by the key's suffix), type, default, "
              "allowed range, what it means, and an example from a bundled vehicle. `qsim keys [SECTION]` prints "
              "the same in the terminal; `qsim schema` prints the JSON Schema itself."), ""]
    by_section: dict[str, list[Key]] = {}
    for k in all_keys():
        by_section.setdefault(k.section, []).append(k)
    for section, rows in by_section.items():
        lines += [f"## `{section}`" if section != "(top level)" else "## Top level", "",
                  "| key | unit | type | default | range | description | example |",
                  "|---|---|---|---|---|---|---|"]
        for k in rows:
            desc = (f"({k.variant}) " if k.variant else "") + k.description
            cells = [f"`{k.key}`", k.unit, k.type, k.default, k.range, desc, f"`{k.example}`" if k.example else ""]
            lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        lines.append("")
    return "\n".join(lines)
