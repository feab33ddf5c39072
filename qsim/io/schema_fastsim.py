"""Vehicle-file sections of the models that follow FASTSim's conventions: a machine and an engine
of efficiency over their output-power fraction (``model = "power_fraction"``; see
:mod:`qsim.stages.motor` and :func:`qsim.stages.engine.power_fraction_engine`)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from qsim.io.schema_types import NonNeg, Pos, Strict


class MotorPowerFraction(Strict):
    """Efficiency against the output-power fraction ``|P_mech|/P_max`` (FASTSim's electric machine):
    ``P_el = P_mech/η`` motoring, ``P_el = P_mech·η_regen`` generating."""

    model: Literal["power_fraction"] = Field(description="efficiency against the output-power fraction (FASTSim's machine)")
    efficiency_curve: str = Field(description="path: power_fraction,efficiency (fractions 0 to 1)")
    max_power_w: Pos = Field(description="mechanical output power limit, both quadrants, W")
    max_torque_nm: Pos = Field(description="shaft torque limit, N m")
    max_speed_radps: Pos = Field(description="highest shaft speed, rad/s")
    regen_efficiency: Literal["same_fraction", "at_zero_power"] = Field(
        "same_fraction", description="generating: the curve at the same |P|/P_max, or its value at 0 "
        "(FASTSim 3.1.0, which clamps a negative fraction to 0)")
    inertia_kgm2: NonNeg = Field(0.0, description="rotor inertia, kg m^2")


class EnginePowerFraction(Strict):
    """Efficiency against the output-power fraction ``P/P_max`` (FASTSim's fuel converter,
    ``eff_interp_from_pwr_out``): fuel power ``P/η(P/P_max)`` whatever the speed; no drag torque."""

    model: Literal["power_fraction"] = Field(description="efficiency against the output-power fraction (FASTSim's fuel converter)")
    efficiency_curve: str = Field(description="path: power_fraction,efficiency (fractions 0 to 1)")
    max_power_w: Pos = Field(description="rated power, W")
    idle_speed_radps: Pos = Field(description="the speed the engine idles at (fuel depends on power only)")
    max_speed_radps: Pos = Field(description="highest engine speed, rad/s")
    idle_fuel_rate_gps: NonNeg | None = Field(None, description="fuel at idle, g/s (default: the curve at zero power)")
    fuel: Literal["gasoline", "diesel", "custom"] = Field("gasoline", description="fuel (custom: give lhv_jpkg, density_kgpl, co2_gpg)")
    lhv_jpkg: Pos | None = Field(None, description="lower heating value, J/kg (default: the fuel's)")
    density_kgpl: Pos | None = Field(None, description="fuel density, kg/L (default: the fuel's)")
    co2_gpg: Pos | None = Field(None, description="g CO2 per g fuel")
    stop_at_standstill: bool = Field(False, description="stop-start: engine off at standstill")
    inertia_kgm2: NonNeg = Field(0.0, description="crank and flywheel inertia, kg m^2")

    @model_validator(mode="after")
    def _check(self):
        if self.fuel == "custom" and None in (self.lhv_jpkg, self.density_kgpl, self.co2_gpg):
            raise ValueError("fuel = 'custom' needs lhv_jpkg, density_kgpl and co2_gpg")
        return self
