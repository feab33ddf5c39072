"""The vehicle file's gearbox sections: a stepped gearbox (manual or automatic, its shift map) or a
CVT, and an automatic's torque converter (:mod:`qsim.io.schema`)."""

from __future__ import annotations

from itertools import pairwise
from typing import Literal

from pydantic import Field, model_validator

from qsim.io.schema_types import Eff, Frac, NonNeg, Pos, Ratio, Strict

__all__ = ["Gearbox", "ShiftMap", "TorqueConverter"]


class ShiftMap(Strict):
    """Upshift and downshift lines over the accelerator demand (the wheels' power over the engine's
    peak power): per gear pair as vehicle speeds, or once as engine speeds (the ratios make them
    vehicle speeds)."""

    demand_fractions: list[Frac] = Field(min_length=2, description="demand points of the lines, increasing")
    upshift_speeds_mps: list[list[Pos]] | None = Field(None, description="per gear pair 1→2, 2→3, …: one speed per demand point")
    downshift_speeds_mps: list[list[Pos]] | None = Field(None, description="per gear pair 2→1, 3→2, …: one speed per demand point")
    upshift_engine_speeds_radps: list[Pos] | None = Field(None, description="engine speed of an upshift, per demand point")
    downshift_engine_speeds_radps: list[Pos] | None = Field(None, description="engine speed in the lower gear below which it downshifts into it, per demand point")
    min_time_in_gear_s: NonNeg = Field(2.0, description="a gear is held at least this long (except at a stop)")
    speed_scale: Pos = Field(1.0, description="every line's speed × this (a sweep parameter: earlier or later shifts)")

    @model_validator(mode="after")
    def _check(self):
        d = self.demand_fractions
        if any(b <= a for a, b in pairwise(d)):
            raise ValueError("shift_map.demand_fractions must increase")
        by_vehicle = self.upshift_speeds_mps is not None or self.downshift_speeds_mps is not None
        by_engine = self.upshift_engine_speeds_radps is not None or self.downshift_engine_speeds_radps is not None
        if by_vehicle == by_engine:
            raise ValueError("shift_map needs either upshift_speeds_mps and downshift_speeds_mps or "
                             "upshift_engine_speeds_radps and downshift_engine_speeds_radps")
        pair = ((self.upshift_speeds_mps, self.downshift_speeds_mps) if by_vehicle
                else (self.upshift_engine_speeds_radps, self.downshift_engine_speeds_radps))
        if None in pair:
            raise ValueError("shift_map needs both the upshift and the downshift lines")
        rows = pair if by_vehicle else ([pair[0]], [pair[1]])
        for name, lines in zip(("upshift", "downshift"), rows, strict=True):
            for line in lines:  # type: ignore[union-attr]
                if len(line) != len(d):
                    raise ValueError(f"shift_map: every {name} line needs one speed per demand point ({len(d)})")
        return self


