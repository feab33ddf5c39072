"""Vehicle files: load a TOML, validate it against :mod:`qsim.io.schema`, and build stage parameters.

Validation happens here, at the edge, and every error names the file and the dotted key path:
``vehicles/x.toml: motor.max_current_a must be > 0 (got -5)``. Maps referenced by a vehicle are
resolved relative to the vehicle file first, then as bundled names.
"""

from __future__ import annotations

import copy
import hashlib
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from qsim.battery.rint import RintParams
from qsim.core.errors import MapError, QsimError, VehicleError, read_text_file
from qsim.core.maps import Curve, Map2D
from qsim.core.vehicle import Vehicle
from qsim.io import map_files, schema, vehicle_gearbox
from qsim.io.resources import resolve
from qsim.io.schema_errors import pydantic_error
from qsim.powertrains import registry
from qsim.stages.accessories import AccessoryParams
from qsim.stages.auxiliaries import from_spec as aux_from_spec
from qsim.stages.brakes import BrakeParams
from qsim.stages.driveline import GearStageParams
from qsim.stages.motor import MotorParams
from qsim.stages.roadload import RoadLoadParams
from qsim.stages.wheel import WheelParams

if TYPE_CHECKING:  # (qsim.stages.engine is imported where an engine is built: a battery-electric run never loads it)
    from qsim.stages.engine import EngineParams

FUELS = {  # LHV J/kg, density kg/L, g CO2 per g fuel (carbon mass fraction × 44/12)
    "gasoline": (42.6e6, 0.749, 3.17),  # ADVISOR fc_fuel_lhv 42600 J/g, 749 g/L; EU reference fuel 86.5 % C
    "diesel": (43.0e6, 0.835, 3.16),  # 86.2 % C (EN 590 typical)
}


# --------------------------------------------------------------------------------------------
# Loading and validation


def set_dotted(raw: dict[str, Any], key: str, value: Any) -> None:
    """Set ``raw["a"]["b"] = value`` for key ``"a.b"`` (creating tables as needed)."""
    parts = key.split(".")
    node = raw
    for part in parts[:-1]:
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise VehicleError(f"{key}: '{part}' is a value, not a table", fix="check the key path")
        node = nxt
    node[parts[-1]] = value


def read_vehicle_toml(path: Path) -> tuple[dict[str, Any], bytes]:
    label = str(path)
    text, data = read_text_file(path, VehicleError, "TOML", "a vehicle .toml file")
    if not text.strip():
        raise VehicleError("empty file", file=label, fix="see the bundled vehicles ('qsim vehicles') for examples")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise VehicleError(f"invalid TOML: {exc}", file=label, fix="fix the syntax") from None
    except RecursionError:  # (the TOML reader recurses once per level of nested arrays or tables)
        raise VehicleError(f"values nested more than {MAX_DEPTH} levels deep", file=label,
                           fix="a vehicle file's values are numbers, strings or flat lists") from None
    if _depth(raw) > MAX_DEPTH:
        raise VehicleError(f"values nested more than {MAX_DEPTH} levels deep", file=label,
                           fix="a vehicle file's values are numbers, strings or flat lists")
    return raw, data


#: the deepest nesting of tables and lists a vehicle file may have (the schema's deepest is 4)
MAX_DEPTH = 16


def _depth(node: Any, level: int = 0) -> int:
    """How deeply tables and lists nest in ``node`` (stops counting past MAX_DEPTH)."""
    if level > MAX_DEPTH:
        return level
    items = node.values() if isinstance(node, dict) else node if isinstance(node, list) else None
    if items is None:
        return level
    return max((_depth(x, level + 1) for x in items), default=level + 1)


