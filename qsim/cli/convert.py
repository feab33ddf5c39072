"""``qsim coastdown``: Cd and Crr from coast-down coefficients (qsim.io.conveniences)."""

from __future__ import annotations

import click

from qsim.cli.common import format_option, reports_errors, to_json
from qsim.core.errors import OptionError


@click.command()
@click.argument("a_n", type=float, metavar="A_N")
@click.argument("b_nspm", type=float, metavar="B_NSPM")
@click.argument("c_ns2pm2", type=float, metavar="C_NS2PM2")
@click.option("--mass-kg", type=float, required=True, help="Test mass (equivalent test weight), kg.")
@click.option("--frontal-area-m2", type=float, required=True, help="Frontal area, m².")
@click.option("--air-density-kgpm3", type=float, default=1.2, show_default=True, help="Air density, kg/m³.")
@format_option
@reports_errors()
def coastdown(a_n, b_nspm, c_ns2pm2, mass_kg, frontal_area_m2, air_density_kgpm3, fmt):
    """Convert coast-down coefficients F = A + B·v + C·v² (N, N/(m/s), N/(m/s)²) to Cd and Crr.

    Crr = A/(m g), speed-proportional Crr = B/(m g), Cd = 2C/(ρ A_f). A warning names each result
    outside what road cars have (Cd 0.15–0.8, Crr 0.004–0.025, B < 0). A negative B follows `--`
    (qsim coastdown --mass-kg 1500 --frontal-area-m2 2.2 -- 150 -0.5 0.4).

    \b
    Example (the bundled bolt_ev_coastdown: EPA's 2022 Chevrolet Bolt EV in SI units):
      qsim coastdown 135.715 0.151246 0.478778 --mass-kg 1757.67 --frontal-area-m2 2.39
    """
    from qsim.io.conveniences import coastdown_to_physical

    try:
        fit = coastdown_to_physical(a_n, b_nspm, c_ns2pm2, mass_kg, frontal_area_m2, air_density_kgpm3)
    except ValueError as exc:
        raise OptionError(str(exc), fix="give --mass-kg, --frontal-area-m2 and --air-density-kgpm3 > 0") from None
    doc = {"drag_coefficient": fit.drag_coefficient, "rolling_coefficient": fit.rolling_coefficient,
           "rolling_coefficient_spm": fit.rolling_coefficient_spm, "warnings": list(fit.warnings)}
    if fmt == "json":
        click.echo(to_json(doc))
    else:
        click.echo(f"drag_coefficient = {fit.drag_coefficient:.4f}")
        click.echo(f"rolling_coefficient = {fit.rolling_coefficient:.5f}")
        click.echo(f"rolling_coefficient_spm = {fit.rolling_coefficient_spm:.3e}")
    for w in fit.warnings:
        click.echo(f"Warning: {w}", err=True)
