"""The vehicle file's ``[auxiliaries]`` section: HVAC, lighting, power steering and other loads."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from qsim.io.schema_types import Eff, Frac, NonNeg, Pos, Signed, Strict, TemperatureC


class AuxHvac(Strict):
    """Cabin heating/cooling (see qsim.stages.auxiliaries): steady heat balance UA·ΔT + ventilation − gains."""

    heating: Literal["resistive", "heat_pump", "waste_heat", "none"] = Field("resistive", description="heat source: resistive heater, heat pump, engine waste heat, or none")
    cooling: bool = Field(True, description="whether the A/C runs when the cabin needs cooling")
    set_point_c: TemperatureC = Field(21.0, description="cabin set-point, °C")
    ambient_temp_c: TemperatureC = Field(20.0, description="ambient, °C, where the cycle has no ambient_temp_c column")
    ua_w_per_k: NonNeg = Field(100.0, description="cabin conductance to ambient, W/K")
    ventilation_kgps: NonNeg = Field(0.03, description="fresh-air mass flow, kg/s")
    solar_gain_w: NonNeg = Field(0.0, description="solar heat into the cabin, W")
    occupant_heat_w: NonNeg = Field(0.0, description="occupants' heat into the cabin, W")
    deadband_k: NonNeg = Field(0.0, description="no heating or cooling within this many K of the set-point")
    heater_efficiency: Eff = Field(0.95, description="resistive heater: heat / electric power")
    heat_pump_cop_at_0c: Pos = Field(2.5, description="heat pump COP at 0 °C ambient")
    heat_pump_cop_per_k: Signed = Field(0.05, description="COP change per K of ambient")
    heat_pump_min_ambient_c: TemperatureC = Field(-10.0, description="below this the resistive heater runs")
    cooling_cop: Pos = Field(2.5, description="A/C coefficient of performance")
    blower_w: NonNeg = Field(150.0, description="blower power while heating or cooling, W")
    max_heating_w: Pos | None = Field(None, description="heater thermal capacity, W (default: unlimited)")
    max_cooling_w: Pos | None = Field(None, description="A/C thermal capacity, W (default: unlimited)")


class AuxLighting(Strict):
    """Lamps: low beam + tail (always, if headlights_on), brake lamps while braking, turn signals at turns."""

    headlights_on: bool = Field(True, description="low beam and tail lamps on for the whole run")
    low_beam_w: NonNeg = Field(110.0, description="low beam lamps, W")
    tail_w: NonNeg = Field(20.0, description="tail and position lamps, W")
    brake_w: NonNeg = Field(47.0, description="brake lamps while braking, W")
    turn_signal_w: NonNeg = Field(47.0, description="one side's indicator lamps while lit, W")
    turn_signal_duty: Frac = Field(0.5, description="share of the time a lit indicator is on")
    brake_at_standstill: bool = Field(True, description="brake lamps lit while standing (foot on the brake)")
    turn_curvature_1pm: Pos = Field(1.0 / 30.0, description="|curvature| from which the road turns, 1/m")
    turn_min_angle_rad: NonNeg = Field(0.5235987755982988, description="heading change that makes a turn, rad")
    turn_lead_s: NonNeg = Field(3.0, description="signal on this long before the turn, s")


class AuxSteering(Strict):
    """Electric power steering: P = P_standby + M_park·v_h²/(v_h²+v²)·|dδ_sw/dt|/η."""

    wheelbase_m: Pos = Field(2.7, description="wheelbase, m (steering angle from path curvature)")
    steering_ratio: Pos = Field(15.0, description="steering-wheel angle / road-wheel angle")
    park_torque_nm: NonNeg = Field(50.0, description="rack load at the steering wheel when parking, N m")
    half_speed_mps: Pos = Field(5.0, description="speed at which the steering effort halves, m/s")
    efficiency: Eff = Field(0.7, description="electric power steering efficiency")
    standby_w: NonNeg = Field(10.0, description="standby power, W")


class AuxOther(Strict):
    power_w: NonNeg = Field(description="constant electric load (infotainment, control units), W")


class Auxiliaries(Strict):
    """Auxiliary subsystems, each its own audit line (see qsim.stages.auxiliaries)."""

    hvac: AuxHvac | None = None
    lighting: AuxLighting | None = None
    steering: AuxSteering | None = None
    other: AuxOther | None = None
