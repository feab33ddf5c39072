"""Import a FASTSim vehicle as a qsim vehicle file (``qsim import fastsim FILE -o vehicle.toml``).

FASTSim 3 vehicle files (YAML, as FASTSim 3.1.0 writes them) of a battery-electric (``BEV``) or
conventional (``Conv``) powertrain become a qsim vehicle built from FASTSim's own component models,
which qsim has as ordinary models: the machine's and the engine's efficiency over the output-power
fraction (``model = "power_fraction"``), the constant-efficiency battery
(``model = "constant_efficiency"``), one constant transmission efficiency, the accessories drawn
through the fired engine while braking (``accessories.while_braking = "from_fuel"``) and FASTSim's
gravity (9.8 m/s²) and drag air density. The efficiency curves are written beside the TOML; the
TOML's comments name the source file and FASTSim's field of every number.

Not expressed (the TOML says so where it applies): FASTSim's engine power ramp
(``pwr_ramp_lag_seconds``: it limits the engine's power while it rises, which matters only where
FASTSim then falls behind the trace, as its Fusion does on US06). A hybrid (``HEV``, a parallel
hybrid) is refused: qsim has no parallel-hybrid powertrain yet. FASTSim 2 database rows are put in
FASTSim 3's shape first (:mod:`qsim.io.fastsim2`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qsim.core.errors import VehicleError, read_text_file

#: FASTSim 3.1.0's gravitational acceleration (``fastsim-core``: ``uc::ACC_GRAV``), m/s²
FASTSIM_GRAVITY_MPS2 = 9.8
#: the air density FASTSim 3.1.0 uses for aerodynamic drag: ``Air::get_density(None, None)`` (22 °C at
#: 180 m elevation), kg/m³, checked against its drag history (benchmarks/fastsim_vehicle_notes.md)
FASTSIM_DRAG_AIR_DENSITY_KGPM3 = 1.1728476932776806
#: a qsim motor needs a torque limit: the one that gives the power limit from 1 m/s on (FASTSim
#: limits power only)
TORQUE_FROM_SPEED_MPS = 1.0
#: the engine's idle speed: a FASTSim engine's fuel depends on its power only; the lowest speed
#: keeps qsim's clutch closed from the first moving interval on (no launch slip, which FASTSim has not)
IDLE_SPEED_RADPS = 0.001
MAX_SPEED_MPS = 100.0

POWERTRAINS = {"BEV": "bev", "Conv": "conventional"}
NEEDS = {"HEV": "a parallel hybrid ('parallel_hev'), which qsim does not have yet",
         "PHEV": "a plug-in parallel hybrid, which qsim does not have yet",
         "FCEV": "a fuel-cell electric powertrain, which qsim does not have yet"}


@dataclass
class Imported:
    """A vehicle file's text and the files beside it (name → text)."""

    toml: str
    files: dict[str, str] = field(default_factory=dict)


def _fail(source: str, what: str, fix: str) -> VehicleError:
    return VehicleError(what, file=source, fix=fix)


def read_yaml(path: str | Path) -> dict[str, Any]:
    """A FASTSim 3 vehicle file's contents."""
    try:
        import yaml
    except ImportError:
        raise _fail(str(path), "reading FASTSim 3 files needs PyYAML", "pip install 'qsim-vehicle[import]'") from None
    text, _ = read_text_file(path, VehicleError, "FASTSim 3 vehicle", "a FASTSim 3 vehicle YAML file")
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise _fail(str(path), f"not valid YAML{where}", "give a FASTSim 3 vehicle file (.yaml)") from None
    if not isinstance(doc, dict) or "pt_type" not in doc or "chassis" not in doc:
        raise _fail(str(path), "not a FASTSim 3 vehicle file (no pt_type and chassis)",
                    "give a vehicle YAML as FASTSim 3 writes it (Vehicle.to_file)")
    return doc


def _get(doc: dict[str, Any], dotted: str, source: str) -> Any:
    node: Any = doc
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise _fail(source, f"FASTSim field {dotted} is missing", "give a complete FASTSim 3 vehicle file")
        node = node[part]
    return node


def _number(doc: dict[str, Any], dotted: str, source: str) -> float:
    value = _get(doc, dotted, source)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(source, f"FASTSim field {dotted} is {value!r}, not a number",
                    "give a FASTSim 3 vehicle file with this field set")
    return float(value)