def load_vehicle(name_or_path: str | Path | Vehicle, overrides: dict[str, Any] | None = None) -> Vehicle:
    """Load a vehicle from a path or a bundled name, optionally with dotted-key overrides."""
    if isinstance(name_or_path, Vehicle):
        if not overrides:
            return name_or_path
        # (build_vehicle copies the raw dict before it sets the overrides: the base is left as it is)
        return build_vehicle(name_or_path.raw, name_or_path.source, overrides=overrides, digest=name_or_path.sha256)
    try:
        path = resolve(name_or_path, "vehicles")
    except QsimError as exc:
        raise VehicleError(exc.what, file=exc.file, fix=exc.fix) from None
    raw, data = read_vehicle_toml(path)
    return build_vehicle(raw, str(path), overrides=overrides, digest=hashlib.sha256(data).hexdigest())


def validate_spec(raw: dict[str, Any], label: str) -> schema.VehicleSpec:
    from pydantic import ValidationError

    version = raw.get("schema_version")
    if version is None:
        raise VehicleError("missing key schema_version", file=label,
                           fix=f"add schema_version = {schema.SCHEMA_VERSION} at the top")
    if isinstance(version, int) and version < schema.SCHEMA_VERSION:
        raise VehicleError(f"schema_version {version} is older than this qsim's {schema.SCHEMA_VERSION}",
                           file=label, fix="see 'Vehicle files → migration' in the README")
    if isinstance(version, int) and version > schema.SCHEMA_VERSION:
        raise VehicleError(f"schema_version {version} is newer than this qsim's {schema.SCHEMA_VERSION}",
                           file=label, fix="upgrade qsim")
    try:
        return schema.VehicleSpec.model_validate(raw)
    except ValidationError as exc:
        raise pydantic_error(exc, label) from None


def copy_tree(value: Any) -> Any:
    """A copy of a parsed TOML value: its tables and arrays copied, the leaves (numbers, strings,
    booleans, dates: immutable) shared — what ``copy.deepcopy`` gives, several times faster."""
    if isinstance(value, dict):
        return {k: copy_tree(v) for k, v in value.items()}
    if isinstance(value, list):
        return [copy_tree(v) for v in value]
    return value if isinstance(value, (str, int, float, bool, type(None))) else copy.deepcopy(value)


def build_vehicle(raw: dict[str, Any], label: str, overrides: dict[str, Any] | None = None,
                  digest: str = "") -> Vehicle:
    """Validate a raw vehicle dict and build the stage parameters."""
    raw = copy_tree(raw)
    for key, value in (overrides or {}).items():
        set_dotted(raw, key, copy_tree(value))
    spec = validate_spec(raw, label)
    base = Path(label).parent if label else Path(".")
    try:
        return _build(spec, raw, label, base, digest)
    except QsimError as exc:
        raise exc.with_file(label) from None


# --------------------------------------------------------------------------------------------
# Building stage parameters