class Gearbox(Strict):
    model: Literal["constant", "map", "cvt"] = Field("constant", description="constant: efficiencies; map: a torque-loss map; cvt: a continuously variable ratio")
    ratios: list[Ratio] | None = Field(None, min_length=1, max_length=32, description="the gears' ratios (not for model = 'cvt')")
    ratio_min: Pos | None = Field(None, description="cvt: the lowest ratio (overdrive)")
    ratio_max: Pos | None = Field(None, description="cvt: the highest ratio (launch)")
    ratio_steps: int = Field(41, ge=2, le=400, description="cvt: candidate ratios on a geometric grid over the range")
    efficiency_map: str | None = Field(None, description="cvt: efficiency over ratio x input torque: ratio,torque_nm,efficiency")
    schedule_speeds_mps: list[NonNeg] | None = Field(None, description="cvt, shift = 'schedule': vehicle speeds …")
    schedule_engine_speeds_radps: list[Pos] | None = Field(None, description="… and the engine speeds the ratio holds there")
    efficiency: Eff | list[Eff] = Field(1.0, description="one efficiency, or one per gear")
    loss_map: str | None = Field(None, description="torque-loss map (model = 'map'): speed_radps,torque_nm,loss_torque_nm")
    spin_loss_w: NonNeg = Field(0.0, description="speed-independent spin loss while turning, W")
    inertia_kgm2: NonNeg = Field(0.0, description="at the gearbox input, kg m^2")
    shift: Literal["min_fuel", "schedule", "cycle", "shift_map"] = Field("min_fuel", description="gear choice: min_fuel (lowest fuel per interval), schedule (upshift speeds), cycle (the cycle's gear column) or shift_map (an automatic's lines with hysteresis)")
    upshift_speeds_mps: list[Pos] | None = Field(None, description="schedule: vehicle speeds of the upshifts 1→2, 2→3, …")
    shift_map: ShiftMap | None = Field(None, description="shift = 'shift_map': the lines with hysteresis")
    pump_loss_w: NonNeg = Field(0.0, description="automatic: hydraulic pump power c0 + c1·ω + c2·ω² at engine speed ω: c0, W")
    pump_loss_w_per_radps: NonNeg = Field(0.0, description="c1, W per rad/s")
    pump_loss_w_per_radps2: NonNeg = Field(0.0, description="c2, W per (rad/s)^2")

    @model_validator(mode="after")
    def _check(self):
        if self.model == "cvt":
            return self._check_cvt()
        if self.ratios is None:
            raise ValueError("missing key gearbox.ratios (or set model = 'cvt' with ratio_min and ratio_max)")
        n = len(self.ratios)
        if isinstance(self.efficiency, list) and len(self.efficiency) != n:
            raise ValueError(f"efficiency has {len(self.efficiency)} values for {n} gears")
        if self.shift == "schedule":
            if self.upshift_speeds_mps is None or len(self.upshift_speeds_mps) != n - 1:
                raise ValueError(f"shift = 'schedule' needs upshift_speeds_mps with {n - 1} increasing speeds")
            s = self.upshift_speeds_mps
            if any(b <= a for a, b in pairwise(s)):
                raise ValueError("upshift_speeds_mps must increase")
        if self.model == "map" and not self.loss_map:
            raise ValueError("model = 'map' needs loss_map")
        if self.shift == "shift_map":
            if self.shift_map is None:
                raise ValueError("shift = 'shift_map' needs a [gearbox.shift_map] table")
            lines = self.shift_map.upshift_speeds_mps
            for name, got in (("upshift_speeds_mps", lines), ("downshift_speeds_mps", self.shift_map.downshift_speeds_mps)):
                if got is not None and len(got) != n - 1:
                    raise ValueError(f"shift_map.{name} needs {n - 1} lines (one per gear pair), got {len(got)}")
        return self


    def _check_cvt(self):
        if self.ratios is not None:
            raise ValueError("a CVT (model = 'cvt') has ratio_min and ratio_max, not gearbox.ratios")
        if self.ratio_min is None or self.ratio_max is None:
            raise ValueError("model = 'cvt' needs gearbox.ratio_min and gearbox.ratio_max")
        if self.ratio_min >= self.ratio_max:
            raise ValueError(f"gearbox.ratio_min ({self.ratio_min:g}) must be below gearbox.ratio_max "
                             f"({self.ratio_max:g})")
        if isinstance(self.efficiency, list):
            raise ValueError("a CVT's gearbox.efficiency is one number (or give gearbox.efficiency_map)")  # noqa: TRY004
        if self.shift not in ("min_fuel", "schedule"):
            raise ValueError("a CVT's shift is 'min_fuel' (the engine's optimal line) or 'schedule'")
        if self.shift == "schedule":
            v, w = self.schedule_speeds_mps, self.schedule_engine_speeds_radps
            if v is None or w is None or len(v) != len(w) or len(v) < 2:
                raise ValueError("a CVT with shift = 'schedule' needs schedule_speeds_mps and "
                                 "schedule_engine_speeds_radps of the same length (two points or more)")
            if any(b <= a for a, b in pairwise(v)):
                raise ValueError("gearbox.schedule_speeds_mps must increase")
        return self

    @property
    def gear_count(self) -> int:
        return self.ratio_steps if self.model == "cvt" else len(self.ratios or ())


class TorqueConverter(Strict):
    """The converter of an automatic gearbox (its presence makes the gearbox an automatic)."""

    curve: str = Field("TC_GENERIC", description="bundled name or path: speed_ratio,torque_ratio,k_factor_radps_per_sqrtnm")
    k_factor_scale: Pos = Field(1.0, description="K × this: a looser (> 1) or stiffer (< 1) converter of the same shape")
    lockup: Literal["schedule", "always", "never"] = Field("schedule", description="lock-up clutch: by the schedule below, always closed, or never")
    lockup_min_gear: int = Field(2, ge=1, description="schedule: locked in this gear and above …")
    lockup_min_speed_mps: NonNeg = Field(5.0, description="… at or above this vehicle speed")
    slip_band_mps: NonNeg = Field(0.0, description="controlled slip of the locked converter below this speed")
    slip_radps: NonNeg = Field(0.0, description="that slip, rad/s")
    neutral_at_stop: bool = Field(False, description="disengage at a stop: no converter load on the idling engine")
