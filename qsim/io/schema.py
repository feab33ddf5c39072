"""The vehicle file format (TOML), as pydantic models.

Every key carries its SI unit suffix. A vehicle carries only the components it has; each stage
names its model explicitly. ``qsim schema`` prints the JSON Schema generated from these models.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from qsim.io.schema_aux import Auxiliaries
from qsim.io.schema_fastsim import EnginePowerFraction, MotorPowerFraction
from qsim.io.schema_gearbox import Gearbox, TorqueConverter
from qsim.io.schema_types import Eff, Frac, Mass, NonNeg, Pos, PosMass, Ratio, Signed, Strict, TemperatureC
from qsim.powertrains import registry
from qsim.strategies.names import NAMES, THERMOSTAT

SCHEMA_VERSION = 1


class Chassis(Strict):
    """Masses. The test mass is ``mass_kg + cargo_mass_kg + driver_mass_kg`` (+ the pack, see battery)."""

    mass_kg: PosMass | None = Field(None, description="curb mass, kg (excludes the pack if battery.cell_mass_kg is given)")
    cargo_mass_kg: Mass = Field(0.0, description="payload added to the test mass, kg")
    driver_mass_kg: Mass = Field(0.0, description="driver (and passengers) added to the test mass, kg")
    rotating_mass_kg: Mass | None = Field(None, description="equivalent mass of rotating parts, kg; "
                                            "default: from the wheel, driveline and machine inertias")
    gravity_mps2: Annotated[float, Field(ge=9.7, le=9.9)] = Field(
        9.80665, description="gravitational acceleration, m/s^2 (standard gravity; FASTSim uses 9.8, the QSS "
        "Toolbox 9.81): rolling, grade and adhesion forces")
    driven_axle_mass_share: Annotated[float, Field(gt=0, le=1)] = Field(
        0.6, description="share of the test mass on the driven axle(s), for the adhesion limit")


class RoadLoadPhysical(Strict):
    model: Literal["physical"] = Field(description="physical: road load from Cd, frontal area and rolling coefficient")
    drag_coefficient: Pos = Field(description="aerodynamic drag coefficient Cd")
    frontal_area_m2: Pos = Field(description="frontal area A, m² (F_aero = ½ ρ Cd A v²); or give width_m and "
                                 "height_m")
    width_m: Pos | None = Field(None, description="overall width (without mirrors), m: with height_m, the frontal "
                                "area is frontal_fill_factor × width × height")
    height_m: Pos | None = Field(None, description="overall height, m (see width_m)")
    frontal_fill_factor: Annotated[float, Field(gt=0, le=1)] = Field(
        0.81, description="share of width × height the silhouette fills (Hucho: ≈ 0.81–0.85 for cars)")

    @model_validator(mode="before")
    @classmethod
    def _area_from_size(cls, data):
        from qsim.io.conveniences import FRONTAL_FILL_FACTOR, frontal_area_m2

        if not isinstance(data, dict) or ("width_m" not in data and "height_m" not in data):
            return data
        if "frontal_area_m2" in data:
            raise ValueError("give frontal_area_m2 or width_m and height_m, not both")
        w, h = data.get("width_m"), data.get("height_m")
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and x > 0 for x in (w, h)):
            raise ValueError("width_m and height_m must both be given, > 0, for the frontal area")
        fill = data.get("frontal_fill_factor", FRONTAL_FILL_FACTOR)
        if not isinstance(fill, (int, float)) or isinstance(fill, bool) or not 0 < fill <= 1:
            return data  # (the field's own check reports it)
        return {**data, "frontal_area_m2": frontal_area_m2(float(w), float(h), float(fill))}
    rolling_coefficient: NonNeg = Field(description="rolling resistance coefficient Crr (F_roll = Crr m g cos θ)")
    rolling_coefficient_spm: NonNeg = Field(0.0, description="speed-proportional rolling coefficient, s/m")
    air_density_kgpm3: Pos = Field(1.2, description="air density ρ, kg/m³")


class RoadLoadCoastdown(Strict):
    model: Literal["coastdown"] = Field(description="coastdown: road load F = A + B v + C v² from a coast-down test")
    a_n: NonNeg = Field(description="coast-down A, N")
    b_nspm: Signed = Field(description="coast-down B, N/(m/s)")
    c_ns2pm2: Pos = Field(description="coast-down C, N/(m/s)^2")
    test_mass_kg: PosMass | None = Field(None, description="equivalent test weight, kg; the mass unless chassis.mass_kg is given")


class Wheel(Strict):
    radius_m: Annotated[float, Field(gt=0, le=3)] = Field(description="dynamic rolling radius, m (at most 3 m); or give tire")
    tire: str | None = Field(None, description="tyre code such as \"215/50R17\": radius_m = 0.97 × the unloaded "
                             "radius (rim/2 + width × aspect)")

    @model_validator(mode="before")
    @classmethod
    def _radius_from_tire(cls, data):
        from qsim.io.conveniences import tyre_radius_m

        if not isinstance(data, dict) or data.get("tire") is None:
            return data
        if "radius_m" in data:
            raise ValueError("give radius_m or tire, not both")
        if not isinstance(data["tire"], str):
            raise ValueError("tire must be a tyre code such as \"215/50R17\"")  # noqa: TRY004 (pydantic reports a ValueError)
        return {**data, "radius_m": tyre_radius_m(data["tire"])}
    inertia_kgm2: NonNeg = Field(0.0, description="all wheels together, kg m^2")
    adhesion_coefficient: Annotated[float, Field(gt=0, le=2)] | None = Field(None, description="tyre–road friction coefficient μ for the adhesion limit; default: no limit")


class FinalDrive(Strict):
    model: Literal["constant", "map"] = Field("constant", description="constant: one efficiency; map: a torque-loss map")
    ratio: Ratio = Field(description="final drive ratio (input speed / wheel speed)")
    efficiency: Eff = Field(1.0, description="constant efficiency, both directions (model = 'constant')")
    loss_map: str | None = Field(None, description="torque-loss map (model = 'map'): speed_radps,torque_nm,loss_torque_nm")
    spin_loss_w: NonNeg = Field(0.0, description="speed-independent spin loss while turning, W")
    inertia_kgm2: NonNeg = Field(0.0, description="rotating inertia at the final drive input, kg m^2")

    @model_validator(mode="after")
    def _map(self):
        if self.model == "map" and not self.loss_map:
            raise ValueError("model = 'map' needs loss_map")
        return self


class MotorMap(Strict):
    model: Literal["map"] = Field(description="map: efficiency map and torque envelope from files")
    efficiency_map: str = Field(description="bundled name or path: speed_radps,torque_nm,efficiency")
    envelope: str = Field(description="bundled name or path: speed_radps,max_torque_nm,min_torque_nm")
    peak_torque_nm: Pos | None = Field(None, description="scale the map to this peak torque")
    peak_power_w: Pos | None = Field(None, description="scale the map to this peak power")
    max_power_w: Pos | None = Field(None, description="cap on motoring shaft power, W; default: the envelope's")
    max_regen_power_w: Pos | None = Field(None, description="cap on generating shaft power, W; default: the envelope's")
    max_speed_radps: Pos | None = Field(None, description="highest machine speed, rad/s; default: the map's")
    inertia_kgm2: NonNeg = Field(0.0, description="rotor inertia, kg m^2")
    out_of_range: Literal["clip", "extrapolate"] = Field("clip", description="operating points outside the map: clip to its edge or extrapolate")

    @model_validator(mode="after")
    def _scale(self):
        if self.peak_torque_nm is not None and self.peak_power_w is not None:
            raise ValueError("give peak_torque_nm or peak_power_w, not both")
        return self


class MotorLossModel(Strict):
    model: Literal["loss_model"] = Field(description="loss_model: copper, iron, windage and constant losses")
    k_copper_w_per_nm2: NonNeg = Field(description="copper loss per torque squared, W/(N m)^2")
    k_iron_w_per_radps: NonNeg = Field(0.0, description="iron loss per speed, W/(rad/s)")
    k_windage_w_per_radps3: NonNeg = Field(0.0, description="windage loss per speed cubed, W/(rad/s)^3")
    constant_loss_w: NonNeg = Field(0.0, description="constant loss while turning, W")
    max_torque_nm: Pos = Field(description="peak torque, N m")
    max_power_w: Pos = Field(description="peak shaft power, W")
    max_speed_radps: Pos = Field(description="highest machine speed, rad/s")
    inertia_kgm2: NonNeg = Field(0.0, description="rotor inertia, kg m^2")


class MotorDC(Strict):
    model: Literal["dc"] = Field(description="dc: DC-equivalent machine (back-EMF, resistance)")
    back_emf_v_per_krpm: Pos = Field(description="back-EMF constant, V per 1000 rpm (DC-equivalent)")
    resistance_ohm: Pos = Field(description="armature (DC-equivalent) resistance")
    no_load_current_a: NonNeg = Field(0.0, description="current drawn at no load, A")
    max_current_a: Pos = Field(description="current limit, A")
    controller_efficiency: Eff = Field(1.0, description="controller (inverter) efficiency")
    inductance_h: NonNeg | None = Field(None, description="recorded only: no effect in a quasi-static model")
    pole_pairs: Annotated[int, Field(ge=1)] | None = Field(None, description="recorded only")
    max_speed_radps: Pos | None = Field(None, description="highest machine speed, rad/s; default: where the back-EMF reaches the bus voltage")
    inertia_kgm2: NonNeg = Field(0.0, description="rotor inertia, kg m^2")


Motor = Annotated[MotorMap | MotorLossModel | MotorDC | MotorPowerFraction, Field(discriminator="model")]


class Engine(Strict):
    model: Literal["map"] = Field("map", description="map: fuel map and torque envelope from files")
    fuel_map: str = Field(description="bundled name or path: speed_radps,torque_nm,fuel_rate_gps (or bsfc_gpkwh)")
    envelope: str = Field(description="bundled name or path: speed_radps,max_torque_nm,closed_throttle_torque_nm")
    peak_torque_nm: Pos | None = Field(None, description="scale the maps to this peak torque, N m")
    peak_power_w: Pos | None = Field(None, description="scale the maps to this peak power, W")
    idle_speed_radps: Pos = Field(description="idle speed, rad/s")
    launch_speed_radps: Pos | None = Field(None, description="engine speed while the clutch slips at launch, rad/s; default: idle")
    idle_fuel_rate_gps: NonNeg | None = Field(None, description="fuel rate at idle, g/s; default: from the map at zero torque")
    max_speed_radps: Pos | None = Field(None, description="highest engine speed, rad/s; default: the map's")
    fuel: Literal["gasoline", "diesel", "custom"] = Field("gasoline", description="fuel: its lower heating value, density and CO2 per gram (custom: give them)")
    lhv_jpkg: Pos | None = Field(None, description="lower heating value, J/kg (fuel = 'custom', or to override)")
    density_kgpl: Pos | None = Field(None, description="fuel density, kg/l (fuel = 'custom', or to override)")
    co2_gpg: Pos | None = Field(None, description="g CO2 per g fuel")
    fuel_cut: bool = Field(True, description="no fuel while the engine is dragged (closed throttle, overrun)")
    stop_at_standstill: bool = Field(False, description="stop-start: engine off at standstill")
    inertia_kgm2: NonNeg = Field(0.0, description="crank and flywheel inertia, kg m^2")
    # the QSS Toolbox's engine conventions, as options
    fuel_cut_torque_nm: float | None = Field(None, description="QSS: no fuel wherever the clutch is closed and the "
                                             "torque is below this (instead of the cut-off at the drag torque)")
    idle_fuel_power_w: NonNeg | None = Field(None, description="QSS: the idle fuel given as a fuel power, W")
    accessory_fuel_power_w: NonNeg = Field(0.0, description="QSS: accessories as a fuel power added while the engine runs, W")

    @model_validator(mode="after")
    def _check(self):
        if self.peak_torque_nm is not None and self.peak_power_w is not None:
            raise ValueError("give peak_torque_nm or peak_power_w, not both")
        if self.idle_fuel_rate_gps is not None and self.idle_fuel_power_w is not None:
            raise ValueError("give idle_fuel_rate_gps or idle_fuel_power_w, not both")
        if self.fuel_cut_torque_nm is not None and not self.fuel_cut:
            raise ValueError("fuel_cut_torque_nm needs fuel_cut = true")
        if self.fuel == "custom" and None in (self.lhv_jpkg, self.density_kgpl, self.co2_gpg):
            raise ValueError("fuel = 'custom' needs lhv_jpkg, density_kgpl and co2_gpg")
        return self


class Battery(Strict):
    model: Literal["rint", "rc", "kibam", "constant_efficiency"] = Field(
        "rint", description="rint: internal resistance; rc: Thevenin with RC branches; kibam: kinetic two-well "
        "model; constant_efficiency: stored energy and one constant one-way efficiency (FASTSim)")
    energy_capacity_j: Pos | None = Field(None, description="constant_efficiency: energy between SOC 0 and 1, J")
    efficiency: Eff | None = Field(None, description="constant_efficiency: one-way efficiency (round trip its square)")
    nominal_voltage_v: Pos = Field(360.0, description="constant_efficiency: the voltage currents are reported at")
    rc_r_ohm: list[Pos] | None = Field(None, description="rc: branch resistances per cell, ohm")
    rc_tau_s: list[Pos] | None = Field(None, description="rc: branch time constants, s")
    kibam_c: Annotated[float, Field(gt=0, le=1)] | None = Field(None, description="kibam: available-well fraction")
    kibam_k_per_s: Pos | None = Field(None, description="kibam: rate constant k (Manwell & McGowan), 1/s")
    cell: str | None = Field(None, description="bundled name or path: temperature_c,soc,ocv_v,r_discharge_ohm,r_charge_ohm,capacity_ah,coulombic_efficiency")
    cells_series: Annotated[int, Field(ge=1)] = Field(1, description="cells in series")
    cells_parallel: Annotated[int, Field(ge=1)] = Field(1, description="cells in parallel")
    capacity_ah: Pos | None = Field(None, description="per cell; default from the table")
    coulombic_efficiency: Eff | None = Field(None, description="charge out / charge in; default from the table")
    temperature_c: TemperatureC = Field(25.0, description="cell temperature at which the table is read, °C")
    soc_init: Frac = Field(0.9, description="state of charge at the start of a run")
    soc_min: Frac = Field(0.0, description="lowest usable state of charge")
    soc_max: Frac = Field(1.0, description="highest usable state of charge")
    max_discharge_power_w: Pos | None = Field(None, description="pack discharge power limit at the terminals, W")
    max_charge_power_w: Pos | None = Field(None, description="pack charge power limit at the terminals, W")
    max_current_a: Pos | None = Field(None, description="pack current limit, A")
    min_cell_voltage_v: NonNeg | None = Field(None, description="lowest cell terminal voltage, V")
    max_cell_voltage_v: Pos | None = Field(None, description="highest cell terminal voltage, V")
    cell_mass_kg: PosMass | None = Field(None, description="if given, the pack mass is added to chassis.mass_kg")

    @model_validator(mode="after")
    def _window(self):
        if self.model == "rc":
            if not self.rc_r_ohm or not self.rc_tau_s or len(self.rc_r_ohm) != len(self.rc_tau_s):
                raise ValueError("model = 'rc' needs rc_r_ohm and rc_tau_s lists of the same length (1 or 2 branches)")
        elif self.rc_r_ohm is not None or self.rc_tau_s is not None:
            raise ValueError("rc_r_ohm and rc_tau_s apply only to model = 'rc'")
        if self.model == "kibam":
            if self.kibam_c is None or self.kibam_k_per_s is None:
                raise ValueError("model = 'kibam' needs kibam_c and kibam_k_per_s")
        elif self.kibam_c is not None or self.kibam_k_per_s is not None:
            raise ValueError("kibam_c and kibam_k_per_s apply only to model = 'kibam'")
        constant = self.model == "constant_efficiency"
        if constant and (self.energy_capacity_j is None or self.efficiency is None):
            raise ValueError("model = 'constant_efficiency' needs energy_capacity_j and efficiency")
        if not constant and (self.energy_capacity_j is not None or self.efficiency is not None):
            raise ValueError("energy_capacity_j and efficiency apply only to model = 'constant_efficiency'")
        if not constant and self.cell is None:
            raise ValueError(f"model = '{self.model}' needs cell (and cells_series)")
        if constant and self.cell is not None:
            raise ValueError("model = 'constant_efficiency' takes no cell table")
        if self.soc_min >= self.soc_max:
            raise ValueError(f"soc_min ({self.soc_min}) must be below soc_max ({self.soc_max})")
        if not self.soc_min <= self.soc_init <= self.soc_max:
            raise ValueError(f"soc_init ({self.soc_init}) must lie in [soc_min, soc_max]")
        return self


class Brakes(Strict):
    regen_share: Frac = Field(1.0, description="share of braking on the driven axle, available for regeneration")
    regen_min_speed_mps: NonNeg = Field(0.0, description="below this vehicle speed braking is all friction, m/s")
    regen_max_power_w: Pos | None = Field(None, description="at the machine shaft")
    regen_max_torque_nm: Pos | None = Field(None, description="at the machine shaft")


class Accessories(Strict):
    electrical_power_w: NonNeg = Field(0.0, description="constant electric accessory load, W")
    mechanical_power_w: NonNeg = Field(0.0, description="constant load on the engine shaft (pumps, fans), W")
    alternator_efficiency: Eff = Field(1.0, description="conventional: electric load / engine shaft power without a [power_net]")
    while_braking: Literal["from_braking", "from_fuel"] = Field(
        "from_braking", description="a conventional car's engine-driven accessories while braking: driven by "
        "the braking (the engine at cut-off), or by the fired engine as FASTSim does")


class Charger(Strict):
    """Charger from the wall (AC) to the battery terminals (DC): ``E_ac = E_dc / η`` (see qsim.stages.charger).

    ``model = "constant"``: one efficiency. ``model = "table"``: efficiency against the DC charging
    power, lists ``dc_power_w`` and ``efficiency`` (linear interpolation, clamped at the ends).
    """

    model: Literal["constant", "table"] = Field("constant", description="constant: one efficiency; table: efficiency against DC power")
    efficiency: Eff | list[Eff] = Field(description="DC energy out / AC energy in; a list for model = 'table'")
    dc_power_w: list[Pos] | None = Field(None, description="model = 'table': DC powers of the efficiency list, W")
    charge_power_w: Pos = Field(7000.0, description="DC power into the battery terminals while recharging, W "
                                "(capped by battery.max_charge_power_w)")

    @model_validator(mode="after")
    def _table(self):
        if self.model == "constant":
            if isinstance(self.efficiency, list) or self.dc_power_w is not None:
                raise ValueError("model = 'constant' takes one efficiency and no dc_power_w; "
                                 "use model = 'table' for efficiency against power")
            return self
        if not isinstance(self.efficiency, list) or self.dc_power_w is None:
            raise ValueError("model = 'table' needs the lists dc_power_w and efficiency")
        if len(self.dc_power_w) != len(self.efficiency) or len(self.dc_power_w) < 2:
            raise ValueError(f"dc_power_w ({len(self.dc_power_w)} values) and efficiency "
                             f"({len(self.efficiency)} values) need the same length, at least 2")
        if any(b <= a for a, b in zip(self.dc_power_w, self.dc_power_w[1:])):
            raise ValueError("dc_power_w must increase")
        return self


class PowerNetAlternator(Strict):
    """Engine-driven alternator: efficiency map over alternator speed × electric output, output limit."""

    efficiency_map: str = Field("ALT_14V_120A_efficiency", description="map (speed_radps, electric_power_w, efficiency)")
    output_limit: str = Field("ALT_14V_120A_output_limit", description="curve (speed_radps, max_power_w)")
    pulley_ratio: Pos = Field(2.5, description="alternator speed / engine speed")
    power_scale: Pos = Field(1.0, description="scales the map's power axis and the output limit (other ratings)")


class PowerNetBattery(Strict):
    """Low-voltage battery, Rint: OCV linear in SOC, constant internal resistance."""

    nominal_voltage_v: Literal[12, 42] = Field(12, description="12 V or 42 V power net")
    capacity_ah: Pos = Field(70.0, description="LV battery capacity, Ah")
    resistance_ohm: Pos | None = Field(None, description="internal resistance, Ω; default 8 mΩ × (V/12)")
    ocv_empty_v: Pos | None = Field(None, description="OCV at SOC 0, V; default 11.8 V × (V/12)")
    ocv_full_v: Pos | None = Field(None, description="OCV at SOC 1, V; default 12.7 V × (V/12)")
    soc_init: Frac = Field(0.8, description="LV battery state of charge at the start")
    soc_min: Frac = Field(0.6, description="lower end of the SOC window of the braking-charge rule")
    soc_max: Frac = Field(0.9, description="upper end of the SOC window of the braking-charge rule")
    max_charge_power_w: Pos = Field(700.0, description="charge acceptance at the terminals, W")

    @model_validator(mode="after")
    def _window(self):
        if not self.soc_min < self.soc_max:
            raise ValueError(f"soc_min ({self.soc_min:g}) must be below soc_max ({self.soc_max:g})")
        if self.ocv_empty_v is not None and self.ocv_full_v is not None and not self.ocv_empty_v < self.ocv_full_v:
            raise ValueError("ocv_empty_v must be below ocv_full_v")
        return self


class PowerNet(Strict):
    """Conventional car's low-voltage power net (see qsim.powertrains.power_net): alternator, LV battery, loads.

    With it, every electric load (accessories.electrical_power_w, the [auxiliaries] and loads_w) is fed
    from the LV bus through the alternator map; accessories.alternator_efficiency is not used."""

    mode: Literal["regulated", "braking_charge"] = Field(
        "regulated", description="regulated: the alternator follows the load; braking_charge: charges while braking")
    loads_w: NonNeg = Field(0.0, description="lumped electric loads (control units, pumps, fans, …), W")
    alternator: PowerNetAlternator = PowerNetAlternator()
    battery: PowerNetBattery = PowerNetBattery()


class Genset(Strict):
    """Engine–generator set of a series hybrid (see qsim.stages.genset): the engine drives the [generator]."""

    speed_ratio: Pos = Field(1.0, description="generator speed / engine speed")
    min_power_w: NonNeg = Field(0.0, description="lowest electric output while running, W")
    max_power_w: Pos | None = Field(None, description="highest electric output, W; default: the operating line's maximum")
    min_on_time_s: NonNeg = Field(0.0, description="once started, the engine runs at least this long, s")
    min_off_time_s: NonNeg = Field(0.0, description="once stopped, the engine stays off at least this long, s")
    start_fuel_g: NonNeg = Field(0.0, description="fuel penalty per engine start, g")
    line_points: Annotated[int, Field(ge=11, le=5001)] = Field(401, description="power nodes of the operating line")

    @model_validator(mode="after")
    def _range(self):
        if self.max_power_w is not None and self.min_power_w >= self.max_power_w:
            raise ValueError(f"empty genset power range: min_power_w ({self.min_power_w:g}) must be below "
                             f"max_power_w ({self.max_power_w:g})")
        return self


def _hysteresis(model):
    if model.soc_low >= model.soc_high:
        raise ValueError(f"soc_low ({model.soc_low}) must be below soc_high ({model.soc_high})")
    return model


class ThermostatControl(Strict):
    """Genset on below soc_low until above soc_high, at power_w (default: best-efficiency point)."""

    soc_low: Frac = Field(0.5, description="genset switches on below this SOC")
    soc_high: Frac = Field(0.7, description="genset switches off above this SOC")
    power_w: Pos | None = Field(None, description="genset electric output while on, W; default: best efficiency")

    _check = model_validator(mode="after")(_hysteresis)


class PowerFollowerControl(Strict):
    """Genset follows the bus demand (+ charge_power_w below soc_low until above soc_high)."""

    soc_low: Frac = Field(0.5, description="charging starts below this SOC")
    soc_high: Frac = Field(0.7, description="charging stops above this SOC")
    on_power_w: NonNeg | None = Field(None, description="demand from which the genset runs, W; default: lowest "
                                      "power at 90 % of the genset's best efficiency")
    charge_power_w: NonNeg | None = Field(None, description="added to the demand while charging, W; default: "
                                          "half the best-efficiency power")

    _check = model_validator(mode="after")(_hysteresis)


class EcmsControl(Strict):
    equivalence_factor: Pos | None = Field(None, description="fixed s; default: found so that the cycle ends "
                                           "charge-sustaining")
    soc_penalty: NonNeg = Field(0.0, description="k of s(SOC) = s·(1 - k·((SOC - soc_target)/(window/2))^3); 0 = off")


class DpControl(Strict):
    soc_grid_points: Annotated[int, Field(ge=11, le=20001)] = Field(500, description="SOC grid points of the dynamic programme")
    soc_min: Frac | None = Field(None, description="grid window; default: battery.soc_min")
    soc_max: Frac | None = Field(None, description="grid window; default: battery.soc_max")
    engine_state: bool | None = Field(None, description="carry the engine state; default: when the genset has a "
                                      "start penalty or minimum on/off times")

    @model_validator(mode="after")
    def _window(self):
        if self.soc_min is not None and self.soc_max is not None and self.soc_min >= self.soc_max:
            raise ValueError(f"soc_min ({self.soc_min}) must be below soc_max ({self.soc_max})")
        return self


class Control(Strict):
    """Supervisory control of a series hybrid (see qsim.strategies.registry)."""

    strategy: Literal[NAMES] = Field(THERMOSTAT, description="supervisory strategy of the genset")  # (Literal of a tuple: each name one choice)
    soc_target: Frac | None = Field(None, description="SOC the strategies sustain; default: battery.soc_init")
    soc_iteration: bool = Field(False, description="rule strategies: iterate the initial SOC until the cycle "
                                "ends where it started")
    cs_tolerance_soc: Annotated[float, Field(gt=0, le=0.2)] = Field(
        0.005, description="|SOC_end - SOC_start| counted as charge-sustaining")
    power_levels: Annotated[int, Field(ge=2, le=2000)] = Field(
        32, description="genset power levels (min to max power) that ecms and dp choose from")
    thermostat: ThermostatControl = ThermostatControl()
    power_follower: PowerFollowerControl = PowerFollowerControl()
    ecms: EcmsControl = EcmsControl()
    dp: DpControl = DpControl()


class VehicleSpec(Strict):
    schema_version: int = Field(description="version of the vehicle file format; 1")
    name: str = Field(description="the vehicle's name in reports and baselines")
    description: str = Field("", description="free text shown by qsim vehicles and qsim show")
    powertrain: Literal[registry.NAMES] = Field(description="powertrain plug-in: which sections the file needs and which stages run")  # type: ignore[valid-type]  # (the registry's names, one source)
    chassis: Chassis
    road_load: Annotated[RoadLoadPhysical | RoadLoadCoastdown, Field(discriminator="model")]
    wheel: Wheel
    final_drive: FinalDrive
    gearbox: Gearbox | None = None
    torque_converter: TorqueConverter | None = Field(None, description="conventional: an automatic gearbox's converter")
    motor: Motor | None = None
    engine: Annotated[Engine | EnginePowerFraction, Field(discriminator="model")] | None = None
    battery: Battery | None = None
    brakes: Brakes = Brakes()
    accessories: Accessories = Accessories()
    auxiliaries: Auxiliaries | None = None
    power_net: PowerNet | None = Field(None, description="conventional: low-voltage power net")
    charger: Charger | None = None
    generator: Motor | None = Field(None, description="series_hev: the genset's generator (with its inverter)")
    genset: Genset | None = Field(None, description="series_hev: engine-generator coupling and limits")
    control: Control | None = Field(None, description="series_hev: supervisory strategy")

    @model_validator(mode="after")
    def _components(self):
        registry.check_sections(self.powertrain, {s for s in registry.SECTIONS if getattr(self, s) is not None})
        if self.chassis.mass_kg is None:
            rl = self.road_load
            if not (rl.model == "coastdown" and rl.test_mass_kg is not None):
                raise ValueError("chassis.mass_kg is required (or road_load.test_mass_kg with model = 'coastdown')")
        gb, tc = self.gearbox, self.torque_converter
        if tc is not None and gb is not None and gb.model != "cvt" and tc.lockup_min_gear > gb.gear_count:
            raise ValueError(f"torque_converter.lockup_min_gear = {tc.lockup_min_gear} names a gear the gearbox "
                             f"lacks (it has {gb.gear_count})")
        if gb is not None and tc is None and (gb.pump_loss_w or gb.pump_loss_w_per_radps or gb.pump_loss_w_per_radps2):
            raise ValueError("gearbox.pump_loss_w… need a [torque_converter] (an automatic gearbox)")
        if "control" in registry.get(self.powertrain).allows and self.battery is not None:
            _check_control_window(self.control or Control(), self.battery)
        return self


def _check_control_window(c: Control, b: Battery) -> None:
    """The strategies' SOC thresholds must lie inside the battery's SOC window."""
    keys = [("control.thermostat.soc_low", c.thermostat.soc_low), ("control.thermostat.soc_high", c.thermostat.soc_high),
            ("control.power_follower.soc_low", c.power_follower.soc_low),
            ("control.power_follower.soc_high", c.power_follower.soc_high), ("control.soc_target", c.soc_target),
            ("control.dp.soc_min", c.dp.soc_min), ("control.dp.soc_max", c.dp.soc_max)]
    for key, v in keys:
        if v is not None and not b.soc_min <= v <= b.soc_max:
            raise ValueError(f"{key} ({v}) lies outside the battery's SOC window [battery.soc_min, battery.soc_max] "
                             f"= [{b.soc_min}, {b.soc_max}]")