def _build(spec: schema.VehicleSpec, raw: dict, label: str, base: Path, digest: str) -> Vehicle:
    ch, rl, wh, fd = spec.chassis, spec.road_load, spec.wheel, spec.final_drive
    derived: dict[str, float] = {}

    motor = engine = battery = None
    soc_init = 0.0
    pack_mass = 0.0
    battery_model = None
    if spec.battery is not None:
        battery, pack_mass = _battery(spec.battery, base)
        soc_init = spec.battery.soc_init
        battery_model = _battery_model(spec.battery, battery)
    if spec.motor is not None:
        motor = _motor(spec.motor, base, battery)
    if spec.engine is not None:
        engine = _engine(spec.engine, base)
    generator = genset = None
    if spec.generator is not None:
        generator = _motor(spec.generator, base, battery, key="generator")
    pt = registry.get(spec.powertrain)
    if "genset" in pt.allows:
        genset = _genset(spec.genset or schema.Genset(), engine, generator)

    if ch.mass_kg is not None:
        mass = ch.mass_kg + pack_mass + ch.cargo_mass_kg + ch.driver_mass_kg
    else:
        # EPA equivalent test weight (includes its standard payload and the pack); a payload given
        # on top of it is added like on any other vehicle
        mass = rl.test_mass_kg + ch.cargo_mass_kg + ch.driver_mass_kg

    gb = spec.gearbox
    cvt = None
    if gb is not None and gb.model == "cvt":
        ratios, cvt = vehicle_gearbox.cvt(gb, base)
        eff = np.full(ratios.size, float(gb.efficiency))  # (a CVT's efficiency is one number: schema)
        gearbox = GearStageParams(efficiency=eff, spin_loss_w=gb.spin_loss_w)
        shift, upshift, j_gb = gb.shift, None, gb.inertia_kgm2
    elif gb is not None:
        ratios = np.asarray(gb.ratios, dtype=float)
        eff = np.asarray(gb.efficiency if isinstance(gb.efficiency, list) else [gb.efficiency] * ratios.size)
        loss_map = None
        if gb.model == "map":
            p, m = map_files.file_ref(gb.loss_map, base, "gearbox.loss_map")
            x, y, z = map_files.loss_torque_map(p, m)
            loss_map = Map2D(x, y, z, z_name="loss_torque_nm", source=p)
        gearbox = GearStageParams(efficiency=eff, spin_loss_w=gb.spin_loss_w, loss_map=loss_map)
        shift = gb.shift
        upshift = np.asarray(gb.upshift_speeds_mps) if gb.upshift_speeds_mps else None
        j_gb = gb.inertia_kgm2
    else:
        ratios = np.ones(1)
        gearbox = GearStageParams()
        shift, upshift, j_gb = "min_fuel", None, 0.0
    automatic = vehicle_gearbox.automatic(spec.torque_converter, gb, base) if spec.torque_converter is not None else None
    shift_map = None
    if gb is not None and gb.shift == "shift_map" and gb.model != "cvt":
        if not pt.engine_drives_wheels:
            raise VehicleError("gearbox.shift = 'shift_map' needs an engine driving the wheels (a conventional car)",
                               fix="choose shift = 'min_fuel', 'schedule' or 'cycle'")
        shift_map = vehicle_gearbox.shift_map(gb, ratios, fd.ratio, wh.radius_m)
    fd_map = None
    if fd.model == "map":
        p, m = map_files.file_ref(fd.loss_map, base, "final_drive.loss_map")
        x, y, z = map_files.loss_torque_map(p, m)
        fd_map = Map2D(x, y, z, z_name="loss_torque_nm", source=p)
    final_drive = GearStageParams(efficiency=fd.efficiency, spin_loss_w=fd.spin_loss_w, loss_map=fd_map)

    # equivalent rotating mass: wheels, final drive, then gearbox + machine at the gearbox input
    # (a series hybrid's engine is not coupled to the wheels)
    j_machine = (spec.motor.inertia_kgm2 if spec.motor is not None else 0.0) + (
        spec.engine.inertia_kgm2 if spec.engine is not None and pt.engine_drives_wheels else 0.0)
    r = wh.radius_m
    i_fd = fd.ratio
    if ch.rotating_mass_kg is not None:
        # the wheels' and driveline's equivalent mass, given: it replaces their inertias (refused with
        # them), while the machines' inertias still count through their gears
        given = {k: v for k, v in (("wheel", wh.inertia_kgm2), ("final_drive", fd.inertia_kgm2),
                                   ("gearbox", j_gb)) if v}
        if given:
            raise VehicleError(f"chassis.rotating_mass_kg replaces the wheel and driveline inertias, and "
                               f"{', '.join(k + '.inertia_kgm2' for k in given)} is given too", file=label,
                               fix="give either chassis.rotating_mass_kg or the inertias")
        fixed, j_gb = ch.rotating_mass_kg, 0.0
    else:
        fixed = (wh.inertia_kgm2 + fd.inertia_kgm2 * i_fd**2) / r**2
    m_rot = fixed + (j_gb + j_machine) * (i_fd * ratios) ** 2 / r**2
    if ratios.size == 1:
        fixed = float(m_rot[0])  # one ratio: every rotating part keeps its speed ratio to the wheels
    road = RoadLoadParams(
        model=rl.model, mass_kg=mass, gravity_mps2=ch.gravity_mps2, rotating_mass_kg=m_rot, fixed_rotating_mass_kg=float(fixed),
        drag_coefficient=getattr(rl, "drag_coefficient", 0.0), frontal_area_m2=getattr(rl, "frontal_area_m2", 0.0),
        air_density_kgpm3=getattr(rl, "air_density_kgpm3", 1.2),
        rolling_coefficient=getattr(rl, "rolling_coefficient", 0.0),
        rolling_coefficient_spm=getattr(rl, "rolling_coefficient_spm", 0.0),
        coastdown_a_n=getattr(rl, "a_n", 0.0), coastdown_b_nspm=getattr(rl, "b_nspm", 0.0),
        coastdown_c_ns2pm2=getattr(rl, "c_ns2pm2", 0.0))
    wheel = WheelParams(radius_m=r, adhesion_coefficient=wh.adhesion_coefficient,
                        driven_mass_kg=mass * ch.driven_axle_mass_share, gravity_mps2=ch.gravity_mps2)
    br = spec.brakes
    brakes = BrakeParams(regen_share=br.regen_share, regen_min_speed_mps=br.regen_min_speed_mps)
    if motor is not None and br.regen_max_power_w is not None:
        motor = _replace(motor, max_regen_power_w=min(motor.max_regen_power_w, br.regen_max_power_w))
    acc = spec.accessories
    accessories = AccessoryParams(electrical_power_w=acc.electrical_power_w,
                                  mechanical_power_w=acc.mechanical_power_w,
                                  alternator_efficiency=acc.alternator_efficiency,
                                  braking_drives=acc.while_braking == "from_braking")

    derived["test_mass_kg"] = float(mass)
    derived["pack_mass_kg"] = float(pack_mass)
    derived["rotating_mass_kg"] = float(m_rot[0]) if m_rot.size == 1 else float(m_rot.mean())
    if m_rot.size > 1:
        for g, mr in enumerate(m_rot, start=1):
            derived[f"rotating_mass_gear{g}_kg"] = float(mr)
    if motor is not None:
        w = np.linspace(0, motor.max_speed_radps if np.isfinite(motor.max_speed_radps) else 1500.0, 400)
        from qsim.stages.motor import torque_limits
        tmax, tmin = torque_limits(motor, w)
        derived["motor_peak_torque_nm"] = float(tmax.max())
        derived["motor_peak_power_w"] = float((tmax * w).max())
        derived["motor_peak_regen_power_w"] = float((-tmin * w).max())
    if engine is not None:
        w = np.linspace(engine.idle_speed_radps, engine.max_speed_radps, 400)
        t = engine.max_torque(w) * engine.torque_scale
        derived["engine_peak_torque_nm"] = float(t.max())
        derived["engine_peak_power_w"] = float((t * w).max())
    if battery is not None:
        derived["battery_capacity_ah"] = battery.capacity_c / 3600.0
        derived["battery_nominal_voltage_v"] = float(battery.ocv_v(np.asarray(0.5)))
        derived["battery_energy_j"] = battery.stored_energy_j(0.0, 1.0)
        derived["battery_usable_energy_j"] = battery.stored_energy_j(battery.soc_min, battery.soc_max)
    if genset is not None:
        derived["genset_max_power_w"] = genset.line.max_power_w
        derived["genset_best_power_w"] = genset.line.best_power_w
        derived["genset_best_efficiency"] = genset.line.best_efficiency
    return Vehicle(name=spec.name, powertrain=spec.powertrain, spec=spec, raw=raw, source=label, sha256=digest,
                   road=road, wheel=wheel, brakes=brakes, final_drive_ratio=fd.ratio, final_drive=final_drive,
                   gear_ratios=ratios, gearbox=gearbox, shift=shift, upshift_speeds_mps=upshift,
                   accessories=accessories, motor=motor, engine=engine, battery=battery,
                   battery_model=battery_model, soc_init=soc_init,
                   regen_max_torque_nm=br.regen_max_torque_nm or np.inf, derived=derived,
                   auxiliaries=aux_from_spec(spec.auxiliaries), generator=generator, genset=genset,
                   control=(spec.control or schema.Control()) if "control" in pt.allows else None,
                   power_net=_power_net(spec.power_net, base), automatic=automatic, shift_map=shift_map, cvt=cvt)