def _curve(doc: dict[str, Any], dotted: str, source: str) -> tuple[list[float], list[float]]:
    interp = _get(doc, dotted, source)
    try:
        x = [float(v) for v in interp["data"]["grid"][0]]
        y = [float(v) for v in interp["data"]["values"]]
    except (KeyError, TypeError, IndexError, ValueError):
        raise _fail(source, f"FASTSim field {dotted} is not a 1-D interpolation table",
                    "give a FASTSim 3 vehicle file with a 1-D efficiency curve") from None
    if len(x) != len(y) or len(x) < 2:
        raise _fail(source, f"FASTSim field {dotted} has {len(x)} grid points and {len(y)} values",
                    "give a 1-D curve of at least two points")
    return x, y


def _csv(x: list[float], y: list[float], source: str, field_name: str) -> str:
    rows = [f"# from {source}, FASTSim's {field_name} (Apache-2.0, NREL FASTSim)",
            "power_fraction,efficiency"] + [f"{a!r},{b!r}" for a, b in zip(x, y, strict=True)]
    return "\n".join(rows) + "\n"


class _Toml:
    def __init__(self, renames: dict[str, str] | None = None) -> None:
        self.lines: list[str] = []
        # the source's own names for FASTSim 3's fields (a FASTSim 2 row's columns), longest first
        self.renames = sorted((renames or {}).items(), key=lambda kv: -len(kv[0]))

    def _named(self, note: str) -> str:
        for k, v in self.renames:
            note = note.replace(k, v)
        return note

    def section(self, name: str) -> None:
        self.lines += ["", f"[{name}]"]

    def key(self, name: str, value: Any, note: str) -> None:
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, str):
            text = '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
        elif isinstance(value, list):
            text = "[" + ", ".join(repr(float(v)) for v in value) + "]"
        else:
            text = repr(float(value))
        self.lines.append(f"{name} = {text}  # {self._named(note)}")

    def comment(self, text: str) -> None:
        self.lines.append(f"# {self._named(text)}")


