"""The vehicle file's ``[auxiliaries]`` section: HVAC, lighting, power steering and other loads."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from qsim.io.schema_types import Eff, Frac, NonNeg, Pos, Signed, Strict, TemperatureC


class AuxHvac(Strict):
    """Cabin heating/cooling (see qsim.stages.auxiliaries): steady heat balance UA·ΔT + ventilation − gains."""

    heating: Literal["resistive", "heat_pump", "waste_heat", "none"] = "resistive"
    cooling: bool = True
    set_point_c: TemperatureC = Field(21.0, description="cabin set-point, °C")
    ambient_temp_c: TemperatureC = Field(20.0, description="ambient, °C, where the cycle has no ambient_temp_c column")
    ua_w_per_k: NonNeg = Field(100.0, description="cabin conductance to ambient, W/K")
    ventilation_kgps: NonNeg = Field(0.03, description="fresh-air mass flow, kg/s")
    solar_gain_w: NonNeg = 0.0
    occupant_heat_w: NonNeg = 0.0
    deadband_k: NonNeg = 0.0
    heater_efficiency: Eff = 0.95
    heat_pump_cop_at_0c: Pos = 2.5
    heat_pump_cop_per_k: Signed = Field(0.05, description="COP change per K of ambient")
    heat_pump_min_ambient_c: TemperatureC = Field(-10.0, description="below this the resistive heater runs")
    cooling_cop: Pos = 2.5
    blower_w: NonNeg = 150.0
    max_heating_w: Pos | None = Field(None, description="heater thermal capacity, W (default: unlimited)")
    max_cooling_w: Pos | None = Field(None, description="A/C thermal capacity, W (default: unlimited)")


class AuxLighting(Strict):
    """Lamps: low beam + tail (always, if headlights_on), brake lamps while braking, turn signals at turns."""

    headlights_on: bool = True
    low_beam_w: NonNeg = 110.0
    tail_w: NonNeg = 20.0
    brake_w: NonNeg = 47.0
    turn_signal_w: NonNeg = Field(47.0, description="one side's indicator lamps while lit, W")
    turn_signal_duty: Frac = 0.5
    brake_at_standstill: bool = True
    turn_curvature_1pm: Pos = Field(1.0 / 30.0, description="|curvature| from which the road turns, 1/m")
    turn_min_angle_rad: NonNeg = Field(0.5235987755982988, description="heading change that makes a turn, rad")
    turn_lead_s: NonNeg = Field(3.0, description="signal on this long before the turn, s")


class AuxSteering(Strict):
    """Electric power steering: P = P_standby + M_park·v_h²/(v_h²+v²)·|dδ_sw/dt|/η."""

    wheelbase_m: Pos = 2.7
    steering_ratio: Pos = 15.0
    park_torque_nm: NonNeg = Field(50.0, description="rack load at the steering wheel when parking, N m")
    half_speed_mps: Pos = 5.0
    efficiency: Eff = 0.7
    standby_w: NonNeg = 10.0


class AuxOther(Strict):
    power_w: NonNeg = Field(description="constant electric load (infotainment, control units), W")


class Auxiliaries(Strict):
    """Auxiliary subsystems, each its own audit line (see qsim.stages.auxiliaries)."""

    hvac: AuxHvac | None = None
    lighting: AuxLighting | None = None
    steering: AuxSteering | None = None
    other: AuxOther | None = None