def _power_net(spec, base: Path):
    if spec is None:  # (no [power_net]: qsim.powertrains.power_net is not even imported)
        return None
    from qsim.powertrains.power_net import from_spec

    return from_spec(spec, base)


def _replace(obj, **kw):
    from dataclasses import replace
    return replace(obj, **kw)


def _battery(b: schema.Battery, base: Path) -> tuple[RintParams, float]:
    inf = np.inf
    if b.model == "constant_efficiency":
        from qsim.battery.constant import ConstantEfficiencyParams, pack

        assert b.energy_capacity_j is not None and b.efficiency is not None  # (the schema checks)
        cp = ConstantEfficiencyParams(b.energy_capacity_j, b.efficiency, b.nominal_voltage_v)
        return pack(cp, b.soc_min, b.soc_max, b.max_discharge_power_w or inf, b.max_charge_power_w or inf), 0.0
    assert b.cell is not None
    p, m = map_files.file_ref(b.cell, base, "battery.cell")
    table = map_files.cell_table(p, m, float(b.temperature_c))
    inf = np.inf
    params = RintParams(
        cell=table, cells_series=b.cells_series, cells_parallel=b.cells_parallel, soc_min=b.soc_min,
        soc_max=b.soc_max, max_discharge_power_w=b.max_discharge_power_w or inf,
        max_charge_power_w=b.max_charge_power_w or inf, max_current_a=b.max_current_a or inf,
        min_cell_voltage_v=b.min_cell_voltage_v or 0.0, max_cell_voltage_v=b.max_cell_voltage_v or inf,
        capacity_ah=b.capacity_ah, coulombic_efficiency=b.coulombic_efficiency)
    pack_mass = (b.cell_mass_kg or 0.0) * b.cells_series * b.cells_parallel
    return params, pack_mass