def from_fastsim3(doc: dict[str, Any], source: str, stem: str, renames: dict[str, str] | None = None,
                  row: str | None = None) -> Imported:
    """The qsim vehicle of a FASTSim 3 vehicle (``source``: the file, named in the comments;
    ``stem``: the name the curve files beside the TOML start with; ``renames`` and ``row``: a FASTSim
    2 database row put in FASTSim 3's shape, :func:`qsim.io.fastsim2.as_fastsim3`)."""
    pt = doc["pt_type"]
    kind = next(iter(pt)) if isinstance(pt, dict) and pt else str(pt)
    if kind in NEEDS:
        raise _fail(source, f"FASTSim powertrain {kind} needs {NEEDS[kind]}",
                    "import a BEV or Conv vehicle, or model this one by hand")
    if kind not in POWERTRAINS:
        raise _fail(source, f"unknown FASTSim powertrain {kind!r}", "give a FASTSim 3 BEV or Conv vehicle")
    p = f"pt_type.{kind}"
    src = Path(source).name
    t = _Toml(renames)
    out = Imported(toml="")
    name = str(doc.get("name") or stem)
    if row is None:
        t.comment(f"Imported from FASTSim 3 vehicle file {src} by `qsim import fastsim` (NREL FASTSim, Apache-2.0).")
        t.comment("Every number names the FASTSim field it comes from; 'FASTSim 3.1.0' marks its fixed conventions.")
    else:
        t.lines.append(f"# Imported from FASTSim 2 vehicle database {src}, row {row!r}, by `qsim import fastsim --row`")
        t.lines.append("# (NREL FASTSim, Apache-2.0). Every number names the database column (or FASTSim 2's rule) it")
        t.lines.append("# comes from; 'FASTSim 3.1.0' marks the conventions of FASTSim 3.1.0, which runs such rows.")
    t.key("schema_version", 1, "qsim vehicle format")
    t.lines[-1] = "schema_version = 1"
    t.lines.append(f'name = "{stem}"')
    desc = f"FASTSim 3: {src}" if row is None else f"FASTSim 2 database: {src}"
    t.lines.append('description = "' + f"{name} ({desc})".replace('"', "'") + '"')
    t.lines.append(f'powertrain = "{POWERTRAINS[kind]}"')

    mass = _get(doc, "mass_kilograms", source)
    if mass is None:
        raise _fail(source, "FASTSim field mass_kilograms is not set (FASTSim would derive it from component masses)",
                    "set the vehicle's mass_kilograms in FASTSim, or model the vehicle by hand")
    r = _number(doc, "chassis.wheel_radius_meters", source)
    t.section("chassis")
    t.key("mass_kg", _number(doc, "mass_kilograms", source), "mass_kilograms: the whole simulated mass (no cargo or driver added)")
    t.key("gravity_mps2", FASTSIM_GRAVITY_MPS2, "FASTSim 3.1.0's g")
    t.key("driven_axle_mass_share", _number(doc, "chassis.drive_axle_weight_frac", source), "chassis.drive_axle_weight_frac")
    t.section("road_load")
    t.lines.append('model = "physical"')
    t.key("drag_coefficient", _number(doc, "chassis.drag_coef", source), "chassis.drag_coef")
    t.key("frontal_area_m2", _number(doc, "chassis.frontal_area_square_meters", source), "chassis.frontal_area_square_meters")
    t.key("rolling_coefficient", _number(doc, "chassis.wheel_rr_coef", source), "chassis.wheel_rr_coef")
    t.key("air_density_kgpm3", FASTSIM_DRAG_AIR_DENSITY_KGPM3, "FASTSim 3.1.0's drag density (22 C, 180 m)")
    t.section("wheel")
    t.key("radius_m", r, "chassis.wheel_radius_meters")
    n_wheels = _number(doc, "chassis.num_wheels", source)
    t.key("inertia_kgm2", n_wheels * _number(doc, "chassis.wheel_inertia_kilogram_square_meters", source),
          "chassis.num_wheels x chassis.wheel_inertia_kilogram_square_meters")
    t.key("adhesion_coefficient", _number(doc, "chassis.wheel_fric_coef", source), "chassis.wheel_fric_coef")
    eta_tx = _get(doc, f"{p}.transmission.eff_interp", source)
    if isinstance(eta_tx, bool) or not isinstance(eta_tx, (int, float)):
        raise _fail(source, f"FASTSim field {p}.transmission.eff_interp is not one constant efficiency",
                    "qsim imports a constant transmission efficiency only")
    w_max = MAX_SPEED_MPS / r
    if kind == "BEV":
        t.section("final_drive")
        t.key("ratio", 1.0, "FASTSim has no ratios: its machine's efficiency depends on power only")
        t.key("efficiency", float(eta_tx), f"{p}.transmission.eff_interp (both directions, as FASTSim)")
        x, y = _curve(doc, f"{p}.em.eff_interp_achieved", source)
        curve = f"{stem}_motor_eff.csv"
        out.files[curve] = _csv(x, y, src, t._named(f"{p}.em.eff_interp_achieved"))
        p_max = _number(doc, f"{p}.em.pwr_out_max_watts", source)
        t.section("motor")
        t.lines.append('model = "power_fraction"')
        t.key("efficiency_curve", curve, f"{p}.em.eff_interp_achieved")
        t.key("max_power_w", p_max, f"{p}.em.pwr_out_max_watts (both quadrants)")
        t.key("max_torque_nm", p_max * r / TORQUE_FROM_SPEED_MPS, "not in FASTSim: its power limit from 1 m/s on")
        t.key("max_speed_radps", w_max, "not in FASTSim: 100 m/s")
        t.lines.append('regen_efficiency = "at_zero_power"  # FASTSim 3.1.0 clamps a negative power fraction to 0')
        res = f"{p}.res"
        eta_b = _get(doc, f"{res}.eff_interp", source)
        if not (isinstance(eta_b, dict) and isinstance(eta_b.get("Constant"), (int, float))):
            raise _fail(source, f"FASTSim field {res}.eff_interp is not Constant",
                        "qsim imports a constant-efficiency battery only")
        t.section("battery")
        t.lines.append('model = "constant_efficiency"')
        t.key("energy_capacity_j", _number(doc, f"{res}.energy_capacity_joules", source), f"{res}.energy_capacity_joules")
        t.key("efficiency", float(eta_b["Constant"]), f"{res}.eff_interp.Constant (one way)")
        t.key("soc_min", _number(doc, f"{res}.min_soc", source), f"{res}.min_soc")
        t.key("soc_max", _number(doc, f"{res}.max_soc", source), f"{res}.max_soc")
        t.key("soc_init", _number(doc, f"{res}.max_soc", source), f"{res}.max_soc: a FASTSim BEV run starts full")
        pb = _number(doc, f"{res}.pwr_out_max_watts", source)
        t.key("max_discharge_power_w", pb, f"{res}.pwr_out_max_watts")
        t.key("max_charge_power_w", pb, f"{res}.pwr_out_max_watts")
        t.section("brakes")
        t.key("regen_share", 1.0, "FASTSim regenerates all braking up to the machine's limit")
        t.section("accessories")
        t.key("electrical_power_w", _number(doc, "pwr_aux_base_watts", source), "pwr_aux_base_watts (at the battery terminals)")
    else:
        fc = f"{p}.fc"
        t.section("final_drive")
        t.key("ratio", 1.0, "FASTSim has no ratios: its engine's efficiency depends on power only")
        t.section("gearbox")
        t.key("ratios", [1.0], "one fixed ratio (see final_drive)")
        t.key("efficiency", float(eta_tx), f"{p}.transmission.eff_interp (traction; FASTSim's engine does not brake)")
        x, y = _curve(doc, f"{fc}.eff_interp_from_pwr_out", source)
        curve = f"{stem}_engine_eff.csv"
        out.files[curve] = _csv(x, y, src, t._named(f"{fc}.eff_interp_from_pwr_out"))
        lhv = _number(doc, f"{p}.fs.specific_energy_joules_per_kilogram", source)
        t.section("engine")
        t.lines.append('model = "power_fraction"')
        t.key("efficiency_curve", curve, f"{fc}.eff_interp_from_pwr_out")
        t.key("max_power_w", _number(doc, f"{fc}.pwr_out_max_watts", source), f"{fc}.pwr_out_max_watts")
        t.key("idle_speed_radps", IDLE_SPEED_RADPS, "not in FASTSim (fuel depends on power only): no launch slip")
        t.key("max_speed_radps", w_max, "not in FASTSim: 100 m/s")
        idle_w = _number(doc, f"{fc}.pwr_idle_fuel_watts", source)
        if idle_w > 0.0:
            t.key("idle_fuel_rate_gps", idle_w / lhv * 1e3, f"{fc}.pwr_idle_fuel_watts / fs.specific_energy")
        t.lines.append('fuel = "custom"')
        t.key("lhv_jpkg", lhv, f"{p}.fs.specific_energy_joules_per_kilogram")
        t.key("density_kgpl", 0.749, "not in FASTSim: gasoline")
        t.key("co2_gpg", 3.09, "not in FASTSim: gasoline")
        if _get(doc, p, source).get("stop_start"):
            t.key("stop_at_standstill", True, "stop_start")
        ramp = _get(doc, f"{fc}.pwr_ramp_lag_seconds", source)
        t.comment(f"not expressed: {fc}.pwr_ramp_lag_seconds = {ramp} (FASTSim's engine power ramp; it matters "
                  "only where FASTSim then misses the trace, e.g. the Fusion on US06)")
        t.section("accessories")
        alt = _number(doc, f"{p}.alt_eff", source)
        t.key("mechanical_power_w", _number(doc, "pwr_aux_base_watts", source) / alt,
              f"pwr_aux_base_watts / {p}.alt_eff, from the engine shaft")
        t.lines.append('while_braking = "from_fuel"  # FASTSim: the fired engine drives the accessories while braking')
    out.toml = "\n".join(t.lines) + "\n"
    return out


def import_file(path: str | Path, out: str | Path, row: str | None = None) -> list[Path]:
    """Import the FASTSim 3 vehicle ``path`` (or, with ``row``, that row of the FASTSim 2 vehicle
    database CSV ``path``) into the vehicle file ``out`` (curves beside it); the paths written."""
    target = Path(out)
    if row is not None:
        from qsim.io import fastsim2

        rows = fastsim2.read_rows(path)
        doc, renames = fastsim2.as_fastsim3(fastsim2.find_row(rows, row, str(path)), str(path))
        imported = from_fastsim3(doc, str(path), target.stem, renames, row=row)
    else:
        imported = from_fastsim3(read_yaml(path), str(path), target.stem)
    written = []
    for name, text in imported.files.items():
        (target.parent / name).write_text(text, encoding="utf-8")
        written.append(target.parent / name)
    target.write_text(imported.toml, encoding="utf-8")
    return [target, *written]