def _battery_model(b: schema.Battery, rint_params: RintParams):
    """Parameters of the rc / kibam models (they reuse the Rint pack's tables and limits)."""
    if b.model == "rc":
        from qsim.battery.rc import RCParams

        return RCParams(rint=rint_params, r_ohm=tuple(b.rc_r_ohm), tau_s=tuple(b.rc_tau_s))
    if b.model == "kibam":
        from qsim.battery.kibam import KibamParams

        return KibamParams(rint=rint_params, c=b.kibam_c, k_per_s=b.kibam_k_per_s)
    if b.model == "constant_efficiency":
        from qsim.battery.constant import ConstantEfficiencyParams

        return ConstantEfficiencyParams(b.energy_capacity_j, b.efficiency, b.nominal_voltage_v)
    return None


def _motor(mo, base: Path, battery: RintParams | None, key: str = "motor") -> MotorParams:
    inf = np.inf
    if mo.model == "map":
        p, m = map_files.file_ref(mo.efficiency_map, base, f"{key}.efficiency_map")
        pe, me = map_files.file_ref(mo.envelope, base, f"{key}.envelope")
        peak_torque, peak_power, signs_ok = map_files.envelope_peaks(pe, me)
        if not signs_ok:
            raise VehicleError(f"{key}.envelope: max_torque_nm must be >= 0 and min_torque_nm <= 0",
                               fix=f"check {pe}")
        if not (peak_torque > 0 and peak_power > 0):  # (a machine that cannot drive: scaling it divides by 0)
            raise VehicleError(f"{key}.envelope: max_torque_nm is 0 at every speed above 0 (no driving torque)",
                               fix=f"check {pe}")
        loss_map, max_torque, min_torque = map_files.motor_maps(p, m, pe, me, mo.out_of_range)
        scale = 1.0
        if mo.peak_torque_nm is not None:
            scale = mo.peak_torque_nm / peak_torque
        elif mo.peak_power_w is not None:
            scale = mo.peak_power_w / peak_power
        return MotorParams(model="map", max_torque=max_torque, min_torque=min_torque, loss_map=loss_map,
                           torque_scale=scale, max_power_w=mo.max_power_w or inf,
                           max_regen_power_w=mo.max_regen_power_w or inf,
                           max_speed_radps=mo.max_speed_radps or float(max_torque.x[-1]))
    if mo.model == "loss_model":
        w = np.array([0.0, mo.max_speed_radps])
        return MotorParams(model="loss_model", max_torque=Curve(w, np.full(2, mo.max_torque_nm)),
                           min_torque=Curve(w, np.full(2, -mo.max_torque_nm)), max_power_w=mo.max_power_w,
                           max_regen_power_w=mo.max_power_w, max_speed_radps=mo.max_speed_radps,
                           k_copper_w_per_nm2=mo.k_copper_w_per_nm2, k_iron_w_per_radps=mo.k_iron_w_per_radps,
                           k_windage_w_per_radps3=mo.k_windage_w_per_radps3, constant_loss_w=mo.constant_loss_w)
    if mo.model == "power_fraction":
        p, m = map_files.file_ref(mo.efficiency_curve, base, f"{key}.efficiency_curve")
        w = np.array([0.0, mo.max_speed_radps])
        return MotorParams(model="power_fraction", max_torque=Curve(w, np.full(2, mo.max_torque_nm)),
                           min_torque=Curve(w, np.full(2, -mo.max_torque_nm)), max_power_w=mo.max_power_w,
                           max_regen_power_w=mo.max_power_w, max_speed_radps=mo.max_speed_radps,
                           efficiency_curve=map_files.power_fraction_curve(p, m),
                           regen_at_zero_power=mo.regen_efficiency == "at_zero_power")
    # dc machine: K in V·s/rad from V per 1000 rpm; supply voltage from the pack's nominal OCV
    k = mo.back_emf_v_per_krpm / (1000.0 * 2.0 * np.pi / 60.0)
    supply = float(battery.ocv_v(np.asarray(0.5))) if battery is not None else inf
    return MotorParams(model="dc", k_nm_per_a=k, resistance_ohm=mo.resistance_ohm,
                       no_load_current_a=mo.no_load_current_a, max_current_a=mo.max_current_a,
                       supply_voltage_v=supply, controller_efficiency=mo.controller_efficiency,
                       max_speed_radps=mo.max_speed_radps or (supply / k if np.isfinite(supply) else inf))


def _engine(e: schema.Engine | schema.EnginePowerFraction, base: Path) -> EngineParams:
    from qsim.stages.engine import EngineParams, power_fraction_engine

    if isinstance(e, schema.EnginePowerFraction):
        p, m = map_files.file_ref(e.efficiency_curve, base, "engine.efficiency_curve")
        lhv, dens, co2 = FUELS.get(e.fuel, (None, None, None))
        return power_fraction_engine(
            map_files.power_fraction_curve(p, m), e.max_power_w, e.idle_speed_radps, e.max_speed_radps,
            lhv_jpkg=e.lhv_jpkg or lhv, density_kgpl=e.density_kgpl or dens, co2_gpg=e.co2_gpg or co2,
            idle_fuel_rate_gps=e.idle_fuel_rate_gps, stop_at_standstill=e.stop_at_standstill)

    p, m = map_files.file_ref(e.fuel_map, base, "engine.fuel_map")
    pe, me = map_files.file_ref(e.envelope, base, "engine.envelope")
    ew, tmax, _ = map_files.envelope(pe, me, "closed_throttle_torque_nm")
    fuel_map, max_torque, closed_throttle = map_files.engine_maps(p, m, pe, me)
    if not (tmax.max() > 0 and (tmax * ew).max() > 0):  # (an engine that cannot drive: scaling it divides by 0)
        raise VehicleError("engine.envelope: max_torque_nm is 0 at every speed above 0 (no driving torque)",
                           fix=f"check {pe}")
    scale = 1.0
    if e.peak_torque_nm is not None:
        scale = e.peak_torque_nm / tmax.max()
    elif e.peak_power_w is not None:
        scale = e.peak_power_w / (tmax * ew).max()
    lhv, dens, co2 = FUELS.get(e.fuel, (None, None, None))
    lhv = e.lhv_jpkg or lhv
    idle_rate = e.idle_fuel_rate_gps if e.idle_fuel_power_w is None else e.idle_fuel_power_w / lhv * 1e3
    _check_fuel_map(fuel_map, lhv, p)
    return EngineParams(
        fuel_map=fuel_map, max_torque=max_torque, closed_throttle_torque=closed_throttle,
        idle_speed_radps=e.idle_speed_radps, max_speed_radps=e.max_speed_radps or float(ew[-1]),
        lhv_jpkg=lhv, density_kgpl=e.density_kgpl or dens, co2_gpg=e.co2_gpg or co2,
        torque_scale=scale, idle_fuel_rate_gps=idle_rate, fuel_cut=e.fuel_cut,
        launch_speed_radps=e.launch_speed_radps,
        stop_at_standstill=e.stop_at_standstill, cut_torque_nm=e.fuel_cut_torque_nm,
        extra_fuel_power_w=e.accessory_fuel_power_w)


def _check_fuel_map(fuel_map: Map2D, lhv_jpkg: float | None, path: str) -> None:
    """A fuel map an engine can run on: some positive torque at a positive speed, and no point where
    the shaft power exceeds the fuel's (an efficiency above 1 is a negative engine loss)."""
    w, t, f = fuel_map.x, fuel_map.y, fuel_map.z
    if not (np.any(t > 0) and np.any(w > 0)):
        raise MapError("the fuel map has no positive torque at a positive speed", file=path,
                       fix="give torque_nm (>= 0 where the engine drives) and speed_radps of the fired engine")
    if lhv_jpkg:
        shaft = np.maximum(w, 0.0)[:, None] * np.maximum(t, 0.0)[None, :]
        over = shaft > f * 1e-3 * lhv_jpkg * (1.0 + 1e-9)
        if over.any():
            i, j = np.argwhere(over)[0]
            raise MapError(f"at speed_radps={w[i]:g}, torque_nm={t[j]:g} the shaft power {shaft[i, j]:.4g} W exceeds "
                           f"the fuel power {f[i, j] * 1e-3 * lhv_jpkg:.4g} W (an efficiency above 1)", file=path,
                           fix="check the fuel-rate unit (g/s) and the torque and speed columns")


def _genset(g: schema.Genset, engine: EngineParams, generator: MotorParams):
    """Genset parameters and the least-fuel operating line (qsim.stages.genset); an empty envelope is an error."""
    from qsim.stages.genset import EmptyEnvelope, GensetParams, cached_operating_line

    try:
        line = cached_operating_line(engine, generator, g.speed_ratio, max_power_w=g.max_power_w,
                                     points=g.line_points)
    except EmptyEnvelope as exc:
        raise VehicleError(f"genset: empty operating envelope: {exc}",
                           fix="check genset.speed_ratio, the [engine] and [generator] maps and their scaling") from None
    if g.min_power_w >= line.max_power_w:
        raise VehicleError(f"genset.min_power_w ({g.min_power_w:g}) is not below the genset's maximum electric "
                           f"power ({line.max_power_w:.0f} W)", fix="lower genset.min_power_w")
    return GensetParams(engine=engine, generator=generator, speed_ratio=g.speed_ratio, line=line,
                        min_power_w=g.min_power_w, min_on_time_s=g.min_on_time_s, min_off_time_s=g.min_off_time_s,
                        start_fuel_g=g.start_fuel_g)
